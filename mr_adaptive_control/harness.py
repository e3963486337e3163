"""
Launch-free harness: build a node graph in one process, run it, collect topics as numpy arrays.

Public API
----------
:class:`Graph` builds chosen nodes (names of :data:`NODES`) with shared and per-node parameter
overrides, gives them their own ``rclpy.Context`` (so many graphs can be built one after the
other in one process, in any order, with nothing leaked), spins them in one executor
(EventsExecutor, falling back to SingleThreadedExecutor), and collects chosen topics::

    from mr_adaptive_control.harness import Graph
    with Graph(['plant', 'constant_voltage'],
               params={'duration': 1.0, 'excitation.time_scale': 5.0},
               node_params={'constant_voltage': {'voltage': 2.25}}) as graph:
        graph.run()                      # lockstep until the plant's duration is done
        res = graph.result()             # RunResult aligned like core.runner.run's
        state = graph.topic('/structure/state')   # TopicData: k, t, position, velocity

:func:`simulate_graph` runs one strategy of the paper's comparison through the graph with
the offline runner's parameter values and returns the offline runner's metrics (``mrac
simulate --graph``, ``mrac demo``); :func:`run_graph` also gives the histories and counters.

``Graph(..., lockstep=False)`` runs in real time: :meth:`Graph.run` then spins for
``duration`` wall seconds (or until the plant's ``duration`` is done).

:class:`Processes` starts nodes as separate processes exactly as ``ros2 run`` does
(``<prefix>/lib/mr_adaptive_control/<exe>``, prefix from the ament index unless given) and
ends every one of them by PID; :class:`Probe` is the test side of such runs (a node in its own
context that records and publishes contract topics).

Design note. The nodes are managed (``nodes/managed.py``) and configure and activate themselves
when created (``lifecycle.autostart``, default true), as under ``ros2 run``; their lifecycle
services are there for a test to drive. Lockstep start-up is race-free: the plant is created
with ``autostart: false`` (its own start of a run, not the lifecycle) and :meth:`Graph.start`
starts it only once every publisher in the graph is matched with every subscription of the same
topic in the graph (DDS discovery is asynchronous even in one process). The plant then drives
the run: each voltage stamped t_k steps it, so :meth:`Graph.run` just spins until the plant
reports ``finished``.
"""

from dataclasses import dataclass
import math
import os
import signal
import struct
import subprocess
import tempfile
import threading
import time

import numpy as np
import rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message

from mr_adaptive_control import topics as T
from mr_adaptive_control.core.runner import RunResult
from mr_adaptive_control.nodes import intra
from mr_adaptive_control.nodes.runner import make_executor

PACKAGE = 'mr_adaptive_control'


def _node_classes():
    """Return {node name: class} (imported lazily: the adaptive nodes need the full core)."""
    from mr_adaptive_control.nodes.constant_voltage import ConstantVoltageNode
    from mr_adaptive_control.nodes.plant import PlantNode
    classes = {'plant': PlantNode, 'constant_voltage': ConstantVoltageNode}
    for name, module, cls in (
            ('damper_identifier', 'damper_identifier', 'DamperIdentifierNode'),
            ('inverse_controller', 'inverse_controller', 'InverseControllerNode'),
            ('reference_controller', 'reference_controller', 'ReferenceControllerNode'),
            ('lqg_controller', 'lqg_controller', 'LQGControllerNode')):
        try:
            mod = __import__(f'mr_adaptive_control.nodes.{module}', fromlist=[cls])
            classes[name] = getattr(mod, cls)
        except ImportError:
            pass
    return classes


#: Node names the harness (and the ``graph`` executable) can build.
NODES = ('plant', 'damper_identifier', 'inverse_controller', 'reference_controller',
         'lqg_controller', 'constant_voltage')

#: Node sets of the paper's strategies.
STRATEGIES = {
    'uncontrolled': ['plant', 'constant_voltage'],
    'passive-off': ['plant', 'constant_voltage'],
    'passive-on': ['plant', 'constant_voltage'],
    'lqg': ['plant', 'lqg_controller', 'damper_identifier', 'inverse_controller'],
    'clipped-optimal': ['plant', 'lqg_controller'],
    'adaptive': ['plant', 'damper_identifier', 'reference_controller', 'inverse_controller'],
}


@dataclass
class TopicData:
    """
    Collected samples of one topic, in arrival order.

    ``k``: sample index of each message's stamp (-1 if off the grid); ``t``: k dt;
    ``position``/``velocity``: JointState vectors (rows), or the scalar of an Accel/Wrench in
    ``position[:, 0]``; ``names``: JointState names of the first message.
    """

    k: np.ndarray
    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    names: list

    def by_name(self, name):
        """Return the column of ``name`` (JointState topics)."""
        return self.position[:, self.names.index(name)]


class _Collector(Node):
    """Subscribes to chosen topics and stores every message's stamp and values."""

    def __init__(self, topic_names, clock, **kwargs):
        super().__init__('harness_collector', **kwargs)
        self.sample_clock = clock
        self.rows = {name: [] for name in topic_names}
        self.names = {}
        self.diagnostics = []
        for name in topic_names:
            topic = T.BY_NAME[name]
            cls = T.message_class(topic)
            # raw through nodes/intra.py: in a composed graph it gets every message directly
            intra.subscribe(self, cls, T.node_name_of(topic),
                            lambda data, name=name, cls=cls: self._store(
                                name, deserialize_message(data, cls)), topic.qos)

    def destroy_node(self):
        """Leave the intra-process registry, then destroy the node."""
        intra.release(self)
        return super().destroy_node()

    def _store(self, name, msg):
        if name == T.DIAGNOSTICS.name:
            for status in msg.status:
                self.diagnostics.append((time.monotonic(), status.name, int.from_bytes(
                    status.level, 'little') if isinstance(status.level, bytes)
                    else int(status.level), status.message))
            return
        if name == T.CLOCK.name:
            ns = T.stamp_to_ns(msg.clock)
            self.rows[name].append((ns, (ns * 1e-9,), ()))
            return
        ns = T.stamp_to_ns(msg.header.stamp)
        if hasattr(msg, 'position'):
            if name not in self.names:
                self.names[name] = list(msg.name)
            self.rows[name].append((ns, tuple(msg.position), tuple(msg.velocity)))
        elif hasattr(msg, 'wrench'):
            self.rows[name].append((ns, (msg.wrench.force.x,), ()))
        else:
            self.rows[name].append((ns, (msg.accel.linear.x,), ()))

    def data(self, name):
        rows = self.rows[name]
        clock = self.sample_clock
        ks = []
        for ns, _, _ in rows:
            k = clock.index(ns)
            ks.append(-1 if k is None else k)
        k = np.array(ks, dtype=np.int64)
        width = max((len(r[1]) for r in rows), default=0)
        vwidth = max((len(r[2]) for r in rows), default=0)
        pos = np.full((len(rows), width), np.nan)
        vel = np.full((len(rows), vwidth), np.nan)
        for i, (_, p, v) in enumerate(rows):
            pos[i, :len(p)] = p
            vel[i, :len(v)] = v
        return TopicData(k=k, t=k * clock.dt, position=pos, velocity=vel,
                         names=self.names.get(name, []))


def _parameters(values):
    return [Parameter(name, value=list(v) if isinstance(v, tuple) else v)
            for name, v in values.items()]


class Graph:
    """
    A node graph spun in this process; see the module docstring.

    ``nodes``: names from :data:`NODES` (or ``(name, node_name)`` pairs to run a node under
    another name); ``params``: overrides given to every node (nodes ignore keys they do not
    declare); ``node_params``: {name: overrides} for one node; ``lockstep``: lockstep simulated
    time (sets ``lockstep`` and, for the controllers, ``use_sim_time``); ``collect``: topic
    names to record (default: every data topic of the contract and /diagnostics);
    ``domain_id``: ROS domain (default: ROS_DOMAIN_ID); ``namespace``: for every node.
    """

    def __init__(self, nodes, params=None, node_params=None, lockstep=True, collect=None,
                 domain_id=None, namespace=None):
        classes = _node_classes()
        self.lockstep = bool(lockstep)
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.nodes = {}
        self.executor = None
        shared = dict(params or {})
        shared['lockstep'] = self.lockstep
        try:
            for entry in nodes:
                kind, name = entry if isinstance(entry, tuple) else (entry, entry)
                if kind not in classes:
                    raise ValueError(f'unknown node {kind!r}: expected one of '
                                     f'{", ".join(sorted(classes))}')
                values = dict(shared)
                if kind == 'plant':
                    values['autostart'] = False
                elif self.lockstep:
                    values['use_sim_time'] = True
                values.update((node_params or {}).get(name, {}))
                kwargs = {'context': self.context, 'parameter_overrides': _parameters(values),
                          'use_global_arguments': False, 'start_parameter_services': False}
                if namespace:
                    kwargs['namespace'] = namespace
                self.nodes[name] = classes[kind](name, **kwargs)
            rate = float(shared.get('rate_hz', 1000.0))
            self.sample_clock = T.SampleClock.from_rate(rate)
            if collect is None:
                collect = [t.name for t in T.CONTRACT if t.name != T.CLOCK.name]
            ns_kwargs = {'namespace': namespace} if namespace else {}
            self.collector = _Collector(list(collect), self.sample_clock, context=self.context,
                                        use_global_arguments=False,
                                        start_parameter_services=False, **ns_kwargs)
            self.executor = make_executor(self.context)
            for node in list(self.nodes.values()) + [self.collector]:
                self.executor.add_node(node)
        except BaseException:
            self.close()
            raise
        self.started = False

    def add_node(self, name, node):
        """
        Add ``node`` (created with ``context=graph.context``, e.g. a RecorderNode) to the graph.

        It is spun by the graph's executor, its subscriptions count in :meth:`matched` (so
        :meth:`start` waits for it) and :meth:`close` destroys it.
        """
        if name in self.nodes:
            raise ValueError(f'the graph already has a node {name!r}')
        self.nodes[name] = node
        self.executor.add_node(node)
        return node

    # context manager -----------------------------------------------------------------------
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def plant(self):
        """Return the PlantNode of the graph (None if the graph has none)."""
        return next((n for n in self.nodes.values() if type(n).__name__ == 'PlantNode'), None)

    def spin(self, seconds):
        """Spin the executor for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def matched(self):
        """Whether every publisher is matched with every same-topic subscription of the graph."""
        all_nodes = list(self.nodes.values()) + [self.collector]
        subs = {}
        for node in all_nodes:
            for sub in node.subscriptions:
                subs[sub.topic_name] = subs.get(sub.topic_name, 0) + 1
        for node in all_nodes:
            for pub in node.publishers:
                want = subs.get(pub.topic_name, 0)
                if pub.topic_name in ('/rosout', '/parameter_events'):
                    continue
                if pub.get_subscription_count() < want:
                    return False
        return True

    def start(self, timeout=20.0):
        """Wait until the graph is matched (bounded), then start the plant."""
        end = time.monotonic() + timeout
        while not self.matched():
            if time.monotonic() > end:
                raise TimeoutError(f'graph not matched within {timeout} s')
            self.spin(0.02)
        self.spin(0.05)
        if self.plant is not None:
            self.plant.start()
        self.started = True

    def run(self, duration=None, timeout=600.0):
        """
        Run the graph; return the wall seconds spent after start.

        Lockstep: until the plant has finished its ``duration`` parameter (``timeout`` wall
        seconds at most, then TimeoutError). Real time: for ``duration`` wall seconds, or until
        the plant finishes if ``duration`` is None.
        """
        if not self.started:
            self.start()
        plant = self.plant
        begin = time.monotonic()
        if self.lockstep or duration is None:
            if plant is None or not plant.steps:
                raise ValueError('run() without a duration needs a plant with a duration')
            end = begin + timeout
            while not plant.finished:
                if time.monotonic() > end:
                    raise TimeoutError(f'plant at sample {plant.plant.k} of {plant.steps} '
                                       f'after {timeout} s')
                self.executor.spin_once(timeout_sec=0.05)
            elapsed = time.monotonic() - begin
            self.spin(0.1)   # let the last messages reach the collector
            return elapsed
        self.spin(duration)
        return time.monotonic() - begin

    # results -------------------------------------------------------------------------------
    def topic(self, name):
        """Return the :class:`TopicData` collected on topic ``name``."""
        return self.collector.data(name)

    @property
    def diagnostics(self):
        """List of (wall time, node name, level, message) received on /diagnostics."""
        return list(self.collector.diagnostics)

    def result(self, telemetry_topics=(T.FORCE_COMMAND.name,)):
        """
        Return the run as a core RunResult, aligned sample for sample with core.runner.run.

        Rows are samples 0..N-1 (N = the plant's steps); ``voltage[k]`` is the voltage the
        plant applied over [t_k, t_k+1] (``/damper/applied_voltage`` stamped t_k+1);
        telemetry holds ``force_command`` and the named entries of the state topics collected.
        """
        plant = self.plant
        steps = plant.steps
        n = plant.plant.structure.n

        def rows(name):
            data = self.topic(name)
            out = np.full((steps + 1, data.position.shape[1] if data.position.size else 1),
                          np.nan)
            vel = np.full((steps + 1, max(data.velocity.shape[1], 1)), np.nan)
            ok = (data.k >= 0) & (data.k <= steps)
            out[data.k[ok]] = data.position[ok]
            if data.velocity.size:
                vel[data.k[ok], :data.velocity.shape[1]] = data.velocity[ok]
            return out, vel, data.names

        state, state_vel, _ = rows(T.STRUCTURE_STATE.name)
        acc, _, _ = rows(T.STRUCTURE_ACCELERATION.name)
        ground, _, _ = rows(T.GROUND_ACCELERATION.name)
        force, _, _ = rows(T.DAMPER_FORCE.name)
        applied, _, _ = rows(T.APPLIED_VOLTAGE.name)
        telemetry = {}
        for name in telemetry_topics:
            if name not in self.collector.rows or not self.collector.rows[name]:
                continue
            values, _, names = rows(name)
            if name == T.FORCE_COMMAND.name:
                telemetry['force_command'] = values[:steps, 0]
            else:
                for i, key in enumerate(names):
                    telemetry[key] = values[:steps, i]
        t = np.arange(steps) * plant.sample_clock.dt
        return RunResult(t=t, x=state[:steps, :n], xd=state_vel[:steps, :n],
                         abs_acc=acc[:steps, :n], ground_acc=ground[:steps, 0],
                         force=force[:steps, 0], voltage=applied[1:steps + 1, 0],
                         stroke=state[:steps, n], stroke_rate=state_vel[:steps, n],
                         telemetry=telemetry, control_start=plant.plant.control_start)

    def close(self):
        """Destroy every node, the executor and the context (idempotent)."""
        if self.executor is not None:
            try:
                self.executor.shutdown(timeout_sec=2.0)
            except Exception:  # noqa: B902
                pass
            self.executor = None
        for node in list(getattr(self, 'nodes', {}).values()) + [
                getattr(self, 'collector', None)]:
            if node is not None:
                try:
                    node.destroy_node()
                except Exception:  # noqa: B902
                    pass
        self.nodes = {}
        self.collector = None
        if self.context is not None:
            try:
                if self.context.ok():
                    rclpy.shutdown(context=self.context)
            except Exception:  # noqa: B902
                pass
            self.context = None


# -- one scenario through the graph ---------------------------------------------------------
#: :data:`mr_adaptive_control.strategies.STRATEGIES` name -> key of :data:`STRATEGIES`.
GRAPH_OF_STRATEGY = {'none': 'uncontrolled', 'passive-off': 'passive-off',
                     'passive-on': 'passive-on', 'lqg': 'lqg',
                     'clipped-optimal': 'clipped-optimal', 'adaptive': 'adaptive'}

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


def strategy_graph(strategy, values):
    """
    Return (node names, per-node overrides) running ``strategy`` with ``values``.

    ``strategy`` is a name of :data:`mr_adaptive_control.strategies.STRATEGIES` (or of
    :data:`STRATEGIES`); 'none' is the uncontrolled structure (the values' damper model is
    'none'), the passive ones a constant-voltage node at 0 V or ``v_max``.
    """
    key = GRAPH_OF_STRATEGY.get(strategy, strategy)
    if key not in STRATEGIES:
        raise ValueError(f'unknown strategy {strategy!r}: expected one of '
                         f'{", ".join(GRAPH_OF_STRATEGY)}')
    node_params = {}
    if key == 'passive-on':
        node_params['constant_voltage'] = {'voltage': float(values['v_max'])}
    elif key in ('uncontrolled', 'passive-off'):
        node_params['constant_voltage'] = {'voltage': 0.0}
    return list(STRATEGIES[key]), node_params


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
    from mr_adaptive_control import scenario, strategies
    from mr_adaptive_control import builders
    values = strategies.scenario_values(strategy, **overrides)
    clock = T.SampleClock.from_rate(values['rate_hz'])
    if duration is None:
        duration = scenario.default_duration(builders.build_plant(values, clock.dt))
    if not duration > 0.0:
        raise ValueError(f'duration must be > 0, got {duration!r}')
    values['duration'] = float(duration)
    nodes, node_params = strategy_graph(strategy, values)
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
    import json
    from mr_adaptive_control.nodes.recorder import RecorderNode
    from mr_adaptive_control.bag.offline import run_bag_name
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


# -- separate processes ----------------------------------------------------------------------
def package_prefix():
    """Return the install prefix of the package from the ament index (as ``ros2 run`` does)."""
    from ament_index_python.packages import get_package_prefix
    return get_package_prefix(PACKAGE)


def _yaml_value(value):
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ('.nan' if value != value else (
            '.inf' if value > 0 else '-.inf'))
    if isinstance(value, (list, tuple)):
        return '[' + ','.join(_yaml_value(v) for v in value) + ']'
    if isinstance(value, str):
        return "'" + value.replace("'", "''") + "'"
    return str(value)


class Processes:
    """
    Start package executables as separate processes and end them by PID.

    ``prefix``: install prefix (default: from the ament index); ``env``: environment (default:
    this process's). Use as a context manager: every process still running at the end is sent
    SIGINT, then SIGKILL after ``grace`` seconds.

    Each process's stdout and stderr go to ``<log_dir>/<name>.log`` (:meth:`log` reads it);
    without ``log_dir``, to a temporary directory removed by :meth:`close`. Never to a pipe:
    nobody reads one while a run lasts, and a node that has logged a pipe's 64 kB would
    block in its next log call (a real-time run froze that way).
    """

    def __init__(self, prefix=None, env=None, log_dir=None, grace=5.0):
        self.prefix = prefix or package_prefix()
        self.env = dict(os.environ if env is None else env)
        self._tmp = None if log_dir else tempfile.TemporaryDirectory(prefix='mrac-logs-')
        self.log_dir = str(log_dir) if log_dir else self._tmp.name
        self.grace = grace
        self.procs = {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def executable(self, exe):
        """Return ``<prefix>/lib/mr_adaptive_control/<exe>``."""
        return os.path.join(self.prefix, 'lib', PACKAGE, exe)

    def start(self, exe, params=None, params_file=None, ros_args=(), name=None):
        """Start ``exe`` with ``-p`` overrides / a params file; return the Popen."""
        cmd = [self.executable(exe), '--ros-args']
        if params_file:
            cmd += ['--params-file', str(params_file)]
        for key, value in (params or {}).items():
            cmd += ['-p', f'{key}:={_yaml_value(value)}']
        cmd += list(ros_args)
        name = name or exe
        os.makedirs(self.log_dir, exist_ok=True)
        with open(self.log_path(name), 'ab') as out:    # a restart appends
            proc = subprocess.Popen(cmd, env=self.env, stdout=out, stderr=subprocess.STDOUT,
                                    start_new_session=True)
        self.procs[name] = proc
        return proc

    def log_path(self, name):
        """Return the file that holds process ``name``'s output."""
        return os.path.join(self.log_dir, f'{name}.log')

    def log(self, name):
        """Return what process ``name`` has written so far (stdout and stderr)."""
        with open(self.log_path(name), encoding='utf-8', errors='replace') as f:
            return f.read()

    def stop(self, name, sig=signal.SIGINT, timeout=None):
        """Send ``sig`` to process ``name`` (by PID), wait; return its exit code."""
        return end_process(self.procs[name], sig, self.grace if timeout is None else timeout)

    def close(self):
        """End every process started here (SIGINT, then SIGKILL), by PID."""
        for name in list(self.procs):
            try:
                self.stop(name)
            except Exception:  # noqa: B902
                pass
            self.procs.pop(name)
        if self._tmp is not None:
            self._tmp.cleanup()


#: Header stamp of a little-endian CDR message (after the 4-byte encapsulation header).
_STAMP = struct.Struct('<iI')


class Probe:
    """
    A test-side node in its own context: records and publishes contract topics.

    For multi-process tests: ``topics`` (contract names) are subscribed with the contract's
    QoS (``reliability``: the graph's ``sample_reliability``, for its data topics) and every
    message is kept with its arrival time (``time.monotonic_ns``);
    ``publish`` (contract names) get publishers, e.g. to feed a controller process or to
    inject a bad sample. Nothing spins by itself: call :meth:`spin` / :meth:`spin_until`.
    ``domain_id`` defaults to ROS_DOMAIN_ID; ``namespace`` applies to every topic.

    For high rates: ``depth`` (e.g. 20000) deepens the subscriptions' queues beyond the
    contract's, so a probe that falls behind for a while loses nothing; ``raw=True`` keeps
    the serialized bytes (no deserialisation in the callback) of every topic but
    /diagnostics: :meth:`stamps` reads their header stamps, :meth:`messages` gives bytes.
    """

    def __init__(self, topics=(), publish=(), domain_id=None, namespace=None, name='probe',
                 depth=None, raw=False, reliability='reliable'):
        self.reliability = reliability
        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain_id,
                   signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        self.executor = None
        self.node = None
        try:
            kwargs = {'namespace': namespace} if namespace else {}
            self.node = Node(name, context=self.context, use_global_arguments=False,
                             start_parameter_services=False, **kwargs)
            self.records = {}
            self.subscriptions = {}
            self.raw = set()
            for topic_name in topics:
                topic = T.BY_NAME[topic_name]
                if raw and topic.name != T.DIAGNOSTICS.name:
                    self.raw.add(topic.name)
                self._subscribe(topic, depth, topic.name in self.raw)
            self.publishers = {}
            for topic_name in publish:
                topic = T.BY_NAME[topic_name]
                self.publishers[topic_name] = self.node.create_publisher(
                    T.message_class(topic), T.node_name_of(topic),
                    T.sample_qos(topic, reliability))
            self.executor = make_executor(self.context)
            self.executor.add_node(self.node)
        except BaseException:
            self.close()
            raise

    def _subscribe(self, topic, depth, raw):
        rows = self.records.setdefault(topic.name, [])
        now = time.monotonic_ns
        qos = T.sample_qos(topic, self.reliability)
        if depth:
            qos = QoSProfile(history=qos.history, depth=max(int(depth), qos.depth),
                             reliability=qos.reliability, durability=qos.durability)

        def callback(msg, rows=rows):
            rows.append((now(), msg))

        self.subscriptions[topic.name] = self.node.create_subscription(
            T.message_class(topic), T.node_name_of(topic), callback, qos, raw=raw)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def spin(self, seconds):
        """Spin for ``seconds`` of wall time."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def spin_until(self, predicate, timeout, poll=0.01):
        """
        Spin until ``predicate()`` is true or ``timeout`` wall seconds passed; return it.

        The predicate is evaluated every ``poll`` seconds (not after every message).
        """
        end = time.monotonic() + timeout
        while not predicate():
            now = time.monotonic()
            if now > end:
                return bool(predicate())
            self.spin(min(poll, end - now))
        return True

    def publish(self, topic_name, msg):
        """Publish ``msg`` on the contract topic ``topic_name``."""
        self.publishers[topic_name].publish(msg)

    def publisher_count(self, topic_name):
        """Return how many publishers the subscription of ``topic_name`` is matched with."""
        return self.subscriptions[topic_name].get_publisher_count()

    def subscription_count(self, topic_name):
        """Return how many subscriptions the publisher of ``topic_name`` is matched with."""
        return self.publishers[topic_name].get_subscription_count()

    def messages(self, topic_name, since_ns=0):
        """Return [(arrival monotonic ns, message)] of ``topic_name`` arrived at/after since."""
        rows = self.records[topic_name]
        return [row for row in rows if row[0] >= since_ns] if since_ns else list(rows)

    def count(self, topic_name):
        """Return how many messages of ``topic_name`` arrived."""
        return len(self.records[topic_name])

    def stamps(self, topic_name, since_ns=0):
        """Return (arrival ns, header stamp ns) arrays of ``topic_name``."""
        rows = self.messages(topic_name, since_ns)
        arrival = np.array([r[0] for r in rows], dtype=np.int64)
        if topic_name in self.raw:
            # CDR: 4 bytes of encapsulation, then the header's stamp (int32 s, uint32 ns)
            stamp = np.array([_STAMP.unpack_from(r[1], 4) for r in rows],
                             dtype=np.int64).reshape(-1, 2)
            stamp = stamp[:, 0] * 1_000_000_000 + stamp[:, 1]
        else:
            stamp = np.array([T.stamp_to_ns(r[1].header.stamp) for r in rows],
                             dtype=np.int64)
        return arrival, stamp

    def diagnostics(self, since_ns=0):
        """Return [(arrival ns, node name, level, message, {key: value})] of /diagnostics."""
        out = []
        for arrival, msg in self.messages(T.DIAGNOSTICS.name, since_ns):
            for status in msg.status:
                level = status.level
                level = int.from_bytes(level, 'little') if isinstance(level, bytes) else int(
                    level)
                out.append((arrival, status.name, level, status.message,
                            {kv.key: kv.value for kv in status.values}))
        return out

    def clear(self):
        """Forget every message received so far."""
        for rows in self.records.values():
            rows.clear()

    def close(self):
        """Destroy the executor, the node and the context (idempotent, best effort)."""
        steps = (('executor', lambda e: e.shutdown(timeout_sec=2.0)),
                 ('node', lambda n: n.destroy_node()),
                 ('context', lambda c: c.try_shutdown()))
        for attribute, finish in steps:
            value = getattr(self, attribute)
            if value is not None:
                try:
                    finish(value)
                except Exception:  # noqa: B902 - teardown must reach the next step
                    pass
                setattr(self, attribute, None)


def end_process(proc, sig=signal.SIGINT, timeout=5.0):
    """Send ``sig`` to ``proc`` by PID, wait, SIGKILL after ``timeout``; return its exit code."""
    if proc.poll() is None:
        try:
            os.kill(proc.pid, sig)
        except ProcessLookupError:
            pass
        try:
            proc.wait(timeout)
        except subprocess.TimeoutExpired:
            try:
                os.kill(proc.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            proc.wait(timeout)
    return proc.returncode


def live_threads():
    """Names of the live non-daemon threads other than the main one (for leak checks)."""
    return [t.name for t in threading.enumerate()
            if t is not threading.main_thread() and t.is_alive() and not t.daemon]
