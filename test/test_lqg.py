"""Tests of the LQG command force and the clipped-optimal controller."""

import math

from hypothesis import given, settings
from hypothesis import strategies as st
import numpy as np
import pytest

from mr_adaptive_control.core import ground_motion
from mr_adaptive_control.core.dampers import PaperDamper
from mr_adaptive_control.core.lqg import ClippedOptimalController, LQGForceCommand
from mr_adaptive_control.core.plant import Plant
from mr_adaptive_control.core.runner import run
from mr_adaptive_control.core.signals import Measurement
from mr_adaptive_control.core.structure import ShearBuilding
from mr_adaptive_control.core.validation import ConfigError

DT = 1e-3
SUBSTEPS = 10
F1 = ShearBuilding().modal()[0][0]   # first natural frequency, 5.47 Hz


class Sine:
    """Ground acceleration amp * sin(2 pi freq t) for t >= 0."""

    def __init__(self, amp, freq):
        self.amp = amp
        self.freq = freq

    def at(self, t):
        return self.amp * math.sin(2.0 * math.pi * self.freq * t) if t >= 0.0 else 0.0


def measurement(structure, t, s, force, ground):
    """Noise-free sample of the linear structure; ``force`` acted over the previous sample."""
    n = structure.n
    x, xd = s[:n].copy(), s[n:].copy()
    return Measurement(t=t, x=x, xd=xd, abs_acc=structure.absolute_acceleration(x, xd, force),
                       ground_acc=ground, force=force,
                       stroke=structure.damper_displacement(x),
                       stroke_rate=structure.damper_velocity(xd), voltage=0.0)


def simulate(structure, ground, duration, force_law, s0=None):
    """
    Linear structure with an ideal actuator: f_k from ``force_law`` held over [t_k, t_k+1].

    Integration is independent of the controller's model: ZOH over SUBSTEPS substeps with the
    ground acceleration at each substep's midpoint. Returns times, states, estimates (or
    None), absolute accelerations and forces, one row per sample.
    """
    ad, bd = structure.discretise(DT / SUBSTEPS)
    n = structure.n
    s = np.zeros(2 * n) if s0 is None else np.array(s0, dtype=float)
    force = 0.0
    rows = []
    for k in range(int(round(duration / DT))):
        t = k * DT
        meas = measurement(structure, t, s, force, ground.at(t))
        acc = meas.abs_acc
        force, estimate = force_law(meas)
        rows.append((t, s.copy(), estimate, acc, force))
        for j in range(SUBSTEPS):
            ag = ground.at(t + (j + 0.5) * DT / SUBSTEPS)
            s = ad @ s + bd[:, 0] * force + bd[:, 1] * ag
    t, states, estimates, accs, forces = zip(*rows)
    return (np.array(t), np.array(states), np.array(estimates), np.array(accs),
            np.array(forces))


def lqg_law(command):
    """Ideal actuator: apply f = f_c."""
    def law(meas):
        return command.update(meas), command.estimate
    return law


def passive(meas):
    """No actuator."""
    return 0.0, None


def rms(a):
    return np.sqrt(np.mean(np.square(a), axis=0))


# -- regulator ------------------------------------------------------------------------------
def test_ideal_actuator_halves_resonant_floor3_acceleration():
    building = ShearBuilding()
    ground = Sine(0.3, F1)
    t, _, _, acc_bare, _ = simulate(building, ground, 3.0, passive)
    t, _, _, acc_lqg, fc = simulate(building, ground, 3.0, lqg_law(LQGForceCommand(building)))
    late = t >= 2.0
    ratio = rms(acc_lqg[late]) / rms(acc_bare[late])
    # Measured: about 0.01-0.02 on every floor (the bare first mode has 0.3 % damping).
    assert ratio[2] < 0.5
    assert np.all(ratio < 0.1)
    assert np.all(np.isfinite(fc))


def test_closed_loop_is_stable_and_better_damped():
    building = ShearBuilding()
    command = LQGForceCommand(building)
    ad, bd = building.discretise(DT)
    closed = ad - np.outer(bd[:, 0], command.gain)
    poles = np.log(np.linalg.eigvals(closed).astype(complex)) / DT
    zeta = -poles.real / np.abs(poles)
    assert np.max(np.abs(np.linalg.eigvals(closed))) < 1.0
    assert zeta.min() > 5.0 * building.modal()[1].max()


def test_el_centro_peak_command_is_order_one_kilonewton():
    building = ShearBuilding()
    record = ground_motion.el_centro().scaled(time_scale=5.0).truncated(6.0)
    t, _, _, acc_bare, _ = simulate(building, record, 6.0, passive)
    t, _, _, acc_lqg, fc = simulate(building, record, 6.0, lqg_law(LQGForceCommand(building)))
    # Measured: peak 0.93 kN; RMS accelerations cut by more than 90 %.
    assert 500.0 < np.max(np.abs(fc)) < 2000.0
    assert np.all(rms(acc_lqg) < 0.2 * rms(acc_bare))


def test_drift_weight_makes_the_ideal_actuator_loop_robust():
    true = ShearBuilding()
    nominal = true.scaled(stiffness=1.3)
    ground = Sine(0.3, F1)
    t, _, _, acc_bare, _ = simulate(true, ground, 2.0, passive)
    t, _, _, acc_acc, _ = simulate(true, ground, 2.0, lqg_law(LQGForceCommand(nominal)))
    t, _, _, acc_drift, _ = simulate(true, ground, 2.0, lqg_law(
        LQGForceCommand(nominal, drift_weight=1e7)))
    late = t >= 1.5
    # Acceleration weights alone: the loop is unstable for this 30 % stiffness error.
    assert rms(acc_acc[late])[2] > 1e3 * rms(acc_bare[late])[2]
    assert rms(acc_drift[late])[2] < 0.5 * rms(acc_bare[late])[2]


# -- estimator ------------------------------------------------------------------------------
def test_kalman_estimate_converges_from_wrong_initial_state():
    building = ShearBuilding()
    command = LQGForceCommand(building)
    rng = np.random.default_rng(1)
    forces = rng.normal(0.0, 200.0, 1000)

    def law(meas):
        command.update(meas)
        return forces[int(round(meas.t / DT))], command.estimate

    s0 = np.array([1e-3, 2e-3, 3e-3, 0.05, -0.05, 0.1])   # the estimator starts from zero
    t, states, estimates, _, _ = simulate(building, Sine(1.0, 7.0), 1.0, law, s0)
    error = np.abs(estimates - states)
    late = t >= 0.5
    scale = np.max(np.abs(states[late]), axis=0)
    assert np.all(error[0] > 0.01 * scale)         # it really started wrong (floor 3)
    assert np.all(error[late] < 0.01 * scale)      # every component within 1 % after 0.5 s


def test_design_uses_the_nominal_structure():
    nominal = ShearBuilding()
    stiff = nominal.scaled(stiffness=1.3)
    a, b = LQGForceCommand(nominal), LQGForceCommand(stiff)
    assert np.allclose(LQGForceCommand(ShearBuilding()).gain, a.gain, rtol=1e-12)
    assert np.max(np.abs(a.gain - b.gain) / np.abs(a.gain)) > 0.05
    assert not np.allclose(a.kalman_gain, b.kalman_gain, rtol=1e-3)


def test_measured_floors_change_the_output_map():
    building = ShearBuilding()
    assert LQGForceCommand(building).kalman_gain.shape == (6, 4)
    assert LQGForceCommand(building, measured_floors=(1, 2, 3)).kalman_gain.shape == (6, 6)


def test_telemetry_and_reset():
    building = ShearBuilding()
    command = LQGForceCommand(building)
    s = np.array([1e-3, 0.0, 0.0, 0.02, 0.0, 0.0])
    fc = command.update(measurement(building, 0.0, s, 0.0, 0.0))
    tel = command.telemetry()
    assert set(tel) == {'force_command', 'estimated_x1', 'estimated_xd1'}
    assert tel['force_command'] == fc != 0.0
    assert tel['estimated_x1'] == command.estimate[0]
    assert tel['estimated_xd1'] == command.estimate[3]
    assert 0.0 < tel['estimated_x1'] < 1e-3     # a steady-state gain: a partial correction
    command.reset()
    assert command.telemetry() == {'force_command': 0.0, 'estimated_x1': 0.0,
                                   'estimated_xd1': 0.0}


# -- non-finite samples ---------------------------------------------------------------------
def nan_sample(building, field):
    good = measurement(building, 0.1, np.full(6, 1e-3), 10.0, 0.5)
    values = {name: getattr(good, name) for name in good.__dataclass_fields__}
    values[field] = np.full(3, np.nan) if field in ('x', 'xd', 'abs_acc') else math.inf
    return Measurement(**values)


@pytest.mark.parametrize('field', ['x', 'xd', 'abs_acc', 'ground_acc', 'force'])
def test_non_finite_sample_holds_command_and_estimate(field):
    building = ShearBuilding()
    command = LQGForceCommand(building)
    s = np.array([1e-3, 1e-3, 1e-3, 0.01, 0.01, 0.01])
    fc = command.update(measurement(building, 0.0, s, 0.0, 0.0))
    estimate = command.estimate
    assert command.update(nan_sample(building, field)) == fc
    assert command.rejected == 1
    assert np.array_equal(command.estimate, estimate)
    assert command.telemetry()['force_command'] == fc


def test_estimate_predicts_across_a_rejected_sample():
    building = ShearBuilding()
    command = LQGForceCommand(building)
    dropped = {300, 301}

    def law(meas):
        if int(round(meas.t / DT)) in dropped:
            meas = nan_sample(building, 'x')
        command.update(meas)
        return 50.0, command.estimate   # a constant force: the held input is exact

    s0 = np.array([1e-3, 2e-3, 3e-3, 0.0, 0.0, 0.0])
    t, states, estimates, _, _ = simulate(building, Sine(0.0, 1.0), 0.35, law, s0)
    assert command.rejected == 2
    scale = np.max(np.abs(states), axis=0)
    assert np.all(np.abs(estimates[-1] - states[-1]) < 1e-3 * scale)


# -- parameter validation -------------------------------------------------------------------
@pytest.mark.parametrize('kwargs, name', [
    ({'dt': 0.0}, 'dt'), ({'dt': -1e-3}, 'dt'), ({'dt': math.nan}, 'dt'),
    ({'acc_weight': 0.0}, 'acc_weight'), ({'acc_weight': -1.0}, 'acc_weight'),
    ({'acc_weight': [1.0, 1.0]}, 'acc_weight'), ({'acc_weight': [1.0, 0.0, 1.0]}, 'acc_weight'),
    ({'force_weight': 0.0}, 'force_weight'), ({'force_weight': math.inf}, 'force_weight'),
    ({'drift_weight': -1.0}, 'drift_weight'), ({'drift_weight': [0.0, 1.0]}, 'drift_weight'),
    ({'measured_floors': ()}, 'measured_floors'), ({'measured_floors': (0,)}, 'measured_floors'),
    ({'measured_floors': (4,)}, 'measured_floors'),
    ({'measured_floors': (1, 1)}, 'measured_floors'),
    ({'measured_floors': (1.5,)}, 'measured_floors'),
    ({'measured_floors': 1}, 'measured_floors'),
    ({'process_noise_std': 0.0}, 'process_noise_std'),
    ({'displacement_noise_std': -1.0}, 'displacement_noise_std'),
    ({'velocity_noise_std': 0.0}, 'velocity_noise_std'),
])
def test_bad_parameters_name_the_parameter(kwargs, name):
    with pytest.raises(ConfigError, match=name):
        LQGForceCommand(ShearBuilding(), **kwargs)


def test_bad_structure_and_controller_parameters():
    with pytest.raises(ConfigError, match='structure'):
        LQGForceCommand('paper')
    with pytest.raises(ConfigError, match='command'):
        ClippedOptimalController(object())
    with pytest.raises(ConfigError, match='v_max'):
        ClippedOptimalController(LQGForceCommand(ShearBuilding()), v_max=0.0)


# -- clipped-optimal ------------------------------------------------------------------------
class FixedCommand(LQGForceCommand):
    """An LQGForceCommand whose f_c is set by the test."""

    def __init__(self):
        super().__init__(ShearBuilding())
        self.next = 0.0

    def update(self, measurement):
        if measurement.is_finite():
            self.force_command = self.next
        return self.force_command


FIXED = FixedCommand()


def clipped(fc, f, v_max=2.25):
    controller = ClippedOptimalController(FIXED, v_max=v_max)
    FIXED.next = fc
    building = ShearBuilding()
    return controller.update(measurement(building, 0.0, np.zeros(6), f, 0.0)), controller


@pytest.mark.parametrize('fc, f, expected', [
    (500.0, 200.0, 2.25),     # push harder in the same direction
    (100.0, 200.0, 0.0),      # too much force: release
    (-500.0, -200.0, 2.25),
    (-100.0, -200.0, 0.0),
    (500.0, -200.0, 0.0),     # opposite sign: the damper cannot, release
    (-500.0, 200.0, 0.0),
    (500.0, 0.0, 0.0),        # H(0) = 0
    (200.0, 200.0, 0.0),
])
def test_clipped_optimal_sign_rule(fc, f, expected):
    voltage, controller = clipped(fc, f)
    assert voltage == expected
    assert controller.telemetry()['force_command'] == fc
    assert controller.telemetry()['voltage'] == expected


@settings(max_examples=200, deadline=None)
@given(st.floats(-5e3, 5e3), st.floats(-5e3, 5e3), st.floats(0.1, 10.0))
def test_clipped_optimal_is_bang_bang(fc, f, v_max):
    voltage, _ = clipped(fc, f, v_max)
    assert voltage in (0.0, v_max)
    assert (voltage == v_max) == ((fc - f) * f > 0.0)


def test_clipped_optimal_non_finite_sample_is_fail_safe():
    command = FixedCommand()
    controller = ClippedOptimalController(command)
    building = ShearBuilding()
    command.next = 800.0
    assert controller.update(measurement(building, 0.0, np.zeros(6), 300.0, 0.0)) == 2.25
    assert controller.update(nan_sample(building, 'force')) == 0.0
    assert controller.telemetry()['force_command'] == 800.0


def test_clipped_optimal_non_finite_keeps_lqg_state():
    building = ShearBuilding()
    command = LQGForceCommand(building)
    controller = ClippedOptimalController(command)
    controller.update(measurement(building, 0.0, np.full(6, 1e-3), 100.0, 0.0))
    estimate, fc = command.estimate, command.force_command
    assert controller.update(nan_sample(building, 'xd')) == 0.0
    assert np.array_equal(command.estimate, estimate)
    assert command.force_command == fc
    assert command.rejected == 1


def test_clipped_optimal_closed_loop_smoke():
    building = ShearBuilding()
    plant = Plant(building, PaperDamper(), Sine(2.0, F1), dt=DT)
    controller = ClippedOptimalController(LQGForceCommand(building))
    result = run(plant, controller, 1.0)
    assert set(np.unique(result.voltage)) == {0.0, 2.25}
    assert np.all(np.isfinite(result.telemetry['force_command']))
    assert np.max(np.abs(result.telemetry['force_command'])) > 10.0
    bare = run(Plant(building, None, Sine(2.0, F1), dt=DT), ClippedOptimalController(
        LQGForceCommand(building)), 1.0)
    assert rms(result.abs_acc[500:, 2]) < 0.5 * rms(bare.abs_acc[500:, 2])


def test_a_law_rebuilt_with_other_measured_floors_carries_the_estimate():
    """A live change of measured_floors rebuilds the law; its state must still fit."""
    from mr_adaptive_control.core.jit import carry_state
    structure = ShearBuilding()
    old = LQGForceCommand(structure, measured_floors=(1, 2))
    sample = Measurement(t=0.0, x=np.array([1e-3, 2e-3, 3e-3]), xd=np.array([0.01, 0.0, -0.01]),
                         abs_acc=np.zeros(3), ground_acc=0.1, force=5.0, stroke=-1e-3,
                         stroke_rate=-0.01, voltage=0.0)
    old.update(sample)
    new = carry_state(LQGForceCommand(structure, measured_floors=(1,)), old)
    assert np.array_equal(new.estimate, old.estimate)
    assert np.isfinite(new.update(sample))
