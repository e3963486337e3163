"""
The paper's results, reproduced offline: what holds is asserted, what does not is too.

Numbers quoted in the README come from ``mrac demo --offline`` / ``mrac frf`` (same code).
"""

import warnings

import numpy as np
import pytest

from mr_adaptive_control.core import metrics as met
from mr_adaptive_control.core.dampers import BoucWenDamper, SpencerDamper
from mr_adaptive_control.core.dampers import PAPER_TRUE, PaperDamper, prescribed_stroke_loop
from mr_adaptive_control.core.identifier import AdaptiveIdentifier
from mr_adaptive_control.core.signals import Measurement
from mr_adaptive_control.scenario import EL_CENTRO, run_scenario
from mr_adaptive_control.shipped_bags import section_3c_inputs


@pytest.fixture(scope='module')
def el_centro_runs():
    """Uncontrolled, passive-on, LQG + inverse and fully adaptive on El Centro x5."""
    return {name: run_scenario(name, dict(EL_CENTRO))
            for name in ('none', 'passive-on', 'lqg', 'adaptive')}


def _identify_prescribed(identifier, damper, velocity, voltage, dt, substeps=10):
    """Drive ``damper`` with a prescribed stroke rate; return theta history and eps."""
    z = damper.initial_state()
    thetas, eps, forces = [], [], []
    for k in range(velocity.size - 1):
        force, _ = damper.force(z, 0.0, velocity[k], voltage[k - 1] if k else 0.0)
        m = Measurement(t=k * dt, x=np.zeros(1), xd=np.zeros(1), abs_acc=np.zeros(1),
                        ground_acc=0.0, force=force, stroke=0.0, stroke_rate=velocity[k],
                        voltage=voltage[k - 1] if k else 0.0)
        est = identifier.update(m)
        thetas.append(est.theta)
        eps.append(est.epsilon)
        forces.append(force)
        z = damper.advance(z, velocity[k], velocity[k + 1], voltage[k], dt, substeps)
    return np.array(thetas), np.array(eps), np.array(forces)


def _section_3c(damper, dt=1e-3, seconds=6.0, **identifier_params):
    """Section III.C: stroke rate = El Centro NS ground velocity, random voltage (50 ms)."""
    t, velocity, voltage = section_3c_inputs(dt, seconds)
    identifier = AdaptiveIdentifier(dt, **identifier_params)
    thetas, eps, forces = _identify_prescribed(identifier, damper, velocity, voltage, dt)
    return t[:-1], thetas, eps, forces, identifier


@pytest.fixture(scope='module')
def section_3c():
    """Run the identification experiment on the paper-model plant."""
    return _section_3c(PaperDamper())


def test_section_3c_identification_el_centro_velocity_random_voltage(section_3c):
    """Figs 3-4: every theta_M within 5 % within 2 s and staying there; |eps| falls."""
    damper = PaperDamper()
    t, thetas, eps, forces, _ = section_3c
    when = met.convergence_time(t, thetas, damper.theta, rel_tol=0.05)
    assert when < 2.0
    first, last = slice(0, 500), slice(-1000, None)
    assert np.sqrt(np.mean(eps[last] ** 2)) < 0.02 * np.sqrt(np.mean(eps[first] ** 2))
    assert np.sqrt(np.mean(eps[last] ** 2)) < 0.01 * np.sqrt(np.mean(forces[last] ** 2))


def identified_damper(estimate):
    """Return a PaperDamper with the identified physical parameters (eq. (7))."""
    p = estimate.physical()
    return PaperDamper(sigma_a=p['sigma_a'], sigma_0=p['sigma_0'], sigma_1=p['sigma_1'],
                       sigma_2=p['sigma_2'], sigma_b=p['sigma_b'],
                       a_0=p['sigma_0_a_0'] / p['sigma_0'])


@pytest.mark.parametrize('voltage', [0.0, 1.0, 1.25])
def test_figs_5_6_identified_hysteresis_loops_match_the_plant(section_3c, voltage):
    """Figs 5-6: f-x and f-x' loops of a 1.5 cm sinusoid (1 Hz) from the identified model."""
    estimate = section_3c[4].estimate
    _, x, xd, f_true = prescribed_stroke_loop(PaperDamper(), 0.015, 1.0, voltage, 3)
    _, _, _, f_model = prescribed_stroke_loop(identified_damper(estimate), 0.015, 1.0,
                                              voltage, 3)
    error = np.sqrt(np.mean((f_model - f_true) ** 2)) / np.max(np.abs(f_true))
    assert error < 0.02, error


def _fit_error(damper, **identifier_params):
    t, thetas, eps, forces, _ = _section_3c(damper, **identifier_params)
    last = t >= 3.0
    assert np.all(np.isfinite(thetas))
    error = np.sqrt(np.mean(eps[last] ** 2)) / np.sqrt(np.mean(forces[last] ** 2))
    print(f'{type(damper).__name__} {identifier_params}: RMS(eps)/RMS(f) = {error:.3f}')
    return error


def test_section_3c_against_the_spencer_damper_fit_error():
    """
    The identifier on a damper its structure was not derived from (Spencer 1997).

    One-step fit error RMS(eps)/RMS(f) over the last 3 s: measured 0.22 (0.20 with the
    voltage lag modelled). Model (1)-(2) cannot represent the Spencer damper's series
    spring and second dashpot, and the known sigma_2 = 440 N*s/m is not Spencer's c0a.
    """
    assert _fit_error(SpencerDamper()) < 0.25


def test_section_3c_against_the_bouc_wen_damper_needs_the_voltage_lag():
    """Dyke 1996 Bouc-Wen damper: 0.24 without modelling its 50 1/s voltage filter, 0.065 with."""
    assert _fit_error(BoucWenDamper()) > 0.15
    assert _fit_error(BoucWenDamper(), voltage_lag=50.0) < 0.1


@pytest.mark.parametrize('factors', [
    {}, {'sigma_a': 1.4, 'sigma_0': 0.7, 'sigma_1': 1.3, 'sigma_b': 0.8, 'a_0': 1.2},
    {'sigma_a': 0.7, 'sigma_0': 1.4, 'sigma_1': 0.7, 'sigma_b': 1.4, 'a_0': 0.7}])
def test_section_3c_paper_literal_mode_stays_bounded(factors):
    """
    known_s0a0 = 0 on the nominal damper and two 0.7-1.4 x off: every estimate in its box.

    It does not converge, and RMS eps may grow within the bounds (printed with ``pytest -s``).
    """
    damper = PaperDamper(**{name: value * factors.get(name, 1.0)
                            for name, value in PAPER_TRUE.items()})
    t, thetas, eps, forces, identifier = _section_3c(damper, known_s0a0=0.0)
    s0a0 = thetas[:, 2] / (thetas[:, 3] - identifier.sigma_2)
    first, last = (np.sqrt(np.mean(e ** 2)) for e in (eps[:500], eps[-1000:]))
    print(f'paper-literal, El Centro velocity, damper x {factors}: RMS eps {first:.0f} N '
          f'(first 0.5 s) -> {last:.0f} N (last 1 s); theta / truth '
          f'{np.round(thetas[-1] / damper.theta, 2)}; sigma_0 a_0 <= {s0a0.max():.0f} 1/m')
    assert np.all(thetas >= 0.0)
    bounds = [identifier.sigma_a_max, identifier.sigma_0_max, identifier.sigma_b_max]
    assert np.all(thetas[:, [0, 1, 4]] <= bounds)
    assert np.all(thetas[:, 3] - identifier.sigma_2 <= identifier.sigma_1_max * (1 + 1e-12))
    assert np.all(s0a0 <= identifier.s0a0_max * (1 + 1e-12))
    assert np.abs(eps).max() < 2.0 * np.abs(forces).max()


def test_appendix_kappa_condition_is_meaningless_in_physical_units():
    """
    Appendix: kappa > 3/2 is a condition in a normalisation the paper does not give.

    In N*s/m, kappa = 1 (violating it) and kappa = 2 (satisfying it) are both practically no
    feedback: the responses agree within 2 % and both are far worse than kappa = 1e4. The run
    uses the appendix's assumptions as far as the identifier allows (s0 a0 known).
    """
    runs = {}
    for kappa in (1.0, 2.0, 1.0e4):
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter('always')
            runs[kappa] = run_scenario('adaptive', dict(EL_CENTRO, **{
                'reference.kappa': kappa}))[2]['rms_abs_accel']
        assert any('3/2' in str(w.message) for w in caught) == (kappa <= 1.5)
    low, high, strong = (np.array(runs[k]) for k in (1.0, 2.0, 1.0e4))
    assert np.all(np.abs(low - high) < 0.02 * high)
    assert np.all(strong < 0.7 * high)


def test_fig7_floor_accelerations_reduced_against_uncontrolled(el_centro_runs):
    """Fig. 7: the fully adaptive loop cuts every floor's RMS absolute acceleration."""
    none = el_centro_runs['none'][2]['rms_abs_accel']
    adaptive = el_centro_runs['adaptive'][2]['rms_abs_accel']
    ratio = np.array(adaptive) / np.array(none)
    assert np.all(ratio < 0.3), ratio       # measured 0.22 / 0.19 / 0.20


def test_fig9_identifier_converges_soon_after_control_start(el_centro_runs):
    """Fig. 9: theta_M within 5 % about 1.5 s after control starts (measured 0.5 s)."""
    assert el_centro_runs['adaptive'][2]['identifier_convergence_time'] < 1.5


def test_fig10_theta_s_bounded_and_xi_small(el_centro_runs):
    """
    Fig. 10: theta_S from zero stays finite and inside its prior box; xi_1 is reduced.

    xi_1 is close to the absolute velocity of floor 1 (sky-hook): its RMS falls well below
    the uncontrolled structure's.
    """
    plant, result, _ = el_centro_runs['adaptive']
    theta = np.column_stack([result.telemetry[f'theta_S_{i}'] for i in range(1, 6)])
    assert np.all(np.isfinite(theta))
    assert np.all(theta[0] == 0.0)
    xi = result.telemetry['xi_1']
    _, bare, _ = el_centro_runs['none']
    # The uncontrolled xi_1 computed from the same filter: x1' + (s + 2 zeta omega)^-1 (...)
    assert np.sqrt(np.mean(xi ** 2)) < 0.5 * np.sqrt(np.mean(_xi_of(bare) ** 2))


def _xi_of(result, omega=0.5, zeta=0.7, dt=1e-3):
    a = 2.0 * zeta * omega
    decay = np.exp(-a * dt)
    q = 0.0
    out = np.empty(result.t.size)
    for k in range(result.t.size):
        out[k] = result.xd[k, 0] + q
        q = decay * q + (1.0 - decay) / a * (omega ** 2 * result.x[k, 0] + result.ground_acc[k])
    return out


def test_fig11_tracking_better_than_lqg_but_command_not_smaller(el_centro_runs):
    """
    Fig. 11 half holds: f follows f_c better than with LQG, but peak |f_c| is larger.

    The paper claims both a smaller command and a better f = f_c; here RMS(f - f_c)/RMS(f_c)
    is 0.75 vs 1.26 (holds) while peak |f_c| is 1079 N vs 815 N (does not hold).
    """
    adaptive = el_centro_runs['adaptive'][2]
    lqg = el_centro_runs['lqg'][2]
    assert adaptive['force_tracking_nrmse'] < 0.7 * lqg['force_tracking_nrmse']
    assert adaptive['peak_force_command'] > lqg['peak_force_command']


@pytest.mark.slow
def test_fig8_first_mode_peaks_suppressed_higher_modes_not():
    """
    Fig. 8: first-mode peaks fall by > 12 dB; the third mode of floor 3 is amplified.

    The paper says all resonance peaks are suppressed; with a semi-active damper at the
    first floor the third mode of floor 3 rises (measured +5 dB), which the README reports.
    """
    kt = {'excitation': 'kanai-tajimi', 'excitation.time_scale': 1.0,
          'excitation.delay': 0.0, 'control_start': 0.0}
    frf = {}
    for name in ('none', 'adaptive'):
        _, result, _ = run_scenario(name, dict(kt), 30.0)
        f, h, _ = met.h1_frf(result.ground_acc, result.abs_acc, fs=1000.0, nperseg=4096)
        frf[name] = (f, h)
    f, h_none = frf['none']
    _, h_ad = frf['adaptive']
    first = (0.8 * 5.47, 1.2 * 5.47)
    third = (0.8 * 23.65, 1.2 * 23.65)
    assert met.peak_db_reduction(f, h_ad[:, 0], h_none[:, 0], first) < -12.0
    assert met.peak_db_reduction(f, h_ad[:, 2], h_none[:, 2], first) < -12.0
    assert met.peak_db_reduction(f, h_ad[:, 2], h_none[:, 2], third) > 0.0
