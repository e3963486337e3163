"""
The scenario library: run one strategy of the paper's scenario offline and measure it.

``run_scenario`` builds the plant and controller of a strategy from one flat dict of
parameter values (the nodes' ROS parameter names, ``strategies.scenario_values``) and runs
the offline loop; ``scenario_metrics`` is the metrics dict every tool reports (``mrac
simulate --json``, the graph harness, the shipped bags), the same for an offline and a graph
run. The command line (``cli``), the harness and the benchmarks import it; it imports none
of them.
"""

import math

import numpy as np

from mr_adaptive_control import strategies
from mr_adaptive_control.core.dampers import PaperDamper
from mr_adaptive_control.core.metrics import convergence_time
from mr_adaptive_control.core.runner import run
from mr_adaptive_control.core.validation import ConfigError

#: Defaults of the paper's El Centro scenario (why x5 and why the delay:
#: doc/2026-12-21-paper-and-implementation.md).
DEFAULT_TIME_SCALE = 5.0
DEFAULT_CONTROL_START = 1.0
#: The paper's El Centro scenario as parameter values: the record played 5x faster after 1 s of
#: quiet, control from 1 s (the plant sections of ``config/el_centro_*.yaml`` say the same).
EL_CENTRO = {'excitation': 'el-centro', 'excitation.time_scale': DEFAULT_TIME_SCALE,
             'excitation.delay': DEFAULT_CONTROL_START, 'control_start': DEFAULT_CONTROL_START}


def noise_levels(fraction, overrides):
    """Sensor noise std of each channel = ``fraction`` x its peak in a passive-off run."""
    if not 0.0 <= fraction < 1.0:
        raise ConfigError(f'--noise must be in [0, 1), got {fraction}')
    quiet = {k: v for k, v in overrides.items() if not k.startswith('noise.')}
    _, result, _ = run_scenario('passive-off', quiet)
    peaks = {'x': result.x, 'xd': result.xd, 'abs_acc': result.abs_acc,
             'ground_acc': result.ground_acc, 'force': result.force}
    return {f'noise.{name}': fraction * float(np.max(np.abs(values)))
            for name, values in peaks.items()}


def run_scenario(strategy, overrides, duration=None, dt=1e-3):
    """Run one strategy offline; return (plant, RunResult, metrics dict)."""
    values = strategies.scenario_values(strategy, **overrides)
    plant, controller = strategies.build(strategy, values, dt)
    if duration is None:
        duration = default_duration(plant)
    result = run(plant, controller, duration)
    return plant, result, scenario_metrics(plant, result)


def default_duration(plant):
    """Return the default simulated seconds of a scenario: the record plus 1 s, whole."""
    gm = plant.ground_motion
    return math.floor(float(gm.time[-1]) + 1.0) if gm is not None else 10.0


def scenario_metrics(plant, result):
    """
    Return the metrics dict of ``mrac simulate --json`` for a run (offline or graph).

    ``result.metrics()`` plus ``identifier_convergence_time`` and, when the run has them,
    ``theta_final`` (theta_1..5 of the identifier) and ``theta_S_final`` (theta_S_1..5 of the
    reference controller) at the last sample. ``plant`` is the core Plant of the run (its
    damper is the truth the convergence time is measured against).
    """
    metrics = result.metrics()
    metrics['identifier_convergence_time'] = _convergence(plant, result)
    for prefix, count in (('theta_', 5), ('theta_S_', 5)):
        names = [f'{prefix}{i}' for i in range(1, count + 1)]
        if all(n in result.telemetry for n in names):
            metrics[f'{prefix}final'] = [float(result.telemetry[n][-1]) for n in names]
    return metrics


def _convergence(plant, result):
    """Seconds after control start until every theta_M stays within 5 % (seed plant only)."""
    names = [f'theta_{i}' for i in range(1, 6)]
    if not isinstance(plant.damper, PaperDamper) or names[0] not in result.telemetry:
        return None
    theta = np.column_stack([result.telemetry[n] for n in names])
    when = convergence_time(result.t, theta, plant.damper.theta, rel_tol=0.05)
    return None if not math.isfinite(when) else max(0.0, when - result.control_start)
