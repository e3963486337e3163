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

from mr_adaptive_control import strategies
from mr_adaptive_control.core import compiled, dampers, ground_motion as gm, jit, runner
from mr_adaptive_control.core.lqg import LQGForceCommand
from mr_adaptive_control.core.plant import Plant, SensorNoise, VoltageLink
from mr_adaptive_control.core.signals import ConstantVoltage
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
    """Return the plant's state and the controller's telemetry after a run."""
    return ((plant.k, plant.voltage, plant.rejected_voltages, plant.state.copy(),
             plant.damper_state.copy(), plant.energy.copy()), controller.telemetry())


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


@pytest.mark.parametrize('options', [{'inverse.voltage_filter': 0.02},
                                     {'reference.command_limit': True},
                                     {'reference.anti_windup': True},
                                     {'reference.command_limit': True,
                                      'reference.anti_windup': True}])
def test_damper_limits_of_the_reference_same_both_ways(options):
    """The voltage lag, and the inverse's force range for the reference law, alike both ways."""
    _assert_same_runs(*_build('adaptive', **options))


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


@pytest.mark.parametrize('strategy', strategies.STRATEGIES)
def test_supported_kinds_take_the_compiled_loop(strategy, python_loop_forbidden):
    """Every strategy's plant and controller run without the Python loop."""
    plant, controller = _build(strategy)
    assert compiled.loop_for(plant, controller) is not None
    runner.run(plant, controller, 0.2)


def test_unsupported_plants_and_controllers_take_the_python_loop(monkeypatch):
    """Sensor noise, a faulty link, an unsampled ground motion or a subclass: Python loop."""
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
        (Plant(plant.structure, plant.damper, plant.ground_motion, DT,
               noise=SensorNoise({'force': 1.0})), controller),
        (Plant(plant.structure, plant.damper, plant.ground_motion, DT,
               link=VoltageLink(delay=1)), controller),
        (Plant(plant.structure, plant.damper, SineGround(), DT), controller),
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
