"""
The compiled closed loop (core.compiled) equals the per-sample Python loop of core.runner.

``run(..., compiled=False)`` forces the Python loop, which calls the classes' ``update``; the
default takes the compiled loop whenever it covers the plant and the controller. Both call the
same kernels, so every history, every telemetry entry and the final states must be equal bit
for bit (NaNs in the same places count as equal).
"""

import math
import os

import numpy as np
import pytest

from mr_adaptive_control import scenario, strategies
from mr_adaptive_control.core import compiled, dampers, ground_motion as gm, jit, runner
from mr_adaptive_control.core.lqg import LQGForceCommand
from mr_adaptive_control.core.plant import LabSensors, Plant, SensorNoise, VoltageLink
from mr_adaptive_control.core.signals import ConstantVoltage, SAMPLE_X
from mr_adaptive_control.core.structure import ShearBuilding
from mr_adaptive_control.scenario import DEFAULT_TIME_SCALE

DT = 1e-3
#: El Centro x5 from t = 0.5 s, control from 0.7 s: 2.5 s holds the strong motion.
DURATION = 2.5
HISTORIES = ('t', 'x', 'xd', 'abs_acc', 'ground_acc', 'force', 'voltage', 'stroke',
             'stroke_rate')


class SineGround:
    """A ground motion given as a function of time only (the plant cannot pre-sample it)."""

    def at(self, t):
        """Return x''_g at t (m/s^2)."""
        return np.sin(10.0 * np.asarray(t))


def _build(strategy, damper='seed', **overrides):
    values = strategies.scenario_values(strategy, **{
        'damper.model': damper, 'excitation.time_scale': DEFAULT_TIME_SCALE,
        'excitation.delay': 0.5, 'control_start': 0.7, **overrides})
    return strategies.build(strategy, values, DT)


def _final_state(plant, controller):
    """
    Return the plant's state, the controller's telemetry and the noise's and link's state.

    The last: the generators' states, the link's line (whether each entry is a command, and
    its value), held command and drop count.
    """
    link = plant.link
    line = ([value is not None for value in link._line],
            [math.nan if value is None else value for value in link._line])
    faults = ((plant.noise._rng.bit_generator.state, link._rng.bit_generator.state),
              (*line, link._held, link.dropped))
    return ((plant.k, plant.voltage, plant.rejected_voltages, plant.state.copy(),
             plant.damper_state.copy(), plant.energy.copy()), controller.telemetry(), faults)


def _assert_same_runs(plant, controller, duration=DURATION):
    """Run both loops from reset; assert equal histories, telemetry and final states."""
    python = runner.run(plant, controller, duration, compiled=False)
    python_state = _final_state(plant, controller)
    fast = runner.run(plant, controller, duration)
    fast_state = _final_state(plant, controller)
    for name in HISTORIES:
        np.testing.assert_array_equal(getattr(fast, name), getattr(python, name), err_msg=name)
    assert list(fast.telemetry) == list(python.telemetry)
    for key, values in python.telemetry.items():
        np.testing.assert_array_equal(fast.telemetry[key], values, err_msg=key)
    for a, b in zip(fast_state[0], python_state[0]):
        np.testing.assert_array_equal(a, b)
    assert fast_state[1].keys() == python_state[1].keys()
    np.testing.assert_array_equal(list(fast_state[1].values()), list(python_state[1].values()))
    assert fast_state[2][0] == python_state[2][0]
    for a, b in zip(fast_state[2][1], python_state[2][1]):
        np.testing.assert_array_equal(a, b)
    return python


@pytest.fixture
def python_loop_forbidden(monkeypatch):
    """Make the Python loop raise, so a run proves it took the compiled loop."""
    def forbidden(*args):
        raise AssertionError('the Python loop ran')
    monkeypatch.setattr(runner, '_python_loop', forbidden)


@pytest.mark.parametrize('strategy', strategies.STRATEGIES)
def test_every_strategy_same_both_ways(strategy):
    """Each strategy of the comparison, on the paper's damper: both loops agree exactly."""
    plant, controller = _build(strategy)
    result = _assert_same_runs(plant, controller)
    if strategy not in ('none', 'passive-off'):
        assert np.max(result.voltage) > 0.0


@pytest.mark.parametrize('damper', ['bouc-wen', 'spencer'])
@pytest.mark.parametrize('strategy', ['passive-on', 'clipped-optimal', 'adaptive'])
def test_other_dampers_same_both_ways(strategy, damper):
    """The voltage filter of Bouc-Wen and the substeps of Spencer go through both loops."""
    _assert_same_runs(*_build(strategy, damper), duration=1.5)


def test_options_same_both_ways():
    """Unknown s0 a0, a voltage lag, observer gains, a force limit: both loops agree."""
    plant, controller = _build('adaptive', **{
        'identifier.known_s0a0': 0.0, 'identifier.voltage_lag': 50.0,
        'identifier.observer_gain': 1e-4, 'inverse.observer_gain': 1e-4,
        'reference.force_limit': 800.0, 'fail_safe_voltage': 0.5})
    _assert_same_runs(plant, controller)


@pytest.mark.parametrize('options', [{'sensors': 'lab'}, {'identifier.known_s0a0': 0.0}])
def test_regression_filter_same_both_ways(options):
    """The identifier's regression filter (both of its targets) alike; it changes the run."""
    plain = runner.run(*_build('adaptive', **options), DURATION)
    plant, controller = _build('adaptive', **{'identifier.regression_filter': 0.01, **options})
    result = _assert_same_runs(plant, controller)
    assert not np.array_equal(result.voltage, plain.voltage)


@pytest.mark.parametrize('strategy', ['adaptive', 'lqg', 'clipped-optimal'])
def test_ground_zeroing_same_both_ways(strategy):
    """The lab filter's table accelerometer zeroing (observer's and LQG's) alike; it acts."""
    plain = runner.run(*_build(strategy, sensors='lab'), DURATION)
    plant, controller = _build(strategy, sensors='lab', **{'observer.ground_zeroing': 0.5})
    result = _assert_same_runs(plant, controller)
    assert not np.array_equal(result.voltage, plain.voltage)


@pytest.mark.parametrize('options', [{'inverse.voltage_filter': 0.02},
                                     {'reference.command_limit': True},
                                     {'reference.anti_windup': True},
                                     {'reference.command_limit': True,
                                      'reference.anti_windup': True},
                                     {'reference.washout': 30.0},
                                     {'reference.washout': 30.0, 'sensors': 'lab'}])
def test_damper_limits_of_the_reference_same_both_ways(options):
    """
    The reference law's options alike both ways.

    The voltage lag, the inverse's force range for the reference law and the law's
    ground-motion washout (with the ideal and the lab sensors).
    """
    _assert_same_runs(*_build('adaptive', **options))


def test_the_ideal_sets_observer_same_both_ways():
    """observe_ideal_sensors: the loop reads the noisy ideal set through the observer alike."""
    noisy = {'noise.x': 1e-4, 'noise.xd': 3e-3, 'noise.force': 7.0}
    result = _assert_same_runs(*_build('adaptive', observe_ideal_sensors=True, **noisy))
    plain = _assert_same_runs(*_build('adaptive', **noisy))
    assert not np.array_equal(result.voltage, plain.voltage)


@pytest.mark.parametrize('strategy', ['lqg', 'clipped-optimal'])
def test_damper_between_floors_and_nominal_mismatch_same_both_ways(strategy):
    """The damper between floors 1 and 2 and an LQG on a stiffer nominal: both loops agree."""
    _assert_same_runs(*_build(strategy, **{'structure.damper_floor': 2,
                                           'mismatch.stiffness': 1.2}))


@pytest.mark.parametrize('strategy', ['clipped-optimal', 'adaptive', 'lqg'])
def test_non_finite_samples_rejected_alike(strategy):
    """
    El Centro x300 drives the damper's integrator unstable: rejections and holds agree.

    The plant's response grows through huge finite values to inf and NaN (equal where both
    have them), which the algorithms reject, holding their last outputs.
    """
    plant, controller = _build(strategy)
    plant = Plant(plant.structure, plant.damper, gm.el_centro().scaled(300.0, 5.0), DT)
    _assert_same_runs(plant, controller, duration=2.0)
    parts = ([controller.command] if strategy == 'clipped-optimal' else
             [controller.identifier, controller.force_law, controller.inverse])
    assert sum(part.rejected for part in parts) > 0


def test_plant_fail_safe_and_clipping_alike():
    """A NaN command is replaced by the fail-safe voltage (and counted), before control too."""
    record = gm.el_centro().scaled(time_scale=5.0)
    for voltage in (math.nan, 7.0, -1.0):
        plant = Plant(ShearBuilding(), dampers.PaperDamper(), record, DT,
                      fail_safe_voltage=0.5, control_start=0.3)
        result = _assert_same_runs(plant, ConstantVoltage(voltage), duration=0.6)
        expected = {7.0: 2.25, -1.0: 0.0}.get(voltage, 0.5)
        assert np.all(result.voltage[:300] == 0.5) and np.all(result.voltage[300:] == expected)
        assert plant.rejected_voltages == (600 if math.isnan(voltage) else 0)


#: Sensor noise of the loop tests: std and bias per channel, about 1 % to 5 % of the peaks.
EVERY_CHANNEL = {'std': {'x': 2e-4, 'xd': 3e-3, 'abs_acc': 0.1, 'ground_acc': 0.05,
                         'force': 20.0},
                 'bias': {'x': 1e-4, 'xd': -1e-3, 'abs_acc': 0.02, 'ground_acc': -0.01,
                          'force': 5.0}}
SOME_CHANNELS = {'std': {'xd': 3e-3, 'force': 20.0}, 'bias': {'x': 1e-4, 'ground_acc': 0.02}}
FAULTS = {
    'noise on every channel': (EVERY_CHANNEL, {}),
    'noise on some channels': (SOME_CHANNELS, {}),
    'bias only': ({'bias': {'force': 30.0, 'abs_acc': 0.05}}, {}),
    'voltage delay': ({}, {'delay': 3}),
    'voltage drops': ({}, {'drop': 0.3}),
    'delay and drops': ({}, {'delay': 2, 'drop': 0.2}),
    'noise, delay and drops': (EVERY_CHANNEL, {'delay': 2, 'drop': 0.2}),
}


def _faulty_plant(plant, noise, link, ground_motion=None):
    """Return ``plant`` rebuilt with sensor noise and a voltage link (seeded)."""
    return Plant(plant.structure, plant.damper,
                 plant.ground_motion if ground_motion is None else ground_motion, DT,
                 noise=SensorNoise(noise.get('std'), noise.get('bias'), seed=11),
                 control_start=plant.control_start, link=VoltageLink(**link, seed=5))


@pytest.mark.parametrize('faults', FAULTS)
@pytest.mark.parametrize('strategy', ['adaptive', 'lqg', 'clipped-optimal', 'passive-on'])
def test_noise_and_link_faults_same_both_ways(strategy, faults):
    """
    The controller sees the noisy sample and the link delays and drops: both loops agree.

    Histories, telemetry, final states, the generators' states and the link's line alike.
    The faults change the controllers' voltage (both loops ignoring them would agree too);
    passive-on's stays v_max from before control starts, so its response is the quiet one:
    the histories hold the true response, not the noisy samples.
    """
    plant, controller = _build(strategy)
    quiet = runner.run(plant, controller, DURATION)
    noise, link = FAULTS[faults]
    plant = _faulty_plant(plant, noise, link)
    result = _assert_same_runs(plant, controller)
    if strategy == 'passive-on':
        for name in HISTORIES:
            np.testing.assert_array_equal(getattr(result, name), getattr(quiet, name))
    else:
        assert not np.array_equal(result.voltage, quiet.voltage)
    if link.get('drop'):
        assert 0 < plant.link.dropped < result.t.size


@pytest.mark.parametrize('damper_floor', [1, 2])
@pytest.mark.parametrize('faults', ['noise on every channel', 'noise on some channels',
                                    'bias only'])
def test_controller_sees_the_sample_of_measure(faults, damper_floor):
    """
    The loop's noisy sample is Plant.measure()'s, byte for byte (signs of zero included).

    Its stroke too, which no controller reads (so the runs above cannot check it).
    """
    structure = ShearBuilding(damper_floor=damper_floor)
    record = gm.el_centro().scaled(time_scale=5.0)
    noise = FAULTS[faults][0]
    one_by_one, up_front = (
        Plant(structure, dampers.PaperDamper(), record, DT,
              noise=SensorNoise(noise.get('std'), noise.get('bias'), seed=3))
        for _ in range(2))
    bias, noisy, draws = up_front.noise.draw(structure.n, 300)
    seen = np.empty(up_front._sample_vector().size)
    for k in range(300):
        measured = one_by_one.measure().vector
        compiled._noisy_sample(up_front._model, up_front._sample_vector(), bias, noisy, draws,
                               k, seen)
        assert seen.tobytes() == measured.tobytes(), k
        one_by_one.step(1.0)
        up_front.step(1.0)


def test_noisy_run_repeats_after_reset():
    """A second compiled run from reset equals the first: noise and link restart too."""
    plant, controller = _build('adaptive')
    plant = _faulty_plant(plant, *FAULTS['noise, delay and drops'])
    first = runner.run(plant, controller, 1.0)
    first_state = _final_state(plant, controller)
    second = runner.run(plant, controller, 1.0)
    for name in HISTORIES:
        np.testing.assert_array_equal(getattr(second, name), getattr(first, name), err_msg=name)
    assert _final_state(plant, controller)[2][0] == first_state[2][0]


def _history_tuple(result):
    """Return a run's histories in the order of the loops' tuple (t, x, xd, abs_acc, ...)."""
    scalars = np.column_stack((result.ground_acc, result.force, result.stroke,
                               result.stroke_rate))
    return result.t, result.x, result.xd, result.abs_acc, scalars, result.voltage


def test_compiled_runs_continue_as_one():
    """Compiled runs of 0.6 s then 0.4 s without reset continue noise and link as one run."""
    plant, controller = _build('adaptive')
    plant = _faulty_plant(plant, *FAULTS['noise, delay and drops'])
    whole = runner.run(plant, controller, 1.0, compiled=False)
    whole_state = _final_state(plant, controller)
    plant.reset()
    controller.reset()
    parts = [compiled.loop_for(plant, controller)(steps)[0] for steps in (600, 400)]
    for whole_history, *part_histories in zip(_history_tuple(whole), *parts):
        np.testing.assert_array_equal(np.concatenate(part_histories), whole_history)
    state = _final_state(plant, controller)
    assert state[2][0] == whole_state[2][0]
    for a, b in zip(state[2][1], whole_state[2][1]):
        np.testing.assert_array_equal(a, b)


def test_nan_commands_through_a_faulty_link_alike():
    """Commands of NaN in a delayed, lossy line arrive (and are rejected) as in Python."""
    record = gm.el_centro().scaled(time_scale=5.0)
    plant = Plant(ShearBuilding(), dampers.PaperDamper(), record, DT, fail_safe_voltage=0.5,
                  link=VoltageLink(delay=2, drop=0.3, seed=2))
    _assert_same_runs(plant, ConstantVoltage(math.nan), duration=0.3)
    assert plant.rejected_voltages > 0 and plant.link.dropped > 0


@pytest.mark.parametrize('faults', FAULTS)
def test_faulty_plants_take_the_compiled_loop(faults, python_loop_forbidden):
    """Sensor noise and a faulty link run without the Python loop."""
    plant, controller = _build('adaptive')
    plant = _faulty_plant(plant, *FAULTS[faults])
    assert compiled.loop_for(plant, controller) is not None
    runner.run(plant, controller, 0.2)


@pytest.mark.parametrize('strategy', strategies.STRATEGIES)
def test_supported_kinds_take_the_compiled_loop(strategy, python_loop_forbidden):
    """Every strategy's plant and controller run without the Python loop."""
    plant, controller = _build(strategy)
    assert compiled.loop_for(plant, controller) is not None
    runner.run(plant, controller, 0.2)


@pytest.mark.parametrize('options', [{}, {'inverse.voltage_filter': 0.02}])
@pytest.mark.parametrize('strategy', strategies.STRATEGIES)
def test_lab_sensors_same_both_ways(strategy, options):
    """
    The lab set at its default levels, read through the observer or not: both loops agree.

    Histories (the true response), telemetry (the observer's estimated stroke rate
    included), final states and the lab sensors' generator alike; the controllers that act
    act differently than with the ideal set (both loops ignoring the lab set would agree).
    """
    ideal = runner.run(*_build(strategy, **options), DURATION)
    plant, controller = _build(strategy, sensors='lab', **options)
    assert isinstance(plant.noise, LabSensors)
    result = _assert_same_runs(plant, controller)
    if strategy in ('adaptive', 'lqg'):
        assert 'estimated_stroke_rate' in result.telemetry
    if strategy in ('adaptive', 'lqg', 'clipped-optimal'):
        assert not np.array_equal(result.voltage, ideal.voltage)


@pytest.mark.parametrize('strategy', ['adaptive', 'lqg', 'clipped-optimal'])
def test_lab_noise_of_the_noise_levels_same_both_ways(strategy):
    """The lab set's noise at 3 % of the passive-off peaks (scenario.noise_levels) alike."""
    values = strategies.scenario_values(strategy, sensors='lab', **scenario.EL_CENTRO)
    levels = scenario.noise_levels(0.03, values)
    plant, controller = strategies.build(strategy, {**values, **levels}, DT)
    default = runner.run(*strategies.build(strategy, values, DT), 2.0)
    result = _assert_same_runs(plant, controller, duration=2.0)
    assert not np.array_equal(result.voltage, default.voltage)


@pytest.mark.parametrize('strategy', ['adaptive', 'lqg', 'clipped-optimal'])
def test_lab_sensors_non_finite_samples_rejected_alike(strategy):
    """
    El Centro x300 with the lab set: the observer's and the laws' rejections agree.

    While the observer rejects, its estimated stroke rate (telemetry) is the last accepted one.
    """
    plant, controller = _build(strategy, sensors='lab')
    plant = Plant(plant.structure, plant.damper, gm.el_centro().scaled(300.0, 5.0), DT,
                  noise=plant.noise)
    _assert_same_runs(plant, controller, duration=2.0)
    rejecting = controller.command if strategy == 'clipped-optimal' else controller.observer
    assert rejecting.rejected > 0


def test_lab_sample_of_the_loop_is_the_read_one():
    """The loop's lab sample is LabSensors.read()'s, byte for byte (NaNs and signs of zero)."""
    lab = _build('none', sensors='lab')[0].noise
    record = gm.el_centro().scaled(time_scale=5.0)
    one_by_one, up_front = (
        Plant(ShearBuilding(), dampers.PaperDamper(), record, DT,
              noise=LabSensors(lab.noise, lab.resolution, lab.bias, seed=3))
        for _ in range(2))
    bias, indices, resolution, draws = up_front.noise.draw(3, 300)
    seen = np.empty(up_front._sample_vector().size)
    for k in range(300):
        measured = one_by_one.measure().vector
        compiled._lab_sample(up_front._sample_vector(), indices, bias, resolution, draws, k,
                             seen)
        assert seen.tobytes() == measured.tobytes(), k
        one_by_one.step(1.0)
        up_front.step(1.0)
    assert (one_by_one.noise._rng.bit_generator.state
            == up_front.noise._rng.bit_generator.state)


def test_lab_sample_rounds_exact_halves_to_even_as_numpy():
    """
    Readings at exactly half a resolution step round to the even multiple both ways.

    With a resolution of 0.5 (a power of two: the division is exact) the true values are
    +-0.5, +-1.5 and +-2.5 steps; rounding half away from zero would give other numbers.
    """
    n = 3
    halves = np.array([-0.75, -0.25, 0.25, 0.75, 1.25, -1.25])
    sensors = LabSensors(resolution=dict.fromkeys(LabSensors.CHANNELS, 0.5))
    bias, indices, resolution, draws = sensors.draw(n, 1)
    sample = np.zeros(SAMPLE_X + 3 * n)
    sample[indices] = halves
    read = sensors.read(sample)
    np.testing.assert_array_equal(read[indices], [-1.0, -0.0, 0.0, 1.0, 1.0, -1.0])
    assert np.signbit(read[indices[1]]) and not np.signbit(read[indices[2]])
    seen = np.empty(sample.size)
    compiled._lab_sample(sample, indices, bias, resolution, draws, 0, seen)
    assert seen.tobytes() == read.tobytes()


def test_lab_compiled_runs_continue_as_one():
    """Compiled lab runs of 0.6 s then 0.4 s continue the readings and the observer as one."""
    plant, controller = _build('adaptive', sensors='lab')
    whole = runner.run(plant, controller, 1.0, compiled=False)
    whole_state = _final_state(plant, controller)
    plant.reset()
    controller.reset()
    loop = compiled.loop_for(plant, controller)
    parts = [loop(steps) for steps in (600, 400)]
    for whole_history, *part_histories in zip(_history_tuple(whole),
                                              *(part[0] for part in parts)):
        np.testing.assert_array_equal(np.concatenate(part_histories), whole_history)
    for key, values in whole.telemetry.items():
        np.testing.assert_array_equal(
            np.concatenate([part[1][key] for part in parts]), values, err_msg=key)
    assert _final_state(plant, controller)[2][0] == whole_state[2][0]


@pytest.mark.parametrize('strategy', strategies.STRATEGIES)
def test_lab_sensors_take_the_compiled_loop(strategy, python_loop_forbidden):
    """Every strategy with the lab set runs without the Python loop."""
    plant, controller = _build(strategy, sensors='lab')
    assert compiled.loop_for(plant, controller) is not None
    runner.run(plant, controller, 0.2)


def test_unsupported_plants_and_controllers_take_the_python_loop(monkeypatch):
    """An unsampled ground motion (noisy or not) or a subclass: the Python loop."""
    calls = []
    python_loop = runner._python_loop

    def counting(*args):
        calls.append(args)
        return python_loop(*args)
    monkeypatch.setattr(runner, '_python_loop', counting)

    class Custom(LQGForceCommand):
        """A subclass may change update: the compiled loop must not assume it."""

    plant, controller = _build('adaptive')
    cases = [
        (Plant(plant.structure, plant.damper, SineGround(), DT), controller),
        (_faulty_plant(plant, *FAULTS['noise, delay and drops'], SineGround()), controller),
    ]
    _, lqg = _build('lqg')
    lqg.force_law = Custom(ShearBuilding())
    cases.append((plant, lqg))
    for case_plant, case_controller in cases:
        assert compiled.loop_for(case_plant, case_controller) is None
        runner.run(case_plant, case_controller, 0.05)
    assert len(calls) == len(cases)


def test_numba_cache_dropped_when_a_source_changes(tmp_path):
    """A cached kernel holds the code of the kernels it calls: any source edit drops them."""
    source, cache = tmp_path / 'core', tmp_path / '__pycache__'
    source.mkdir()
    cache.mkdir()
    (source / 'identifier.py').write_text('x = 1\n')
    kept = ['identifier.cpython-311.pyc', 'mr_adaptive_control_core.sources']
    cached = ['compiled._closed_loop-61.py311.nbi', 'compiled._closed_loop-61.py311.1.nbc']

    def drop_and_list():
        jit.drop_stale_cache(str(cache), str(source))
        return sorted(os.listdir(cache))

    (cache / kept[0]).write_text('')
    for name in cached:
        (cache / name).write_text('')
    assert drop_and_list() == kept                      # no stamp yet: dropped
    for name in cached:
        (cache / name).write_text('')
    assert drop_and_list() == sorted(kept + cached)     # same sources: kept
    (source / 'identifier.py').write_text('x = 2\n')
    assert drop_and_list() == kept                      # an edit: dropped
