"""
Adaptive identifier with adaptive observer for the MR damper, eqs. (8)-(13).

Model (3)/(6): f = theta_M^T phi_M with theta_M = (sa, s0, s0 s1 a0, s1 + s2, sb) (4) and
phi_M = (z, z v, -|x'| z, x', x' v) (5). The internal state z is not measured: the observer (9)
z_hat' = x' - (s0 a0)_hat |x'| z_hat - L eps runs on the current estimates, and the parameters
follow the normalised gradient law (12) with the variable gain (13).

Discretisation (the result converges to the continuous laws as dt -> 0 and does not depend on
dt otherwise):

* (13) is solved exactly over a sample with the normalised regressor held: in information form
  d(Gamma^-1)/dt = -lambda1 Gamma^-1 + lambda2 a a^T, so
  Gamma^-1(t+dt) = e^(-lambda1 dt) Gamma^-1 + lambda2 (1 - e^(-lambda1 dt)) / lambda1 a a^T,
  applied as a rank-one (Sherman-Morrison) update: Gamma stays symmetric positive definite.
* (12) is taken implicitly (a posteriori error), theta+ = theta - dt Gamma a eps_N /
  (1 + dt a^T Gamma a): unconditionally stable for any dt, equal to (12) to first order.
* (9) is a linear first-order ODE in z_hat: it is solved exactly from t_k-1 to t_k when
  sample k arrives, with x' taken at the midpoint of the two samples (second order in dt)
  and eps of sample k-1 held.

Safeguards the paper leaves implicit (all documented parameters):

* Regressor scaling: the law runs in the coordinates phi_s = phi / scale, theta_s = theta *
  scale (a change of coordinates, equivalent to Gamma(0) = diag(scale) Gamma_s(0) diag(scale))
  so one scalar Gamma(0) suits entries of very different units.
* Projection onto the assumptions' bounds after each step: sigma_1_hat = theta4 - sigma_2 in
  [sigma_1_min, sigma_1_max] (assumption iii, and sigma_1 > 0 so that s0 a0 = theta3 /
  sigma_1 is defined), (s0 a0)_hat in [s0a0_min, s0a0_max] (assumption ii: g_hat = 1/(s0
  a0)_hat <= g_max), theta1, theta2, theta5 in [0, sigma_a_max], [0, sigma_0_max], [0,
  sigma_b_max] (physical stiffness and viscosity of a damper of bounded size).
* Bounded gain: with lambda1 > 0 and no excitation, (13) grows Gamma like e^(lambda1 t); the
  trace of Gamma_s is capped at ``trace_max`` (scaled down when it would exceed it), so
  Gamma stays bounded through quiet periods and the next excitation is still identified.
* ``known_s0a0`` (default 600 1/m, 0 = unknown as in the paper): when the product s0 a0 is
  known (it is only identifiable through theta3 / (theta4 - sigma_2), i.e. when
  sigma_1 != 0), the model is linear in the remaining
  parameters: f - s2 x' = sa z + s0 z v + s1 (x' - s0a0 |x'| z) + sb x' v, and the same laws
  (12)-(13) run on that regressor with theta3 = s0a0 s1 following from sigma_1. Started
  from zero, the paper-literal identifier (s0 a0 unknown) converges slowly or not at all
  because the observer (9) depends on the estimate of s0 a0; see the README for numbers.
* ``voltage_lag`` (0 = off): the rate (1/s) of a first-order filter applied to the measured
  voltage before it enters the regressor, for dampers whose coil current lags the command.
* ``regression_filter`` (0 = off): the time constant tau (s) of one first-order low-pass
  F = e^(-dt/tau) applied alike to the regressor phi_M and to its target (f - sigma_2 x' with
  ``known_s0a0``, f without), the law (12)-(13) adapting on the filtered error
  theta^T F[phi_M] - F[target]. theta is constant, so the filtered model holds with the same
  theta: the filter costs no bias. It keeps out of the law the noise of a stroke rate that
  is estimated (the state observer's, :mod:`observer`): noise in a regressor biases a
  gradient or least-squares law (errors in variables), the more the larger its share of the
  regressor's power, and the filter removes the share above its corner. The published f_hat
  and epsilon, and the observer (9), stay unfiltered.
* Non-finite samples, and implausible ones (|f| > force_max, |x'| > stroke_rate_max, or x'
  jumping from the last accepted sample faster than stroke_accel_max), are rejected (counted
  in ``rejected``, the gated ones also in ``force_gated``, ``stroke_rate_gated``): the last
  estimate is held and the observer (9) spans the gap to the next accepted sample.
* Bounded step: the output error entering (12) and (9) is clipped to +-epsilon_max, so one
  sample moves theta by at most dt |Gamma a| epsilon_max / norm, whatever its size.

One sample's math is the compiled kernel :func:`identifier_update`, on a flat state vector
that the class's attributes read; :meth:`AdaptiveIdentifier.update` and the compiled closed
loop (:mod:`compiled`) both call it. The module is longer than the other laws' because (8)-(13)
and (9) with their safeguards are one update on one state layout, and the kernels, that
layout and the class reading it stay together.
"""

from dataclasses import dataclass
import math

import numpy as np

from mr_adaptive_control.core import validation as check
from mr_adaptive_control.core.jit import kernel, state_slice, state_value
from mr_adaptive_control.core.signals import (all_finite, SAMPLE_FORCE, SAMPLE_RATE,
                                              SAMPLE_VOLTAGE, SAMPLE_X)

#: Names of the entries of :meth:`DamperEstimate.as_vector`, in order (the /damper/estimate
#: message uses them as its JointState names).
ESTIMATE_FIELDS = ('theta_1', 'theta_2', 'theta_3', 'theta_4', 'theta_5', 'sigma_a', 'sigma_0',
                   'sigma_1', 'sigma_0_a_0', 'sigma_b', 'z_hat', 'f_hat', 'epsilon',
                   'trace_gamma')


@kernel
def sigma_1_hat(theta_4, sigma_2):
    """sigma_1_hat = theta4 - sigma_2 (eq. (7))."""
    return theta_4 - sigma_2


@kernel(error_model='numpy')
def s0a0_hat(theta_3, theta_4, sigma_2):
    """(sigma_0 a_0)_hat = theta3 / sigma_1_hat (eq. (7)); inf or NaN for sigma_1_hat = 0."""
    return theta_3 / sigma_1_hat(theta_4, sigma_2)


@dataclass(frozen=True)
class DamperEstimate:
    """The identifier's output at one sample (SI units; theta as in eq. (7))."""

    theta: np.ndarray
    sigma_2: float
    z_hat: float
    f_hat: float
    epsilon: float
    trace_gamma: float

    @property
    def sigma_1(self):
        """sigma_1_hat = theta4 - sigma_2 (eq. (7))."""
        return float(sigma_1_hat(float(self.theta[3]), float(self.sigma_2)))

    @property
    def s0a0(self):
        """(sigma_0 a_0)_hat = theta3 / sigma_1_hat (eq. (7))."""
        return float(s0a0_hat(float(self.theta[2]), float(self.theta[3]),
                              float(self.sigma_2)))

    def physical(self):
        """Physical parameters recovered from theta via eq. (7)."""
        return {'sigma_a': float(self.theta[0]), 'sigma_0': float(self.theta[1]),
                'sigma_1': self.sigma_1, 'sigma_0_a_0': self.s0a0,
                'sigma_b': float(self.theta[4]), 'sigma_2': self.sigma_2}

    def as_vector(self):
        """Return the values named by :data:`ESTIMATE_FIELDS` (float64)."""
        p = self.physical()
        return np.array([*self.theta, p['sigma_a'], p['sigma_0'], p['sigma_1'],
                         p['sigma_0_a_0'], p['sigma_b'], self.z_hat, self.f_hat,
                         self.epsilon, self.trace_gamma])

    @classmethod
    def from_vector(cls, values, sigma_2):
        """Inverse of :meth:`as_vector` (exact: theta, z_hat, f_hat and eps are stored)."""
        values = np.asarray(values, dtype=float)
        if values.shape != (len(ESTIMATE_FIELDS),):
            raise check.ConfigError(f'estimate must have {len(ESTIMATE_FIELDS)} values '
                                    f'({", ".join(ESTIMATE_FIELDS)}), got {values.shape}')
        return cls(theta=values[:5].copy(), sigma_2=float(sigma_2), z_hat=float(values[10]),
                   f_hat=float(values[11]), epsilon=float(values[12]),
                   trace_gamma=float(values[13]))


# Layout of the identifier's state vector: theta_s, Gamma_s (row-major), z_hat, the filtered
# voltage, the last accepted stroke rate, the rejected and accepted sample counts, the samples
# rejected since the last accepted one, the samples rejected by the force and the stroke-rate
# gates, the filtered regressor phi_M and target of ``regression_filter``, the estimate at the
# last accepted sample in the order of ESTIMATE_FIELDS, then the scratch of one update, which
# holds nothing between samples: the next theta_s and Gamma_s (kept apart until the update is
# known finite), phi_s (then the normalised a), Gamma a, and the next filtered regressor and
# target.
(_THETA_S, _GAMMA_S, _Z_HAT, _VOLTAGE, _LAST_RATE, _REJECTED, _SAMPLES, _GAP, _FORCE_GATED,
 _RATE_GATED, _FILTERED, _ESTIMATE) = (0, 5, 30, 31, 32, 33, 34, 35, 36, 37, 38, 44)
_THETA_NEXT = _ESTIMATE + len(ESTIMATE_FIELDS)
_GAMMA_NEXT, _PHI_S, _GAIN_PHI = _THETA_NEXT + 5, _THETA_NEXT + 30, _THETA_NEXT + 35
_FILTERED_NEXT = _GAIN_PHI + 5
_STATE_SIZE = _FILTERED_NEXT + 6
(_EST_SIGMA_A, _EST_SIGMA_0, _EST_SIGMA_1, _EST_S0A0, _EST_SIGMA_B, _EST_Z_HAT, _EST_F_HAT,
 _EST_EPSILON, _EST_TRACE) = (ESTIMATE_FIELDS.index(name) for name in (
     'sigma_a', 'sigma_0', 'sigma_1', 'sigma_0_a_0', 'sigma_b', 'z_hat', 'f_hat', 'epsilon',
     'trace_gamma'))
# Layout of the parameter vector (0 stands for an option that is off).
(_SCALE, _SIGMA_2, _RHO, _ALPHA, _INFO, _DT, _TRACE_MAX, _OBSERVER_GAIN, _SIGMA_1_MIN,
 _SIGMA_1_MAX, _S0A0_MIN, _KNOWN_S0A0, _VOLTAGE_LAG, _LAG_DECAY, _SIGMA_A_MAX, _SIGMA_0_MAX,
 _SIGMA_B_MAX, _S0A0_MAX, _FORCE_MAX, _STROKE_RATE_MAX, _STROKE_ACCEL_MAX, _EPSILON_MAX,
 _REGRESSION_DECAY) = (0, *range(5, 27))


@kernel(inline='always')
def _gain_times_a(state):
    """Write Gamma a (next Gamma_s, a at _PHI_S) to the state's _GAIN_PHI; return a^T Gamma a."""
    a_ga = 0.0
    for i in range(5):
        ga = 0.0
        for j in range(5):
            ga += state[_GAMMA_NEXT + 5 * i + j] * state[_PHI_S + j]
        state[_GAIN_PHI + i] = ga
    for i in range(5):
        a_ga += state[_PHI_S + i] * state[_GAIN_PHI + i]
    return a_ga


@kernel(error_model='numpy', inline='always')
def _adapt(state, eps, rho, alpha, info, dt, trace_max):
    """
    Eqs. (10)-(13) over one sample, on the state's scratch; return trace(Gamma).

    Reads Gamma_s and phi_s, writes the next Gamma_s and steps the next theta_s (which holds
    theta_s on entry). (13) exactly in information form (a rank-one update of Gamma / alpha),
    then the implicit step of (12) with the new gain; see the module doc. The products are
    loops summed in index order.
    """
    phi_phi = 0.0
    for i in range(5):
        phi_phi += state[_PHI_S + i] * state[_PHI_S + i]
    norm = math.sqrt(rho + phi_phi)                                   # (10)
    for i in range(5):
        state[_PHI_S + i] /= norm                                     # a
    eps_n = eps / norm                                                # (11)
    for i in range(25):
        state[_GAMMA_NEXT + i] = state[_GAMMA_S + i] / alpha
    a_ga = _gain_times_a(state)
    weight = info / (1.0 + info * a_ga)
    for i in range(5):                                                # (13)
        for j in range(5):
            state[_GAMMA_NEXT + 5 * i + j] -= (state[_GAIN_PHI + i]
                                               * state[_GAIN_PHI + j]) * weight
    for i in range(5):
        for j in range(i, 5):
            symmetric = 0.5 * (state[_GAMMA_NEXT + 5 * i + j] + state[_GAMMA_NEXT + 5 * j + i])
            state[_GAMMA_NEXT + 5 * i + j] = symmetric
            state[_GAMMA_NEXT + 5 * j + i] = symmetric
    trace = 0.0
    for i in range(5):
        trace += state[_GAMMA_NEXT + 6 * i]
    if trace > trace_max:
        shrink = trace_max / trace
        for i in range(25):
            state[_GAMMA_NEXT + i] *= shrink
    a_ga = _gain_times_a(state)
    for i in range(5):                                                # (12)
        state[_THETA_NEXT + i] -= dt * state[_GAIN_PHI + i] * eps_n / (1.0 + dt * a_ga)
    return trace


@kernel(inline='always')
def _regressor(z, stroke_rate, voltage, known_s0a0, phi, at):
    """Write phi_M of eq. (5) (or its known-s0a0 form, see the module doc) to phi[at:at + 5]."""
    phi[at] = z
    phi[at + 1] = z * voltage
    if known_s0a0 > 0.0:
        phi[at + 2] = 0.0
        phi[at + 3] = stroke_rate - known_s0a0 * abs(stroke_rate) * z
    else:
        phi[at + 2] = -abs(stroke_rate) * z
        phi[at + 3] = stroke_rate
    phi[at + 4] = stroke_rate * voltage


@kernel
def _project(state, at, p):
    """Keep theta_s = state[at:at + 5] inside the bounds of (ii)-(iii) (module doc), in place."""
    for i in range(5):
        state[at + i] /= p[_SCALE + i]
    state[at] = min(max(state[at], 0.0), p[_SIGMA_A_MAX])
    state[at + 1] = min(max(state[at + 1], 0.0), p[_SIGMA_0_MAX])
    state[at + 4] = min(max(state[at + 4], 0.0), p[_SIGMA_B_MAX])
    if p[_KNOWN_S0A0] > 0.0:
        state[at + 2] = 0.0
        state[at + 3] = min(max(state[at + 3], p[_SIGMA_1_MIN]), p[_SIGMA_1_MAX])
    else:
        sigma_1 = min(max(state[at + 3] - p[_SIGMA_2], p[_SIGMA_1_MIN]), p[_SIGMA_1_MAX])
        state[at + 3] = p[_SIGMA_2] + sigma_1
        state[at + 2] = min(max(state[at + 2], p[_S0A0_MIN] * sigma_1), p[_S0A0_MAX] * sigma_1)
    for i in range(5):
        state[at + i] *= p[_SCALE + i]


@kernel
def _publish_estimate(state, p, f_hat, eps, trace):
    """Write the estimate (ESTIMATE_FIELDS) of the current theta_s and z_hat into the state."""
    est = _ESTIMATE
    for i in range(5):
        state[est + i] = state[_THETA_S + i] / p[_SCALE + i]
    if p[_KNOWN_S0A0] > 0.0:
        # the adapted slot 4 holds sigma_1 (module doc)
        state[est + 3] += p[_SIGMA_2]
        state[est + 2] = p[_KNOWN_S0A0] * (state[est + 3] - p[_SIGMA_2])
    state[est + _EST_SIGMA_A] = state[est]
    state[est + _EST_SIGMA_0] = state[est + 1]
    state[est + _EST_SIGMA_1] = sigma_1_hat(state[est + 3], p[_SIGMA_2])
    state[est + _EST_S0A0] = s0a0_hat(state[est + 2], state[est + 3], p[_SIGMA_2])
    state[est + _EST_SIGMA_B] = state[est + 4]
    state[est + _EST_Z_HAT] = state[_Z_HAT]
    state[est + _EST_F_HAT] = f_hat
    state[est + _EST_EPSILON] = eps
    state[est + _EST_TRACE] = trace


@kernel(inline='always')
def identifier_estimate(state):
    """
    Return (at, z_hat, epsilon, sigma_1_hat) of the estimate in the state.

    theta_M is ``state[at:at + 5]`` (an offset, not a view: no array per sample).
    """
    est = _ESTIMATE
    return est, state[est + _EST_Z_HAT], state[est + _EST_EPSILON], state[est + _EST_SIGMA_1]


@kernel(inline='always')
def identifier_telemetry(state, out, at):
    """Write the estimate (:data:`ESTIMATE_FIELDS`) to out[at:]."""
    for i in range(len(ESTIMATE_FIELDS)):
        out[at + i] = state[_ESTIMATE + i]


@kernel
def _reset(state, p, theta_0, gamma_0):
    """Return the state to theta_0, Gamma(0), z_hat = 0 and no samples."""
    state[:] = 0.0
    theta_s = state[_THETA_S:_THETA_S + 5]
    theta_s[:] = theta_0
    if p[_KNOWN_S0A0] > 0.0:
        theta_s[3] -= p[_SIGMA_2]
    theta_s *= p[_SCALE:_SCALE + 5]
    _project(state, _THETA_S, p)
    state[_GAMMA_S:_GAMMA_S + 25] = gamma_0.ravel()
    _publish_estimate(state, p, 0.0, 0.0, np.trace(gamma_0))


@kernel(error_model='numpy')
def _observer(z_hat, rate_before, rate, s0a0, eps, observer_gain, dt):
    """Eq. (9) from t_k-1 to t_k (module doc): return z_hat at t_k."""
    decay_rate = s0a0 * 0.5 * (abs(rate_before) + abs(rate))
    drive = 0.5 * (rate_before + rate) - observer_gain * eps
    if decay_rate * dt < 1e-12:
        return z_hat + drive * dt
    decay = math.exp(-decay_rate * dt)
    return z_hat * decay + drive / decay_rate * (1.0 - decay)


@kernel
def _reject(state):
    """Count a rejected sample (the estimate is held); return False."""
    state[_REJECTED] += 1.0
    state[_GAP] += 1.0
    return False


@kernel(error_model='numpy')
def identifier_update(state, p, sample):
    """
    Eqs. (8)-(13) and (9) for the sample at t_k, in place on the state; return if accepted.

    Uses the damper's stroke rate x'_k, the voltage applied over [t_k-1, t_k] and the
    measured force f_k. A non-finite sample, one beyond the gates |f_k| <= force_max,
    |x'_k| <= stroke_rate_max and |x'_k - x'_last| <= stroke_accel_max (t_k - t_last) (last:
    the last accepted sample), or one whose update overflows, is rejected: the estimate is
    held and the rejection counted; the observer (9) then spans the gap from the last accepted
    sample to the next one. The output error the law (12) sees (through ``regression_filter``
    when it is on) is clipped to +-epsilon_max, which bounds the step one sample can make.
    """
    rate = sample[SAMPLE_RATE]
    force = sample[SAMPLE_FORCE]
    voltage = sample[SAMPLE_VOLTAGE]
    if not (np.isfinite(rate) and np.isfinite(force) and np.isfinite(voltage)):
        return _reject(state)
    force_gated = abs(force) > p[_FORCE_MAX]
    # a stroke rate beyond the limit, or one that jumped faster than the stroke can accelerate
    # from the last accepted sample (the allowance grows with the samples rejected since)
    rate_gated = abs(rate) > p[_STROKE_RATE_MAX] or (
        state[_SAMPLES] > 0.0 and abs(rate - state[_LAST_RATE])
        > p[_STROKE_ACCEL_MAX] * p[_DT] * (1.0 + state[_GAP]))
    if force_gated or rate_gated:
        state[_FORCE_GATED] += force_gated
        state[_RATE_GATED] += rate_gated
        return _reject(state)
    z_hat = state[_Z_HAT]
    eps_max = p[_EPSILON_MAX]
    if state[_SAMPLES] > 0.0:
        held_eps = min(max(state[_ESTIMATE + _EST_EPSILON], -eps_max), eps_max)
        z_hat = _observer(z_hat, state[_LAST_RATE], rate, state[_ESTIMATE + _EST_S0A0],
                          held_eps, p[_OBSERVER_GAIN], p[_DT] * (1.0 + state[_GAP]))
    regressor_voltage = state[_VOLTAGE] if p[_VOLTAGE_LAG] > 0.0 else voltage
    _regressor(z_hat, rate, regressor_voltage, p[_KNOWN_S0A0], state, _PHI_S)
    f_hat = 0.0                                                       # f_hat = theta^T phi
    for i in range(5):
        f_hat += state[_THETA_S + i] / p[_SCALE + i] * state[_PHI_S + i]
    if p[_KNOWN_S0A0] > 0.0:
        f_hat += p[_SIGMA_2] * rate
    eps = f_hat - force                                               # (8)
    adapted_eps = eps
    decay = p[_REGRESSION_DECAY]
    if decay > 0.0:
        # the law (12)-(13) sees the regressor and its target f - s2 x' (f without known_s0a0)
        # through the same low-pass: theta^T phi = target holds for the filtered signals too
        target = force - p[_SIGMA_2] * rate if p[_KNOWN_S0A0] > 0.0 else force
        target = decay * state[_FILTERED + 5] + (1.0 - decay) * target
        state[_FILTERED_NEXT + 5] = target
        adapted_eps = -target
        for i in range(5):
            value = decay * state[_FILTERED + i] + (1.0 - decay) * state[_PHI_S + i]
            state[_FILTERED_NEXT + i] = value
            state[_PHI_S + i] = value
            adapted_eps += state[_THETA_S + i] / p[_SCALE + i] * value
    for i in range(5):
        state[_THETA_NEXT + i] = state[_THETA_S + i]
        state[_PHI_S + i] /= p[_SCALE + i]
    trace = _adapt(state, min(max(adapted_eps, -eps_max), eps_max), p[_RHO], p[_ALPHA],
                   p[_INFO], p[_DT], p[_TRACE_MAX])
    _project(state, _THETA_NEXT, p)
    if not (np.isfinite(f_hat) and np.isfinite(eps) and np.isfinite(z_hat)
            and all_finite(state, _THETA_NEXT, _THETA_NEXT + 5)
            and all_finite(state, _GAMMA_NEXT, _GAMMA_NEXT + 25)):
        # a finite but huge sample overflowed somewhere: reject it
        return _reject(state)
    for i in range(30):
        state[_THETA_S + i] = state[_THETA_NEXT + i]          # theta_s and Gamma_s
    state[_Z_HAT] = z_hat
    if decay > 0.0:
        for i in range(6):
            state[_FILTERED + i] = state[_FILTERED_NEXT + i]
    _publish_estimate(state, p, f_hat, eps, trace)
    state[_LAST_RATE] = rate
    if p[_VOLTAGE_LAG] > 0.0:
        state[_VOLTAGE] = p[_LAG_DECAY] * state[_VOLTAGE] + (1.0 - p[_LAG_DECAY]) * voltage
    state[_SAMPLES] += 1.0
    state[_GAP] = 0.0
    return True


class AdaptiveIdentifier:
    """
    Adaptive observer/identifier of eqs. (8)-(13) with the safeguards of the module doc.

    Parameters (SI units): ``dt`` sample time; ``sigma_2`` the known viscous coefficient
    (assumption i); ``theta_0`` initial theta_M; ``gamma_0`` initial Gamma_s (scalar, diagonal
    or matrix, in scaled coordinates); ``lambda_1`` >= 0 and 0 <= ``lambda_2`` < 2 of (13);
    ``rho`` > 0 of (10); ``observer_gain`` L with 0 <= L <= 1/sigma_1_max (9);
    ``sigma_1_min``/``sigma_1_max`` bounds on sigma_1_hat; ``s0a0_min`` lower bound on
    (s0 a0)_hat; ``scale`` regressor scales; ``trace_max`` cap on trace(Gamma_s);
    ``known_s0a0``, ``voltage_lag`` and ``regression_filter`` (s) as in the module doc; the
    bounds, gates and error clip
    of :attr:`PARAMETER_HELP`. The defaults are the project's one documented parameter set
    (the identifier node declares them as its ROS parameter defaults).
    """

    #: What the robustness parameters mean (their ROS parameter descriptions). The defaults
    #: derive from the nominal damper (:data:`dampers.PAPER_TRUE`, 0-2.25 V), whose largest
    #: hysteretic force is (sigma_a + sigma_0 v_max) / (sigma_0 a_0) = 2450 N and which gives
    #: 25 kN at 2 m/s and 2.25 V.
    PARAMETER_HELP = {
        'sigma_a_max': 'upper bound of sigma_a_hat = theta_1 (N/m, > 0; projection); default '
                       'about 10 x the nominal 1.3e5',
        'sigma_0_max': 'upper bound of sigma_0_hat = theta_2 (N/(m V), > 0; projection); '
                       'default about 10 x the nominal 6.0e5',
        'sigma_b_max': 'upper bound of sigma_b_hat = theta_5 (N s/(m V), > 0; projection); '
                       'default about 10 x the nominal 4400',
        's0a0_max': 'upper bound of (sigma_0 a_0)_hat (1/m, > s0a0_min; projection of theta_3 '
                    'when known_s0a0 is 0); default 2 x the nominal 600',
        'force_max': 'plausibility gate: a sample with |damper force| above it (N, > 0) is '
                     'rejected and counted, the estimate held; default 2 x what the nominal '
                     'damper gives at v_max and stroke_rate_max',
        'stroke_rate_max': 'plausibility gate: a sample with |stroke rate| above it (m/s, > 0) '
                           'is rejected and counted; default 5 x the fastest shipped run',
        'stroke_accel_max': 'plausibility gate: a sample whose stroke rate differs from the '
                            'last accepted one by more than this times the time between them '
                            '(m/s^2, > 0) is rejected and counted; default 5 g',
        'epsilon_max': 'bounded step: the output error (N, > 0) one sample feeds the law (12) '
                       'and the observer (9) is clipped to +-epsilon_max; default a fifth of '
                       "the nominal damper's 2450 N hysteretic force",
    }

    def __init__(self, dt, sigma_2=440.0, theta_0=(0.0, 0.0, 0.0, 0.0, 0.0), gamma_0=1.0e4,
                 lambda_1=0.5, lambda_2=1.0, rho=1.0, observer_gain=0.0, sigma_1_min=10.0,
                 sigma_1_max=1.0e4, s0a0_min=50.0, scale=(1.0e-3, 1.0e-3, 1.0e-4, 0.1, 0.1),
                 trace_max=1.0e6, known_s0a0=600.0, voltage_lag=0.0, sigma_a_max=1.5e6,
                 sigma_0_max=6.0e6, sigma_b_max=5.0e4, s0a0_max=1.2e3, force_max=5.0e4,
                 stroke_rate_max=2.0, stroke_accel_max=50.0, epsilon_max=500.0,
                 regression_filter=0.0):
        self.dt = check.positive('dt', dt)
        self.sigma_2 = check.non_negative('sigma_2', sigma_2)
        self.scale = check.positive_array('scale', scale, (5,))
        self.theta_0 = check.finite_array('theta_0', theta_0, (5,))
        self.gamma_0 = check.positive_definite('gamma_0', gamma_0, 5)
        self.lambda_1 = check.non_negative('lambda_1', lambda_1)
        self.lambda_2 = check.in_range('lambda_2', lambda_2, 0.0, 2.0, high_open=True)
        self.rho = check.positive('rho', rho)
        self.sigma_1_min = check.positive('sigma_1_min', sigma_1_min)
        self.sigma_1_max = check.positive('sigma_1_max', sigma_1_max)
        if self.sigma_1_max <= self.sigma_1_min:
            raise check.ConfigError('sigma_1_max must be > sigma_1_min, got '
                                    f'{sigma_1_max!r} <= {sigma_1_min!r}')
        self.observer_gain = check.in_range('observer_gain', observer_gain, 0.0,
                                            1.0 / self.sigma_1_max)
        self.s0a0_min = check.positive('s0a0_min', s0a0_min)
        self.s0a0_max = check.positive('s0a0_max', s0a0_max)
        if self.s0a0_max <= self.s0a0_min:
            raise check.ConfigError('s0a0_max must be > s0a0_min, got '
                                    f'{s0a0_max!r} <= {s0a0_min!r}')
        self.sigma_a_max = check.positive('sigma_a_max', sigma_a_max)
        self.sigma_0_max = check.positive('sigma_0_max', sigma_0_max)
        self.sigma_b_max = check.positive('sigma_b_max', sigma_b_max)
        self.force_max = check.positive('force_max', force_max)
        self.stroke_rate_max = check.positive('stroke_rate_max', stroke_rate_max)
        self.stroke_accel_max = check.positive('stroke_accel_max', stroke_accel_max)
        self.epsilon_max = check.positive('epsilon_max', epsilon_max)
        self.trace_max = check.positive('trace_max', trace_max)
        if np.trace(self.gamma_0) > self.trace_max:
            raise check.ConfigError('trace of gamma_0 must be <= trace_max')
        # 0 switches either option off (a ROS parameter cannot be None).
        known_s0a0 = check.non_negative('known_s0a0', known_s0a0)
        self.known_s0a0 = known_s0a0 or None
        voltage_lag = check.non_negative('voltage_lag', voltage_lag)
        self.voltage_lag = voltage_lag or None
        # Forgetting factor and information weight of the exact solution of (13).
        alpha = math.exp(-self.lambda_1 * self.dt)
        info = (self.lambda_2 * self.dt if self.lambda_1 == 0.0 else
                self.lambda_2 * (1.0 - alpha) / self.lambda_1)
        lag_decay = math.exp(-voltage_lag * self.dt) if voltage_lag else 0.0
        self.regression_filter = check.non_negative('regression_filter', regression_filter)
        regression_decay = (math.exp(-self.dt / self.regression_filter)
                            if self.regression_filter > 0.0 else 0.0)
        self._params = np.array([
            *self.scale, self.sigma_2, self.rho, alpha, info, self.dt, self.trace_max,
            self.observer_gain, self.sigma_1_min, self.sigma_1_max, self.s0a0_min, known_s0a0,
            voltage_lag, lag_decay, self.sigma_a_max, self.sigma_0_max, self.sigma_b_max,
            self.s0a0_max, self.force_max, self.stroke_rate_max, self.stroke_accel_max,
            self.epsilon_max, regression_decay])
        self._state = np.zeros(_STATE_SIZE)
        self.reset()
        # load the kernels (from numba's cache) now, not at the first sample of a real-time run
        identifier_update(self._state.copy(), self._params, np.zeros(SAMPLE_X + 3))
        identifier_telemetry(self._state, np.empty(len(ESTIMATE_FIELDS)), 0)
        self.estimate.physical()

    def reset(self):
        """Return to theta_0, Gamma(0), z_hat = 0."""
        _reset(self._state, self._params, np.ascontiguousarray(self.theta_0),
               np.ascontiguousarray(self.gamma_0))
        self._estimate = None

    theta_s = state_slice(
        _THETA_S, _THETA_S + 5, 'Return theta in the scaled coordinates the law runs in (a copy).')

    @property
    def gamma_s(self):
        """Return Gamma_s, the gain of (12)-(13) in scaled coordinates (a copy)."""
        return self._state[_GAMMA_S:_GAMMA_S + 25].reshape(5, 5).copy()

    z_hat = state_value(
        _Z_HAT, float, 'Return the observer state at the last accepted sample (m).')

    voltage_state = state_value(
        _VOLTAGE, float,
        'Return the filtered voltage of ``voltage_lag`` (V; 0 when the filter is off).')

    rejected = state_value(_REJECTED, int, 'Return the number of rejected samples.')

    force_gated = state_value(
        _FORCE_GATED, int, 'Return the number of samples rejected for |f| > force_max.')

    stroke_rate_gated = state_value(
        _RATE_GATED, int,
        "Return the number of samples rejected for |x'| > stroke_rate_max or a jump of x' "
        'beyond stroke_accel_max.')

    samples = state_value(_SAMPLES, int, 'Return the number of accepted samples.')

    theta = state_slice(
        _ESTIMATE, _ESTIMATE + 5, 'Return the current theta_M (eq. (7)) in physical units.')

    @property
    def estimate(self):
        """Return the :class:`DamperEstimate` at the last accepted sample (held after)."""
        # made when first asked for after a change, so rejected samples return the same object
        if self._estimate is None or self._estimate_samples != self._state[_SAMPLES]:
            est = self._state[_ESTIMATE:]
            values = est.tolist()
            self._estimate = DamperEstimate(
                theta=est[:5].copy(), sigma_2=self.sigma_2, z_hat=values[_EST_Z_HAT],
                f_hat=values[_EST_F_HAT], epsilon=values[_EST_EPSILON],
                trace_gamma=values[_EST_TRACE])
            self._estimate_samples = self._state[_SAMPLES]
        return self._estimate

    def regressor(self, z, stroke_rate, voltage):
        """phi_M of eq. (5) (or its known-s0a0 form, see the module doc)."""
        phi = np.empty(5)
        _regressor(float(z), float(stroke_rate), float(voltage), self._params[_KNOWN_S0A0],
                   phi, 0)
        return phi

    def update(self, measurement):
        """
        Process the sample at t_k; return the :class:`DamperEstimate` at t_k.

        Uses the damper's stroke rate x'_k, the voltage applied over [t_k-1, t_k] and the
        measured force f_k; z_hat is propagated to t_k when the next sample arrives. A
        non-finite sample, or one whose update overflows, is rejected (counted in
        ``rejected``): the state is untouched and the last estimate held.
        """
        identifier_update(self._state, self._params, measurement.vector)
        return self.estimate

    def telemetry(self):
        """Return the current estimate as named floats (:data:`ESTIMATE_FIELDS`)."""
        out = np.empty(len(ESTIMATE_FIELDS))
        identifier_telemetry(self._state, out, 0)
        return dict(zip(ESTIMATE_FIELDS, out.tolist()))
