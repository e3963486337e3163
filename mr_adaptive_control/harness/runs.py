"""
One strategy of the paper's comparison through the in-process graph (``mrac simulate --graph``).

:func:`run_graph` runs it with the offline runner's parameter values and gives the histories,
counters and metrics; :func:`simulate_graph` only the metrics.
"""

from dataclasses import dataclass
import json
import os

import rclpy
from rclpy.parameter import Parameter

from mr_adaptive_control import builders, scenario, strategies
from mr_adaptive_control import topics as T
from mr_adaptive_control.bag.offline import run_bag_name
from mr_adaptive_control.core.runner import RunResult
from mr_adaptive_control.core.validation import ConfigError
from mr_adaptive_control.harness.graph import Graph
from mr_adaptive_control.nodes.recorder import RecorderNode


#: Topics :func:`run_graph` collects: what RunResult and the metrics need (collecting the
#: rest would only slow the graph down).
_RUN_TOPICS = tuple(t.name for t in T.MEASUREMENT_TOPICS) + (
    T.DAMPER_ESTIMATE.name, T.REFERENCE_STATE.name, T.LQG_STATE.name,
    T.FORCE_COMMAND.name, T.DIAGNOSTICS.name)
#: Telemetry topics, /damper/force_command last so that its f_c is the one kept.
_TELEMETRY = (T.DAMPER_ESTIMATE.name, T.REFERENCE_STATE.name, T.LQG_STATE.name,
              T.FORCE_COMMAND.name)


@dataclass
class GraphRun:
    """
    What :func:`run_graph` returns.

    ``plant``: the plant node's core Plant (its damper is the truth); ``result``: the
    RunResult; ``metrics``: the ``mrac simulate --json`` dict; ``counters``: the plant node's
    voltage counters; ``wall``: wall seconds of the lockstep run; ``bag``: the bag directory
    (None if not recorded); ``values``: the parameter values every node was given.
    """

    plant: object
    result: RunResult
    metrics: dict
    counters: dict
    wall: float
    bag: object
    values: dict


def run_graph(strategy, overrides, duration=None, bag_dir=None, timeout=None):
    """
    Run one strategy through the node graph in lockstep; return a :class:`GraphRun`.

    The parameter values are ``strategies.scenario_values(strategy, **overrides)`` (the same
    values the offline ``scenario.run_scenario`` builds its core objects from), given to every
    node; ``duration`` defaults to the offline default (the record plus 1 s, whole seconds).
    ``bag_dir``: also record every contract topic (in-process ``RecorderNode``, simulated
    log time) into ``bag_dir/<scenario>-<strategy>-<UTC time>``, named as offline runs are.
    ``timeout``: wall seconds for the run (default 60 + 30 per simulated second), then
    TimeoutError.
    """
    values = strategies.scenario_values(strategy, **overrides)
    if values['sensors'] == 'lab':
        raise ConfigError("sensors: lab: the graph's topics carry the lab's readings, not "
                          'the response its metrics need (run it offline, or record a bag)')
    clock = T.SampleClock.from_rate(values['rate_hz'])
    if duration is None:
        duration = scenario.default_duration(builders.build_plant(values, clock.dt))
    if not duration > 0.0:
        raise ValueError(f'duration must be > 0, got {duration!r}')
    values['duration'] = float(duration)
    nodes, node_params = strategies.graph(strategy, values)
    timeout = 60.0 + 30.0 * float(duration) if timeout is None else timeout
    bag = None
    with Graph(nodes, params=values, node_params=node_params, collect=_RUN_TOPICS) as graph:
        recorder = None
        if bag_dir is not None:
            recorder = _add_recorder(graph, bag_dir, strategy, values)
            bag = recorder.path
        wall = graph.run(timeout=timeout)
        if recorder is not None:
            graph.spin(0.2)
            recorder.close()
        result = graph.result(telemetry_topics=_TELEMETRY)
        counters = graph.plant.counters()
        plant = graph.plant.plant
    metrics = scenario.scenario_metrics(plant, result)
    return GraphRun(plant=plant, result=result, metrics=metrics, counters=counters, wall=wall,
                    bag=bag, values=values)


_RECORDER_NAME = 'harness_recorder'


def _add_recorder(graph, bag_dir, strategy, values):
    """Add a RecorderNode of every contract topic to ``graph``; return it."""
    name = run_bag_name(values, strategy)
    out = os.path.join(str(bag_dir), name)
    suffix = 1
    while os.path.exists(out):
        suffix += 1
        out = os.path.join(str(bag_dir), f'{name}-{suffix}')
    os.makedirs(str(bag_dir), exist_ok=True)
    overrides = [Parameter('use_sim_time', value=True),
                 Parameter('scenario', value=str(strategy)),
                 Parameter('run_parameters', value=json.dumps(values, default=list))]
    # its start/close lines would interleave with the demo's table: warnings only
    rclpy.logging.set_logger_level(_RECORDER_NAME, rclpy.logging.LoggingSeverity.WARN)
    recorder = RecorderNode(_RECORDER_NAME, out=out, context=graph.context,
                            parameter_overrides=overrides, use_global_arguments=False,
                            start_parameter_services=False)
    return graph.add_node(_RECORDER_NAME, recorder)


def simulate_graph(strategy, overrides, duration=None, bag_dir=None):
    """
    Run one strategy through the node graph in lockstep; return the metrics dict.

    The dict is the one ``scenario.run_scenario`` returns for the same ``strategy`` and
    ``overrides`` (``RunResult.metrics()`` plus identifier_convergence_time, theta_final,
    theta_S_final): equal to it to 1e-9 relative, since lockstep reproduces the offline run.
    ``bag_dir``: see :func:`run_graph`.
    """
    return run_graph(strategy, overrides, duration, bag_dir=bag_dir).metrics
