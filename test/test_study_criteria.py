"""Tests of mr_adaptive_control.study.criteria: hand-computed runs and a real El Centro pair."""

import math
import os

import numpy as np
import pytest

from mr_adaptive_control import scenario
from mr_adaptive_control.core.runner import RunResult
from mr_adaptive_control.core.validation import ConfigError
from mr_adaptive_control.study import criteria as C

SAMPLES = 1000                     # one period of the 1 Hz sinusoids, sampled at 1 kHz
MASSES = (100.0, 200.0)
HEIGHTS = (4.0, 2.5)
V_MAX = 2.25


def _synthetic(offset=0.0, force_command=True):
    """
    Return a two-floor RunResult of 1 Hz sinusoids over one whole period from ``offset`` s.

    Drifts d_1 = 0.02 sin, d_2 = 0.01 cos; accelerations a_1 = 3 sin, a_2 = -2 sin (base
    shear with MASSES: -100 sin); f = 50 sin, f_c = 40 sin; the voltage is at v_max on the
    first 300 samples, 1e-12 below it on the next 100 and 2 V afterwards.
    """
    phase = 2.0 * np.pi * np.arange(SAMPLES) / SAMPLES
    sin, cos = np.sin(phase), np.cos(phase)
    drift = np.column_stack([0.02 * sin, 0.01 * cos])
    voltage = np.full(SAMPLES, 2.0)
    voltage[:300] = V_MAX
    voltage[300:400] = V_MAX * (1.0 - 1e-12)
    telemetry = {'force_command': 40.0 * sin} if force_command else {}
    return RunResult(t=offset + np.arange(SAMPLES) / SAMPLES, x=np.cumsum(drift, axis=1),
                     xd=np.zeros((SAMPLES, 2)),
                     abs_acc=np.column_stack([3.0 * sin, -2.0 * sin]),
                     ground_acc=np.zeros(SAMPLES), force=50.0 * sin, voltage=voltage,
                     stroke=np.zeros(SAMPLES), stroke_rate=np.zeros(SAMPLES),
                     telemetry=telemetry)


def _with_prefix(result, samples, value):
    """Return ``result`` after ``samples`` earlier samples at ``value`` everywhere (v_max)."""
    def before(arr, fill):
        arr = np.asarray(arr)
        return np.concatenate([np.full((samples,) + arr.shape[1:], fill), arr])

    start = result.t[0]
    prefix_t = start - (samples - np.arange(samples)) / SAMPLES
    return RunResult(t=np.concatenate([prefix_t, result.t]), x=before(result.x, value),
                     xd=before(result.xd, value), abs_acc=before(result.abs_acc, value),
                     ground_acc=before(result.ground_acc, value),
                     force=before(result.force, value), voltage=before(result.voltage, V_MAX),
                     stroke=before(result.stroke, value),
                     stroke_rate=before(result.stroke_rate, value),
                     telemetry={k: before(v, 0.0) for k, v in result.telemetry.items()})


def test_measures_of_known_sinusoids():
    """Peaks, RMS (amplitude / sqrt 2 over a whole period), base shear, tracking, at v_max."""
    m = C.response_measures(_synthetic(), MASSES, HEIGHTS, V_MAX)
    expected = {
        'peak_drift_ratio_1': 0.02 / 4.0, 'peak_drift_ratio_2': 0.01 / 2.5,
        'rms_drift_ratio_1': 0.02 / 4.0 / math.sqrt(2.0),
        'rms_drift_ratio_2': 0.01 / 2.5 / math.sqrt(2.0),
        'peak_accel_1': 3.0, 'peak_accel_2': 2.0,
        'rms_accel_1': 3.0 / math.sqrt(2.0), 'rms_accel_2': 2.0 / math.sqrt(2.0),
        'peak_base_shear': 100.0,        # |100 * 3 - 200 * 2| sin: the floors cancel in part
        'peak_force': 50.0, 'peak_command': 40.0,
        'tracking_error': 0.25,          # RMS(10 sin) / RMS(40 sin)
        'time_at_vmax': 0.4,             # 300 at v_max + 100 within the 1e-9 tolerance
    }
    assert list(m) == list(expected)
    for name, value in expected.items():
        assert m[name] == pytest.approx(value, rel=1e-12, abs=1e-15), name
    assert all(isinstance(v, float) for v in m.values())


def test_measures_skip_samples_before_start_time():
    """Samples before start_time, 100x larger and at v_max, change nothing."""
    plain = C.response_measures(_synthetic(offset=0.1), MASSES, HEIGHTS, V_MAX,
                                start_time=0.1)
    prefixed = _with_prefix(_synthetic(offset=0.1), 100, 300.0)
    assert prefixed.t[99] < 0.1 <= prefixed.t[100]
    assert C.response_measures(prefixed, MASSES, HEIGHTS, V_MAX, start_time=0.1) == plain
    everything = C.response_measures(prefixed, MASSES, HEIGHTS, V_MAX, start_time=0.0)
    assert everything['peak_accel_1'] == 300.0
    assert everything['peak_base_shear'] == pytest.approx(300.0 * 300.0)
    assert everything['time_at_vmax'] == pytest.approx(500.0 / 1100.0)


def test_measures_nan_without_a_force_command():
    """No f_c: peak_command and tracking_error NaN; an all-zero f_c: peak 0, tracking NaN."""
    m = C.response_measures(_synthetic(force_command=False), MASSES, HEIGHTS, V_MAX)
    assert math.isnan(m['peak_command']) and math.isnan(m['tracking_error'])
    assert m['peak_force'] == pytest.approx(50.0)
    zero = _synthetic()
    zero.telemetry['force_command'] = np.zeros(SAMPLES)
    m = C.response_measures(zero, MASSES, HEIGHTS, V_MAX)
    assert m['peak_command'] == 0.0 and math.isnan(m['tracking_error'])


def test_measures_reject_bad_structure_data():
    """Masses and heights must be positive, one per floor; v_max positive."""
    run = _synthetic()
    with pytest.raises(ConfigError, match='masses'):
        C.response_measures(run, (100.0,), HEIGHTS, V_MAX)
    with pytest.raises(ConfigError, match='story_heights'):
        C.response_measures(run, MASSES, (4.0, 0.0), V_MAX)
    with pytest.raises(ConfigError, match='v_max'):
        C.response_measures(run, MASSES, HEIGHTS, 0.0)


def _measures(drift, rms_drift, accel, rms_accel, base_shear, force, command,
              tracking=0.3, at_vmax=0.2):
    """Return a two-floor measures dict from per-floor pairs and scalars."""
    m = {}
    for key, pair in (('peak_drift_ratio', drift), ('rms_drift_ratio', rms_drift),
                      ('peak_accel', accel), ('rms_accel', rms_accel)):
        m.update({f'{key}_{i}': v for i, v in enumerate(pair, start=1)})
    m.update(peak_base_shear=base_shear, peak_force=force, peak_command=command,
             tracking_error=tracking, time_at_vmax=at_vmax)
    return m


def test_criteria_by_hand():
    """Per-floor ratios, J = (max over floors) / (uncontrolled max over floors), forces."""
    run = _measures((0.004, 0.006), (0.001, 0.003), (2.0, 6.0), (1.0, 1.5), 500.0, 80.0, 120.0)
    ref = _measures((0.010, 0.008), (0.002, 0.004), (4.0, 5.0), (2.0, 1.0), 1000.0, 0.0,
                    math.nan, tracking=math.nan, at_vmax=0.0)
    j = C.criteria(run, ref)
    assert list(j) == C.criterion_names(2)
    expected = {'peak_drift_ratio_1': 0.4, 'peak_drift_ratio_2': 0.75,
                'peak_accel_ratio_1': 0.5, 'peak_accel_ratio_2': 1.2,
                'rms_accel_ratio_1': 0.5, 'rms_accel_ratio_2': 1.5,     # 1.0 / 2.0, 1.5 / 1.0
                'J_peak_drift': 0.6,       # 0.006 / 0.010: not the largest floor ratio 0.75
                'J_peak_accel': 1.2, 'J_base_shear': 0.5,
                'J_rms_drift': 0.75, 'J_rms_accel': 0.75,   # 0.003 / 0.004, 1.5 / 2.0
                'J_peak_force': 0.08, 'J_peak_command': 0.12,
                'tracking_error': 0.3, 'time_at_vmax': 0.2}
    for name, value in expected.items():
        assert j[name] == pytest.approx(value, rel=1e-12), name


def test_criteria_zero_reference_gives_nan():
    """An uncontrolled run that did not move: every ratio NaN, the pass-through values kept."""
    run = _measures((0.004, 0.006), (0.001, 0.003), (2.0, 6.0), (1.0, 1.5), 500.0, 80.0, 120.0)
    still = _measures((0.0, 0.0), (0.0, 0.0), (0.0, 0.0), (0.0, 0.0), 0.0, 0.0, math.nan)
    j = C.criteria(run, still)
    assert j['tracking_error'] == 0.3 and j['time_at_vmax'] == 0.2
    passed_through = ('tracking_error', 'time_at_vmax')
    assert all(math.isnan(v) for k, v in j.items() if k not in passed_through)
    run['peak_command'] = math.nan
    assert math.isnan(C.criteria(run, run)['J_peak_command'])
    assert C.criteria(run, run)['J_peak_accel'] == 1.0


def test_criteria_reject_mismatched_measures():
    """A reference with another number of floors, or no measures at all, is an error."""
    run = _measures((0.004, 0.006), (0.001, 0.003), (2.0, 6.0), (1.0, 1.5), 500.0, 80.0, 120.0)
    one_floor = {k: v for k, v in run.items() if not k.endswith('_2')}
    with pytest.raises(ConfigError, match='reference must have the 2 floors'):
        C.criteria(run, one_floor)
    with pytest.raises(ConfigError, match='measures must hold'):
        C.criteria({}, run)


def test_criterion_names_and_table():
    """Names expand per floor in CRITERIA's order; every row is documented."""
    assert C.criterion_names(2) == [
        'peak_drift_ratio_1', 'peak_drift_ratio_2', 'peak_accel_ratio_1', 'peak_accel_ratio_2',
        'rms_accel_ratio_1', 'rms_accel_ratio_2', 'J_peak_drift', 'J_peak_accel', 'J_base_shear',
        'J_rms_drift', 'J_rms_accel', 'J_peak_force', 'J_peak_command', 'tracking_error',
        'time_at_vmax']
    assert len(C.criterion_names(3)) == len(C.criterion_names(2)) + 3
    assert len({row.name for row in C.CRITERIA}) == len(C.CRITERIA)
    assert all(row.formula and row.meaning for row in C.CRITERIA)
    with pytest.raises(ConfigError, match='floors'):
        C.criterion_names(0)


@pytest.fixture(scope='module')
def el_centro_pair():
    """Return (plant, passive-on result, uncontrolled result) on the El Centro scenario."""
    plant, passive, _ = scenario.run_scenario('passive-on', dict(scenario.EL_CENTRO), 12.0)
    _, bare, _ = scenario.run_scenario('none', dict(scenario.EL_CENTRO), 12.0)
    return plant, passive, bare


def test_el_centro_criteria_match_the_histories(el_centro_pair):
    """Per-floor peak ratios as mrac robustness computes them; J between the floor ratios."""
    plant, passive, bare = el_centro_pair
    masses, heights = plant.structure.masses, np.full(plant.structure.n, 3.0)
    v_max = plant.damper.v_max
    run = C.response_measures(passive, masses, heights, v_max)
    ref = C.response_measures(bare, masses, heights, v_max)
    j = C.criteria(run, ref)

    floor_ratios = np.max(np.abs(passive.abs_acc), axis=0) / np.max(np.abs(bare.abs_acc), axis=0)
    names = [f'peak_accel_ratio_{i}' for i in range(1, plant.structure.n + 1)]
    np.testing.assert_allclose([j[n] for n in names], floor_ratios, rtol=1e-12)
    assert floor_ratios.min() <= j['J_peak_accel'] <= floor_ratios.max()
    assert j['J_peak_accel'] == pytest.approx(
        np.max(np.abs(passive.abs_acc)) / np.max(np.abs(bare.abs_acc)), rel=1e-12)
    assert j['peak_drift_ratio_1'] == pytest.approx(
        np.max(np.abs(passive.x[:, 0])) / np.max(np.abs(bare.x[:, 0])), rel=1e-12)
    bare_shear = np.max(np.abs(bare.abs_acc @ np.asarray(masses)))
    assert j['J_peak_force'] == pytest.approx(np.max(np.abs(passive.force)) / bare_shear,
                                              rel=1e-12)
    assert j['J_peak_drift'] < 1.0 and j['J_rms_drift'] < 1.0   # the damper at v_max helps
    assert math.isnan(j['J_peak_command']) and math.isnan(j['tracking_error'])
    # passive-on holds v_max from control start on; the uncontrolled run never does
    assert j['time_at_vmax'] == pytest.approx(np.mean(passive.t >= passive.control_start),
                                              abs=1.0 / passive.t.size)
    later = C.response_measures(passive, masses, heights, v_max, passive.control_start)
    assert later['time_at_vmax'] == 1.0
    assert ref['time_at_vmax'] == 0.0 and ref['peak_force'] == 0.0
    same = C.criteria(ref, ref)
    assert same['J_peak_force'] == 0.0
    assert all(same[k] == 1.0 for k in C.criterion_names(plant.structure.n)
               if k.startswith(('peak_', 'J_')) and k not in ('J_peak_force', 'J_peak_command'))


def test_the_studies_note_gives_every_criterion_with_its_formula():
    path = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'doc',
                        '2026-12-21-studies.md')
    with open(path, encoding='utf-8') as handle:
        text = handle.read()
    for row in C.CRITERIA:
        name = f'{row.name}_i' if row.per_floor else row.name
        assert f'- `{name}` = `{row.formula}`: {row.meaning}.' in text, name
