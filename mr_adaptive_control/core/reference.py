"""
Adaptive reference (model-following) controller for the structure, eqs. (16)-(26).

The first floor should follow the reference dynamics (16)
x1'' + 2 zeta omega x1' + omega^2 x1 = -x''_g. With the filter state q = (s + 2 zeta omega)^-1
(omega^2 x1 + x''_g), the sliding variable (18) is xi_1 = x1' + q, the regressor of (19) is
phi_S = (x1, x2, x1', x2', x''_g - s/(s + 2 zeta omega)(omega^2 x1 + x''_g)) whose last entry is
-omega^2 x1 + 2 zeta omega q, and theta_S = (k1 + k2, -k2, c1 + c2, -c2, m1). The command force
is (26) f_c = kappa xi_1 - phi_S^T theta_S_hat, adapted by (23) theta_S_hat' = -P phi_S xi_1.

Discretisation: q is the exact zero-order-hold solution of its filter; (23) is integrated with
the signals held over a sample (exact for held signals).

Ground-motion washout (``washout`` = omega_w > 0; 0 is the paper's (16)): floor 1 is isolated
only from the ground acceleration above omega_w and follows the rest. The measured x''_g is
split into a low-passed part g_L = (sqrt2 omega_w s + omega_w^2) / (s^2 + sqrt2 omega_w s +
omega_w^2) x''_g (Butterworth) and the high-passed rest x''_g - g_L, which replaces x''_g on the
right of (16): x1'' + 2 zeta omega x1' + omega^2 x1 = -(x''_g - g_L). Below its first natural
frequency the structure moves with the ground as one body, and isolating floor 1 there would
ask the damper's stroke to carry the ground displacement: on a record with a large
low-frequency ground velocity, q holds that velocity and sets the sign of xi_1, and so the
damper's switching, whatever the structure does. A constant offset of the measured x''_g goes
to g_L too (the filter's gain at 0 is 1) instead of building up in q. The filter becomes
q = (s + 2 zeta omega)^-1 (omega^2 x1 + x''_g - g_L), and m1 xi_1' = -phi_S^T theta_S - f holds
with the regressor's last entry -omega^2 x1 + 2 zeta omega q + g_L, so (23) is the same
gradient law (the Lyapunov function (19) is unchanged). g_L is the exact zero-order-hold
solution of its filter for the held x''_g.

A semi-active damper delivers f != f_c (it only dissipates and saturates), and (23) assumes
f = f_c. Modifications (documented parameters; set them to zero/None for the paper-literal law):

* Augmented error (Karason & Annaswamy 1994, adaptive control with input constraints): the
  tracking error that the force deficiency f - f_c causes through m1 xi' = -kappa xi - (f - f_c)
  is simulated with the nominal ``m1_nominal`` and subtracted from xi_1 before adapting, so
  theta_S_hat does not wind up on what the damper could not deliver.
* sigma-modification (leakage) ``leakage`` (1/s) pulling theta_S_hat towards ``theta_prior``.
* Projection onto the box [theta_min, theta_max] after each step (use +-inf to disable).
* The damper's limits (``command_limit``, ``anti_windup``; off by default, the paper-literal
  law). In the fully adaptive loop the identified damper (the identifier's estimate and the
  inverse (14), :func:`inverse.force_range`) can give only forces in [low, high] over the next
  sample. ``command_limit`` clips f_c into that range: the command then says what the damper
  is asked for; the voltage is the same (the inverse clips v into [0, v_max], which is the
  same range), and the augmented error keeps seeing the law's own f_c. ``anti_windup`` holds
  theta_S_hat (no step of (23)) while the law's f_c is beyond the range and (23) would move
  it further out (the error's sign, since f_c rises by dt phi^T P phi e): conditional
  adaptation, which stops theta_S_hat adapting towards forces the damper cannot produce.

``kappa`` carries units of N*s/m; the appendix's condition kappa > 3/2 holds in its
normalisation only: a warning is issued below it (it is practically no feedback here).

One sample's math is the compiled kernel :func:`reference_update`, on a flat state vector
that the class's attributes read; the class's ``update`` and the compiled closed loop
(:mod:`compiled`) both call it.
"""

import math
import warnings

import numpy as np

from mr_adaptive_control.core import validation as check
from mr_adaptive_control.core.jit import kernel, state_slice, state_value
from mr_adaptive_control.core.signals import (all_finite, finite_sample, sample_floors,
                                              SAMPLE_FORCE, SAMPLE_GROUND, SAMPLE_X)

THETA_S_NAMES = ('theta_S_1', 'theta_S_2', 'theta_S_3', 'theta_S_4', 'theta_S_5')
#: theta_S of the paper's nominal structure (k1+k2, -k2, c1+c2, -c2, m1): the prior that sets
#: the default projection box [0, 2 theta] (sign-wise) and the nominal m1.
PAPER_THETA_S = (5.26e5 + 6.84e5, -6.84e5, 125.0 + 50.0, -50.0, 98.3)


def prior_box(theta_nominal, factor=2.0):
    """Return (theta_min, theta_max): [0, factor theta] sign-wise around a nominal theta_S."""
    return (tuple(min(0.0, factor * v) for v in theta_nominal),
            tuple(max(0.0, factor * v) for v in theta_nominal))


DEFAULT_THETA_MIN, DEFAULT_THETA_MAX = prior_box(PAPER_THETA_S)


def structure_theta(structure):
    """Return the true theta_S of a ShearBuilding: (k1+k2, -k2, c1+c2, -c2, m1)."""
    k, c, m = structure.stiffness, structure.damping, structure.masses
    k2 = k[1] if structure.n > 1 else 0.0
    c2 = c[1] if structure.n > 1 else 0.0
    return np.array([k[0] + k2, -k2, c[0] + c2, -c2, m[0]])


# Layout of the controller's state vector, whose last entries are the scratch of one update
# (the next theta_S_hat and phi_S, kept apart until the update is known finite; they hold
# nothing between samples), and of its parameter vector (0 stands for an option that is off).
# _FORCE_COMMAND is the f_c sent, _COMMAND the law's own (before command_limit); _WASHOUT the
# state w = (z, z') of g_L's filter (washout_matrices).
(_THETA, _Q, _DEFICIENCY, _XI, _FORCE_COMMAND, _PHI, _REJECTED, _COMMAND, _WASHOUT,
 _THETA_NEXT, _PHI_NEXT) = (0, 5, 6, 7, 8, 9, 14, 15, 16, 18, 23)
_STATE_SIZE = 28
(_OMEGA, _ZETA, _KAPPA, _GAIN, _DT, _LEAKAGE, _PRIOR, _LOW, _HIGH, _M1_NOMINAL, _FORCE_LIMIT,
 _Q_DECAY, _Q_INPUT, _E_DECAY, _E_INPUT, _COMMAND_LIMIT, _ANTI_WINDUP, _WASHOUT_ON,
 _WASHOUT_DECAY, _WASHOUT_INPUT, _WASHOUT_OUTPUT) = (
    0, 1, 2, 3, 28, 29, 30, 35, 40, 45, 46, 47, 48, 49, 50, 51, 52, 53, 54, 58, 60)
#: Names of :func:`reference_telemetry`'s values, in order.
TELEMETRY_NAMES = ('xi_1', 'force_command', *THETA_S_NAMES)
#: Damping ratio of the washout's filter (Butterworth: maximally flat).
WASHOUT_DAMPING = 1.0 / math.sqrt(2.0)


def washout_matrices(omega_w, dt):
    """
    Return (A_d, b_d, c) of g_L's filter (module doc), exact zero-order hold at ``dt``.

    The state w = (z, z') of z'' + sqrt2 omega_w z' + omega_w^2 z = x''_g, g_L = c^T w with
    c = (omega_w^2, sqrt2 omega_w); A_d = e^(A dt) in closed form (the poles -sigma +- j w_d),
    b_d = A^-1 (A_d - I) (0, 1).
    """
    sigma = WASHOUT_DAMPING * omega_w
    damped = omega_w * math.sqrt(1.0 - WASHOUT_DAMPING ** 2)
    a = np.array([[0.0, 1.0], [-omega_w ** 2, -2.0 * sigma]])
    decay = math.exp(-sigma * dt) * (math.cos(damped * dt) * np.eye(2)
                                     + math.sin(damped * dt) / damped * (a + sigma * np.eye(2)))
    b_d = np.linalg.solve(a, (decay - np.eye(2)) @ np.array([0.0, 1.0]))
    return decay, b_d, np.array([omega_w ** 2, 2.0 * sigma])


@kernel(inline='always')
def _adapt(state, p, error):
    """
    (23) with leakage over one sample, projected on the box: the next theta_S_hat.

    Reads theta_S_hat and the next phi_S from the state, writes the next theta_S_hat
    (P phi_S a loop summed in index order).
    """
    dt, leakage = p[_DT], p[_LEAKAGE]
    for i in range(5):
        gain_phi = 0.0
        for j in range(5):
            gain_phi += p[_GAIN + 5 * i + j] * state[_PHI_NEXT + j]
        theta = state[_THETA + i]
        value = theta - dt * (gain_phi * error + leakage * (theta - p[_PRIOR + i]))   # (23)
        state[_THETA_NEXT + i] = min(max(value, p[_LOW + i]), p[_HIGH + i])


@kernel(error_model='numpy')
def reference_update(state, p, sample, low, high):
    """
    Return f_c (N) for the sample at t_k and adapt theta_S_hat over [t_k, t_k+1], in place.

    Eqs. (18), (26), (23) with the augmented error, leakage, projection, force limit and the
    damper's limits of the module doc: [low, high] (N) is the force range the damper can give
    over the next sample ((-inf, inf) when unknown; read only by the options that use it). A
    non-finite sample, or one whose update overflows, is rejected (counted) and the last f_c
    returned, the state untouched (but for the scratch).
    """
    if not finite_sample(sample):
        state[_REJECTED] += 1.0
        return state[_FORCE_COMMAND]
    n = sample_floors(sample)
    x1, v1 = sample[SAMPLE_X], sample[SAMPLE_X + n]
    x2, v2 = (sample[SAMPLE_X + 1], sample[SAMPLE_X + n + 1]) if n > 1 else (0.0, 0.0)
    w2 = p[_OMEGA] * p[_OMEGA]
    a = 2.0 * p[_ZETA] * p[_OMEGA]
    q = state[_Q]
    ground = sample[SAMPLE_GROUND]
    isolated = ground                   # the part of x''_g floor 1 is isolated from
    washout = p[_WASHOUT_ON] > 0.0
    followed = z_next = dz_next = 0.0
    if washout:
        z, dz = state[_WASHOUT], state[_WASHOUT + 1]
        followed = p[_WASHOUT_OUTPUT] * z + p[_WASHOUT_OUTPUT + 1] * dz       # g_L
        isolated = ground - followed
        z_next = (p[_WASHOUT_DECAY] * z + p[_WASHOUT_DECAY + 1] * dz
                  + p[_WASHOUT_INPUT] * ground)
        dz_next = (p[_WASHOUT_DECAY + 2] * z + p[_WASHOUT_DECAY + 3] * dz
                   + p[_WASHOUT_INPUT + 1] * ground)
    deficiency_error = state[_DEFICIENCY]
    if p[_M1_NOMINAL] > 0.0:
        # The delivered force of sample k answers the command of sample k-1.
        deficiency_error = (p[_E_DECAY] * deficiency_error
                            - p[_E_INPUT] * (sample[SAMPLE_FORCE] - state[_COMMAND]))
    xi = v1 + q                                                       # (18)
    phi = _PHI_NEXT
    state[phi] = x1
    state[phi + 1] = x2
    state[phi + 2] = v1
    state[phi + 3] = v2
    state[phi + 4] = -w2 * x1 + a * q
    if washout:
        state[phi + 4] += followed
    phi_theta = 0.0
    for i in range(5):
        phi_theta += state[phi + i] * state[_THETA + i]
    fc = p[_KAPPA] * xi - phi_theta                                   # (26)
    if p[_FORCE_LIMIT] > 0.0:
        fc = min(max(fc, -p[_FORCE_LIMIT]), p[_FORCE_LIMIT])
    command = fc
    if p[_COMMAND_LIMIT] > 0.0:
        fc = min(max(fc, low), high)
    error = xi - deficiency_error
    if p[_ANTI_WINDUP] > 0.0 and ((command > high and error > 0.0)
                                  or (command < low and error < 0.0)):
        for i in range(5):
            state[_THETA_NEXT + i] = state[_THETA + i]
    else:
        _adapt(state, p, error)
    q = p[_Q_DECAY] * q + p[_Q_INPUT] * (w2 * x1 + isolated)
    if not (np.isfinite(fc) and np.isfinite(q) and np.isfinite(deficiency_error)
            and all_finite(state, _THETA_NEXT, _THETA_NEXT + 5)):
        state[_REJECTED] += 1.0
        return state[_FORCE_COMMAND]
    if washout:
        if not (np.isfinite(z_next) and np.isfinite(dz_next)):
            state[_REJECTED] += 1.0
            return state[_FORCE_COMMAND]
        state[_WASHOUT] = z_next
        state[_WASHOUT + 1] = dz_next
    for i in range(5):
        state[_THETA + i] = state[_THETA_NEXT + i]
        state[_PHI + i] = state[phi + i]
    state[_Q] = q
    state[_DEFICIENCY] = deficiency_error
    state[_XI] = xi
    state[_FORCE_COMMAND] = fc
    state[_COMMAND] = command
    return fc


@kernel(inline='always')
def reference_telemetry(state, out):
    """Write xi_1, f_c and theta_S_hat (:data:`TELEMETRY_NAMES`) to out[:7]."""
    out[0] = state[_XI]
    out[1] = state[_FORCE_COMMAND]
    for i in range(5):
        out[2 + i] = state[_THETA + i]


class AdaptiveReferenceController:
    """
    Eqs. (16)-(26) with the modifications of the module doc.

    Parameters (SI): ``dt`` sample time; ``omega`` (rad/s) and ``zeta`` of (16); ``kappa``
    (N*s/m) > 0; ``washout`` omega_w (rad/s) of the module doc's ground-motion washout (0:
    off, the paper's (16)); ``gain`` P (scalar, diagonal or 5x5, positive definite);
    ``theta_0`` initial theta_S_hat (the paper's zeros by default); ``theta_min``/
    ``theta_max`` projection box (default [0, 2 theta] of the paper's nominal structure,
    sign-wise); ``leakage`` >= 0 (1/s); ``theta_prior`` leakage target; ``m1_nominal`` (kg)
    for the augmented error (0: off); ``force_limit`` (N): |f_c| is clipped to it (0: no
    clip); ``command_limit`` and ``anti_windup`` (bool) the damper's limits of the module doc.
    The defaults are the project's one documented parameter set; 0 switches an option off
    because a ROS parameter cannot be None.
    """

    def __init__(self, dt, omega=0.5, zeta=0.7, kappa=1.0e4,
                 gain=(1.0e11, 1.0e11, 1.0e5, 1.0e5, 1.0e5), theta_0=(0.0,) * 5,
                 theta_min=DEFAULT_THETA_MIN, theta_max=DEFAULT_THETA_MAX, leakage=1.0,
                 theta_prior=(0.0,) * 5, m1_nominal=PAPER_THETA_S[4], force_limit=0.0,
                 command_limit=False, anti_windup=False, washout=0.0):
        self.dt = check.positive('dt', dt)
        self.omega = check.positive('omega', omega)
        self.zeta = check.positive('zeta', zeta)
        self.kappa = check.positive('kappa', kappa)
        if self.kappa <= 1.5:
            warnings.warn(f'kappa = {self.kappa} <= 3/2 breaks the appendix stability '
                          'condition (33)', stacklevel=2)
        self.gain = check.positive_definite('gain', gain, 5)
        self.theta_0 = check.finite_array('theta_0', theta_0, (5,))
        self.theta_min = check.bound_array('theta_min', theta_min, (5,))
        self.theta_max = check.bound_array('theta_max', theta_max, (5,))
        if np.any(self.theta_min > self.theta_max):
            raise check.ConfigError('theta_min must be <= theta_max everywhere')
        if np.any(self.theta_0 < self.theta_min) or np.any(self.theta_0 > self.theta_max):
            raise check.ConfigError('theta_0 must lie inside [theta_min, theta_max]')
        self.leakage = check.non_negative('leakage', leakage)
        self.theta_prior = check.finite_array('theta_prior', theta_prior, (5,))
        self.m1_nominal = check.non_negative('m1_nominal', m1_nominal) or None
        self.force_limit = check.non_negative('force_limit', force_limit) or None
        self.command_limit = check.boolean('command_limit', command_limit)
        self.anti_windup = check.boolean('anti_windup', anti_windup)
        self.washout = check.non_negative('washout', washout)
        washout_filter = ((np.zeros((2, 2)), np.zeros(2), np.zeros(2)) if self.washout == 0.0
                          else washout_matrices(self.washout, self.dt))
        a = 2.0 * self.zeta * self.omega
        q_decay = math.exp(-a * self.dt)
        e_decay = e_input = 0.0
        if self.m1_nominal is not None:
            b = self.kappa / self.m1_nominal
            e_decay = math.exp(-b * self.dt)
            e_input = (1.0 - e_decay) / self.kappa
        self._params = np.concatenate([
            (self.omega, self.zeta, self.kappa), self.gain.ravel(), (self.dt, self.leakage),
            self.theta_prior, self.theta_min, self.theta_max,
            (self.m1_nominal or 0.0, self.force_limit or 0.0, q_decay, (1.0 - q_decay) / a,
             e_decay, e_input, float(self.command_limit), float(self.anti_windup),
             self.washout), *(m.ravel() for m in washout_filter)])
        self._state = np.zeros(_STATE_SIZE)
        self.reset()
        # load the kernels (from numba's cache) now, not at the first sample of a real-time run
        reference_update(self._state.copy(), self._params, np.zeros(SAMPLE_X + 3), -np.inf,
                         np.inf)
        reference_telemetry(self._state, np.empty(len(TELEMETRY_NAMES)))

    def reset(self):
        """Zero filter states, theta_S_hat = theta_0."""
        self._state[:] = 0.0
        self._state[_THETA:_THETA + 5] = np.clip(self.theta_0, self.theta_min, self.theta_max)

    theta = state_slice(_THETA, _THETA + 5, 'Return theta_S_hat (a copy).')

    phi = state_slice(_PHI, _PHI + 5, 'Return phi_S of the last accepted sample (a copy).')

    q = state_value(_Q, float, 'Return the filter state q of (18).')

    deficiency_error = state_value(
        _DEFICIENCY, float, "Return the augmented error's state (module doc).")

    xi = state_value(
        _XI, float, 'Return the sliding variable xi_1 (18) of the last accepted sample.')

    force_command = state_value(_FORCE_COMMAND, float, 'Return the last f_c (N).')

    rejected = state_value(_REJECTED, int, 'Return the number of rejected samples.')

    #: its sample is the one its controllers read (through an observer, the estimate)
    FILTERS_SENSORS = False

    @property
    def uses_force_range(self):
        """Return whether :meth:`update` reads the damper's force range (module doc)."""
        return self.command_limit or self.anti_windup

    def update(self, measurement, force_range=(-math.inf, math.inf)):
        """
        Return f_c (N) for the sample at t_k and adapt theta_S_hat over [t_k, t_k+1].

        ``measurement.force`` (the delivered f at t_k) drives the augmented error when enabled;
        ``force_range`` (low, high) is what the damper can give (module doc). A non-finite
        sample, or one so large that the update overflows, is rejected (counted in
        ``rejected``) and the last f_c held, the state untouched.
        """
        low, high = force_range
        return float(reference_update(self._state, self._params, measurement.vector,
                                      float(low), float(high)))

    def telemetry(self):
        """xi_1, f_c and theta_S_hat after the last update."""
        out = np.empty(len(TELEMETRY_NAMES))
        reference_telemetry(self._state, out)
        return dict(zip(TELEMETRY_NAMES, out.tolist()))
