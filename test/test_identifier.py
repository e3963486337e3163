"""
Tests of mr_adaptive_control.core.identifier: the adaptive identifier/observer (8)-(13).

The damper is the paper's model (1)-(2) with its documented true parameters
(:class:`PaperDamper`), driven by a prescribed stroke: a sum-of-sines velocity of 0.02-0.1 m/s
amplitude and a random piecewise-constant voltage in [0, 2.25] V changing every 50 ms. Its
state z is integrated by RK4 with 10 substeps per sample through the model's own
right-hand side (:func:`dampers.damper_rhs`).
"Converged" here means every theta_M entry within 5 % of the truth and staying there.
"""

import math

from hypothesis import given, settings, strategies as st
import numba
import numpy as np
import pytest

from mr_adaptive_control.core import dampers
from mr_adaptive_control.core.identifier import (AdaptiveIdentifier, DamperEstimate,
                                                 ESTIMATE_FIELDS)
from mr_adaptive_control.core.signals import Measurement
from mr_adaptive_control.core.validation import ConfigError

TRUE = dampers.PaperDamper()
VOLTAGE_HOLD = 0.05                       # s
FREQS = np.array([0.7, 1.9, 3.3, 5.1])     # Hz
AMPS = np.array([0.04, 0.03, 0.02, 0.01])  # m/s: total 0.1 m/s at most


@numba.njit(cache=True)
def _active(t, windows):
    """Index of the excitation window [start, stop) holding t, or -1."""
    for i in range(windows.shape[0]):
        if windows[i, 0] <= t < windows[i, 1]:
            return i
    return -1


@numba.njit(cache=True)
def _velocity(t, amps, freqs, phases, windows):
    i = _active(t, windows)
    if i < 0:
        return 0.0
    start = windows[i, 0]
    v = 0.0
    for j in range(amps.size):
        v += amps[j] * math.sin(2.0 * math.pi * freqs[j] * (t - start) + phases[j])
    return v * math.sin(math.pi * min(1.0, (t - start) / 0.2) / 2.0) ** 2


@numba.njit(cache=True)
def _drive(model_id, params_a, params_b, switch, n, dt, substeps, amps, freqs, phases, levels,
           hold, windows, rate, force, voltage):
    """
    Sample k: stroke rate and force at t_k with the voltage applied over [t_k-1, t_k].

    Outside the excitation windows the stroke is at rest and the voltage 0 V.
    """
    z = np.zeros(1)
    k4 = np.empty((4, 1))
    trial = np.empty(1)
    scratch = np.empty(1)
    h = dt / substeps
    v_prev = 0.0
    offsets = (0.0, 0.5, 0.5, 1.0)
    for k in range(n):
        t = k * dt
        params = params_a if t < switch else params_b
        r = _velocity(t, amps, freqs, phases, windows)
        rate[k] = r
        voltage[k] = v_prev
        force[k] = dampers.damper_rhs(model_id, z, 0.0, r, v_prev, params, scratch)
        v = levels[int(t / hold + 1e-9)] if _active(t, windows) >= 0 else 0.0
        for s in range(substeps):
            for stage in range(4):
                trial[0] = z[0] if stage == 0 else z[0] + offsets[stage] * h * k4[stage - 1, 0]
                ts = t + s * h + offsets[stage] * h
                dampers.damper_rhs(model_id, trial, 0.0,
                                   _velocity(ts, amps, freqs, phases, windows), v, params,
                                   k4[stage])
            z[0] += h / 6.0 * (k4[0, 0] + 2.0 * k4[1, 0] + 2.0 * k4[2, 0] + k4[3, 0])
        v_prev = v


def stroke_record(duration, dt, seed=0, after=None, switch=math.inf, windows=((0.0, math.inf),)):
    """
    Return (t, stroke_rate, force, voltage) of the prescribed-stroke test.

    ``after``: the true damper from ``switch`` (s) on; ``windows``: (start, stop) pairs of
    excitation, each starting with a 0.2 s ramp.
    """
    rng = np.random.default_rng(seed)
    phases = rng.uniform(0.0, 2.0 * math.pi, FREQS.size)
    levels = rng.uniform(0.0, TRUE.v_max, int(math.ceil(duration / VOLTAGE_HOLD)) + 2)
    n = int(round(duration / dt))
    rate, force, voltage = np.empty(n), np.empty(n), np.empty(n)
    params_b = (after or TRUE).params
    _drive(TRUE.model_id, TRUE.params, params_b, switch, n, dt, 10, AMPS, FREQS, phases,
           levels, VOLTAGE_HOLD, np.array(windows, dtype=float), rate, force, voltage)
    return np.arange(n) * dt, rate, force, voltage


def sample(t, rate, force, voltage):
    """Return a Measurement with what the identifier uses (structure fields are dummies)."""
    zero = np.zeros(3)
    return Measurement(t=float(t), x=zero, xd=zero, abs_acc=zero, ground_acc=0.0,
                       force=float(force), stroke=0.0, stroke_rate=float(rate),
                       voltage=float(voltage))


def identify(identifier, record):
    """Feed a record; return the theta history (samples x 5)."""
    theta = np.empty((record[0].size, 5))
    for k, values in enumerate(zip(*record)):
        theta[k] = identifier.update(sample(*values)).theta
    return theta


def settle_time(t, theta, truth, tol=0.05):
    """First time after which every theta entry stays within tol of truth (inf if never)."""
    ok = np.all(np.abs(theta / truth - 1.0) < tol, axis=1)
    bad = np.flatnonzero(~ok)
    if bad.size == 0:
        return t[0]
    if bad[-1] + 1 >= t.size:
        return math.inf
    return t[bad[-1] + 1]


@pytest.fixture(scope='module')
def record_1ms():
    """6 s of prescribed stroke at 1 kHz."""
    return stroke_record(6.0, 1e-3)


def test_stroke_record_is_as_specified(record_1ms):
    """The excitation has the specified amplitudes and voltages; the force is realistic."""
    t, rate, force, voltage = record_1ms
    assert 0.05 < np.abs(rate).max() <= 0.1
    assert voltage.min() >= 0.0 and voltage.max() <= 2.25 and np.unique(voltage).size > 50
    assert 1000.0 < np.abs(force).max() < 4000.0      # N, the damper's range


def test_converges_within_two_seconds(record_1ms):
    """Every theta_M within 5 % of PaperDamper().theta within 2 s, and staying (0.36 s)."""
    ident = AdaptiveIdentifier(1e-3)
    theta = identify(ident, record_1ms)
    t = record_1ms[0]
    settle = settle_time(t, theta, TRUE.theta)
    assert settle < 2.0                       # measured 0.355 s
    assert np.all(np.abs(theta[-1] / TRUE.theta - 1.0) < 0.01)
    est = ident.estimate
    assert est.sigma_1 == pytest.approx(1000.0, rel=0.02)
    assert est.s0a0 == pytest.approx(600.0, rel=1e-12)      # known_s0a0
    # the output error |eps| falls (fig 3): over the last 2 s < 1 % of the force RMS
    ident.reset()
    eps = np.array([ident.update(sample(*v)).epsilon for v in zip(*record_1ms)])
    force_rms = np.sqrt(np.mean(record_1ms[2] ** 2))
    late = np.sqrt(np.mean(eps[-2000:] ** 2))
    assert late < 1e-4 * force_rms            # measured 0.05 N of a 1460 N RMS force
    assert np.sqrt(np.mean(eps[:250] ** 2)) > 100.0 * late
    assert ident.rejected == 0


def test_physical_parameters_recovered(record_1ms):
    """Eq. (7): sigma_a, sigma_0, sigma_1, sigma_b from theta within 2 %."""
    ident = AdaptiveIdentifier(1e-3)
    identify(ident, record_1ms)
    p = ident.estimate.physical()
    for name in ('sigma_a', 'sigma_0', 'sigma_1', 'sigma_b'):
        assert p[name] == pytest.approx(dampers.PAPER_TRUE[name], rel=0.02), name
    assert p['sigma_2'] == 440.0


def test_regression_filter_keeps_the_regression_exact(record_1ms):
    """
    Noise-free, the filtered law finds the true theta: the filter is on both sides of (6).

    Every theta_M ends within 1 % of the truth, as without the filter (within 2 % of that
    run's), although the path there differs.
    """
    plain = identify(AdaptiveIdentifier(1e-3), record_1ms)
    ident = AdaptiveIdentifier(1e-3, regression_filter=0.01)
    filtered = identify(ident, record_1ms)
    assert ident.regression_filter == 0.01
    assert np.all(np.abs(filtered[-1] / TRUE.theta - 1.0) < 0.01)
    assert np.all(np.abs(filtered[-1] / plain[-1] - 1.0) < 0.02)
    assert not np.array_equal(filtered, plain)


def test_convergence_independent_of_sample_time():
    """Sample time 1e-3 vs 5e-4 on the same excitation: final estimates within 1 %."""
    finals = []
    for dt in (1e-3, 5e-4):
        record = stroke_record(4.0, dt)
        ident = AdaptiveIdentifier(dt)
        theta = identify(ident, record)
        finals.append(theta[-1])
        assert settle_time(record[0], theta, TRUE.theta) < 2.0
    np.testing.assert_allclose(finals[0], finals[1], rtol=0.01)


def test_gain_bounded_through_ten_quiet_minutes():
    """
    10 quiet minutes: trace(Gamma_s) <= trace_max, theta frozen; then re-identified in 3 s.

    Excitation 0-3 s, then 600 s at rest (zero stroke, 0 V), then a new excitation. Run at
    dt = 5 ms (sample-time independence is tested above) to keep it fast.
    """
    dt = 5e-3
    quiet_end = 3.0 + 600.0
    record = stroke_record(quiet_end + 4.0, dt, seed=1,
                           windows=((0.0, 3.0), (quiet_end, math.inf)))
    t = record[0]
    ident = AdaptiveIdentifier(dt)
    theta = np.empty((t.size, 5))
    traces = np.empty(t.size)
    for k, values in enumerate(zip(*record)):
        theta[k] = ident.update(sample(*values)).theta
        traces[k] = np.trace(ident.gamma_s)
    first = t < 3.0
    quiet = (t >= 3.0) & (t < quiet_end)
    assert settle_time(t[first], theta[first], TRUE.theta) < 2.0
    assert np.all(traces <= ident.trace_max * (1.0 + 1e-12))
    assert np.all(np.isfinite(theta))
    # with lambda_1 > 0 and no data (13) winds Gamma up: it does grow, to the cap
    assert traces[quiet][-1] > 10.0 * traces[first][-1]     # measured 22x
    assert traces[quiet][-1] == pytest.approx(ident.trace_max, rel=1e-9)
    # theta cannot move without excitation: at rest the only regressor entry left is the
    # constant z_hat (phi = (z, 0, 0, 0, 0)), which absorbs the last 1 N of output error in
    # the first seconds (measured 0.61 %); after that it is frozen (measured 1.3e-5 over 590 s)
    quiet_theta = theta[quiet]
    assert np.abs(quiet_theta / quiet_theta[0] - 1.0).max() < 0.01
    late = t[quiet] >= 13.0
    assert np.abs(quiet_theta[late] / quiet_theta[late][0] - 1.0).max() < 1e-4
    assert np.all(np.abs(quiet_theta / TRUE.theta - 1.0) < 0.05)
    assert np.abs(record[1][quiet]).max() == 0.0
    after = t >= quiet_end
    assert settle_time(t[after], theta[after], TRUE.theta) - quiet_end < 3.0


def test_paper_literal_mode_stays_bounded_but_does_not_converge(record_1ms):
    """
    known_s0a0 = 0 (sigma_0 a_0 identified as in the paper): bounded, finite, not within 5 %.

    Measured after 6 s on this excitation (printed with ``pytest -s``): relative errors about
    (0.01, 0.10, 2.8, 1.7, 0.04) for theta_1..theta_5: theta_3 = s0 s1 a0 and theta_4 =
    s1 + s2 settle on a wrong pair; the README reports it does not converge.
    """
    ident = AdaptiveIdentifier(1e-3, known_s0a0=0.0)
    theta = identify(ident, record_1ms)
    assert np.all(np.isfinite(theta)) and np.all(np.isfinite(ident.gamma_s))
    assert math.isfinite(ident.z_hat)
    assert np.trace(ident.gamma_s) <= ident.trace_max * (1.0 + 1e-12)
    final = np.abs(theta[-1] / TRUE.theta - 1.0)
    print('paper-literal identifier, relative errors after 6 s:', np.round(final, 2))
    assert final.max() > 0.05                 # it has not converged
    assert final.max() < 100.0                # but it has not run away either
    # projection keeps the assumptions: sigma_1 and sigma_0 a_0 in bounds
    est = ident.estimate
    assert ident.sigma_1_min <= est.sigma_1 <= ident.sigma_1_max
    assert ident.s0a0_min * (1.0 - 1e-12) <= est.s0a0 <= ident.s0a0_max * (1.0 + 1e-12)
    assert np.all(theta[:, [0, 1, 4]] >= 0.0)


def test_estimate_vector_round_trip():
    """DamperEstimate.as_vector / from_vector is exact."""
    est = DamperEstimate(theta=np.array([1.3e5, 5.9e5, 6.0e5, 1440.0, 4400.0]), sigma_2=440.0,
                         z_hat=1.234e-3, f_hat=-567.8, epsilon=0.0123, trace_gamma=4.5e4)
    vec = est.as_vector()
    assert vec.shape == (len(ESTIMATE_FIELDS),)
    back = DamperEstimate.from_vector(vec, 440.0)
    np.testing.assert_array_equal(back.theta, est.theta)
    assert (back.z_hat, back.f_hat, back.epsilon, back.trace_gamma) == (
        est.z_hat, est.f_hat, est.epsilon, est.trace_gamma)
    np.testing.assert_array_equal(back.as_vector(), vec)
    named = dict(zip(ESTIMATE_FIELDS, vec))
    assert named['sigma_1'] == pytest.approx(1000.0)
    assert named['sigma_0_a_0'] == pytest.approx(600.0)
    with pytest.raises(ConfigError, match='14 values'):
        DamperEstimate.from_vector(vec[:-1], 440.0)


def test_telemetry_names_the_estimate(record_1ms):
    """telemetry() returns ESTIMATE_FIELDS with the current estimate."""
    ident = AdaptiveIdentifier(1e-3)
    for values in list(zip(*record_1ms))[:100]:
        ident.update(sample(*values))
    tel = ident.telemetry()
    assert tuple(tel) == ESTIMATE_FIELDS
    np.testing.assert_array_equal(list(tel.values()), ident.estimate.as_vector())


@pytest.mark.parametrize('kwargs, name', [
    ({'observer_gain': -1e-6}, 'observer_gain'),
    ({'observer_gain': 1.01e-4}, 'observer_gain'),            # > 1/sigma_1_max = 1e-4
    ({'observer_gain': 0.011, 'sigma_1_max': 100.0}, 'observer_gain'),
    ({'lambda_2': -0.1}, 'lambda_2'), ({'lambda_2': 2.0}, 'lambda_2'),
    ({'lambda_2': math.nan}, 'lambda_2'),
    ({'lambda_1': -0.1}, 'lambda_1'),
    ({'gamma_0': 0.0}, 'gamma_0'), ({'gamma_0': -1.0}, 'gamma_0'),
    ({'gamma_0': (1.0, 1.0, -1.0, 1.0, 1.0)}, 'gamma_0'),
    ({'gamma_0': np.eye(5) + np.triu(np.ones((5, 5)), 1)}, 'gamma_0'),   # not symmetric
    ({'gamma_0': np.ones((5, 5))}, 'gamma_0'),                          # singular
    ({'gamma_0': np.eye(4)}, 'gamma_0'),
    ({'rho': 0.0}, 'rho'), ({'rho': -1.0}, 'rho'), ({'rho': math.inf}, 'rho'),
    ({'dt': 0.0}, 'dt'), ({'sigma_2': -1.0}, 'sigma_2'),
    ({'theta_0': (0.0, 0.0, math.nan, 0.0, 0.0)}, 'theta_0'),
    ({'sigma_1_max': 5.0}, 'sigma_1_max'), ({'s0a0_min': 0.0}, 's0a0_min'),
    ({'trace_max': 1.0}, 'trace'), ({'known_s0a0': -600.0}, 'known_s0a0'),
    ({'scale': (1.0, 1.0, 0.0, 1.0, 1.0)}, 'scale'),
    ({'s0a0_max': 50.0}, 's0a0_max'), ({'sigma_a_max': 0.0}, 'sigma_a_max'),
    ({'sigma_0_max': -1.0}, 'sigma_0_max'), ({'sigma_b_max': math.nan}, 'sigma_b_max'),
    ({'force_max': 0.0}, 'force_max'), ({'stroke_rate_max': -1.0}, 'stroke_rate_max'),
    ({'stroke_accel_max': math.inf}, 'stroke_accel_max'), ({'epsilon_max': 0.0}, 'epsilon_max'),
    ({'regression_filter': -0.01}, 'regression_filter'),
])
def test_constructor_validation(kwargs, name):
    """Each bad parameter raises ConfigError naming it."""
    kwargs.setdefault('dt', 1e-3)
    with pytest.raises(ConfigError, match=name):
        AdaptiveIdentifier(**kwargs)


def test_boundary_values_accepted():
    """L = 1/sigma_1_max, L = 0, lambda_2 = 0 and lambda_1 = 0 are allowed."""
    AdaptiveIdentifier(1e-3, observer_gain=1e-4)
    AdaptiveIdentifier(1e-3, observer_gain=0.0, lambda_2=0.0, lambda_1=0.0)
    AdaptiveIdentifier(1e-3, gamma_0=np.diag([1.0, 2.0, 3.0, 4.0, 5.0]))


def _state(ident):
    return (ident.theta_s.copy(), ident.gamma_s.copy(), ident.z_hat, ident.samples,
            ident.estimate)


@pytest.mark.parametrize('field', ['stroke_rate', 'force', 'voltage'])
@pytest.mark.parametrize('bad', [math.nan, math.inf, -math.inf])
def test_non_finite_sample_rejected(record_1ms, field, bad):
    """A NaN/inf sample leaves the state untouched, is counted, and the estimate is held."""
    ident = AdaptiveIdentifier(1e-3)
    for values in list(zip(*record_1ms))[:300]:
        ident.update(sample(*values))
    theta_s, gamma_s, z_hat, samples, estimate = _state(ident)
    values = {'t': 0.3, 'rate': 0.05, 'force': 100.0, 'voltage': 1.0}
    key = {'stroke_rate': 'rate'}.get(field, field)
    values[key] = bad
    out = ident.update(sample(values['t'], values['rate'], values['force'], values['voltage']))
    assert out is estimate
    np.testing.assert_array_equal(ident.theta_s, theta_s)
    np.testing.assert_array_equal(ident.gamma_s, gamma_s)
    assert ident.z_hat == z_hat and ident.samples == samples
    assert ident.rejected == 1


_NON_FINITE = st.sampled_from([math.nan, math.inf, -math.inf])
_SANE = st.one_of(_NON_FINITE, st.floats(min_value=-0.2, max_value=0.2),
                  st.floats(min_value=-5e3, max_value=5e3),
                  st.floats(min_value=-1e6, max_value=1e6))
_ANY = st.one_of(_SANE, st.floats(allow_nan=True, allow_infinity=True),
                 st.sampled_from([1e300, -1e300, 1e-300, 1e154, -1e154]))


def _check_sequence(rows, known):
    ident = AdaptiveIdentifier(1e-3, known_s0a0=600.0 if known else 0.0)
    for k, (rate, force, voltage) in enumerate(rows):
        est = ident.update(sample(k * 1e-3, rate, force, voltage))
        assert np.all(np.isfinite(ident.theta_s))
        assert np.all(np.isfinite(ident.gamma_s))
        assert math.isfinite(ident.z_hat)
        assert np.all(np.isfinite(est.theta)) and math.isfinite(est.z_hat)
        assert np.trace(ident.gamma_s) <= ident.trace_max * (1.0 + 1e-9)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(_SANE, _SANE, _SANE), min_size=1, max_size=60), st.booleans())
def test_any_physical_or_non_finite_sequence_keeps_state_finite(rows, known):
    """Finite values up to 1e6 mixed with NaN/inf: no exception, a finite state."""
    _check_sequence(rows, known)


@pytest.mark.filterwarnings('ignore::RuntimeWarning')
@pytest.mark.parametrize('known', [True, False])
@pytest.mark.parametrize('huge', [(1e300, 0.0, 1e9), (0.01, 1e308, 1.0), (1e308, 1.0, 1.0)])
def test_huge_finite_sample_keeps_state_finite(known, huge):
    """One finite but huge sample must not make the state NaN."""
    _check_sequence([(0.01, 10.0, 1.0)] * 4 + [huge] + [(0.01, 10.0, 1.0)] * 3, known)


@pytest.mark.filterwarnings('ignore::RuntimeWarning')
@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(_ANY, _ANY, _ANY), min_size=1, max_size=60), st.booleans())
def test_any_input_sequence_keeps_state_finite(rows, known):
    """Any sequence of finite/non-finite/huge samples: no exception, a finite state."""
    _check_sequence(rows, known)


# -- robustness to one absurd sample and bounds in every mode ---------------------------------
def _shipped_bag_inputs():
    """Return (builder of the bag's identifier, stroke rate, force, voltage) of a shipped bag."""
    import os
    from mr_adaptive_control.bag.identify import _inputs, identifier_values, run_parameters
    from mr_adaptive_control.bag.reader import open_bag
    from mr_adaptive_control import builders
    bag = open_bag(os.path.join(os.path.dirname(__file__), '..', 'bags', 'el-centro-adaptive'))
    values = identifier_values(run_parameters(bag.custom_data))
    _, rate, force, voltage = _inputs(bag)
    return lambda: builders.build_identifier(values, 1e-3), rate, force, voltage


@pytest.fixture(scope='module')
def glitch_sources(record_1ms):
    """Return a simulated record (glitch at 3 s) and the shipped bag (glitch at 2 s)."""
    _, rate, force, voltage = record_1ms
    return {'record': (lambda: AdaptiveIdentifier(1e-3), rate, force, voltage, 3000),
            'shipped bag': (*_shipped_bag_inputs(), 2000)}


def _run(ident, rate, force, voltage):
    theta = np.empty((rate.size, 5))
    for k in range(rate.size):
        theta[k] = ident.update(sample(k * 1e-3, rate[k], force[k], voltage[k])).theta
    return theta


@pytest.mark.parametrize('source', ['record', 'shipped bag'])
@pytest.mark.parametrize('field, value, rejected', [
    ('force', 1e5, 1), ('force', 1e7, 1), ('force', -2e4, 0),  # beyond and within force_max
    ('stroke_rate', 1e3, 1),                                  # beyond stroke_rate_max
    ('stroke_rate', 1.9, 1),                                  # within it, a jump too fast
    ('stroke_rate offset', 0.04, 0),                          # within stroke_accel_max * dt
])
def test_one_absurd_sample_moves_no_theta_more_than_a_few_percent(glitch_sources, source,
                                                                  field, value, rejected):
    """One glitch of any size: every theta within 3 % of the clean run, within 5 % after 2 s."""
    make, rate, force, voltage, k0 = glitch_sources[source]
    clean = _run(make(), rate, force, voltage)
    rate, force = rate.copy(), force.copy()
    if field == 'force':
        force[k0] = value
    elif field == 'stroke_rate':
        rate[k0] = value
    else:
        rate[k0] += value
    ident = make()
    theta = _run(ident, rate, force, voltage)
    moved = np.abs(theta[k0:] / clean[k0:] - 1.0).max()
    print(f'{source}, {field} {value:g}: largest move {moved:.4f}, rejected {ident.rejected}')
    assert moved < 0.03
    back = min(k0 + 2000, rate.size - 1)                  # 2 s later, or the bag's end
    assert np.all(np.abs(theta[back] / theta[k0 - 1] - 1.0) < 0.05)
    assert ident.rejected == rejected


@pytest.mark.parametrize('field, value, counter', [
    ('force', 1e7, 'force_gated'), ('rate', 10.0, 'stroke_rate_gated'),
    ('rate', 0.3, 'stroke_rate_gated'),                    # a jump of 0.3 m/s in 1 ms
])
def test_implausible_sample_rejected_counted_and_estimate_held(record_1ms, field, value,
                                                               counter):
    """A gated sample: counted, the estimate object held, theta and Gamma untouched."""
    ident = AdaptiveIdentifier(1e-3)
    for values in list(zip(*record_1ms))[:300]:
        ident.update(sample(*values))
    theta_s, gamma_s, _, samples, estimate = _state(ident)
    values = {'rate': record_1ms[1][300], 'force': record_1ms[2][300]}
    values[field] = value
    assert ident.update(sample(0.3, values['rate'], values['force'], 1.0)) is estimate
    np.testing.assert_array_equal(ident.theta_s, theta_s)
    np.testing.assert_array_equal(ident.gamma_s, gamma_s)
    assert ident.samples == samples and ident.rejected == 1 and getattr(ident, counter) == 1
    # the next plausible sample is accepted (the rate allowance spans the rejected sample)
    ident.update(sample(*[r[301] for r in record_1ms]))
    assert ident.samples == samples + 1


#: two dampers whose parameters are 0.7-1.4 x the nominal ones
OTHER_DAMPERS = ({'sigma_a': 1.4, 'sigma_0': 0.7, 'sigma_1': 1.3, 'sigma_b': 0.8, 'a_0': 1.2},
                 {'sigma_a': 0.7, 'sigma_0': 1.4, 'sigma_1': 0.7, 'sigma_b': 1.4, 'a_0': 0.7})


@pytest.mark.parametrize('factors', OTHER_DAMPERS)
def test_paper_literal_mode_stays_bounded_on_another_damper(factors):
    """
    known_s0a0 = 0 on a damper 0.7-1.4 x the nominal one: every estimate in its box, eps falls.

    Measured on 12 s of the multi-sine stroke (``pytest -s``): RMS eps 145 -> 70 N and
    253 -> 38 N from the first 0.5 s to the last second.
    """
    damper = dampers.PaperDamper(**{name: value * factors.get(name, 1.0)
                                    for name, value in dampers.PAPER_TRUE.items()})
    record = stroke_record(12.0, 1e-3, after=damper, switch=0.0)
    ident = AdaptiveIdentifier(1e-3, known_s0a0=0.0)
    theta, eps, s0a0 = np.empty((record[0].size, 5)), np.empty(record[0].size), np.empty(
        record[0].size)
    for k, values in enumerate(zip(*record)):
        est = ident.update(sample(*values))
        theta[k], eps[k], s0a0[k] = est.theta, est.epsilon, est.s0a0
    assert np.all(theta[:, 0] <= ident.sigma_a_max) and np.all(theta[:, 1] <= ident.sigma_0_max)
    assert np.all(theta[:, 4] <= ident.sigma_b_max) and np.all(theta >= 0.0)
    sigma_1 = theta[:, 3] - ident.sigma_2
    assert np.all((sigma_1 >= ident.sigma_1_min) & (sigma_1 <= ident.sigma_1_max * (1 + 1e-12)))
    assert np.all((s0a0 >= ident.s0a0_min * (1 - 1e-12)) & (s0a0 <= ident.s0a0_max * (1 + 1e-12)))
    first, last = (np.sqrt(np.mean(e ** 2)) for e in (eps[:500], eps[-1000:]))
    print(f'paper-literal on {factors}: RMS eps {first:.0f} N (first 0.5 s) -> {last:.0f} N '
          f'(last 1 s); theta / truth {np.round(theta[-1] / damper.theta, 2)}')
    assert last < first
    assert np.abs(eps).max() < 2.0 * np.abs(record[2]).max()
