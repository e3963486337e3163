"""
LQG command force (section V.C) and the clipped-optimal law of Dyke et al. (1996).

:class:`LQGForceCommand` is a discrete-time LQG regulator designed at the sample time on a
*nominal* :class:`~mr_adaptive_control.core.structure.ShearBuilding`, which may differ from the
plant's true structure. Its output is the command damper force f_c (N); turning it into a
voltage is left to a force-tracking law such as :class:`ClippedOptimalController` or an inverse
damper model.

Design model (exact zero-order-hold discretisation of eq. (15) at ``dt``)::

    s_k+1 = Ad s_k + bf f_k + (ground-acceleration terms),   s = [x; x']

Regulator (in the manner of Dyke, Spencer, Sain and Carlson 1996, "Modeling and control of
magnetorheological dampers for seismic response reduction", Smart Mater. Struct. 5:565-575,
whose designs weight the absolute floor accelerations; not checked against that text here):
the regulated output is the vector of absolute floor accelerations
a = M^-1 (gamma f - C x' - K x) = Cz s + dz f and, optionally, the story drifts
d_i = x_i - x_i-1. The per-sample cost is a' Qa a + d' Qd d + r f^2 with
Qa = diag(``acc_weight``) ((m/s^2)^-2), Qd = diag(``drift_weight``) (m^-2, default 0) and
r = ``force_weight`` (N^-2). Because a depends on f directly, the cost has a cross term
s' Cz' Qa dz f and the effective control weight is r + dz' Qa dz; both enter
``scipy.linalg.solve_discrete_are``. The law is f_c,k = -K s_hat_k with the current
(filtered) estimate.

Acceleration weights alone make the optimal ideal actuator cancel most of the first story's
stiffness (K on x1 is 5.0e5 N/m against k1 = 5.26e5 N/m with the defaults), so with an ideal
actuator the loop is not robust: it is unstable when the nominal stiffness is 1.15x the true
one or more. An MR damper is dissipative and cannot destabilise the structure, so this only
matters for ideal-actuator studies; there ``drift_weight`` = 1e7 m^-2 keeps the LQG loop
stable for nominal stiffness 0.7x to 1.3x the true one (not 1.5x), at 0.57 kN peak |f_c| on
El Centro x5.

Estimator: a steady-state Kalman filter on the same nominal model (design and kernel in
:mod:`observer`). Measured outputs are the displacements and then the velocities of
``measured_floors`` (the paper measures x1, x2, x1', x2'); with ``sensors='lab'`` they are
the stroke and the absolute floor accelerations of a lab's sensors, and the noise model that
of :class:`observer.StateObserver` (``process_noise_std``, ``acceleration_noise_std``,
``stroke_noise_std``), so the law is f_c = -K times the observer's estimate. The ground
acceleration x''_g is measured in the paper, so it is used as a *known input* rather than as
the disturbance of Dyke et al.: between samples the plant interpolates x''_g linearly, so the
prediction uses the exact first-order-hold discretisation of x''_g from the previous and the
current measured values. The damper force is also a known input: the force
reported at t_k is the one produced by the voltage applied over [t_k-1, t_k]
(:class:`~mr_adaptive_control.core.signals.Measurement`), so it is taken as the force held over
that interval (exact for an ideal zero-order-hold actuator; for an MR damper it is the
end-of-interval value at the right voltage, which the force reported at t_k-1 is not after a
voltage switch). The process noise is independent white accelerations held on every floor over
each sample, standing for the error of the measured x''_g and f and of the nominal model, with
standard deviation ``process_noise_std`` (m/s^2); the measurement noise has standard deviations
``displacement_noise_std`` (m) and ``velocity_noise_std`` (m/s). The defaults (0.5 m/s^2,
10 um, 1 mm/s) put the slowest estimator pole near -39 rad/s on the paper's structure, an
order of magnitude faster than the regulated first mode.

Per sample k (``update``), with f_k the force and ag_k the x''_g reported at t_k: predict
s_k|k-1 = Ad s_k-1 + bf f_k + g0 ag_k-1 + g1 ag_k (FOH matrices g0, g1), then
correct s_k = s_k|k-1 + L (y_k - Cy s_k|k-1) with the steady-state gain L = P Cy' (Cy P Cy' +
V)^-1 of the a-priori covariance P. The first sample after ``reset`` is a correction of the
zero prior only.

One sample's math is a compiled kernel (:func:`lqg_update`, :func:`clipped_voltage`) on flat
state and parameter vectors; the classes' ``update`` and the compiled closed loop
(:mod:`compiled`) both call it.
"""

import numpy as np
import scipy.linalg

from mr_adaptive_control.core import validation as check
from mr_adaptive_control.core.jit import kernel, state_value
from mr_adaptive_control.core.observer import (DEFAULT_ACCELERATION_BIAS_DRIFT,
                                               DEFAULT_ACCELERATION_NOISE_STD,
                                               DEFAULT_STROKE_BIAS_DRIFT,
                                               DEFAULT_STROKE_NOISE_STD, ESTIMATE,
                                               kalman_commit, kalman_correct,
                                               kalman_parameters, lab_filter, LAST_FORCE,
                                               measured_finite, OUTPUT, parameters_end,
                                               REJECTED, SENSOR_SETS, state_size)
from mr_adaptive_control.core.signals import (all_finite, Controller,
                                              SAMPLE_FORCE, SAMPLE_X)
from mr_adaptive_control.core.structure import ShearBuilding

#: Default weight of each floor's absolute acceleration, (m/s^2)^-2.
DEFAULT_ACC_WEIGHT = 1.0
#: Default weight of the damper force, N^-2. With acc_weight = 1 the direct term of floor 1
#: adds (1 / 98.3 kg)^2 = 1.03e-4 N^-2, so the effective weight is 1.05e-4 N^-2: an ideal
#: actuator on the paper's structure then needs a peak |f_c| of 0.93 kN on El Centro played
#: 5x faster (RMS absolute accelerations 0.27/0.31/0.40 m/s^2 against 3.1/4.9/5.9 bare).
DEFAULT_FORCE_WEIGHT = 2e-6
#: Default process-noise standard deviation: white acceleration of each floor (m/s^2).
DEFAULT_PROCESS_NOISE_STD = 0.5
#: Default displacement and velocity measurement-noise standard deviations (m, m/s).
DEFAULT_DISPLACEMENT_NOISE_STD = 1e-5
DEFAULT_VELOCITY_NOISE_STD = 1e-3


def _floor_list(measured_floors, n):
    """Return the validated 1-based floor indices, raising ConfigError otherwise."""
    rule = f'measured_floors must be a non-empty list of distinct floors in [1, {n}]'
    try:
        floors = tuple(measured_floors)
    except TypeError:
        raise check.ConfigError(f'{rule}, got {measured_floors!r}') from None
    valid = all(isinstance(i, (int, np.integer)) and not isinstance(i, bool) and 1 <= i <= n
                for i in floors)
    if not floors or not valid or len(set(floors)) != len(floors):
        raise check.ConfigError(f'{rule}, got {measured_floors!r}')
    return tuple(int(i) for i in floors)


def _per_floor(name, value, n, positive):
    """Return a weight given as a scalar or one per floor as a length-n array."""
    weights = check.finite_array(name, value)
    if weights.ndim == 0:
        weights = np.full(n, float(weights))
    if positive:
        return check.positive_array(name, weights, (n,))
    weights = check.finite_array(name, weights, (n,))
    if np.any(weights < 0.0):
        raise check.ConfigError(f'{name} must be >= 0 everywhere, got {value!r}')
    return weights


# The law's state is the filter's (core.observer), its f_c in the filter's output slot.
_FORCE_COMMAND = OUTPUT
#: Names of :func:`lqg_telemetry`'s values, in order.
LQG_TELEMETRY_NAMES = ('force_command', 'estimated_x1', 'estimated_xd1')


@kernel(error_model='numpy')
def lqg_update(state, p, sample):
    """
    Filter the sample at t_k and return f_c = -K s_hat_k (N) for [t_k, t_k+1], in place.

    The filter is :func:`observer.kalman_correct`'s (see the module doc); a sample it
    rejects, or one whose update overflows, is counted rejected and f_c held, the estimate
    untouched. K follows the filter's parameters; the product is a loop in index order.
    """
    estimate = kalman_correct(state, p, sample)
    if estimate < 0:
        return state[_FORCE_COMMAND]
    size = int(p[0])
    gain = parameters_end(p)
    force_command = 0.0
    for i in range(size):
        force_command += p[gain + i] * state[estimate + i]
    force_command = -force_command
    if not (np.isfinite(force_command) and all_finite(state, estimate, estimate + size)):
        # finite but huge inputs overflowed: reject like a non-finite sample
        state[REJECTED] += 1.0
        return state[_FORCE_COMMAND]
    kalman_commit(state, p, estimate, sample)
    state[_FORCE_COMMAND] = force_command
    return force_command


@kernel(inline='always')
def lqg_telemetry(state, p, out):
    """Write f_c and the estimated floor-1 x and x' (:data:`LQG_TELEMETRY_NAMES`) into out."""
    out[0] = state[_FORCE_COMMAND]
    out[1] = state[ESTIMATE]
    out[2] = state[ESTIMATE + int(p[3]) // 2]


@kernel
def clipped_voltage(force_command, sample, v_max, p):
    """
    Return v_max H((f_c - f) f) for the sample's force f.

    0 V for a sample the law's filter (parameters ``p``) cannot read: one with a non-finite
    measured value.
    """
    if not measured_finite(p, sample):
        return 0.0
    force = sample[SAMPLE_FORCE]
    return v_max if (force_command - force) * force > 0.0 else 0.0


class LQGForceCommand:
    """
    Discrete LQG command-force law on a nominal structure; see the module docstring.

    ``structure``: the controller's nominal ShearBuilding; ``dt``: sample time (s);
    ``acc_weight``: positive weight of the absolute floor accelerations, a scalar or one per
    floor ((m/s^2)^-2); ``force_weight``: positive weight of f (N^-2); ``drift_weight``:
    non-negative weight of the story drifts, a scalar or one per story (m^-2); ``measured_floors``:
    1-based floors whose displacement and velocity are measured; ``process_noise_std``,
    ``displacement_noise_std``, ``velocity_noise_std``: positive noise standard deviations;
    ``sensors``: 'ideal' (those floors' x and x') or 'lab' (the stroke and the absolute
    accelerations, with ``acceleration_noise_std`` and ``stroke_noise_std``, the offsets'
    drifts and the table accelerometer zeroing ``ground_zeroing`` of :mod:`observer`).

    After construction, ``gain`` is the LQR row K (f_c = -K s), ``kalman_gain`` the L above,
    and ``rejected`` counts non-finite measurements, for which f_c is held and the estimate
    is left untouched (the next valid sample predicts across the gap).
    """

    #: the law does not read the damper's force range (``core.adaptive``)
    uses_force_range = False
    #: its Kalman filter reads the sensors: through an observer it reads the measured sample
    FILTERS_SENSORS = True

    def __init__(self, structure, dt=1e-3, acc_weight=DEFAULT_ACC_WEIGHT,
                 force_weight=DEFAULT_FORCE_WEIGHT, drift_weight=0.0, measured_floors=(1, 2),
                 process_noise_std=DEFAULT_PROCESS_NOISE_STD,
                 displacement_noise_std=DEFAULT_DISPLACEMENT_NOISE_STD,
                 velocity_noise_std=DEFAULT_VELOCITY_NOISE_STD, sensors='ideal',
                 acceleration_noise_std=DEFAULT_ACCELERATION_NOISE_STD,
                 stroke_noise_std=DEFAULT_STROKE_NOISE_STD,
                 acceleration_bias_drift=DEFAULT_ACCELERATION_BIAS_DRIFT,
                 stroke_bias_drift=DEFAULT_STROKE_BIAS_DRIFT, ground_zeroing=0.0):
        if not isinstance(structure, ShearBuilding):
            raise check.ConfigError(
                f'structure must be a ShearBuilding, got {type(structure).__name__}')
        self.structure = structure
        n = structure.n
        self.dt = check.positive('dt', dt)
        self.acc_weight = _per_floor('acc_weight', acc_weight, n, positive=True)
        self.drift_weight = _per_floor('drift_weight', drift_weight, n, positive=False)
        self.force_weight = check.positive('force_weight', force_weight)
        self.measured_floors = _floor_list(measured_floors, n)
        process_std = check.positive('process_noise_std', process_noise_std)
        disp_std = check.positive('displacement_noise_std', displacement_noise_std)
        vel_std = check.positive('velocity_noise_std', velocity_noise_std)
        if sensors not in SENSOR_SETS:
            raise check.ConfigError(f'sensors must be one of {", ".join(SENSOR_SETS)}, '
                                    f'got {sensors!r}')
        self.sensors = sensors

        ad, bd = structure.discretise(self.dt)
        a, b = structure.state_matrices()

        # LQR on z = [a; d]: absolute accelerations a = Cz s + dz f and drifts d.
        drift = np.hstack((np.eye(n) - np.eye(n, k=-1), np.zeros((n, n))))
        cz = np.vstack((a[n:, :], drift))
        dz = np.concatenate((b[n:, 0], np.zeros(n)))
        qa = np.diag(np.concatenate((self.acc_weight, self.drift_weight)))
        q = cz.T @ qa @ cz
        cross = (cz.T @ qa @ dz)[:, None]
        r = np.array([[self.force_weight + dz @ qa @ dz]])
        bf = bd[:, :1]
        p = scipy.linalg.solve_discrete_are(ad, bf, q, r, s=cross)
        self.gain = np.linalg.solve(r + bf.T @ p @ bf, bf.T @ p @ ad + cross.T)[0]

        # Steady-state Kalman filter (core.observer), process noise on every floor.
        m = len(self.measured_floors)
        if self.sensors == 'ideal':
            filter_params, self.kalman_gain = kalman_parameters(
                structure, self.dt, 'ideal', [disp_std] * m + [vel_std] * m, process_std,
                self.measured_floors)
        else:
            filter_params, self.kalman_gain = lab_filter(
                structure, self.dt, process_std, acceleration_noise_std, stroke_noise_std,
                acceleration_bias_drift, stroke_bias_drift, ground_zeroing)
        size = int(filter_params[0])
        # f_c = -K s over the structure's states; the lab filter's offsets have no gain
        self._params = np.concatenate((filter_params, self.gain, np.zeros(size - 2 * n)))
        self._state = np.zeros(state_size(size))
        self.reset()
        # load the kernels (from numba's cache) now, not at the first sample of a real-time run
        lqg_update(self._state.copy(), self._params, np.zeros(SAMPLE_X + 3 * n))
        lqg_telemetry(self._state, self._params, np.empty(len(LQG_TELEMETRY_NAMES)))

    def reset(self):
        """Return to the zero prior estimate, zero command and no rejected samples."""
        self._state[:] = 0.0

    @property
    def estimate(self):
        """Return the current state estimate s_hat = [x; x'] (a copy)."""
        return self._state[ESTIMATE:ESTIMATE + 2 * self.structure.n].copy()

    _estimate = estimate                    # the name of the attribute it replaces

    @property
    def force_command(self):
        """Return the last f_c (N)."""
        return float(self._state[_FORCE_COMMAND])

    @force_command.setter
    def force_command(self, value):
        """Set f_c (N): what a law built on this one (or a test double) commands."""
        self._state[_FORCE_COMMAND] = value

    rejected = state_value(REJECTED, int, 'Return the number of rejected samples.')

    _last_force = state_value(
        LAST_FORCE, float, 'Return the force of the last accepted sample (N).')

    def update(self, measurement):
        """Filter the sample at t_k and return the command force f_c (N) for [t_k, t_k+1]."""
        return float(lqg_update(self._state, self._params, measurement.vector))

    def telemetry(self):
        """Command force (N) and estimated floor-1 displacement (m) and velocity (m/s)."""
        out = np.empty(len(LQG_TELEMETRY_NAMES))
        lqg_telemetry(self._state, self._params, out)
        return dict(zip(LQG_TELEMETRY_NAMES, out.tolist()))


class ClippedOptimalController(Controller):
    """
    Clipped-optimal law of Dyke et al. (1996): v = v_max H((f_c - f) f).

    ``command`` is the :class:`LQGForceCommand` giving f_c; f is the measured damper force.
    The voltage is v_max when the damper should push harder in the direction it already
    pushes, else 0 V (H(0) = 0, so 0 V while f = 0). A non-finite measurement gives the
    fail-safe 0 V and leaves the command law's state untouched.
    """

    def __init__(self, command, v_max=2.25):
        if not isinstance(command, LQGForceCommand):
            raise check.ConfigError(
                f'command must be an LQGForceCommand, got {type(command).__name__}')
        self.command = command
        self.v_max = check.positive('v_max', v_max)
        # one slot, so that the compiled closed loop can hold it too
        self._state = np.zeros(1)
        # load the kernels (from numba's cache) now, not at the first sample of a real-time run
        clipped_voltage(0.0, np.zeros(SAMPLE_X + 3 * command.structure.n), self.v_max,
                        command._params)

    voltage = state_value(0, float, 'Return the last voltage command, in V.')

    def reset(self):
        """Reset the command law and return to 0 V."""
        self.command.reset()
        self._state[0] = 0.0

    def update(self, measurement):
        """Return v_max or 0 V for [t_k, t_k+1]."""
        fc = self.command.update(measurement)
        self._state[0] = clipped_voltage(float(fc), measurement.vector, self.v_max,
                                         self.command._params)
        return self.voltage

    def telemetry(self):
        """Return the command law's telemetry plus the voltage (V)."""
        values = self.command.telemetry()
        values['voltage'] = self.voltage
        return values
