"""Tests of mr_adaptive_control.core.inverse: the inverse voltage controller, eq. (14)."""

import math

from hypothesis import given, settings, strategies as st
import numpy as np
import pytest

from mr_adaptive_control.core import dampers
from mr_adaptive_control.core.identifier import DamperEstimate
from mr_adaptive_control.core.inverse import InverseVoltageController
from mr_adaptive_control.core.signals import Measurement
from mr_adaptive_control.core.validation import ConfigError

TRUE = dampers.PaperDamper()
SIGMA_2 = dampers.PAPER_TRUE['sigma_2']


def _sample(rate):
    zero = np.zeros(3)
    return Measurement(t=0.0, x=zero, xd=zero, abs_acc=zero, ground_acc=0.0, force=0.0,
                       stroke=0.0, stroke_rate=float(rate), voltage=0.0)


def _true_estimate(z, theta=None, sigma_2=SIGMA_2, epsilon=0.0):
    """Return the estimate an exact identifier would report: true theta, z_hat = z."""
    return DamperEstimate(theta=TRUE.theta if theta is None else np.asarray(theta),
                          sigma_2=sigma_2, z_hat=float(z), f_hat=0.0, epsilon=epsilon,
                          trace_gamma=1.0)


def _force(z, rate, voltage):
    return TRUE.force(np.array([z]), 0.0, rate, voltage)[0]


def test_exact_inverse_with_true_parameters():
    """With the true theta and z, f(v) = f_c to 1e-9 whenever the needed v is in range."""
    rng = np.random.default_rng(0)
    inv = InverseVoltageController(v_max=TRUE.v_max, delta=10.0)
    z_max = 1.0 / 600.0            # |z| <= 1/(s0 a0) on the model's yield surface
    checked = clipped = 0
    for _ in range(3000):
        z = rng.uniform(-z_max, z_max)
        rate = rng.uniform(-0.3, 0.3)
        fc = rng.uniform(-3000.0, 3000.0)
        v = inv.update(fc, _sample(rate), _true_estimate(z))
        assert 0.0 <= v <= TRUE.v_max
        beta = TRUE.theta[1] * z + TRUE.theta[4] * rate
        f0 = _force(z, rate, 0.0)
        needed = (fc - f0) / beta
        if abs(beta) > inv.delta and 0.0 <= needed <= TRUE.v_max:
            assert _force(z, rate, v) == pytest.approx(fc, rel=1e-9, abs=1e-9 * abs(f0))
            assert inv.voltage_unclipped == v
            checked += 1
        elif abs(beta) > inv.delta:
            assert v == (0.0 if needed < 0.0 else TRUE.v_max)
            clipped += 1
    assert checked > 300 and clipped > 300


def test_force_at_v_is_monotone_so_clip_is_best():
    """Outside [0, Vmax] the clipped voltage gives the force nearest f_c."""
    inv = InverseVoltageController()
    z, rate = 1.2e-3, 0.05
    f0, f_max = _force(z, rate, 0.0), _force(z, rate, TRUE.v_max)
    assert f_max > f0
    assert inv.update(f_max + 500.0, _sample(rate), _true_estimate(z)) == TRUE.v_max
    assert inv.voltage_unclipped > TRUE.v_max
    assert inv.update(f0 - 500.0, _sample(rate), _true_estimate(z)) == 0.0
    assert inv.voltage_unclipped < 0.0
    # a force of the "wrong" sign (the damper cannot push): 0 V
    assert inv.update(-f_max, _sample(rate), _true_estimate(z)) == 0.0


def test_negative_beta_inverts_too():
    """With z and x' negative beta < 0 and the inverse still hits f_c."""
    inv = InverseVoltageController()
    z, rate = -1.0e-3, -0.08
    target = 0.5 * (_force(z, rate, 0.0) + _force(z, rate, TRUE.v_max))
    v = inv.update(target, _sample(rate), _true_estimate(z))
    assert 0.0 < v < TRUE.v_max
    assert _force(z, rate, v) == pytest.approx(target, rel=1e-9)


def test_dead_band_replaces_small_beta_by_delta():
    """|beta| <= delta: v = (f_c - passive) / delta, no division by a vanishing gain."""
    inv = InverseVoltageController(delta=50.0)
    theta = TRUE.theta
    z, rate = 0.0, 0.005                  # beta = sb x' = 22 N/V < delta
    beta = theta[1] * z + theta[4] * rate
    assert abs(beta) < 50.0
    passive = _force(z, rate, 0.0)
    inv.update(passive + 10.0, _sample(rate), _true_estimate(z))
    assert inv.voltage_unclipped == pytest.approx(10.0 / 50.0, rel=1e-12)
    # beta = 0 exactly (at rest): still finite
    v = inv.update(100.0, _sample(0.0), _true_estimate(0.0))
    assert inv.voltage_unclipped == pytest.approx(100.0 / 50.0)
    assert v == pytest.approx(2.0)
    # just outside the band the true beta is used
    rate = 60.0 / theta[4]
    inv.update(passive + 10.0, _sample(rate), _true_estimate(0.0))
    assert inv.voltage_unclipped == pytest.approx(
        (passive + 10.0 - _force(0.0, rate, 0.0)) / 60.0, rel=1e-9)


def test_observer_gain_term():
    """The -sigma_1 L eps term of the corrected (14)."""
    inv0 = InverseVoltageController(observer_gain=0.0)
    inv1 = InverseVoltageController(observer_gain=1e-4)
    z, rate, eps = 1.0e-3, 0.05, 20.0
    est = _true_estimate(z, epsilon=eps)
    inv0.update(1500.0, _sample(rate), est)
    inv1.update(1500.0, _sample(rate), est)
    beta = TRUE.theta[1] * z + TRUE.theta[4] * rate
    sigma_1 = TRUE.theta[3] - SIGMA_2
    assert inv1.voltage_unclipped - inv0.voltage_unclipped == pytest.approx(
        sigma_1 * 1e-4 * eps / beta, rel=1e-9)


@pytest.mark.parametrize('field', ['force_command', 'rate', 'z', 'epsilon', 'theta'])
def test_non_finite_input_holds_last_voltage(field):
    """A NaN/inf input is rejected, counted, and the last voltage held."""
    inv = InverseVoltageController()
    good = inv.update(1500.0, _sample(0.05), _true_estimate(1e-3))
    assert 0.0 < good < TRUE.v_max
    args = {'force_command': 1500.0, 'rate': 0.05, 'z': 1e-3, 'epsilon': 0.0,
            'theta': TRUE.theta}
    args[field] = np.array([1.0, math.nan, 1.0, 1.0, 1.0]) if field == 'theta' else math.inf
    est = _true_estimate(args['z'], theta=args['theta'], epsilon=args['epsilon'])
    assert inv.update(args['force_command'], _sample(args['rate']), est) == good
    assert inv.rejected == 1
    inv.reset()
    assert inv.voltage == 0.0 and inv.rejected == 0


def test_fail_safe_until_first_valid_sample():
    """Before any valid sample the fail-safe voltage is returned."""
    inv = InverseVoltageController(fail_safe_voltage=1.0)
    assert inv.update(math.nan, _sample(0.0), _true_estimate(0.0)) == 1.0


@pytest.mark.parametrize('kwargs, name', [
    ({'v_max': 0.0}, 'v_max'), ({'v_max': -1.0}, 'v_max'), ({'v_max': math.inf}, 'v_max'),
    ({'delta': 0.0}, 'delta'), ({'delta': math.nan}, 'delta'),
    ({'observer_gain': -1.0}, 'observer_gain'),
    ({'fail_safe_voltage': -0.1}, 'fail_safe_voltage'),
    ({'fail_safe_voltage': 2.5}, 'fail_safe_voltage'),
])
def test_validation(kwargs, name):
    """Each bad parameter raises ConfigError naming it."""
    with pytest.raises(ConfigError, match=name):
        InverseVoltageController(**kwargs)


_SANE = st.one_of(st.floats(min_value=-1e6, max_value=1e6),
                  st.sampled_from([math.nan, math.inf, -math.inf, 0.0]))
_ANY = st.one_of(_SANE, st.floats(allow_nan=True, allow_infinity=True),
                 st.sampled_from([1e300, -1e300, 1e308, -1e308, 1e-300]))


def _check(values, v_max, observer_gain):
    inv = InverseVoltageController(v_max=v_max, observer_gain=observer_gain)
    for fc, rate, z, eps, sigma_2, *theta in values:
        est = DamperEstimate(theta=np.array(theta), sigma_2=sigma_2, z_hat=z, f_hat=0.0,
                             epsilon=eps, trace_gamma=1.0)
        v = inv.update(fc, _sample(rate), est)
        assert not math.isnan(v)
        assert 0.0 <= v <= v_max


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(*[_SANE] * 4, st.floats(0.0, 1e4), *[_SANE] * 5), min_size=1,
                max_size=10),
       st.floats(0.1, 10.0), st.sampled_from([0.0, 1e-4]))
def test_voltage_in_range_for_moderate_or_non_finite_inputs(values, v_max, observer_gain):
    """Values up to 1e6 or NaN/inf in f_c, x', z_hat, eps, theta: v in [0, v_max], not NaN."""
    _check(values, v_max, observer_gain)


@pytest.mark.filterwarnings('ignore::RuntimeWarning')
@pytest.mark.parametrize('sigma_2, z, rate', [
    (math.nan, 1e-3, 0.05),           # NaN sigma_2
    (math.inf, 1e-3, 0.05),           # inf sigma_2
    (SIGMA_2, 1e304, 1e-3),           # passive = inf, beta = inf: -inf / inf
])
def test_voltage_never_nan_for_bad_estimate(sigma_2, z, rate):
    """A NaN sigma_2 or an overflowing estimate must not give a NaN voltage."""
    inv = InverseVoltageController()
    v = inv.update(100.0, _sample(rate), _true_estimate(z, sigma_2=sigma_2))
    assert not math.isnan(v) and 0.0 <= v <= inv.v_max


@pytest.mark.filterwarnings('ignore::RuntimeWarning')
@settings(max_examples=500, deadline=None)
@given(st.lists(st.tuples(*[_ANY] * 10), min_size=1, max_size=10), st.floats(0.1, 10.0),
       st.sampled_from([0.0, 1e-4]))
def test_voltage_in_range_for_any_inputs(values, v_max, observer_gain):
    """ANY inputs (NaN/inf/huge in every field, sigma_2 too): v in [0, v_max], never NaN."""
    _check(values, v_max, observer_gain)


@pytest.mark.parametrize('z,rate', [(1.0 / 1200, 0.2), (-1.0 / 1200, -0.05), (0.0, 0.0),
                                    (-1.0 / 600, 0.3)])
def test_force_range_is_what_the_inverse_can_command(z, rate):
    """force_range's ends need v = 0 and v = v_max; inside it the inverse hits f_c exactly."""
    inv = InverseVoltageController(v_max=TRUE.v_max, delta=10.0)
    estimate, meas = _true_estimate(z), _sample(rate)
    low, high = inv.force_range(meas, estimate)
    assert low < high
    ends = sorted((inv.update(low, meas, estimate), inv.update(high, meas, estimate)))
    assert ends[0] == pytest.approx(0.0, abs=1e-9) and ends[1] == pytest.approx(TRUE.v_max)
    beyond = (inv.update(low - 100.0, meas, estimate), inv.update(high + 100.0, meas, estimate))
    assert sorted(beyond) == [0.0, TRUE.v_max]          # clipped: nothing more to give
    beta = estimate.theta[1] * z + estimate.theta[4] * rate
    if abs(beta) > inv.delta:
        assert high - low == pytest.approx(abs(beta) * TRUE.v_max)
        middle = 0.5 * (low + high)
        assert _force(z, rate, inv.update(middle, meas, estimate)) == pytest.approx(
            middle, rel=1e-9, abs=1e-6)
    else:                                   # the dead band: delta stands for beta
        assert high - low == pytest.approx(inv.delta * TRUE.v_max)


def test_force_range_is_unbounded_for_a_non_finite_estimate():
    """No limit is known from a non-finite input."""
    inv = InverseVoltageController()
    bad = _true_estimate(math.nan)
    assert inv.force_range(_sample(0.1), bad) == (-math.inf, math.inf)
    assert inv.force_range(_sample(math.inf), _true_estimate(0.0)) == (-math.inf, math.inf)


def test_voltage_filter_lags_the_clipped_voltage():
    """voltage_filter tau: v_k = e^(-dt/tau) v_k-1 + (1 - e^(-dt/tau)) clip(v_c); 0: none."""
    plain = InverseVoltageController(v_max=TRUE.v_max)
    lagged = InverseVoltageController(v_max=TRUE.v_max, voltage_filter=0.02, dt=1e-3,
                                      fail_safe_voltage=0.5)
    decay = math.exp(-1e-3 / 0.02)
    estimate, meas = _true_estimate(1.0 / 1200), _sample(0.2)
    expected = 0.5
    for fc in (2000.0, 2000.0, -500.0, 300.0, 1e6):
        target = plain.update(fc, meas, estimate)
        expected = decay * expected + (1.0 - decay) * target
        assert lagged.update(fc, meas, estimate) == pytest.approx(expected, rel=1e-12)
        assert 0.0 <= lagged.voltage <= TRUE.v_max
    assert lagged.voltage_unclipped == plain.voltage_unclipped
    held = lagged.voltage
    assert lagged.update(math.nan, meas, estimate) == held      # a rejected input holds it
    with pytest.raises(ConfigError, match='voltage_filter'):
        InverseVoltageController(voltage_filter=-1.0)
