"""
``mrac identify``: re-run the damper identifier (8)-(13) offline on a bag.

Design note: the inputs are what the ``damper_identifier`` node subscribes to, joined by header
stamp: the stroke rate (``velocity`` of the ``damper_stroke`` entry of ``/structure/state``), the
force (``/damper/force``) and the voltage applied over the previous sample
(``/damper/applied_voltage``). The identifier is the core ``AdaptiveIdentifier`` built by
``builders.build_identifier`` from the node's parameter defaults, overridden by the
``identifier.*``, ``v_max`` and ``rate_hz`` entries of the ``run_parameters`` JSON the bag's
``custom_data`` holds (every bag this package writes has it), so a bag re-identifies with the
parameters it was recorded with, and then by the ones given on the command line (``-p``, the node's
ROS parameter names). A bag from another tool carries none: it is identified with the package's
damper-specific defaults, with a warning saying so. The sample time is ``1 / rate_hz``, or the
median stamp interval of a foreign bag. The result holds the final theta_M, the physical parameters
(7), the RMS of epsilon (overall, first 0.5 s, last 1 s), the settling time (every theta_M within 5
% of its final value from then on), the convergence time to the true parameters when the bag says
the plant was the paper's model, and, if the bag has ``/damper/estimate``, the largest difference
to it as a fraction of each field's peak over the run (``series.peak_scaled_difference``) with the
verdict ``equal`` (within ``series.SAME_RESULT``: another CPU rounds the last bits differently).
"""

import json
import math

import numpy as np

from mr_adaptive_control import builders, params
from mr_adaptive_control.bag.reader import BagError, open_bag
from mr_adaptive_control.bag.series import aligned, peak_scaled_difference, read_series
from mr_adaptive_control.bag.series import SAME_RESULT, Series
from mr_adaptive_control.core import metrics as met
from mr_adaptive_control.core.dampers import make_damper
from mr_adaptive_control.core.identifier import ESTIMATE_FIELDS
from mr_adaptive_control.core.signals import Measurement
from mr_adaptive_control.core.validation import ConfigError

STATE = '/structure/state'
FORCE = '/damper/force'
APPLIED = '/damper/applied_voltage'
ESTIMATE = '/damper/estimate'
STROKE_NAME = 'damper_stroke'


def run_parameters(custom_data):
    """Return the ``run_parameters`` dict of a bag's custom data ({} if none or unreadable)."""
    try:
        value = json.loads(custom_data.get('run_parameters', '{}') or '{}')
    except (TypeError, ValueError):
        return {}
    return value if isinstance(value, dict) else {}


#: Identifier parameters that describe the damper itself: a bag from another damper needs its own.
DAMPER_SPECIFIC = ('identifier.sigma_2', 'identifier.known_s0a0')


def identifier_values(recorded, overrides=None):
    """
    Return the identifier node's parameter values for a bag.

    Defaults, then the bag's ``recorded`` ones, then ``overrides`` ({ROS parameter name:
    value}, e.g. from ``mrac identify -p``).

    An override is checked like a ``--ros-args -p`` of the node: an unknown name, a value of
    the wrong type or out of its range raises ConfigError naming the parameter and the rule.
    """
    names = params.NODES['damper_identifier']
    values = params.defaults(names)
    values['rate_hz'] = None
    for key in list(values):
        if key in recorded:
            values[key] = recorded[key]
    for key, value in (overrides or {}).items():
        if key not in names:
            raise ConfigError(f'unknown identifier parameter {key!r} (known: '
                              f'{", ".join(sorted(names))})')
        values[key] = params.PARAMETERS[key].validate(value)
    return values


def _inputs(bag):
    """Return (stamps ns, stroke rate, force, applied voltage) of the bag."""
    missing = [t for t in (STATE, FORCE, APPLIED) if not bag.topics.get(t) or
               not bag.topics[t].count]
    if missing:
        raise BagError(f'{bag.path}: no messages on {", ".join(missing)} (identify needs '
                       f'{STATE}, {FORCE} and {APPLIED})')
    series = read_series(bag, (STATE, FORCE, APPLIED))
    state, force, applied = series[STATE], series[FORCE], series[APPLIED]
    if STROKE_NAME not in state.names:
        raise BagError(f'{bag.path}: {STATE} has no {STROKE_NAME} entry')
    column = state.names.index(STROKE_NAME)
    if state.velocity.shape[1] <= column and len(state.names) == 1:
        raise BagError(f'{bag.path}: {STATE} has the stroke only (a run with the lab sensor '
                       'set): identify needs the measured stroke rate')
    if state.velocity.shape[1] <= column or applied.position.shape[1] < 1:
        raise BagError(f'{bag.path}: {STATE} has no {STROKE_NAME} velocity or {APPLIED} is'
                       ' empty')
    ns, (i_state, i_force, i_applied) = aligned(state, force, applied)
    if ns.size < 2:
        raise BagError(f'{bag.path}: fewer than 2 samples with a stamp common to {STATE},'
                       f' {FORCE} and {APPLIED}')
    return (ns, state.velocity[i_state, column], force.value[i_force],
            applied.position[i_applied, 0])


def identify(path, warn=None, overrides=None):
    """
    Re-run the identifier on the bag at ``path``; return the result dict (module note).

    ``overrides``: identifier parameters by their ROS names, over the bag's own. A bag that
    carries no parameters gets a warning (through ``warn``, else in the result's
    ``warnings``) naming the package defaults it is judged with.
    """
    overrides = dict(overrides or {})
    if overrides:
        try:
            builders.build_identifier(identifier_values({}, overrides), 1e-3)
        except ConfigError as exc:
            raise ConfigError(f'invalid identifier parameters given with -p: {exc}') from None
    bag = open_bag(path, warn=warn)
    recorded = run_parameters(bag.custom_data)
    values = identifier_values(recorded, overrides)
    ns, rate, force, voltage = _inputs(bag)
    warnings = list(bag.warnings)
    assumed = [key for key in DAMPER_SPECIFIC if key not in recorded and key not in overrides]
    if assumed:
        text = (f"{bag.path} carries no identifier parameters: assuming this package's damper ("
                + ', '.join(f'{key} = {values[key]:g}' for key in assumed)
                + "); give your damper's with -p NAME:=VALUE")
        if warn is not None:
            warn(text)
        else:
            warnings.append(text)
    if values['rate_hz']:
        dt = 1.0 / float(values['rate_hz'])
        dt = round(dt * 1e9) / 1e9
    else:
        dt = float(np.median(np.diff(ns))) / 1e9
    try:
        identifier = builders.build_identifier(values, dt)
    except ConfigError as exc:
        raise BagError(f'{bag.path}: invalid identifier parameters: {exc}') \
            from None
    zero = np.zeros(1)
    rows = np.empty((ns.size, len(ESTIMATE_FIELDS)))
    for k in range(ns.size):
        meas = Measurement(t=ns[k] / 1e9, x=zero, xd=zero, abs_acc=zero, ground_acc=0.0,
                           force=float(force[k]), stroke=0.0, stroke_rate=float(rate[k]),
                           voltage=float(voltage[k]))
        rows[k] = identifier.update(meas).as_vector()
    t = (ns - ns[0]) / 1e9
    result = _summary(identifier, rows, t, ESTIMATE_FIELDS, recorded)
    result.update({'bag': bag.path, 'samples': int(ns.size), 'dt': dt,
                   'rejected': int(identifier.rejected),
                   'parameters': {k: v for k, v in values.items() if k.startswith(
                       'identifier.')}, 'overridden': sorted(overrides),
                   'warnings': warnings})
    result['recorded_estimate'] = _compare(bag, ns, rows, ESTIMATE_FIELDS)
    result['history'] = {'ns': ns, 'estimates': rows, 'fields': list(ESTIMATE_FIELDS)}
    return result


def _rms(values):
    values = values[np.isfinite(values)]
    return float(np.sqrt(np.mean(values ** 2))) if values.size else math.nan


def _summary(identifier, rows, t, fields, recorded):
    """Return final estimates, epsilon RMS and convergence numbers."""
    theta = rows[:, :5]
    eps = rows[:, fields.index('epsilon')]
    final = theta[-1]
    settle = math.nan
    if np.all(np.abs(final) > 0) and np.all(np.isfinite(final)):
        settle = float(met.convergence_time(t, theta, final, rel_tol=0.05))
    truth_time = None
    truth = None
    if recorded.get('damper.model') == 'seed':
        truth = make_damper('seed').theta
        when = float(met.convergence_time(t, theta, truth, rel_tol=0.05))
        truth_time = when if math.isfinite(when) else None
    early = t < 0.5
    late = t > t[-1] - 1.0
    return {
        'theta_final': final.tolist(),
        'physical': identifier.estimate.physical(),
        'rms_epsilon': _rms(eps), 'rms_epsilon_first_0.5s': _rms(eps[early]),
        'rms_epsilon_last_1s': _rms(eps[late]),
        'settling_time_5pct_of_final': settle if math.isfinite(settle) else None,
        'true_theta': None if truth is None else truth.tolist(),
        'convergence_time_5pct_of_truth': truth_time,
    }


def _compare(bag, ns, rows, fields):
    """Return the largest differences to the bag's /damper/estimate (None if it has none)."""
    info = bag.topics.get(ESTIMATE)
    if info is None or not info.count:
        return None
    series = read_series(bag, (ESTIMATE,))[ESTIMATE]
    names = [n for n in fields if n in series.names]
    if not names:
        return None
    stamps, (mine, theirs) = aligned(Series(ESTIMATE, '', ns), series)
    ours = rows[mine][:, [list(fields).index(n) for n in names]]
    recorded = series.position[theirs][:, [series.names.index(n) for n in names]]
    diff = np.where(np.isfinite(ours) & np.isfinite(recorded), np.abs(ours - recorded), 0.0)
    scaled = peak_scaled_difference(recorded, ours)
    worst = int(np.argmax(scaled)) if scaled.size else 0
    worst_scaled = float(scaled[worst]) if scaled.size else 0.0
    return {'compared_samples': int(stamps.size), 'fields': names,
            'max_abs_difference': float(diff.max()) if diff.size else 0.0,
            'max_abs_difference_theta': float(diff[:, :5].max()) if diff.size else 0.0,
            'max_difference_of_peak': worst_scaled,
            'worst_field': names[worst] if names else None,
            'tolerance_of_peak': SAME_RESULT,
            'equal': worst_scaled <= SAME_RESULT}


def format_identify(result):
    """Return the identify result as text."""

    def num(value, fmt='.6g'):
        return '-' if value is None else format(value, fmt)
    lines = [f"bag: {result['bag']}",
             f"samples: {result['samples']} (dt {result['dt']:g} s, rejected"
             f" {result['rejected']})",
             'final theta_M: ' + ', '.join(f'{n} = {v:.6g}' for n, v in zip(
                 ESTIMATE_FIELDS[:5], result['theta_final'])),
             'physical: ' + ', '.join(f'{k} = {v:.6g}' for k, v in result['physical'].items()),
             f"RMS epsilon: {result['rms_epsilon']:.6g} N (first 0.5 s"
             f" {result['rms_epsilon_first_0.5s']:.6g} N, last 1 s"
             f" {result['rms_epsilon_last_1s']:.6g} N)",
             'settling time (every theta_M within 5 % of its final value):'
             f" {num(result['settling_time_5pct_of_final'], '.3f')} s"]
    if result['true_theta'] is not None:
        lines.append('convergence time to the true theta_M (paper model, 5 %): '
                     f"{num(result['convergence_time_5pct_of_truth'], '.3f')} s")
    cmp = result['recorded_estimate']
    if cmp is None:
        lines.append('recorded /damper/estimate: none in the bag')
    else:
        verdict = 'equal to' if cmp['equal'] else 'DIFFERENT from'
        lines.append(f"recorded /damper/estimate: {cmp['compared_samples']} samples compared,"
                     f' {verdict} the re-run: largest difference'
                     f" {cmp['max_difference_of_peak']:.3g} of the peak of"
                     f" {cmp['worst_field']} (tolerance {cmp['tolerance_of_peak']:g}), max"
                     f" |difference| {cmp['max_abs_difference']:.3g}"
                     f" (theta_M {cmp['max_abs_difference_theta']:.3g})")
    lines.extend(f'warning: {w}' for w in result['warnings'])
    return '\n'.join(lines)
