"""
Sensor noise: what it does to the adaptive loop, and what the voltage lag buys back.

Noise of 1 % and 3 % of each signal's passive-off peak (``scenario.noise_levels``) on every
sensor, three realisations each. ``inverse.voltage_filter`` 20 ms keeps the adaptive loop's
peak and RMS absolute accelerations at every floor within 10 % of its own noise-free values;
without it the floor-1 peak reaches 1.9x (El Centro x5) and 3.4x (Kanai-Tajimi). The cost,
noise-free, is measured beside it, and so is where the adaptive loop stays behind LQG. With
the lab set the identifier reads the observer's noisy stroke rate, which biases its estimate
(errors in variables); ``identifier.regression_filter`` takes most of that bias out.
"""

import numpy as np
import pytest

from mr_adaptive_control import scenario, strategies
from mr_adaptive_control.core.runner import run

KANAI_TAJIMI = {'excitation': 'kanai-tajimi', 'excitation.time_scale': 1.0,
                'excitation.delay': 0.0, 'control_start': 0.0}
NOISE = (0.01, 0.03)
SEEDS = (0, 1, 2)
LAG = {'inverse.voltage_filter': 0.02}
#: The identifier's regression filter, 10 ms (a 16 Hz corner).
REGRESSION_FILTER = {'identifier.regression_filter': 0.01}


def _accelerations(strategy, record, noise, seed, options):
    """Return (peak, RMS) absolute floor accelerations of one run (m/s^2, per floor)."""
    values = scenario.scenario_overrides(noise=0.0, seed=seed)
    duration = 8.0
    if record == 'kanai-tajimi':
        values.update(KANAI_TAJIMI)
        duration = 30.0
    if noise:
        values.update(scenario.noise_levels(
            noise, strategies.scenario_values('passive-off', **values)))
    values.update(options)
    plant, controller = strategies.build(strategy, strategies.scenario_values(
        strategy, **values), 1e-3)
    metrics = run(plant, controller, duration).metrics()
    return np.array(metrics['peak_abs_accel']), np.array(metrics['rms_abs_accel'])


def _noise_runs(strategy, record, options=None):
    """Return the noise-free (peak, RMS) and the list of the noisy ones."""
    options = options or {}
    clean = _accelerations(strategy, record, 0.0, 0, options)
    noisy = [_accelerations(strategy, record, level, seed, options)
             for level in NOISE for seed in SEEDS]
    return clean, noisy


def _worst_ratios(clean, noisy):
    """Return the largest noisy / noise-free ratio of the peaks and of the RMS, any floor."""
    return (max(float(np.max(peak / clean[0])) for peak, _ in noisy),
            max(float(np.max(rms / clean[1])) for _, rms in noisy))


@pytest.mark.slow
def test_voltage_lag_keeps_the_adaptive_loop_within_10_percent_of_noise_free_on_el_centro():
    """El Centro x5: within 10 % with the lag (1.07 / 1.04), 1.91x peak without."""
    plain = _noise_runs('adaptive', 'el-centro')
    lagged = _noise_runs('adaptive', 'el-centro', LAG)
    lqg = _noise_runs('lqg', 'el-centro')
    assert _worst_ratios(*plain)[0] > 1.5
    peak, rms = _worst_ratios(*lagged)
    print(f'El Centro, worst noisy / noise-free with the lag: peak {peak:.3f}, RMS {rms:.3f}')
    assert peak <= 1.1 and rms <= 1.1
    # below LQG's RMS at every floor, noise or not
    lqg_rms = np.min([rms for _, rms in [lqg[0], *lqg[1]]], axis=0)
    assert np.all(np.max([rms for _, rms in [lagged[0], *lagged[1]]], axis=0) < lqg_rms)
    # the cost, noise-free: floors 2 and 3 lose 10-15 % RMS, every peak falls
    (peak_lag, rms_lag), (peak_plain, rms_plain) = lagged[0], plain[0]
    assert np.all(peak_lag < peak_plain)
    assert rms_lag[0] < rms_plain[0] and np.all(rms_lag[1:] > 1.08 * rms_plain[1:])


@pytest.mark.slow
def test_voltage_lag_on_kanai_tajimi_within_10_percent_but_not_below_lqg_on_floors_2_3():
    """Kanai-Tajimi 30 s: 3.4x peak without the lag, within 10 % with it; LQG ahead on 2-3."""
    plain = _noise_runs('adaptive', 'kanai-tajimi')
    lagged = _noise_runs('adaptive', 'kanai-tajimi', LAG)
    assert _worst_ratios(*plain)[0] > 2.0
    peak, rms = _worst_ratios(*lagged)
    print(f'Kanai-Tajimi, worst noisy / noise-free with the lag: peak {peak:.3f}, RMS {rms:.3f}')
    assert peak <= 1.1 and rms <= 1.1
    lqg_clean = _accelerations('lqg', 'kanai-tajimi', 0.0, 0, {})
    assert lagged[0][1][0] < lqg_clean[1][0]                   # floor 1: below LQG
    assert np.all(lagged[0][1][1:] > lqg_clean[1][1:])         # floors 2, 3: not


def _identified_run(sensors, noise, seed, options):
    """Return (theta_M history over t >= 1.5 s, RMS accelerations) of El Centro x5 with lag."""
    values = scenario.scenario_overrides(sensors=sensors, noise=noise, seed=seed)
    values.update(LAG, **options)
    result = run(*strategies.build('adaptive', strategies.scenario_values(
        'adaptive', **values), 1e-3), 8.0)
    theta = np.column_stack([result.telemetry[f'theta_{i}'] for i in range(1, 6)])
    return theta[result.t >= 1.5], np.array(result.metrics()['rms_abs_accel'])


def test_regression_filter_takes_most_of_the_noise_bias_out_of_the_identifier():
    """
    Lab set, 3 % noise, El Centro x5: theta_4, theta_5 off by 30-44 % on average, 9-21 % filtered.

    The deviation is from the noise-free run's theta (ideal sensors, no filter) over the
    strong motion and after, per seed; the adaptive loop's RMS accelerations fall with it
    (worst floor 1.041-1.053 of noise-free without the filter, 1.030-1.039 with it).
    Noise-free, the filter moves the response by at most 0.3 % RMS.
    """
    clean_theta, clean_rms = _identified_run('ideal', 0.0, 0, {})
    filtered_theta, filtered_rms = _identified_run('ideal', 0.0, 0, REGRESSION_FILTER)
    assert np.all(np.abs(filtered_rms / clean_rms - 1.0) < 0.005)
    assert np.all(np.mean(np.abs(filtered_theta / clean_theta - 1.0), axis=0) < 0.02)
    for seed in SEEDS:
        plain = _identified_run('lab', 0.03, seed, {})
        filtered = _identified_run('lab', 0.03, seed, REGRESSION_FILTER)
        plain_error, filtered_error = (np.mean(np.abs(theta / clean_theta - 1.0), axis=0)
                                       for theta, _ in (plain, filtered))
        assert np.all(plain_error[3:] > 0.29)
        assert np.all(filtered_error[3:] < 0.22)
        assert np.all(filtered_error[3:] < 0.7 * plain_error[3:])
        assert np.max(plain[1] / clean_rms) > 1.04
        assert np.max(filtered[1] / clean_rms) < 1.04
