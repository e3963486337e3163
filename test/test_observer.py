"""
The lab sensor set (core.plant.LabSensors) and its state observer (core.observer).

What a lab measures (accelerations, stroke, force, table acceleration) reaches the
controllers through :class:`StateObserver`; the tests hold the observer to what its module
doc claims: noise-free it gives the ideal-sensor response back, with the default sensor
errors it estimates the stroke rate far better than differencing the stroke does, the LQG law
with the lab set is -K times its estimate, and a sample with a non-finite measured value is
rejected, counted and ends at the inverse's fail-safe.
"""

import math

import numpy as np
import pytest
import scipy.linalg

from mr_adaptive_control import builders, params, scenario, strategies
from mr_adaptive_control.core import runner
from mr_adaptive_control.core.lqg import LQGForceCommand
from mr_adaptive_control.core.observer import ObservedController, StateObserver
from mr_adaptive_control.core.plant import LabSensors
from mr_adaptive_control.core.signals import (ConstantVoltage, Measurement, SAMPLE_FORCE,
                                              SAMPLE_GROUND, SAMPLE_RATE, SAMPLE_STROKE,
                                              SAMPLE_T, SAMPLE_VOLTAGE, SAMPLE_X)
from mr_adaptive_control.core.structure import ShearBuilding
from mr_adaptive_control.core.validation import ConfigError

DT = 1e-3
N = 3
#: El Centro x5: 6 s hold its strong motion.
DURATION = 6.0
#: Every lab.* level at zero: the lab set then reads the true values.
NOISE_FREE_LAB = {f'lab.{kind}.{channel}': 0.0 for kind in ('noise', 'resolution', 'bias')
                  for channel in LabSensors.CHANNELS}
#: Where each lab channel is in a sample vector of N floors.
ENTRIES = {'abs_acc': slice(SAMPLE_X + 2 * N, SAMPLE_X + 3 * N),
           'stroke': slice(SAMPLE_STROKE, SAMPLE_STROKE + 1),
           'force': slice(SAMPLE_FORCE, SAMPLE_FORCE + 1),
           'ground_acc': slice(SAMPLE_GROUND, SAMPLE_GROUND + 1)}
UNMEASURED = list(range(SAMPLE_X, SAMPLE_X + 2 * N)) + [SAMPLE_RATE]


def rms(values, axis=0):
    return np.sqrt(np.mean(np.square(values), axis=axis))


def true_sample(seed=0):
    """Return a sample vector of N floors, every entry finite and distinct."""
    rng = np.random.default_rng(seed)
    sample = rng.normal(0.0, 1.0, SAMPLE_X + 3 * N)
    sample[SAMPLE_T] = 0.25
    sample[SAMPLE_VOLTAGE] = 1.5
    return sample


def lab_values(strategy, **overrides):
    return strategies.scenario_values(strategy, **scenario.EL_CENTRO, sensors='lab',
                                      **overrides)


def plant_samples(values, steps, voltage=1.0):
    """Return the sample vectors the plant of ``values`` reports, held at ``voltage``."""
    plant = builders.build_plant(values, DT)
    plant.reset()
    samples = []
    for _ in range(steps):
        samples.append(plant.measure().vector.copy())
        plant.step(voltage)
    return samples


# -- the sensors ----------------------------------------------------------------------------
def test_lab_sensors_read_nan_where_nothing_is_measured():
    sample = true_sample()
    read = LabSensors().read(sample)
    assert np.all(np.isnan(read[UNMEASURED]))
    assert read[SAMPLE_T] == sample[SAMPLE_T] and read[SAMPLE_VOLTAGE] == sample[SAMPLE_VOLTAGE]
    for channel, entry in ENTRIES.items():
        assert np.array_equal(read[entry], sample[entry]), channel   # no error configured


def test_lab_sensors_bias_and_rounding_to_the_resolution():
    sample = true_sample()
    bias = {'abs_acc': 0.01, 'stroke': 1e-5, 'force': 1.0, 'ground_acc': -0.02}
    biased = LabSensors(bias=bias).read(sample)
    for channel, entry in ENTRIES.items():
        assert np.allclose(biased[entry], sample[entry] + bias[channel], rtol=0, atol=1e-15)
    resolution = {'abs_acc': 6e-4, 'stroke': 1e-6, 'force': 0.1, 'ground_acc': 0.05}
    rounded = LabSensors(resolution=resolution, bias=bias).read(sample)
    for channel, entry in ENTRIES.items():
        steps = rounded[entry] / resolution[channel]
        assert np.allclose(steps, np.round(steps), rtol=0, atol=1e-9), channel
        # the nearest step of the biased value
        assert np.all(np.abs(rounded[entry] - biased[entry]) <= 0.5 * resolution[channel]
                      + 1e-12), channel
    assert not np.array_equal(rounded[ENTRIES['ground_acc']], biased[ENTRIES['ground_acc']])


def test_lab_sensors_draw_n_plus_3_normals_per_sample_in_channel_order():
    noise = {'abs_acc': 0.1, 'stroke': 0.2, 'force': 0.3, 'ground_acc': 0.4}
    sensors = LabSensors(noise=noise, seed=7)
    normals = np.random.default_rng(7).standard_normal((2, N + 3))
    order = np.concatenate(([noise['abs_acc']] * N,
                            [noise['stroke'], noise['force'], noise['ground_acc']]))
    picked = np.r_[ENTRIES['abs_acc'], ENTRIES['stroke'], ENTRIES['force'],
                   ENTRIES['ground_acc']]
    for k in range(2):
        sample = true_sample(k)
        read = sensors.read(sample)
        assert np.allclose(read[picked] - sample[picked], order * normals[k], rtol=0,
                           atol=1e-14)


def test_lab_sensors_are_reproducible_by_seed():
    noise = dict.fromkeys(LabSensors.CHANNELS, 0.1)
    sample = true_sample()
    first = LabSensors(noise=noise, seed=3)
    again = LabSensors(noise=noise, seed=3)
    other = LabSensors(noise=noise, seed=4)
    reads = [first.read(sample) for _ in range(3)]
    assert all(np.array_equal(a, b, equal_nan=True)
               for a, b in zip(reads, [again.read(sample) for _ in range(3)]))
    assert not np.array_equal(reads[0], reads[1], equal_nan=True)    # fresh draws per sample
    assert not np.array_equal(reads[0], other.read(sample), equal_nan=True)
    first.reset()
    assert np.array_equal(first.read(sample), reads[0], equal_nan=True)


@pytest.mark.parametrize('kwargs, words', [
    ({'noise': {'x': 0.1}}, ('lab sensor', 'x')),
    ({'bias': {'stroke_rate': 0.1}}, ('lab sensor', 'stroke_rate')),
    ({'noise': {'force': -1.0}}, ('noise of force', '>= 0')),
    ({'resolution': {'abs_acc': -1e-3}}, ('resolution of abs_acc', '>= 0')),
    ({'noise': {'stroke': math.nan}}, ('noise of stroke', 'finite')),
    ({'bias': {'ground_acc': math.inf}}, ('bias of ground_acc', 'finite')),
])
def test_lab_sensors_refuse_bad_channels_and_levels(kwargs, words):
    with pytest.raises(ConfigError) as error:
        LabSensors(**kwargs)
    assert all(word in str(error.value) for word in words)


def test_ideal_sensor_noise_parameters_are_refused_with_the_lab_set():
    with pytest.raises(ConfigError) as error:
        params.validate({'sensors': 'lab', 'noise.x': 1e-3})
    message = str(error.value)
    assert 'noise.x' in message and 'lab.*' in message
    assert params.validate({'sensors': 'lab', 'noise.seed': 3, 'lab.noise.stroke': 1e-6})
    assert params.validate({'sensors': 'ideal', 'noise.x': 1e-3})


def test_the_plant_publishes_only_what_the_lab_measures():
    plant = builders.build_plant(lab_values('passive-on'), DT)
    for _ in range(1500):
        plant.step(plant.damper.v_max)
    read, true = plant.measure().vector, plant.measure(with_noise=False).vector
    assert np.all(np.isnan(read[UNMEASURED])) and np.all(np.isfinite(true))
    for channel, entry in ENTRIES.items():
        assert np.all(np.isfinite(read[entry])), channel
        assert not np.array_equal(read[entry], true[entry]), channel


# -- the observer in the closed loop --------------------------------------------------------
def test_noise_free_lab_sensors_give_the_ideal_sensors_response():
    _, ideal, _ = scenario.run_scenario('adaptive', dict(scenario.EL_CENTRO), DURATION)
    _, lab, _ = scenario.run_scenario('adaptive', dict(scenario.EL_CENTRO, sensors='lab',
                                                       **NOISE_FREE_LAB), DURATION)
    ideal_metrics, lab_metrics = ideal.metrics(), lab.metrics()
    # Measured: RMS within 0.13 %, peaks within 0.5 %, peak drifts within 0.14 %.
    for name, tolerance in (('rms_abs_accel', 3e-3), ('peak_abs_accel', 1e-2),
                            ('peak_drift', 5e-3), ('rms_drift', 5e-3)):
        assert np.allclose(lab_metrics[name], ideal_metrics[name], rtol=tolerance), name
    # the stroke rate the controllers read: measured 0.9 % of its RMS
    error = np.asarray(lab.telemetry['estimated_stroke_rate']) - lab.stroke_rate
    assert rms(error) < 0.02 * rms(lab.stroke_rate)


def test_observer_stroke_rate_is_far_better_than_differencing_the_measured_stroke():
    values = lab_values('adaptive')
    plant, controller = strategies.build('adaptive', values, DT)
    assert isinstance(controller, ObservedController)
    plant.reset()
    controller.reset()
    estimated, differenced, true = [], [], []
    last_stroke = None
    for _ in range(int(DURATION / DT)):
        sample = plant.measure()
        true.append(plant.measure(with_noise=False).stroke_rate)
        voltage = controller.update(sample)
        estimated.append(controller.observer.stroke_rate)
        differenced.append(0.0 if last_stroke is None else (sample.stroke - last_stroke) / DT)
        last_stroke = sample.stroke
        plant.step(voltage)
    true = np.asarray(true)
    observer_error = rms(np.asarray(estimated) - true)
    difference_error = rms(np.asarray(differenced) - true)
    assert controller.observer.rejected == 0
    # Measured: 0.44 against 7.1 mm/s, 3.6 % of the true RMS (12.4 mm/s); differencing a
    # 5 um stroke noise every 1 ms gives 57 % of it.
    assert observer_error < 0.2 * difference_error
    assert observer_error < 0.1 * rms(true)
    assert difference_error > 0.3 * rms(true)


# -- the LQG law with the lab set -----------------------------------------------------------
def test_lab_lqg_law_is_minus_k_times_the_observers_estimate():
    values = lab_values('lqg')
    command, _ = builders.build_lqg(values, DT)
    observer = builders.build_observer(values, DT)
    assert command.sensors == 'lab'
    # the filter's noise model is observer.* (process noise 0.3), not lqg.* (0.5)
    assert np.array_equal(command.kalman_gain, observer.kalman_gain)
    forces = []
    for vector in plant_samples(values, 2500):
        force_command = command.update(Measurement.from_vector(vector))
        observer.update(Measurement.from_vector(vector))
        expected = -command.gain @ observer.estimate
        assert force_command == pytest.approx(expected, rel=1e-9, abs=1e-6)
        forces.append(force_command)
    assert np.max(np.abs(forces)) > 100.0          # the law did command something


def _independent_ideal_lqg(structure, law, values, samples):
    """
    Return f_c of the ideal-sensor LQG law written from its module doc in dense numpy.

    The input matrices from the closed forms of a held and a ramped input through the
    invertible state matrix A, not from an augmented exponential, and L from P of the
    docstring's Riccati equation.
    """
    n = structure.n
    a, b = structure.state_matrices()
    ad = scipy.linalg.expm(a * DT)
    a_inv = np.linalg.inv(a)
    held = a_inv @ (ad - np.eye(2 * n))          # int_0^dt e^(A s) ds
    bf = held @ b[:, 0]
    ramp = a_inv @ (held - np.eye(2 * n) * DT) / DT   # input rising from 0 to 1 over dt
    g1 = ramp @ b[:, 1]
    g0 = held @ b[:, 1] - g1
    floors = list(law.measured_floors)
    rows = [i - 1 for i in floors] + [n + i - 1 for i in floors]
    cy = np.eye(2 * n)[rows]
    noise_v = np.diag([values['lqg.displacement_noise_std'] ** 2] * len(floors)
                      + [values['lqg.velocity_noise_std'] ** 2] * len(floors))
    noise_input = held[:, n:]                    # white accelerations held on each floor
    noise_w = values['lqg.process_noise_std'] ** 2 * noise_input @ noise_input.T
    prior = scipy.linalg.solve_discrete_are(ad.T, cy.T, noise_w, noise_v)
    gain_l = prior @ cy.T @ np.linalg.inv(cy @ prior @ cy.T + noise_v)
    estimate, forces, last = np.zeros(2 * n), [], None
    for vector in samples:
        force, ground = vector[SAMPLE_FORCE], vector[SAMPLE_GROUND]
        if last is not None:
            estimate = ad @ estimate + bf * force + g0 * last + g1 * ground
        y = vector[SAMPLE_X:SAMPLE_X + 2 * n][rows]
        estimate = estimate + gain_l @ (y - cy @ estimate)
        forces.append(-law.gain @ estimate)
        last = ground
    return np.asarray(forces), gain_l


def test_ideal_lqg_law_is_its_documented_filter():
    """f_c of the ideal set against the module doc's equations, the plant held at 1 V."""
    values = strategies.scenario_values('lqg', **scenario.EL_CENTRO)
    command, _ = builders.build_lqg(values, DT)
    assert command.sensors == 'ideal'
    samples = plant_samples(values, 2500)
    forces = np.array([command.update(Measurement.from_vector(v)) for v in samples])
    expected, gain_l = _independent_ideal_lqg(ShearBuilding(), command, values, samples)
    # Measured: L within 7e-7 (the two Riccati solutions' rounding), f_c within 1.6e-10
    assert np.allclose(command.kalman_gain, gain_l, rtol=1e-5, atol=1e-9)
    assert np.max(np.abs(forces - expected)) < 1e-8 * np.max(np.abs(expected))
    assert np.max(np.abs(expected)) > 100.0


# -- samples the observer cannot use --------------------------------------------------------
def observed_adaptive(**overrides):
    values = lab_values('adaptive', **overrides)
    return strategies.build('adaptive', values, DT)


@pytest.mark.parametrize('channel', ['abs_acc', 'stroke', 'force', 'ground_acc'])
def test_a_nan_in_a_measured_entry_is_rejected_and_held_at_the_inverse(channel):
    plant, controller = observed_adaptive()
    observer, inverse = controller.observer, controller.controller.inverse
    plant.reset()
    controller.reset()
    voltages = []
    for _ in range(1500):
        voltages.append(controller.update(plant.measure()))
        plant.step(voltages[-1])
    assert observer.rejected == 0 and inverse.rejected == 0   # the lab's NaNs are not read
    assert 0.0 < voltages[-1]
    estimate = observer.estimate
    bad = plant.measure().vector.copy()
    bad[ENTRIES[channel].start] = math.nan
    seen = observer.update(Measurement.from_vector(bad.copy()))
    assert observer.rejected == 1 and np.array_equal(observer.estimate, estimate)
    assert math.isnan(seen.stroke_rate) and np.all(np.isnan(seen.x))
    # through the whole loop: the inverse rejects the sample and holds its voltage
    assert controller.update(Measurement.from_vector(bad)) == voltages[-1]
    assert observer.rejected == 2 and inverse.rejected == 1
    # the next good sample predicts across the gap and is used
    controller.update(plant.measure())
    assert observer.rejected == 2 and inverse.rejected == 1


def test_a_nan_sample_first_gives_the_fail_safe_voltage():
    plant, controller = observed_adaptive(fail_safe_voltage=1.25)
    plant.reset()
    controller.reset()
    bad = plant.measure().vector.copy()
    bad[SAMPLE_STROKE] = math.inf
    assert controller.update(Measurement.from_vector(bad)) == 1.25
    assert controller.observer.rejected == 1


def test_the_uncontrolled_and_passive_strategies_do_not_observe():
    for strategy in ('none', 'passive-off', 'passive-on'):
        _, controller = strategies.build(strategy, lab_values(strategy), DT)
        assert isinstance(controller, ConstantVoltage), strategy


@pytest.mark.parametrize('make, words', [
    (lambda: StateObserver(ShearBuilding(), process_noise_std=0.0), ('process_noise_std',)),
    (lambda: StateObserver(ShearBuilding(), stroke_noise_std=-1.0), ('stroke_noise_std',)),
    (lambda: StateObserver('building'), ('structure', 'ShearBuilding')),
    (lambda: ObservedController(object(), ConstantVoltage(0.0)), ('observer',)),
    (lambda: LQGForceCommand(ShearBuilding(), sensors='camera'), ('sensors', 'ideal, lab')),
])
def test_bad_observer_parameters_name_the_parameter(make, words):
    with pytest.raises(ConfigError) as error:
        make()
    assert all(word in str(error.value) for word in words)


def test_the_offset_states_take_the_sensors_bias_out_of_the_loop():
    """
    Bias only (no noise, no rounding): with the offset states the response stays within 7 %.

    Measured on 6 s of El Centro x5: peaks 0.90-1.04x and RMS 1.00-1.07x the ideal sensors';
    without them (drifts 0) the floor-1 peak is 2.17x. The estimated stroke offset is the
    transducer's 10 um plus the static stroke the biased table acceleration and force imply
    (1.8e-5 m); the accelerometer offsets come out well below their 0.01 m/s^2 bias (at most
    2.4e-3 after 6 s, 1e-13 after 30 s), as the table's equal bias explains the floors'.
    """
    bias_only = {f'lab.{kind}.{channel}': 0.0 for kind in ('noise', 'resolution')
                 for channel in LabSensors.CHANNELS}
    _, ideal, _ = scenario.run_scenario('adaptive', dict(scenario.EL_CENTRO), DURATION)
    ideal_metrics = ideal.metrics()
    peak, rms_ratio = {}, {}
    no_offsets = {'observer.acceleration_bias_drift': 0.0, 'observer.stroke_bias_drift': 0.0}
    for states, drifts in (('with', {}), ('without', no_offsets)):
        values = lab_values('adaptive', **bias_only, **drifts)
        plant, controller = strategies.build('adaptive', values, DT)
        metrics = runner.run(plant, controller, DURATION).metrics()
        peak[states] = np.array(metrics['peak_abs_accel']) / ideal_metrics['peak_abs_accel']
        rms_ratio[states] = np.array(metrics['rms_abs_accel']) / ideal_metrics['rms_abs_accel']
        if states == 'with':
            offsets = controller.observer.offsets
    assert np.all(peak['with'] < 1.07) and np.all(rms_ratio['with'] < 1.07)
    assert peak['without'][0] > 2.0
    assert 1.5e-5 < offsets[0] < 2.0e-5 and np.all(np.abs(offsets[1:]) < 5e-3)


def test_ground_zeroing_takes_the_table_accelerometer_offset_out_of_the_reading():
    """
    A table at rest: the x''_g the observer passes on is the reading less its window's mean.

    The default lab levels (0.01 m/s^2 offset, 0.02 noise) over the 1 s of quiet before
    El Centro: with 0.5 s of zeroing the reading after the window averages within 3e-3 of
    zero (the window's mean of 500 noisy readings is that good); without, 0.01.
    """
    values = lab_values('adaptive')
    quiet = plant_samples(values, 1000)
    passed = {}
    for window in (0.0, 0.5):
        observer = StateObserver(ShearBuilding(), DT, ground_zeroing=window)
        readings = [observer.update(Measurement.from_vector(s)).ground_acc for s in quiet]
        passed[window] = np.array(readings)
    assert abs(np.mean(passed[0.0][500:]) - 0.01) < 3e-3
    assert abs(np.mean(passed[0.5][500:])) < 3e-3
    # the first reading is its own mean, the window's running mean follows
    assert passed[0.5][0] == 0.0
    np.testing.assert_allclose(passed[0.0][:500] - passed[0.5][:500],
                               np.cumsum(passed[0.0][:500]) / np.arange(1, 501), atol=1e-15)


def test_ground_zeroing_takes_the_table_bias_out_of_the_adaptive_loop():
    """
    Lab set, 20 ms lag, El Centro x5 after 1 s of quiet: at most 1.5 % above the ideal sensors.

    Without the zeroing the table accelerometer's offset, integrated by the reference law's
    q (16)-(18), raises the floor-2 peak 1.09x (floor-2/3 RMS 1.03-1.04x); zeroed over the
    quiet second no peak or RMS is above 1.003x, none below 0.95x (seeds 0, 1, 2).
    """
    lag = {'inverse.voltage_filter': 0.02}
    _, ideal, _ = scenario.run_scenario('adaptive', dict(scenario.EL_CENTRO, **lag), 8.0)
    clean = ideal.metrics()
    for seed in (0, 1, 2):
        ratios = {}
        for window in (0.0, 1.0):
            values = lab_values('adaptive', **lag, **{'noise.seed': seed,
                                                      'observer.ground_zeroing': window})
            metrics = runner.run(*strategies.build('adaptive', values, DT), 8.0).metrics()
            ratios[window] = np.concatenate((
                np.array(metrics['peak_abs_accel']) / clean['peak_abs_accel'],
                np.array(metrics['rms_abs_accel']) / clean['rms_abs_accel']))
        assert ratios[0.0][1] > 1.05
        assert np.all(ratios[1.0] < 1.015) and np.all(ratios[1.0] > 0.95)


#: The options with which the adaptive loop is below LQG on both records (doc note
#: 2026-12-21-noise-options.md): the washout, a 5 ms lag, the inverse's dead band 100 N/V and
#: the z-observer gains of (9) at their bound.
BELOW_LQG = {'reference.washout': 30.0, 'inverse.voltage_filter': 0.005, 'inverse.delta': 100.0,
             'identifier.observer_gain': 1e-4, 'inverse.observer_gain': 1e-4}


def _el_centro_peaks(noise, seed, **options):
    """Peak absolute floor accelerations of the adaptive loop, El Centro x5 (m/s^2)."""
    values = {**scenario.scenario_overrides(noise=noise, seed=seed), **BELOW_LQG, **options}
    return np.array(scenario.run_scenario('adaptive', values)[2]['peak_abs_accel'])


def test_the_ideal_sets_observer_keeps_the_noisy_loop_near_noise_free():
    """
    observe_ideal_sensors: the loop within 3 % of noise-free where the readings give 1.18x.

    El Centro x5, 3 % noise, seed 7, the options above: the noisy stroke rate random-walks the
    identifier's z observer (9) early in the run and the floor-1 peak is 1.183x noise-free;
    read through the observer, 1.027x. Noise-free the observer moves the peaks by < 1 %.
    """
    readings = _el_centro_peaks(0.03, 7) / _el_centro_peaks(0.0, 0)
    clean = _el_centro_peaks(0.0, 0, observe_ideal_sensors=True)
    observed = _el_centro_peaks(0.03, 7, observe_ideal_sensors=True) / clean
    assert readings[0] > 1.15 and np.max(observed) < 1.05
    np.testing.assert_allclose(clean, _el_centro_peaks(0.0, 0), rtol=0.01)


def test_the_observer_needs_the_dead_band_and_the_z_observer_gains():
    """
    Observed, but with the inverse's dead band 10 N/V and no force injection in (9): 1.12x.

    El Centro x5, 3 % noise, seed 5, the washout and the 5 ms lag: the floor-1 peak is 1.121x
    noise-free; with the dead band 100 N/V and the gains 1e-4 m/(N s), within 10 %.
    """
    defaults = params.defaults()
    paper = {name: defaults[name] for name in ('inverse.delta', 'identifier.observer_gain',
                                               'inverse.observer_gain')}
    clean = _el_centro_peaks(0.0, 0, observe_ideal_sensors=True, **paper)
    noisy = _el_centro_peaks(0.03, 5, observe_ideal_sensors=True, **paper) / clean
    assert noisy[0] > 1.10
    clean = _el_centro_peaks(0.0, 0, observe_ideal_sensors=True)
    assert np.max(_el_centro_peaks(0.03, 5, observe_ideal_sensors=True) / clean) < 1.10


def test_through_the_observer_the_lqg_law_reads_the_measured_sample():
    """
    LQG + inverse through the observer: the identifier and inverse read it, the law does not.

    The law's f_c equals that of the same law fed the measured samples (its own filter reads
    the sensors), while the voltage differs from the run without the observer.
    """
    noisy = dict(scenario.scenario_overrides(noise=0.03), **BELOW_LQG)
    del noisy['reference.washout']
    runs = {}
    for observed in (False, True):
        plant, controller = strategies.build('lqg', strategies.scenario_values(
            'lqg', **noisy, observe_ideal_sensors=observed), DT)
        runs[observed] = runner.run(plant, controller, 3.0)
    law = LQGForceCommand(ShearBuilding(), DT)
    plant, _ = strategies.build('lqg', strategies.scenario_values('lqg', **noisy), DT)
    samples = []
    plant.reset()
    for voltage in runs[True].voltage:
        samples.append(law.update(plant.measure()))
        plant.step(voltage)
    np.testing.assert_allclose(runs[True].telemetry['force_command'], samples, rtol=0, atol=1e-9)
    assert not np.array_equal(runs[True].voltage, runs[False].voltage)
