"""
Evaluation criteria of a run in the form of the structural-control benchmark problems.

The benchmarks (Spencer et al. 1998; Ohtori et al. 2004, *Benchmark control problems for
seismically excited nonlinear buildings*, criteria J1-J5) judge a controller by response
peaks and RMS values of the controlled structure, each divided by the same measure of the
uncontrolled structure on the same record and amplitude, so that 1 means "as uncontrolled"
and lower is better. :func:`response_measures` reduces one run to its raw measures,
:func:`criteria` divides a run's measures by the uncontrolled run's, and :data:`CRITERIA`
names and documents every criterion (the study report's legend and the documentation are
generated from it).

Notation: floor i = 1..n, x_i floor displacement relative to the ground, story drift
d_1 = x_1 and d_i = x_i - x_{i-1}, h_i story height, a_i absolute floor acceleration, m_i floor
mass, f damper force, f_c force command, v command voltage; max and RMS over the samples with
t >= start_time; "/ unc." divides by the same measure of the uncontrolled run.
"""

from dataclasses import dataclass
import math

import numpy as np

from mr_adaptive_control.core import metrics
from mr_adaptive_control.core import validation as check

#: A voltage counts as saturated when it is at least this fraction of v_max (float rounding).
VMAX_FRACTION = 1.0 - 1e-9


@dataclass(frozen=True)
class Criterion:
    """One evaluation criterion: its column name, formula and meaning (per floor: _1.._n)."""

    name: str
    formula: str
    meaning: str
    per_floor: bool = False


#: Every criterion, in the order of :func:`criterion_names`; all are lower-is-better.
CRITERIA = (
    Criterion('peak_drift_ratio', 'max|d_i|/h_i / unc.',
              'peak interstory drift ratio of story i, relative to the uncontrolled structure',
              per_floor=True),
    Criterion('peak_accel_ratio', 'max|a_i| / unc.',
              'peak absolute acceleration of floor i, relative to the uncontrolled structure',
              per_floor=True),
    Criterion('rms_accel_ratio', 'RMS(a_i) / unc.',
              'RMS absolute acceleration of floor i, relative to the uncontrolled structure',
              per_floor=True),
    Criterion('J_peak_drift', 'max_i max|d_i|/h_i / unc.',
              'peak interstory drift ratio over all stories (benchmark J1)'),
    Criterion('J_peak_accel', 'max_i max|a_i| / unc.',
              'peak absolute floor acceleration over all floors (benchmark J2)'),
    Criterion('J_base_shear', 'max|sum_i m_i a_i| / unc.',
              'peak base shear, the total inertia force of the floors (benchmark J3)'),
    Criterion('J_rms_drift', 'max_i RMS(d_i)/h_i / unc.',
              'largest RMS interstory drift ratio over the stories (benchmark J4)'),
    Criterion('J_rms_accel', 'max_i RMS(a_i) / unc.',
              'largest RMS absolute floor acceleration over the floors (benchmark J5)'),
    Criterion('J_peak_force', 'max|f| / unc. max|sum_i m_i a_i|',
              'peak damper force in units of the uncontrolled peak base shear'),
    Criterion('J_peak_command', 'max|f_c| / unc. max|sum_i m_i a_i|',
              'peak force command in units of the uncontrolled peak base shear '
              '(NaN without a force command)'),
    Criterion('tracking_error', 'RMS(f - f_c) / RMS(f_c)',
              'how far the damper force is from the command (not normalised; NaN without a '
              'command or for an all-zero one)'),
    Criterion('time_at_vmax', '#{v >= v_max} / #samples',
              'fraction of the samples at the damper voltage limit (not normalised)'),
)


def criterion_names(floors):
    """Return the criterion columns for ``floors`` floors: per-floor names as name_1..name_n."""
    floors = check.positive_int('floors', floors)
    names = []
    for row in CRITERIA:
        if row.per_floor:
            names.extend(f'{row.name}_{i}' for i in range(1, floors + 1))
        else:
            names.append(row.name)
    return names


def _nan_if_none(value):
    """Return ``value`` as float, NaN for None (a measure the run does not define)."""
    return math.nan if value is None else float(value)


def response_measures(result, masses, story_heights, v_max, start_time=0.0):
    """
    Return the raw measures of one run over the samples with t >= ``start_time``.

    ``result`` is a :class:`mr_adaptive_control.core.runner.RunResult`, ``masses`` the n
    floor masses (kg), ``story_heights`` the n story heights h_i (m), ``v_max`` the damper's
    voltage limit (V). Keys (floats): per floor i = 1..n ``peak_drift_ratio_i`` max|d_i|/h_i,
    ``rms_drift_ratio_i`` RMS(d_i)/h_i, ``peak_accel_i`` max|a_i| (m/s^2), ``rms_accel_i``;
    ``peak_base_shear`` max|sum_i m_i a_i| (N), ``peak_force`` max|f| (N),
    ``peak_command`` max|f_c| (N; NaN when the controller has no force command),
    ``tracking_error`` RMS(f - f_c)/RMS(f_c) (NaN without a command or if RMS(f_c) = 0) and
    ``time_at_vmax``, the fraction of the samples with v >= (1 - 1e-9) v_max.
    """
    summary = result.metrics(start_time)
    time = np.asarray(result.t, dtype=float)
    floors = len(summary['peak_abs_accel'])
    masses = check.positive_array('masses', masses, (floors,))
    heights = check.positive_array('story_heights', story_heights, (floors,))
    v_max = check.positive('v_max', v_max)
    keep = time >= float(start_time)
    abs_acc = np.reshape(np.asarray(result.abs_acc, dtype=float), (time.size, floors))[keep]
    voltage = np.asarray(result.voltage, dtype=float)[keep]
    per_floor = {'peak_drift_ratio': np.asarray(summary['peak_drift']) / heights,
                 'rms_drift_ratio': np.asarray(summary['rms_drift']) / heights,
                 'peak_accel': summary['peak_abs_accel'], 'rms_accel': summary['rms_abs_accel']}
    measures = {f'{key}_{i}': value for key, values in per_floor.items()
                for i, value in enumerate(values, start=1)}
    measures['peak_base_shear'] = float(metrics.peak(abs_acc @ masses))
    measures['peak_force'] = summary['peak_damper_force']
    measures['peak_command'] = _nan_if_none(summary['peak_force_command'])
    measures['tracking_error'] = _nan_if_none(summary['force_tracking_nrmse'])
    measures['time_at_vmax'] = float(np.mean(voltage >= VMAX_FRACTION * v_max))
    return {name: float(value) for name, value in measures.items()}


def _floors(name, measures):
    """Return the number of floors of a measures dict (its peak_accel_i keys)."""
    floors = 0
    while f'peak_accel_{floors + 1}' in measures:
        floors += 1
    if floors == 0:
        raise check.ConfigError(f'{name} must hold the measures of response_measures '
                                f'(peak_accel_1, ...), got keys {sorted(measures)!r}')
    return floors


def _ratio(value, reference):
    """Return value / reference, or NaN unless the reference is > 0 (it did not move)."""
    return value / reference if reference > 0.0 else math.nan


def criteria(measures, reference):
    """
    Return the criteria of a run (keys and order of :func:`criterion_names`).

    ``measures`` and ``reference`` are :func:`response_measures` of the run and of the
    uncontrolled structure on the same record and amplitude (the same number of floors). A
    ratio whose reference is 0 (or NaN) is NaN; ``tracking_error`` and ``time_at_vmax`` are
    the run's own values. The criterion ``peak_drift_ratio_i`` is the run's measure of that
    name (max|d_i|/h_i) divided by the uncontrolled one.
    """
    floors = _floors('measures', measures)
    reference_floors = _floors('reference', reference)
    if reference_floors != floors:
        raise check.ConfigError(f'reference must have the {floors} floors of measures, got '
                                f'{reference_floors}')

    def worst_floor_ratio(key):
        keys = [f'{key}_{i}' for i in range(1, floors + 1)]
        return _ratio(max(measures[k] for k in keys), max(reference[k] for k in keys))

    values = {}
    for i in range(1, floors + 1):
        drift, accel = f'peak_drift_ratio_{i}', f'peak_accel_{i}'
        values[drift] = _ratio(measures[drift], reference[drift])
        values[f'peak_accel_ratio_{i}'] = _ratio(measures[accel], reference[accel])
        rms = f'rms_accel_{i}'
        values[f'rms_accel_ratio_{i}'] = _ratio(measures[rms], reference[rms])
    values['J_peak_drift'] = worst_floor_ratio('peak_drift_ratio')
    values['J_peak_accel'] = worst_floor_ratio('peak_accel')
    values['J_base_shear'] = _ratio(measures['peak_base_shear'], reference['peak_base_shear'])
    values['J_rms_drift'] = worst_floor_ratio('rms_drift_ratio')
    values['J_rms_accel'] = worst_floor_ratio('rms_accel')
    values['J_peak_force'] = _ratio(measures['peak_force'], reference['peak_base_shear'])
    values['J_peak_command'] = _ratio(measures['peak_command'], reference['peak_base_shear'])
    values['tracking_error'] = measures['tracking_error']
    values['time_at_vmax'] = measures['time_at_vmax']
    return {name: float(values[name]) for name in criterion_names(floors)}
