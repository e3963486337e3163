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
from mr_adaptive_control.core.reference import prior_box, structure_theta
from mr_adaptive_control.core.runner import run
from mr_adaptive_control.core.structure import PAPER_DAMPING, PAPER_MASSES, PAPER_STIFFNESS
from mr_adaptive_control.core.structure import ShearBuilding
from mr_adaptive_control.core.validation import ConfigError

#: Defaults of the paper's El Centro scenario (why x5 and why the delay:
#: doc/2026-12-21-paper-and-implementation.md).
DEFAULT_TIME_SCALE = 5.0
DEFAULT_CONTROL_START = 1.0
#: The paper's El Centro scenario as parameter values: the record played 5x faster after 1 s of
#: quiet, control from 1 s (the plant sections of ``config/el_centro_*.yaml`` say the same).
EL_CENTRO = {'excitation': 'el-centro', 'excitation.time_scale': DEFAULT_TIME_SCALE,
             'excitation.delay': DEFAULT_CONTROL_START, 'control_start': DEFAULT_CONTROL_START}


def noise_levels(fraction, values, record=None, dt=1e-3):
    """
    Return sensor noise std of each channel = ``fraction`` x its peak in a passive-off run.

    The channels are those of the values' sensor set (``noise.*``, or ``lab.noise.*`` for
    the lab set, whose resolution and bias stay as the values give them). ``values`` are a
    scenario's parameter values (:func:`strategies.scenario_values`); the passive-off run
    plays their record (or ``record``, see builders.ground_motion) without noise, over the
    default duration.
    """
    if not 0.0 <= fraction < 1.0:
        raise ConfigError(f'noise must be in [0, 1), got {fraction}')
    defaults = strategies.default_values()
    quiet = {k: defaults[k] if k.startswith('noise.') else v for k, v in values.items()}
    quiet['sensors'] = 'ideal'
    _, result = run_values('passive-off', quiet, None, dt, record)
    if values['sensors'] == 'lab':
        # the lab set's sensors; their resolution and bias stay as given
        prefix, peaks = 'lab.noise', {'abs_acc': result.abs_acc, 'stroke': result.stroke,
                                      'force': result.force, 'ground_acc': result.ground_acc}
    else:
        prefix, peaks = 'noise', {'x': result.x, 'xd': result.xd, 'abs_acc': result.abs_acc,
                                  'ground_acc': result.ground_acc, 'force': result.force}
    return {f'{prefix}.{name}': fraction * float(np.max(np.abs(values)))
            for name, values in peaks.items()}


def scenario_overrides(damper='seed', excitation='el-centro', scale=1.0,
                       time_scale=DEFAULT_TIME_SCALE, delay=None,
                       control_start=DEFAULT_CONTROL_START, structure_error=0.0, seed=0,
                       noise=0.0, voltage_delay=0, voltage_drop=0.0, record=None,
                       sensors='ideal'):
    """
    Return the parameter values (keys as the ROS parameters) of a scenario's options.

    The options are ``mrac simulate``'s and a study's variant keys: ``structure_error`` is the
    relative error of the controllers' nominal k, c, m (the plant stays the paper's
    structure), ``noise`` the sensor noise std as a fraction of each signal's passive-off peak
    (:func:`noise_levels`, on ``record`` if given), ``seed`` that of the noise and of the
    voltage faults, ``delay`` the zeros before the record (default: ``control_start``),
    ``sensors`` the sensor set (with 'lab', ``noise`` sets the lab sensors' noise).
    """
    factor = 1.0 + structure_error
    if factor <= 0.0:
        raise ConfigError(f'structure_error must be > -1, got {structure_error}')
    # The controllers' nominal model is off by the given relative error: the LQG design uses
    # it, and so do the adaptive reference controller's prior (its projection box and the m1
    # of the augmented error); the mismatch factors keep the true plant the paper's.
    nominal = ShearBuilding().scaled(factor, factor, factor)
    theta_min, theta_max = prior_box(structure_theta(nominal))
    overrides = {
        'reference.theta_min': list(theta_min),
        'reference.theta_max': list(theta_max),
        'reference.m1_nominal': float(nominal.masses[0]),
        'damper.model': damper,
        'excitation': excitation,
        'excitation.scale': scale,
        'excitation.time_scale': time_scale,
        'excitation.delay': control_start if delay is None else delay,
        'control_start': control_start,
        'structure.masses': [m * factor for m in PAPER_MASSES],
        'structure.damping': [c * factor for c in PAPER_DAMPING],
        'structure.stiffness': [k * factor for k in PAPER_STIFFNESS],
        'mismatch.mass': 1.0 / factor,
        'mismatch.damping': 1.0 / factor,
        'mismatch.stiffness': 1.0 / factor,
        'noise.seed': seed,
        'fault.voltage_delay': voltage_delay,
        'fault.voltage_drop': voltage_drop,
        'fault.seed': seed,
        'sensors': sensors,
    }
    if noise:
        values = strategies.scenario_values('passive-off', **overrides)
        overrides.update(noise_levels(noise, values, record))
    return overrides


def run_scenario(strategy, overrides, duration=None, dt=1e-3, record=None):
    """Run one strategy offline; return (plant, RunResult, metrics dict)."""
    values = strategies.scenario_values(strategy, **overrides)
    plant, result = run_values(strategy, values, duration, dt, record)
    return plant, result, scenario_metrics(plant, result)


def run_values(strategy, values, duration=None, dt=1e-3, record=None):
    """
    Run one strategy offline on validated ``values``; return (plant, RunResult).

    ``values`` as :func:`strategies.scenario_values` returns them; ``record``, a GroundMotion,
    replaces the one ``excitation`` names; ``duration`` None is :func:`default_duration`.
    """
    plant, controller = strategies.build(strategy, values, dt, record)
    if duration is None:
        duration = default_duration(plant)
    return plant, run(plant, controller, duration)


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
