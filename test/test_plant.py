"""Tests of mr_adaptive_control.core.plant: structure + damper + ground motion."""

import math

import numpy as np
import pytest

from mr_adaptive_control.core import dampers, ground_motion as gm
from mr_adaptive_control.core.plant import Plant, SensorNoise, VoltageLink
from mr_adaptive_control.core.runner import run
from mr_adaptive_control.core.signals import (ConstantVoltage, SAMPLE_FORCE, SAMPLE_GROUND,
                                              SAMPLE_X)
from mr_adaptive_control.core.structure import ShearBuilding
from mr_adaptive_control.core.validation import ConfigError

DURATION = 7.0      # s, covers the x5 El Centro record (6.24 s) and some free decay


@pytest.fixture(scope='module')
def el_centro_x5():
    """El Centro NS played five times faster (the scale model's record)."""
    return gm.el_centro().scaled(time_scale=5)


def _history(plant, voltage, duration=DURATION):
    """Step ``plant`` at a constant voltage; return (states, forces, energy residuals)."""
    steps = int(round(duration / plant.dt))
    states = np.empty((steps, plant.state.size))
    forces = np.empty(steps)
    residual = np.empty(steps)
    inputs = np.empty(steps)
    for k in range(steps):
        plant.step(voltage)
        states[k] = plant.state
        forces[k] = plant.true_force()
        n = plant.structure.n
        stored = plant.structure.energy(plant.state[:n], plant.state[n:])
        dissipated, structural, ground = plant.energy
        residual[k] = ground - (dissipated + structural + stored)
        inputs[k] = ground
    return states, forces, residual, inputs


def test_energy_balance_closes(el_centro_x5):
    """Ground input = damper + structural dissipation + stored energy (measured 7.5e-7)."""
    plant = Plant(damper=dampers.PaperDamper(), ground_motion=el_centro_x5, dt=1e-3)
    _, _, residual, inputs = _history(plant, 1.0)
    dissipated, structural, ground = plant.energy
    assert ground > 1.0                       # J: the record does work on the structure
    assert dissipated > 10.0 * structural     # the damper at 1 V does most of the dissipating
    assert structural > 0.0
    # the spec asks < 1 %; it closes to 7.5e-7 of the input: assert with a 10x margin
    assert np.abs(residual).max() < 1e-5 * np.abs(inputs).max()
    assert abs(residual[-1]) < 1e-5 * ground


def test_halving_step_and_substeps_changes_response_little(el_centro_x5):
    """Halving dt, or doubling the substeps, changes x and f by < 0.1 % (measured 1e-5)."""
    base = Plant(damper=dampers.PaperDamper(), ground_motion=el_centro_x5, dt=1e-3)
    sub = Plant(damper=dampers.PaperDamper(), ground_motion=el_centro_x5, dt=1e-3, substeps=2)
    half = Plant(damper=dampers.PaperDamper(), ground_motion=el_centro_x5, dt=5e-4)
    assert base.substeps == 1 and half.substeps == 1
    xa, fa, _, _ = _history(base, 1.0)
    xs, fs, _, _ = _history(sub, 1.0)
    xh, fh, _, _ = _history(half, 1.0)
    scale_x = np.abs(xa).max(axis=0)
    scale_f = np.abs(fa).max()
    for x, f in ((xs, fs), (xh[1::2], fh[1::2])):
        assert np.all(np.abs(x - xa).max(axis=0) < 1e-4 * scale_x)
        assert np.abs(f - fa).max() < 1e-3 * scale_f


def test_voltage_is_clipped_to_range():
    """Voltages below 0 and above v_max are clipped; in range they pass unchanged."""
    plant = Plant(damper=dampers.PaperDamper(v_max=2.25))
    for sent, applied in ((-1.0, 0.0), (3.0, 2.25), (1e300, 2.25), (-math.inf, 0.0),
                          (1.3, 1.3), (0.0, 0.0), (2.25, 2.25)):
        plant.step(sent)
        if math.isinf(sent):
            continue
        assert plant.voltage == applied
        assert plant.measure().voltage == applied
    assert plant.rejected_voltages == 1       # only -inf is non-finite


def test_nan_voltage_fails_safe_and_is_counted():
    """A NaN or inf voltage applies fail_safe_voltage and is counted."""
    plant = Plant(damper=dampers.PaperDamper(), fail_safe_voltage=0.5)
    plant.step(2.0)
    assert plant.voltage == 2.0
    plant.step(math.nan)
    assert plant.voltage == 0.5
    plant.step(math.inf)
    assert plant.voltage == 0.5
    assert plant.rejected_voltages == 2
    assert np.all(np.isfinite(plant.state)) and np.all(np.isfinite(plant.damper_state))
    plant.reset()
    assert plant.rejected_voltages == 0


def test_control_start_applies_fail_safe_before(el_centro_x5):
    """Before control_start the plant applies the fail-safe voltage whatever it is sent."""
    plant = Plant(damper=dampers.PaperDamper(), ground_motion=el_centro_x5, dt=1e-3,
                  control_start=0.1, fail_safe_voltage=0.25)
    applied = []
    for _ in range(200):
        plant.step(2.0)
        applied.append(plant.voltage)
    applied = np.array(applied)
    assert np.all(applied[:100] == 0.25)      # samples at t = 0 .. 0.099 s
    assert np.all(applied[100:] == 2.0)       # from t = 0.1 s on


def test_sensor_noise_is_reproducible_by_seed(el_centro_x5):
    """The same seed gives the same noisy samples (after reset too); another seed differs."""
    std = {'x': 1e-5, 'xd': 1e-3, 'abs_acc': 0.01, 'ground_acc': 0.01, 'force': 5.0}

    def samples(seed):
        plant = Plant(damper=dampers.PaperDamper(), ground_motion=el_centro_x5,
                      noise=SensorNoise(std, seed=seed))
        out = []
        for _ in range(50):
            m = plant.measure()
            scalars = [m.ground_acc, m.force, m.stroke, m.stroke_rate]
            out.append(np.concatenate([m.x, m.xd, m.abs_acc, scalars]))
            plant.step(1.0)
        return np.array(out), plant

    a, plant = samples(3)
    b, _ = samples(3)
    c, _ = samples(4)
    np.testing.assert_array_equal(a, b)
    assert np.abs(a - c).max() > 0.0
    plant.reset()
    assert plant.measure().force == a[0, 10]
    # the noise does not enter the true state
    clean = Plant(damper=dampers.PaperDamper(), ground_motion=el_centro_x5)
    noisy = Plant(damper=dampers.PaperDamper(), ground_motion=el_centro_x5,
                  noise=SensorNoise(std, seed=3))
    for _ in range(50):
        clean.measure()
        noisy.measure()
        clean.step(1.0)
        noisy.step(1.0)
    np.testing.assert_array_equal(clean.state, noisy.state)


def test_sensor_bias_and_noise_statistics():
    """A bias shifts the channel; the noise has the configured std."""
    plant = Plant(damper=dampers.NoDamper(),
                  noise=SensorNoise({'force': 2.0}, {'ground_acc': 0.3}, seed=1))
    forces = np.array([plant.measure().force for _ in range(4000)])
    assert abs(forces.mean()) < 0.15
    assert forces.std() == pytest.approx(2.0, rel=0.05)
    assert plant.measure().ground_acc == pytest.approx(0.3)


@pytest.mark.parametrize('std', [{'x': 1e-5, 'xd': 1e-3, 'abs_acc': 0.01, 'ground_acc': 0.01,
                                  'force': 5.0},
                                 {'xd': 1e-3, 'force': 5.0}, {}])
def test_sensor_noise_drawn_up_front_equals_measure(std, el_centro_x5):
    """
    draw(n, steps) gives the bias and noise measure() adds over steps samples, in one go.

    The same values bit for bit (bias first, then noise), and the generator ends alike.
    """
    bias = {'x': 1e-4, 'ground_acc': -0.02, 'force': 3.0}

    def plant():
        return Plant(damper=dampers.PaperDamper(), ground_motion=el_centro_x5,
                     noise=SensorNoise(std, bias, seed=7))
    one_by_one, up_front = plant(), plant()
    n = up_front.structure.n
    biases, noisy, noise = up_front.noise.draw(n, 40)
    widths = {'x': n, 'xd': n, 'abs_acc': n, 'ground_acc': 1, 'force': 1}
    assert noise.shape == (40, sum(widths[channel] for channel in std))
    # the channels' entries of a sample vector: x''_g, f, then x, x', absolute accelerations
    channels = [SAMPLE_GROUND, SAMPLE_FORCE] + list(range(SAMPLE_X, SAMPLE_X + 3 * n))
    for k in range(40):
        measured = one_by_one.measure().vector
        expected = up_front.measure(with_noise=False).vector.copy()
        expected[channels] += biases[channels]
        expected[noisy] += noise[k]
        np.testing.assert_array_equal(measured[channels], expected[channels])
        one_by_one.step(1.0)
        up_front.step(1.0)
    assert (one_by_one.noise._rng.bit_generator.state
            == up_front.noise._rng.bit_generator.state)


@pytest.mark.parametrize('drop', [0.0, 0.3])
def test_link_drops_drawn_up_front_equal_transmit(drop):
    """draw_drops(steps) marks the commands transmit loses; the generator ends alike."""
    one_by_one, up_front = VoltageLink(drop=drop, seed=4), VoltageLink(drop=drop, seed=4)
    lost = up_front.draw_drops(500)
    for k in range(500):
        dropped = one_by_one.dropped
        one_by_one.transmit(1.0)
        assert (one_by_one.dropped > dropped) == lost[k]
    assert one_by_one._rng.bit_generator.state == up_front._rng.bit_generator.state
    assert lost.sum() == one_by_one.dropped and (lost.sum() > 0) == (drop > 0)


def test_sensor_noise_validation():
    """Unknown channels and negative stds raise ConfigError naming them."""
    with pytest.raises(ConfigError, match='noise channel'):
        SensorNoise({'speed': 1.0})
    with pytest.raises(ConfigError, match='noise std of force'):
        SensorNoise({'force': -1.0})
    with pytest.raises(ConfigError, match='bias of x'):
        SensorNoise(bias={'x': math.nan})


def test_measure_reports_voltage_of_previous_sample():
    """measure() at t_k reports the voltage applied over [t_k-1, t_k]."""
    plant = Plant(damper=dampers.PaperDamper(), fail_safe_voltage=0.0)
    assert plant.measure().voltage == 0.0
    for k, v in enumerate((0.3, 1.1, 2.0, 0.0)):
        plant.step(v)
        m = plant.measure()
        assert m.voltage == v
        assert m.t == pytest.approx((k + 1) * plant.dt)


def test_measured_force_uses_applied_voltage():
    """The measured force is the model force at the state and the voltage just applied."""
    damper = dampers.PaperDamper()
    rec = gm.GroundMotion([0.0, 1.0], [3.0, 3.0])
    plant = Plant(damper=damper, ground_motion=rec)
    for _ in range(20):
        plant.step(2.0)
    m = plant.measure()
    expected, _ = damper.force(plant.damper_state, m.stroke, m.stroke_rate, 2.0)
    assert m.force == expected
    assert m.stroke_rate == pytest.approx(plant.state[3])
    np.testing.assert_allclose(m.abs_acc, plant.structure.absolute_acceleration(
        plant.state[:3], plant.state[3:], expected))


def test_passive_on_halves_peak_drift(el_centro_x5):
    """Passive-on (2.25 V) reduces the El Centro x5 peak floor-1 drift by > 50 % (measured)."""
    drift = {}
    for name, damper, voltage in (('none', dampers.NoDamper(), 0.0),
                                  ('on', dampers.PaperDamper(), 2.25)):
        plant = Plant(damper=damper, ground_motion=el_centro_x5, dt=1e-3)
        result = run(plant, ConstantVoltage(voltage), DURATION)
        drift[name] = np.abs(result.x[:, 0]).max()
    # the project's notes: 5.3 mm uncontrolled (Dyke et al. 1996: about 5.4 mm), 1.1 mm on
    assert drift['none'] == pytest.approx(5.3e-3, rel=0.05)
    assert drift['on'] < 0.5 * drift['none']


@pytest.mark.parametrize('kwargs, name', [
    ({'dt': 0.0}, 'dt'), ({'dt': math.nan}, 'dt'), ({'substeps': 0}, 'substeps'),
    ({'substeps': 1.5}, 'substeps'), ({'fail_safe_voltage': -0.1}, 'fail_safe_voltage'),
    ({'fail_safe_voltage': 3.0}, 'fail_safe_voltage'), ({'control_start': -1.0},
                                                        'control_start'),
])
def test_plant_validation(kwargs, name):
    """Bad plant parameters raise ConfigError naming them."""
    with pytest.raises(ConfigError, match=name):
        Plant(damper=dampers.PaperDamper(), **kwargs)


def test_reset_returns_to_rest(el_centro_x5):
    """reset() restores t = 0, zero state and energy."""
    plant = Plant(structure=ShearBuilding(), damper=dampers.PaperDamper(),
                  ground_motion=el_centro_x5)
    for _ in range(100):
        plant.step(1.0)
    assert np.abs(plant.state).max() > 0.0
    plant.reset()
    assert plant.t == 0.0 and plant.k == 0
    assert not np.any(plant.state) and not np.any(plant.energy)
