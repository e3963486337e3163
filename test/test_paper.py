"""
The paper's results, reproduced offline: what holds is asserted, what does not is too.

Numbers quoted in the README come from ``mrac demo --offline`` / ``mrac frf`` (same code).
"""

import warnings

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from mr_adaptive_control.core import ground_motion as gm
from mr_adaptive_control.core import metrics as met
from mr_adaptive_control.core.dampers import BoucWenDamper, SpencerDamper
from mr_adaptive_control.core.dampers import PAPER_TRUE, PaperDamper, prescribed_stroke_loop
from mr_adaptive_control.core.identifier import AdaptiveIdentifier
from mr_adaptive_control.core.signals import Measurement
from mr_adaptive_control.core.structure import ShearBuilding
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


def test_fig11_holds_whole_with_the_damper_limits(el_centro_runs):
    """
    reference.command_limit: f_c is what the identified damper can give, at no cost.

    Clipped into the forces (14) can command, the adaptive f_c peaks at 706 N on El Centro x5,
    below LQG's (unlimited) 815 N, and the damper follows it (tracking 0.07 vs LQG's 1.26);
    the voltage, hence the response, is the same to rounding. On the 30 s Kanai-Tajimi
    record the command falls from 4.7 kN to 1.45 kN, within the damper's 2.45 kN
    hysteretic force (the issue's ~2.4 kN). anti_windup, measured beside it: it lowers the
    law's peak f_c on El Centro (796 N) but costs floors 2 and 3 ~10 % RMS acceleration, and
    on Kanai-Tajimi the law still asks for 4.4 kN: what makes f_c large there is kappa xi_1,
    not a wound-up theta_S_hat.
    """
    from mr_adaptive_control.bag.series import peak_scaled_difference
    limit = {'reference.command_limit': True}
    _, paper_law, paper = el_centro_runs['adaptive']
    _, limited, capped = run_scenario('adaptive', dict(EL_CENTRO, **limit))
    lqg = el_centro_runs['lqg'][2]
    assert capped['peak_force_command'] < lqg['peak_force_command'] < paper['peak_force_command']
    assert capped['force_tracking_nrmse'] < 0.1 * lqg['force_tracking_nrmse']
    assert np.max(np.abs(limited.voltage - paper_law.voltage)) < 1e-9
    assert np.max(peak_scaled_difference(paper_law.abs_acc, limited.abs_acc)) < 1e-9
    capacity = ((PAPER_TRUE['sigma_a'] + PAPER_TRUE['sigma_0'] * 2.25)
                / (PAPER_TRUE['sigma_0'] * PAPER_TRUE['a_0']))
    assert capacity == pytest.approx(2450.0, rel=0.01)
    kt = {'excitation': 'kanai-tajimi', 'excitation.time_scale': 1.0,
          'excitation.delay': 0.0, 'control_start': 0.0}
    _, _, kt_paper = run_scenario('adaptive', dict(kt), 30.0)
    _, _, kt_capped = run_scenario('adaptive', dict(kt, **limit), 30.0)
    assert kt_paper['peak_force_command'] > 1.5 * capacity
    assert kt_capped['peak_force_command'] <= 1.1 * capacity
    anti_windup = {'reference.anti_windup': True}
    _, _, held = run_scenario('adaptive', dict(EL_CENTRO, **anti_windup))
    assert held['peak_force_command'] < 0.8 * paper['peak_force_command']
    for floor in (1, 2):
        assert held['rms_abs_accel'][floor] > 1.05 * paper['rms_abs_accel'][floor]
    _, _, kt_held = run_scenario('adaptive', dict(kt, **anti_windup), 30.0)
    assert kt_held['peak_force_command'] > 1.5 * capacity


@pytest.mark.slow
def test_fig8_first_mode_peaks_suppressed_higher_modes_not():
    """
    Fig. 8: first-mode peaks fall by > 12 dB; the third mode of floor 3 is amplified.

    The paper says all resonance peaks are suppressed; in the H1 estimate of one 30 s record
    (``mrac frf``) the fully adaptive loop raises the third mode of floor 3 (measured +5 dB),
    which the README reports. Why, and what a floor-1 damper can do: the two tests below.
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


def _peak_changes(freq, h, h_reference, modes):
    """Peak change (dB) in each mode's band (0.8-1.2 f_mode): array (mode, floor)."""
    return np.array([met.peak_db_reduction(freq, h, h_reference, (0.8 * f, 1.2 * f))
                     for f in modes])


def test_fig8_a_floor_1_damper_reaches_the_third_mode_little_and_locking_story_1_raises_it():
    """
    Fig. 8, analytic: what a linear viscous damper c at floor 1 can do to the third mode.

    Mode 3 keeps 7 % of its strain energy in story 1 (mode 1: 62 %), so a floor-1 damper adds
    at most ~6 % damping to it (at c ~ 8.7 kN s/m) against ~29 % to mode 1. Every c from 100 N
    s/m to 20 kN s/m still lowers every peak on every floor (mode 3 on floor 3 by 12 dB at c =
    4.2 kN s/m). Locking story 1 (c -> inf) moves the second mode to the 21.5 Hz of floors 2-3
    on a rigid story 1, inside the third mode's band, where floors 2 and 3 then peak > 10 dB
    above the bare third mode while floor 1 moves with the ground.
    """
    bare = ShearBuilding()
    modes, _ = bare.modal()
    _, shapes = scipy.linalg.eigh(bare.K, bare.M)
    story_1_share = [bare.stiffness[0] * s[0] ** 2 / (s @ bare.K @ s) for s in shapes.T]
    assert story_1_share[2] < 0.1 < 0.5 < story_1_share[0]
    # up to 15.8 kN s/m all three modes stay oscillatory (modal() lists only those)
    added = np.logspace(1.0, 4.2, 161)
    zeta = np.array([ShearBuilding(damping=(bare.damping[0] + c, *bare.damping[1:])).modal()[1]
                     for c in added])
    assert zeta.shape[1] == 3
    print('story-1 share of the strain energy, modes 1/2/3: '
          + '/'.join(f'{share:.3f}' for share in story_1_share))
    best = np.argmax(zeta[:, 2])
    print(f'highest mode-3 damping ratio of a floor-1 viscous damper: {100 * zeta[best, 2]:.2f} % '
          f'at c = {added[best]:.0f} N s/m (mode 1 there {100 * zeta[best, 0]:.1f} %; '
          f'mode 1 at c = {added[-1]:.0f} N s/m: {100 * zeta[-1, 0]:.1f} %)')
    assert 0 < best < added.size - 1
    assert 0.05 < zeta[:, 2].max() < 0.07
    assert zeta[:, 0].max() > 0.25
    grid = np.arange(0.5, 40.0, 0.002)
    h_bare = bare.frf(grid)
    responses = {c: bare.frf(grid, added_damping=c)
                 for c in (100.0, 1000.0, 4200.0, 20000.0, 5e4, 1e5, 1e7)}
    changes = {c: _peak_changes(grid, h, h_bare, modes) for c, h in responses.items()}
    for c, change in changes.items():
        print(f'viscous c = {c:.0f} N s/m, modes 1/2/3 on floors 1/2/3 (dB): '
              + ' | '.join('/'.join(f'{x:+.1f}' for x in mode) for mode in change))
    assert all(np.all(change < -1.0) for c, change in changes.items() if c <= 20000.0)
    assert changes[4200.0][2, 2] < -12.0
    # c = 1e7 N s/m: story 1 locked
    third = (grid >= 0.8 * modes[2]) & (grid <= 1.2 * modes[2])
    upper = ShearBuilding(bare.masses[1:], bare.damping[1:], bare.stiffness[1:])
    locked_peak = grid[third][np.argmax(np.abs(responses[1e7][third, 2]))]
    assert abs(locked_peak - upper.modal()[0][1]) < 0.05
    assert changes[1e7][2, 0] < -10.0 and changes[1e7][2, 1] > 5.0 and changes[1e7][2, 2] > 10.0


def _kanai_tajimi_runs(strategy, seeds):
    """Run ``strategy`` on the 30 s Kanai-Tajimi record of each seed; return the results."""
    kt = {'excitation': 'kanai-tajimi', 'excitation.time_scale': 1.0,
          'excitation.delay': 0.0, 'control_start': 0.0}
    return [run_scenario(strategy, dict(kt), 30.0, record=gm.kanai_tajimi(seed=seed))[1]
            for seed in seeds]


def _h1(results, output='abs_acc'):
    """H1 estimate (freq, H, coherence) from x''_g to ``output`` over the records, in turn."""
    return met.h1_frf(np.concatenate([r.ground_acc for r in results]),
                      np.concatenate([getattr(r, output) for r in results]), fs=1000.0,
                      nperseg=4096)


@pytest.mark.slow
def test_fig8_third_mode_rise_is_the_adaptive_loops_force_not_a_limit_of_the_damper():
    """
    Fig. 8: the third mode's rise on floor 3 comes from the adaptive loop's damper force.

    Measured on the 30 s Kanai-Tajimi record of seeds 0-19. One record (what ``mrac frf``
    uses) gives the rise, but at a bin whose coherence is < 0.5: most of the response there
    is not linear in the ground motion. The 20 records averaged give the linear part: it
    falls on floors 1 and 3. The whole response power there, |H1| / sqrt(coherence), rises:
    the damper force in the band (18.9-28.4 Hz) is 2x passive-on's and almost incoherent with
    the ground. The damper itself can do it: at 0 V every peak on floors 1 and 3 falls.
    Full voltage stiffens story 1 (pre-yield stiffness sigma_a + sigma_0 v), which pulls the
    second mode up into the third mode's band (below 21.5 Hz) and raises its peak there.
    Printed by ``pytest -s test/test_paper.py -k fig8``.
    """
    modes, _ = ShearBuilding().modal()
    runs = {name: _kanai_tajimi_runs(name, range(20))
            for name in ('none', 'passive-off', 'passive-on', 'adaptive')}
    one = {name: _h1(results[:1]) for name, results in runs.items()}
    every = {name: _h1(results) for name, results in runs.items()}
    freq = one['none'][0]
    third = (freq >= 0.8 * modes[2]) & (freq <= 1.2 * modes[2])

    def power(estimate):
        return np.abs(estimate[1]) / np.sqrt(estimate[2])

    def band_force(results):
        _, psd = scipy.signal.welch(np.concatenate([r.force for r in results]), fs=1000.0,
                                    nperseg=4096)
        return np.sqrt(np.sum(psd[third]) * (freq[1] - freq[0]))

    changes = {}
    for name in runs:
        changes[name] = {
            'one record': _peak_changes(freq, one[name][1], one['none'][1], modes),
            '20 records': _peak_changes(freq, every[name][1], every['none'][1], modes),
            'power, 20': _peak_changes(freq, power(every[name]), power(every['none']), modes)}
        for what, change in changes[name].items():
            print(f'{name:12s} {what:10s} modes 1/2/3 on floors 1/2/3 (dB): '
                  + ' | '.join('/'.join(f'{x:+.1f}' for x in mode) for mode in change))
    per_record = {name: [_peak_changes(freq, _h1([run])[1], _h1([bare])[1], modes)[2, 2]
                         for run, bare in zip(runs[name], runs['none'])]
                  for name in ('passive-off', 'adaptive')}
    for name, values in per_record.items():
        print(f'{name}: third mode on floor 3, each record alone (dB): '
              + ' '.join(f'{x:+.1f}' for x in values))
    force = {name: band_force(runs[name]) for name in ('passive-off', 'passive-on', 'adaptive')}
    force_coherence = np.mean(_h1(runs['adaptive'], 'force')[2][third])
    print('damper force RMS in the third mode band (N): '
          + ', '.join(f'{name} {value:.1f}' for name, value in force.items())
          + f'; mean coherence of the adaptive force with the ground there {force_coherence:.2f}')
    adaptive = changes['adaptive']
    # one record: the rise, at a bin where the response is mostly not linear in x''_g
    assert adaptive['one record'][2, 2] > 0.0
    assert np.mean(per_record['adaptive']) > 2.0 and max(per_record['passive-off']) < 0.0
    peak = np.argmax(np.abs(one['adaptive'][1][third, 2]))
    print(f'coherence at the adaptive one-record peak on floor 3 ({freq[third][peak]:.2f} Hz): '
          f'{one["adaptive"][2][third, 2][peak]:.2f}')
    assert one['adaptive'][2][third, 2][peak] < 0.5
    # 20 records: the linear part falls; the response power rises, driven by the force
    assert adaptive['20 records'][2, 0] < -2.0 and adaptive['20 records'][2, 2] < -2.0
    assert adaptive['power, 20'][2, 2] > 2.0
    assert force['adaptive'] > 1.5 * force['passive-on']
    assert force_coherence < 0.3
    # the damper at 0 V lowers every peak on floors 1 and 3
    assert np.all(changes['passive-off']['one record'][:, [0, 2]] < -3.0)
    assert changes['passive-off']['power, 20'][2, 2] < -4.0
    # full voltage: the stiffened second mode peaks in the third mode's band
    on, off = every['passive-on'][1][third, 2], every['passive-off'][1][third, 2]
    assert 20.0 * np.log10(np.abs(on).max() / np.abs(off).max()) > 4.0
    assert 19.0 < freq[third][np.argmax(np.abs(on))] < 21.5
