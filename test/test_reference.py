"""Tests of mr_adaptive_control.core.reference: the adaptive reference controller (16)-(26)."""

import math
import warnings

import numpy as np
import pytest
import scipy.signal

from mr_adaptive_control import scenario, strategies
from mr_adaptive_control.core import dampers, ground_motion as gm
from mr_adaptive_control.core.plant import Plant
from mr_adaptive_control.core.reference import (AdaptiveReferenceController, PAPER_THETA_S,
                                                structure_theta, WASHOUT_DAMPING)
from mr_adaptive_control.core.runner import run
from mr_adaptive_control.core.signals import Measurement
from mr_adaptive_control.core.structure import ShearBuilding
from mr_adaptive_control.core.validation import ConfigError

LITERAL = {'theta_min': (-math.inf,) * 5, 'theta_max': (math.inf,) * 5, 'leakage': 0.0,
           'm1_nominal': 0.0}


def _meas(x, xd, ag=0.0, force=0.0, t=0.0):
    x, xd = np.atleast_1d(np.asarray(x, float)), np.atleast_1d(np.asarray(xd, float))
    return Measurement(t=t, x=x, xd=xd, abs_acc=np.zeros(x.size), ground_acc=float(ag),
                       force=float(force), stroke=float(x[0]), stroke_rate=float(xd[0]),
                       voltage=0.0)


def _filter_inputs(dt, seed, n=3000):
    """Return (t, x1, x1', x''_g): sines with noise, for the filters' ZOH tests."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * dt
    x1 = 0.01 * np.sin(2.0 * math.pi * 3.0 * t) + 1e-3 * rng.standard_normal(n)
    v1 = rng.standard_normal(n)
    ag = 3.0 * np.sin(2.0 * math.pi * 1.3 * t) + rng.standard_normal(n)
    return t, x1, v1, ag


@pytest.mark.parametrize('omega, zeta', [(0.5, 0.7), (20.0, 0.3)])
def test_filter_is_exact_zoh_of_its_transfer_function(omega, zeta):
    """xi_1 - x1' = q = exact ZOH of (s + 2 zeta omega)^-1 (omega^2 x1 + x''_g) (lsim)."""
    dt = 1e-3
    t, x1, v1, ag = _filter_inputs(dt, 1)
    n = t.size
    ctl = AdaptiveReferenceController(dt, omega=omega, zeta=zeta, **LITERAL)
    q = np.empty(n)
    for k in range(n):
        ctl.update(_meas([x1[k], 0.0, 0.0], [v1[k], 0.0, 0.0], ag[k]))
        q[k] = ctl.xi - v1[k]
    u = omega ** 2 * x1 + ag
    _, ref, _ = scipy.signal.lsim(([1.0], [1.0, 2.0 * zeta * omega]), u, t, interp=False)
    np.testing.assert_allclose(q, ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize('omega_w', [5.0, 30.0])
def test_washout_filter_is_exact_zoh_of_its_transfer_function(omega_w):
    """
    With the washout, g_L, q and the regressor's last entry are their filters' exact ZOH.

    g_L of (sqrt2 w_w s + w_w^2)/(s^2 + sqrt2 w_w s + w_w^2) x''_g, q of (s + 2 zeta
    omega)^-1 (omega^2 x1 + x''_g - g_L), the entry -omega^2 x1 + 2 zeta omega q + g_L (lsim).
    """
    dt, omega, zeta = 1e-3, 0.5, 0.7
    t, x1, v1, ag = _filter_inputs(dt, 2)
    n = t.size
    ctl = AdaptiveReferenceController(dt, omega=omega, zeta=zeta, washout=omega_w, **LITERAL)
    q, phi_5 = np.empty(n), np.empty(n)
    for k in range(n):
        ctl.update(_meas([x1[k], 0.0, 0.0], [v1[k], 0.0, 0.0], ag[k]))
        q[k] = ctl.xi - v1[k]
        phi_5[k] = ctl.phi[4]
    two_sigma = 2.0 * WASHOUT_DAMPING * omega_w
    _, followed, _ = scipy.signal.lsim(([two_sigma, omega_w ** 2],
                                        [1.0, two_sigma, omega_w ** 2]), ag, t, interp=False)
    a = 2.0 * zeta * omega
    _, ref, _ = scipy.signal.lsim(([1.0], [1.0, a]), omega ** 2 * x1 + ag - followed, t,
                                  interp=False)
    np.testing.assert_allclose(q, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())
    expected = -omega ** 2 * x1 + a * ref + followed
    np.testing.assert_allclose(phi_5, expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    # the filter passes a constant x''_g to g_L (DC gain 1): the isolated part decays
    paper = AdaptiveReferenceController(dt, omega=omega, zeta=zeta, **LITERAL)
    washed = AdaptiveReferenceController(dt, omega=omega, zeta=zeta, washout=omega_w, **LITERAL)
    for k in range(int(round(20.0 / omega_w / dt))):
        paper.update(_meas([0.0] * 3, [0.0] * 3, 1.0))
        washed.update(_meas([0.0] * 3, [0.0] * 3, 1.0))
    assert abs(washed.q) < 0.02 * abs(paper.q)


def test_command_force_26_on_hand_made_inputs():
    """f_c = kappa xi_1 - phi_S^T theta_S_hat, phi_S = (x1, x2, x1', x2', -w^2 x1 + 2 z w q)."""
    dt, omega, zeta, kappa = 1e-3, 2.0, 0.5, 300.0
    theta = np.array([1.0e5, -4.0e4, 20.0, -5.0, 10.0])
    ctl = AdaptiveReferenceController(dt, omega=omega, zeta=zeta, kappa=kappa, gain=1e-30,
                                      theta_0=theta, **LITERAL)
    x, xd, ag = [0.01, 0.02, 0.0], [0.3, -0.1, 0.0], 2.0
    fc = ctl.update(_meas(x, xd, ag))
    # first sample: q = 0, xi = x1'
    phi = np.array([0.01, 0.02, 0.3, -0.1, -omega ** 2 * 0.01])
    assert ctl.xi == 0.3
    np.testing.assert_allclose(ctl.phi, phi)
    assert fc == pytest.approx(kappa * 0.3 - phi @ theta, rel=1e-12)
    # q after one sample: exact ZOH of u = w^2 x1 + ag
    a = 2.0 * zeta * omega
    q = (1.0 - math.exp(-a * dt)) / a * (omega ** 2 * 0.01 + ag)
    fc = ctl.update(_meas(x, xd, ag))
    assert ctl.xi == pytest.approx(0.3 + q, rel=1e-12)
    phi = np.array([0.01, 0.02, 0.3, -0.1, -omega ** 2 * 0.01 + a * q])
    assert fc == pytest.approx(kappa * (0.3 + q) - phi @ theta, rel=1e-9)
    # sign: with theta_S_hat = 0 a floor moving in +x gets a force opposing it (gamma f)
    zero = AdaptiveReferenceController(dt, **LITERAL)
    assert zero.update(_meas([0.0] * 3, [0.2, 0.0, 0.0])) == pytest.approx(1.0e4 * 0.2)
    assert zero.update(_meas([0.0] * 3, [-0.2, 0.0, 0.0])) < 0.0


def test_adaptation_law_23_one_step():
    """theta+ = theta - dt (P phi xi + leakage (theta - prior)), then the projection."""
    dt = 1e-3
    gain = np.array([1e9, 2e9, 3e3, 4e3, 5e3])
    prior = np.array([1.0e6, -6.0e5, 150.0, -40.0, 90.0])
    ctl = AdaptiveReferenceController(dt, gain=gain, leakage=2.0, theta_prior=prior,
                                      theta_min=(-math.inf,) * 5, theta_max=(math.inf,) * 5,
                                      m1_nominal=0.0)
    ctl.update(_meas([0.01, 0.02, 0.0], [0.3, -0.1, 0.0], 1.0))
    phi = np.array([0.01, 0.02, 0.3, -0.1, -0.25 * 0.01])
    expected = -dt * (gain * phi * 0.3 + 2.0 * (0.0 - prior))
    np.testing.assert_allclose(ctl.theta, expected, rtol=1e-12)
    # the default box [0, 2 theta_paper] (sign-wise) clips
    boxed = AdaptiveReferenceController(dt)
    boxed.update(_meas([0.01, 0.02, 0.0], [0.3, -0.1, 0.0], 1.0))
    assert np.all(boxed.theta >= boxed.theta_min) and np.all(boxed.theta <= boxed.theta_max)
    assert boxed.theta[0] == 0.0          # pushed negative, clipped at 0


def _ideal_loop(structure, record, duration, dt=1e-3, **kwargs):
    """Apply f = f_c exactly (ZOH) to ``structure``; return t, xi, f_c, V_S, controller."""
    ad, bd = structure.discretise(dt)
    ctl = AdaptiveReferenceController(dt, **kwargs)
    n = int(round(duration / dt))
    t = np.arange(n) * dt
    ag = record.at(t)
    s = np.zeros(2 * structure.n)
    xi, fc, lyap = np.empty(n), np.empty(n), np.empty(n)
    truth = structure_theta(structure)
    p_inv = np.linalg.inv(ctl.gain)
    m1 = structure.masses[0]
    for k in range(n):
        f = ctl.update(_meas(s[:structure.n], s[structure.n:], ag[k], t=t[k]))
        err = ctl.theta - truth
        xi[k], fc[k] = ctl.xi, f
        lyap[k] = 0.5 * m1 * ctl.xi ** 2 + 0.5 * err @ p_inv @ err       # (19)
        s = ad @ s + bd @ np.array([f, ag[k]])
    return t, xi, fc, lyap, ctl


@pytest.mark.parametrize('structure', [ShearBuilding(),
                                       ShearBuilding([98.3], [125.0], [5.26e5])],
                         ids=['3-dof', '1-dof'])
def test_lyapunov_property_with_ideal_actuator(structure):
    """
    Ideal actuator (f = f_c), the law taken literally: xi_1 -> 0, V_S (19) never grows.

    Measured (3-DOF, El Centro x5): RMS xi over the last second 0.13 % of the first second's;
    V_S(0) - V_S(T) = 0.668 J against kappa * integral xi^2 = 0.693 (3.7 %, the sampling).
    """
    record = gm.el_centro().scaled(time_scale=5)
    t, xi, _, lyap, ctl = _ideal_loop(structure, record, 7.0, **LITERAL)
    first = np.sqrt(np.mean(xi[t < 1.0] ** 2))
    last = np.sqrt(np.mean(xi[t >= 6.0] ** 2))
    assert first > 0.0
    assert last < 0.05 * first
    assert last < 0.01 * first             # measured 0.13 % (3-DOF) and 0.1 % (1-DOF)
    # (24): V_S' = -kappa xi^2 <= 0
    assert lyap.max() <= lyap[0] * (1.0 + 1e-5)
    assert np.max(np.diff(lyap)) <= 1e-5 * lyap[0]
    drop = lyap[0] - lyap[-1]
    assert drop == pytest.approx(ctl.kappa * np.sum(xi ** 2) * 1e-3, rel=0.08)


def test_lyapunov_property_with_the_washout():
    """
    The washout keeps (23) the gradient law of (19): with f = f_c, V_S never grows, xi_1 -> 0.

    Measured (3-DOF, El Centro x5, omega_w 30 rad/s): RMS xi over the last second 6.7 % of
    the first second's.
    """
    record = gm.el_centro().scaled(time_scale=5)
    t, xi, _, lyap, ctl = _ideal_loop(ShearBuilding(), record, 7.0, washout=30.0, **LITERAL)
    first = np.sqrt(np.mean(xi[t < 1.0] ** 2))
    last = np.sqrt(np.mean(xi[t >= 6.0] ** 2))
    assert first > 0.0 and last < 0.1 * first
    assert lyap.max() <= lyap[0] * (1.0 + 1e-5)
    assert np.max(np.diff(lyap)) <= 1e-5 * lyap[0]


#: The Kanai-Tajimi record of config/studies/lab.yaml, played at its own time scale.
KANAI_TAJIMI = {'duration': 30.0, 'omega_g': 15.6, 'zeta_g': 0.6, 'pga': 3.0, 'seed': 0}


def _rms_accel(strategy, record, time_scale, **options):
    """RMS absolute acceleration per floor of ``strategy``, noise-free sensors (m/s^2)."""
    overrides = dict(scenario.scenario_overrides(time_scale=time_scale), **options)
    _, result, _ = scenario.run_scenario(strategy, overrides, record=record)
    return np.sqrt(np.mean(result.abs_acc ** 2, axis=0))


def test_washout_brings_the_adaptive_loop_below_lqg_on_kanai_tajimi_floors_2_3():
    """
    Washout 30 rad/s: the adaptive loop below LQG + inverse at every floor of both records.

    The paper's law is above LQG at floors 2-3 on Kanai-Tajimi; omega_w 30 rad/s brings every
    floor there below LQG and keeps El Centro x5 below it at every floor.

    Measured (RMS / LQG's, floors 1/2/3): Kanai-Tajimi 0.887/1.016/1.038 without, 0.912/
    0.947/0.939 with; El Centro x5 0.719/0.715/0.708 without, 0.678/0.798/0.825 with.
    """
    kanai_tajimi, el_centro = gm.kanai_tajimi(**KANAI_TAJIMI), gm.el_centro()
    for record, time_scale in ((kanai_tajimi, 1.0), (el_centro, 5.0)):
        lqg = _rms_accel('lqg', record, time_scale)
        paper = _rms_accel('adaptive', record, time_scale) / lqg
        washed = _rms_accel('adaptive', record, time_scale, **{'reference.washout': 30.0}) / lqg
        if record is kanai_tajimi:
            assert np.all(paper[1:] > 1.01)
            assert np.all(washed[1:] < 0.96) and washed[0] < 0.95
        else:
            assert np.all(paper < 0.75) and np.all(washed < 0.85)


@pytest.fixture(scope='module')
def strong_record_run():
    """Run the default fully adaptive loop on the paper's damper, 60 s Kanai-Tajimi, pga 5."""
    values = strategies.scenario_values('adaptive', excitation='none')
    _, controller = strategies.build('adaptive', values, 1e-3)
    record = gm.kanai_tajimi(duration=60.0, pga=5.0, seed=0, strong=40.0)
    plant = Plant(ShearBuilding(), dampers.PaperDamper(), record, dt=1e-3)
    return run(plant, controller, 60.0), controller


def test_theta_s_bounded_on_strong_record(strong_record_run):
    """
    60 s strong record, default modifications: theta_S_hat stays bounded, all finite.

    Measured: |f_c| <= 8.1 kN, |f| <= 2.25 kN, theta_S_5 (m1) on a bound 63 % of the time.
    """
    result, controller = strong_record_run
    law = controller.force_law
    theta = np.array([result.telemetry[name] for name in
                      ('theta_S_1', 'theta_S_2', 'theta_S_3', 'theta_S_4', 'theta_S_5')]).T
    assert np.all(np.isfinite(theta))
    assert np.all(theta >= law.theta_min - 1e-9) and np.all(theta <= law.theta_max + 1e-9)
    fc = result.telemetry['force_command']
    assert np.all(np.isfinite(fc)) and np.abs(fc).max() < 2.0e4
    assert result.voltage.min() >= 0.0 and result.voltage.max() <= 2.25
    assert np.all(np.isfinite(result.x)) and np.abs(result.x[:, 0]).max() < 0.02
    assert np.all(np.isfinite(result.telemetry['xi_1']))


@pytest.mark.slow
def test_theta_s_bounded_without_projection_on_strong_record():
    """
    Leakage + augmented error alone (box at +-1e30) keep theta_S_hat bounded over 60 s.

    Measured: max |theta_S_hat| / |theta_S true| about 0.7, 1.0, 0.14, 0.73, 3.6; no
    growth from the first 20 s to the last 20 s.
    """
    values = strategies.scenario_values('adaptive', excitation='none')
    _, controller = strategies.build('adaptive', values, 1e-3)
    controller.force_law = AdaptiveReferenceController(1e-3, theta_min=(-1e30,) * 5,
                                                       theta_max=(1e30,) * 5)
    record = gm.kanai_tajimi(duration=60.0, pga=5.0, seed=0, strong=40.0)
    plant = Plant(ShearBuilding(), dampers.PaperDamper(), record, dt=1e-3)
    result = run(plant, controller, 60.0)
    theta = np.abs(np.array([result.telemetry[f'theta_S_{i}'] for i in range(1, 6)]).T)
    truth = np.abs(np.array(PAPER_THETA_S))
    assert np.all(theta.max(axis=0) < 10.0 * truth)
    early, late = theta[result.t < 20.0].max(axis=0), theta[result.t >= 40.0].max(axis=0)
    assert np.all(late <= early * 1.2)


def test_kappa_at_or_below_three_halves_warns():
    """Warn for kappa <= 3/2 (appendix condition (33)), not above it."""
    with pytest.warns(UserWarning, match='kappa'):
        AdaptiveReferenceController(1e-3, kappa=1.5)
    with pytest.warns(UserWarning, match='kappa'):
        AdaptiveReferenceController(1e-3, kappa=0.1)
    with warnings.catch_warnings():
        warnings.simplefilter('error')
        AdaptiveReferenceController(1e-3, kappa=1.51)


@pytest.mark.parametrize('kwargs, name', [
    ({'dt': 0.0}, 'dt'), ({'omega': 0.0}, 'omega'), ({'omega': math.nan}, 'omega'),
    ({'zeta': -0.7}, 'zeta'), ({'kappa': 0.0}, 'kappa'), ({'kappa': -1e4}, 'kappa'),
    ({'gain': 0.0}, 'gain'), ({'gain': (1.0, 1.0, -1.0, 1.0, 1.0)}, 'gain'),
    ({'gain': np.triu(np.ones((5, 5)))}, 'gain'), ({'gain': np.eye(3)}, 'gain'),
    ({'theta_0': (0.0,) * 4}, 'theta_0'), ({'theta_0': (math.nan,) * 5}, 'theta_0'),
    ({'theta_0': (1e9, 0.0, 0.0, 0.0, 0.0)}, 'theta_0'),          # outside the box
    ({'theta_min': (1.0,) * 5, 'theta_max': (0.0,) * 5}, 'theta_min'),
    ({'leakage': -1.0}, 'leakage'), ({'m1_nominal': -1.0}, 'm1_nominal'),
    ({'force_limit': -1.0}, 'force_limit'), ({'theta_prior': (0.0,) * 3}, 'theta_prior'),
    ({'washout': -1.0}, 'washout'), ({'washout': math.inf}, 'washout'),
])
def test_validation(kwargs, name):
    """Each bad parameter raises ConfigError naming it."""
    kwargs.setdefault('dt', 1e-3)
    with warnings.catch_warnings():
        warnings.simplefilter('ignore')
        with pytest.raises(ConfigError, match=name):
            AdaptiveReferenceController(**kwargs)


def test_infinite_box_disables_projection():
    """theta_min = -inf, theta_max = +inf is accepted (documented as 'no projection')."""
    AdaptiveReferenceController(1e-3, theta_min=(-math.inf,) * 5, theta_max=(math.inf,) * 5)


def test_force_limit_clips_command():
    """force_limit clips |f_c|."""
    ctl = AdaptiveReferenceController(1e-3, force_limit=500.0)
    assert ctl.update(_meas([0.0] * 3, [1.0, 0.0, 0.0])) == 500.0
    assert ctl.update(_meas([0.0] * 3, [-1.0, 0.0, 0.0])) == -500.0


def test_command_limit_clips_into_the_damper_range_and_adapts_as_without():
    """command_limit: f_c in [low, high]; theta_S_hat and the augmented error as without it."""
    sample = _meas([0.01, 0.02, 0.0], [0.3, -0.1, 0.0], 1.0, force=50.0)
    free = AdaptiveReferenceController(1e-3)
    limited = AdaptiveReferenceController(1e-3, command_limit=True)
    assert limited.uses_force_range and not free.uses_force_range
    for step in range(6):
        fc = free.update(sample)
        assert fc > 100.0
        low, high = [(-20.0, 100.0), (fc + 1.0, fc + 2.0), (-math.inf, math.inf)][step % 3]
        assert limited.update(sample, (low, high)) == min(max(fc, low), high)
        np.testing.assert_array_equal(limited.theta, free.theta)
        assert limited.deficiency_error == free.deficiency_error


def test_force_range_is_ignored_without_the_options():
    """The paper-literal law reads no range: a narrow one changes nothing."""
    sample = _meas([0.01, 0.02, 0.0], [0.3, -0.1, 0.0], 1.0, force=50.0)
    a, b = AdaptiveReferenceController(1e-3), AdaptiveReferenceController(1e-3)
    assert a.update(sample) == b.update(sample, (-1.0, 1.0))
    np.testing.assert_array_equal(a.theta, b.theta)


@pytest.mark.parametrize('x1,xd1,theta_1,low,high,held', [
    (0.0, 0.3, 0.0, -20.0, 100.0, True),        # f_c above high, (23) would raise it: held
    (0.0, -0.3, 0.0, -100.0, 20.0, True),       # below low, (23) would lower it: held
    (0.0, 0.3, 0.0, -1e6, 1e6, False),          # inside the range: adapts
    (0.01, -0.1, -1e6, -20.0, 100.0, False)])   # f_c = 9 kN above high, (23) lowers it
def test_anti_windup_holds_theta_only_while_the_command_is_pushed_out_of_range(
        x1, xd1, theta_1, low, high, held):
    """anti_windup: no step of (23) while f_c is beyond the range and (23) pushes further."""
    sample = _meas([x1, 0.0, 0.0], [xd1, 0.0, 0.0], 0.0)
    theta_0 = (theta_1, 0.0, 0.0, 0.0, 0.0)
    free = AdaptiveReferenceController(1e-3, theta_0=theta_0, **LITERAL)
    guarded = AdaptiveReferenceController(1e-3, theta_0=theta_0, anti_windup=True, **LITERAL)
    fc = free.update(sample)
    assert guarded.update(sample, (low, high)) == fc          # the command itself is not clipped
    assert (low <= fc <= high) == (high == 1e6)               # only the third case is inside
    if held:
        np.testing.assert_array_equal(guarded.theta, theta_0)
    else:
        np.testing.assert_array_equal(guarded.theta, free.theta)
        assert np.any(free.theta != theta_0)


@pytest.mark.parametrize('field', ['x', 'xd', 'ground_acc', 'force', 't'])
def test_non_finite_sample_holds_output(field):
    """NaN/inf in any field: last f_c returned, no state touched, counted."""
    ctl = AdaptiveReferenceController(1e-3)
    for k in range(20):
        fc = ctl.update(_meas([0.001, 0.002, 0.003], [0.1, 0.05, 0.0], 1.0, 100.0, k * 1e-3))
    state = (ctl.theta.copy(), ctl.q, ctl.xi, ctl.deficiency_error)
    args = {'x': [0.001, 0.002, 0.003], 'xd': [0.1, 0.05, 0.0], 'ag': 1.0, 'force': 100.0,
            't': 0.02}
    key = {'ground_acc': 'ag'}.get(field, field)
    args[key] = [0.001, math.nan, 0.0] if field in ('x', 'xd') else math.inf
    assert ctl.update(_meas(**args)) == fc
    np.testing.assert_array_equal(ctl.theta, state[0])
    assert (ctl.q, ctl.xi, ctl.deficiency_error) == state[1:]
    assert ctl.rejected == 1
    assert ctl.telemetry()['force_command'] == fc


def test_structure_theta_and_telemetry():
    """structure_theta of the paper's building is PAPER_THETA_S; telemetry names."""
    np.testing.assert_allclose(structure_theta(ShearBuilding()), PAPER_THETA_S)
    ctl = AdaptiveReferenceController(1e-3)
    ctl.update(_meas([0.0] * 3, [0.1, 0.0, 0.0]))
    tel = ctl.telemetry()
    assert set(tel) == {'xi_1', 'force_command', 'theta_S_1', 'theta_S_2', 'theta_S_3',
                        'theta_S_4', 'theta_S_5'}
    assert tel['xi_1'] == 0.1
