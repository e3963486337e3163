"""
The steady-state Kalman filter of the structure, and the state observer of a lab's sensors.

A shaking-table lab measures the absolute floor accelerations (accelerometers), the damper
stroke (a displacement transducer), the damper force (a load cell) and the table acceleration;
the floor displacements and velocities and the stroke rate are not measured. The plant's lab
sensor set (:class:`LabSensors`) gives only those, the others as NaN; :class:`StateObserver`
estimates x, x' and the stroke rate -gamma^T x' from them, so the identifier (8)-(13), the
reference controller (26) and the inverse (14) run unchanged on the estimated sample. With
the ideal set (``sensors='ideal'``) it filters the measured x and x' of every floor instead:
noisy readings of the stroke rate otherwise drive the identifier's z observer (9), which
integrates them into a random walk while the stroke moves less than the noise, and the
inverse then divides f_c by a voltage gain that is mostly noise.

Filter (the LQG baseline's, :mod:`lqg`, which uses this design and kernel with the ideal or
the lab output map). Model: the exact zero-order-hold discretisation of eq. (15) on the
controllers' *nominal* structure at the sample time, s = [x; x'],

    s_k = Ad s_k-1 + bf f_k + g0 ag_k-1 + g1 ag_k,

with the measured damper force f_k as a known input held over [t_k-1, t_k] (the force
reported at t_k is the one the voltage applied over that interval produced) and the measured
x''_g as a known input interpolated linearly between samples (the plant interpolates it so;
g0, g1 are the exact first-order-hold matrices). Measured outputs y = Cy s + dy f:

- ``ideal``: x_i and x'_i of the measured floors (rows of the identity, dy = 0);
- ``lab``: the stroke -gamma^T x, then the n absolute accelerations a = M^-1 (gamma f - C x'
  - K x): the acceleration rows of eq. (15)'s state matrix, dy = M^-1 gamma.

Sensor offsets (the lab set's filter, unless its drifts are 0): each output has a constant
offset as a state of its own, y = Cy s + dy f + offset, drifting as a random walk of the given
intensity. A structure at rest under a known ground motion reads no constant stroke or
acceleration, so the offsets are observable; without them a 10 um stroke offset alone raises
the adaptive loop's floor-1 peak acceleration 1.8x on El Centro x5 (the observer's x1 is
off by it, and the reference controller acts on x1).

Table accelerometer zeroing (the lab set's filter, when ``ground_zeroing`` > 0): the x''_g
input is the reading less the mean of the readings over the first ``ground_zeroing`` seconds
after reset (the running mean while they last), a lab's zero-offset calibration of a table
at rest. x''_g is an input, not an output: its offset has no state of its own, and a
constant one drives the model (and the reference controller (16)-(18), which integrates
x''_g) as a constant ground acceleration would. The table must be at rest over the window
(the scenario's ``excitation.delay``), else its motion is taken for an offset.

Noise model: independent white accelerations held on every floor over each sample (standing
for the errors of the measured x''_g and f and of the nominal model), standard deviation
``process_noise_std`` (m/s^2), and independent white measurement noise of the given standard
deviations. The steady-state gain L = P Cy' (Cy P Cy' + V)^-1 comes from the a-priori
covariance P of ``scipy.linalg.solve_discrete_are``.

Per sample: predict with the inputs of the sample (across rejected samples the last accepted
ones are held), then correct s = s- + L (y - Cy s- - dy f); the first sample after reset
corrects the zero prior only. A sample with a non-finite *measured* value (the lab set's NaNs
are not read), or whose correction overflows, is rejected and counted, the estimate untouched.
"""

import numpy as np
import scipy.linalg

from mr_adaptive_control.core import validation as check
from mr_adaptive_control.core.jit import kernel, state_value
from mr_adaptive_control.core.signals import (all_finite, Controller, finite_sample, Measurement,
                                              sample_floors, SAMPLE_FORCE, SAMPLE_GROUND,
                                              SAMPLE_RATE, SAMPLE_STROKE, SAMPLE_X)
from mr_adaptive_control.core.structure import ShearBuilding

#: The sensor sets: the plant's paper-literal ideal one and a lab's.
SENSOR_SETS = ('ideal', 'lab')
#: Default accelerometer and stroke noise standard deviations of the lab filter (m/s^2, m),
#: the observer's and, with the lab set, the LQG law's.
DEFAULT_ACCELERATION_NOISE_STD = 0.02
DEFAULT_STROKE_NOISE_STD = 5e-6
#: Default displacement and velocity noise standard deviations of the ideal set's observer
#: (m, m/s): about 3 % of the El Centro x5 peaks of floor 1.
DEFAULT_DISPLACEMENT_NOISE_STD = 1e-4
DEFAULT_VELOCITY_NOISE_STD = 3e-3
#: The keywords of the lab filter (:func:`lab_filter`), the observer's and the LQG law's.
LAB_FILTER_KEYWORDS = ('process_noise_std', 'acceleration_noise_std', 'stroke_noise_std',
                       'acceleration_bias_drift', 'stroke_bias_drift', 'ground_zeroing')
#: Default drift intensities of the lab filter's sensor offsets (m/s^2 and m per sqrt(s)).
DEFAULT_ACCELERATION_BIAS_DRIFT = 0.01
DEFAULT_STROKE_BIAS_DRIFT = 1e-5

# Layout of a filter's state vector: its owner's output (the LQG law's f_c; unused by the
# observer), the rejected count, the last accepted x''_g (zeroed) and f, whether a sample was
# accepted since reset, samples rejected since then, the sum and the count of the accepted
# x''_g readings of the zeroing window, this sample's zeroed x''_g (scratch until the sample
# is accepted), then s_hat (N entries) and the scratch of one update, which holds nothing
# between samples: two N-blocks the prediction and the correction alternate between (s_hat
# stays untouched until the update is known finite) and a third for the M <= N innovations
# (N whatever M is, so a filter rebuilt with other outputs still carries the state of the
# old one).
(OUTPUT, REJECTED, _LAST_GROUND, LAST_FORCE, _STARTED, _MISSED, _GROUND_SUM, _GROUND_COUNT,
 _ZEROED_GROUND, ESTIMATE) = range(10)


def state_size(size):
    """Return the length of the state vector of a filter of N = ``size`` states."""
    return ESTIMATE + 4 * size


def _ground_foh(structure, dt):
    """First-order-hold input matrices (g0, g1) of x''_g over one sample: exact for ramps."""
    a, b = structure.state_matrices()
    size = a.shape[0]
    aug = np.zeros((size + 2, size + 2))
    aug[:size, :size] = a
    aug[:size, size] = b[:, 1]
    aug[size, size + 1] = 1.0
    phi = scipy.linalg.expm(aug * dt)
    slope = phi[:size, size + 1] / dt
    return phi[:size, size] - slope, slope


def _floor_noise_input(structure, dt):
    """ZOH input matrix of white accelerations held on each floor over one sample."""
    a, _ = structure.state_matrices()
    n = structure.n
    size = a.shape[0]
    aug = np.zeros((size + n, size + n))
    aug[:size, :size] = a
    aug[n:size, size:] = np.eye(n)
    return scipy.linalg.expm(aug * dt)[:size, size:]


def output_map(structure, sensors, measured_floors=(1, 2)):
    """
    Return (Cy, dy, sample indices) of a sensor set's outputs (see the module doc).

    The indices say where each output is in a sample vector (:mod:`signals`).
    """
    n = structure.n
    if sensors == 'ideal':
        states = [i - 1 for i in measured_floors] + [n + i - 1 for i in measured_floors]
        return np.eye(2 * n)[states], np.zeros(len(states)), [SAMPLE_X + j for j in states]
    if sensors != 'lab':
        raise check.ConfigError(f'sensors must be one of {", ".join(SENSOR_SETS)}, '
                                f'got {sensors!r}')
    a, b = structure.state_matrices()
    stroke = np.concatenate((-structure.gamma, np.zeros(n)))
    cy = np.vstack((stroke, a[n:, :]))
    dy = np.concatenate(([0.0], b[n:, 0]))
    return cy, dy, [SAMPLE_STROKE] + list(range(SAMPLE_X + 2 * n, SAMPLE_X + 3 * n))


def kalman_parameters(structure, dt, sensors, output_std, process_noise_std,
                      measured_floors=(1, 2), bias_drift=None, ground_zeroing=0.0):
    """
    Return (parameter vector, L) of the filter; ``output_std``: one std per output.

    ``ground_zeroing`` (s, 0: off): the window of the table accelerometer zeroing (module
    doc), whole samples of ``dt``.

    ``bias_drift``, one per output (or None: no bias states), adds a constant-offset state to
    each output whose drift is a random walk of that intensity (output unit per sqrt(s));
    the state is then s = [x; x'; offsets] (N = 2 n + M), its offsets in no other equation.
    The parameter vector's layout is :func:`_layout`'s; its owner appends its own (the LQG
    law its gain K over the N states, the observer gamma) after :func:`parameters_end`.
    """
    ad, bd = structure.discretise(dt)
    g0, g1 = _ground_foh(structure, dt)
    cy, dy, indices = output_map(structure, sensors, measured_floors)
    g = _floor_noise_input(structure, dt)
    noise_w = process_noise_std ** 2 * (g @ g.T)
    bf = bd[:, 0]
    if bias_drift is not None:
        offsets = len(indices)
        ad = scipy.linalg.block_diag(ad, np.eye(offsets))
        bf, g0, g1 = (np.concatenate((v, np.zeros(offsets))) for v in (bf, g0, g1))
        cy = np.hstack((cy, np.eye(offsets)))
        noise_w = scipy.linalg.block_diag(
            noise_w, np.diag(np.asarray(bias_drift, dtype=float) ** 2 * dt))
    noise_v = np.diag(np.asarray(output_std, dtype=float) ** 2)
    prior = scipy.linalg.solve_discrete_are(ad.T, cy.T, noise_w, noise_v)
    innovation = cy @ prior @ cy.T + noise_v
    gain = np.linalg.solve(innovation, cy @ prior).T
    # the ideal set's sample is checked whole (every entry a controller may read is measured)
    check_all = 1.0 if sensors == 'ideal' else 0.0
    window = round(ground_zeroing / dt)
    vector = np.concatenate(((ad.shape[0], len(indices), check_all, 2 * structure.n, window),
                             ad.ravel(), bf, g0, g1, indices, cy.ravel(), dy, gain.T.ravel()))
    return vector, gain


def lab_filter(structure, dt, process_noise_std, acceleration_noise_std, stroke_noise_std,
               acceleration_bias_drift, stroke_bias_drift, ground_zeroing=0.0):
    """
    Return (parameter vector, L) of the lab set's filter, the observer's and the LQG law's.

    The stds, drifts and zeroing window validated here, named as the keywords; drifts both
    0: no offset states (see :func:`kalman_parameters`).
    """
    process = check.positive('process_noise_std', process_noise_std)
    acceleration = check.positive('acceleration_noise_std', acceleration_noise_std)
    stroke = check.positive('stroke_noise_std', stroke_noise_std)
    drifts = (check.non_negative('stroke_bias_drift', stroke_bias_drift),
              check.non_negative('acceleration_bias_drift', acceleration_bias_drift))
    if (drifts[0] > 0.0) != (drifts[1] > 0.0):
        raise check.ConfigError('acceleration_bias_drift and stroke_bias_drift must be both '
                                f'> 0 (offset states) or both 0, got {drifts[1]!r} and '
                                f'{drifts[0]!r}')
    zeroing = check.non_negative('ground_zeroing', ground_zeroing)
    n = structure.n
    return kalman_parameters(structure, dt, 'lab', [stroke] + [acceleration] * n, process,
                             bias_drift=[drifts[0]] + [drifts[1]] * n if drifts[0] else None,
                             ground_zeroing=zeroing)


def ideal_filter(structure, dt, process_noise_std, displacement_noise_std, velocity_noise_std,
                 ground_zeroing=0.0):
    """
    Return (parameter vector, L) of the ideal set's filter: every floor's x and x' measured.

    The stds and the zeroing window validated here, named as the keywords; no offset states
    (the ideal set has no bias).
    """
    n = structure.n
    return kalman_parameters(
        structure, dt, 'ideal',
        [check.positive('displacement_noise_std', displacement_noise_std)] * n
        + [check.positive('velocity_noise_std', velocity_noise_std)] * n,
        check.positive('process_noise_std', process_noise_std),
        measured_floors=range(1, n + 1),
        ground_zeroing=check.non_negative('ground_zeroing', ground_zeroing))


@kernel(inline='always')
def _layout(p):
    """
    Return the offsets (N, M, Ad, bf, g0, g1, indices, Cy, dy, L^T) into the parameters.

    Their layout: N states, M outputs, whether the whole sample must be finite, the 2 n
    states of the structure (the first ones; N - 2 n output offsets follow), the samples of
    the table accelerometer zeroing (0: off), Ad (N x N), bf,
    g0, g1, the M outputs' indices in a sample vector, Cy (M x N), dy (M) and L^T (M x N),
    row-major (L^T is how the design computes L).
    """
    size, outputs = int(p[0]), int(p[1])
    ad = 5
    bf = ad + size * size
    g0 = bf + size
    g1 = g0 + size
    indices = g1 + size
    cy = indices + outputs
    dy = cy + outputs * size
    kalman_t = dy + outputs
    return size, outputs, ad, bf, g0, g1, indices, cy, dy, kalman_t


@kernel(inline='always')
def parameters_end(p):
    """Return the offset past the filter's parameters (where its owner's begin)."""
    size, outputs, _, _, _, _, _, _, _, kalman_t = _layout(p)
    return kalman_t + size * outputs


@kernel(inline='always')
def _other_block(at, size):
    """Return the scratch block of the state to write to while reading the one at ``at``."""
    first = ESTIMATE + size
    return first + size if at == first else first


@kernel(inline='always')
def _predict(state, p, source, target, force, ground_before, ground, held):
    """
    Write the prediction of s = state[source:] to state[target:].

    Ad s + bf f + g0 ag_k-1 + g1 ag_k, or with ``held`` Ad s + bf f + (g0 + g1) ag_k-1 (the
    sum first, as the input held across a rejected sample is one value).
    """
    size, _, ad, bf, g0, g1, _, _, _, _ = _layout(p)
    for i in range(size):
        ad_s = 0.0
        for j in range(size):
            ad_s += p[ad + size * i + j] * state[source + j]
        value = ad_s + p[bf + i] * force
        if held:
            value += (p[g0 + i] + p[g1 + i]) * ground_before
        else:
            value = value + p[g0 + i] * ground_before + p[g1 + i] * ground
        state[target + i] = value


@kernel(inline='always')
def measured_finite(p, sample):
    """Return whether the values the filter reads (x''_g, f and its outputs) are finite."""
    if p[2] > 0.0:
        return finite_sample(sample)
    _, outputs, _, _, _, _, indices, _, _, _ = _layout(p)
    if not (np.isfinite(sample[SAMPLE_GROUND]) and np.isfinite(sample[SAMPLE_FORCE])):
        return False
    for i in range(outputs):
        if not np.isfinite(sample[int(p[indices + i])]):
            return False
    return True


@kernel(inline='always')
def _zeroed_ground(state, p, ground):
    """Return x''_g less the zeroing window's running mean (as is with zeroing off)."""
    window = p[4]
    if window <= 0.0:
        return ground
    total, count = state[_GROUND_SUM], state[_GROUND_COUNT]
    if count < window:
        total += ground
        count += 1.0
    return ground - total / count


@kernel(inline='always')
def kalman_correct(state, p, sample):
    """
    Predict and correct with the sample at t_k; return the offset of the new estimate.

    The estimate is written to a scratch block of ``state``, s_hat left as it was: the caller
    checks it (and what it computes from it) and then calls :func:`kalman_commit`. A sample
    with a non-finite measured value is counted rejected; -1 is returned then. The products
    are loops summed in index order.
    """
    if not measured_finite(p, sample):
        state[REJECTED] += 1.0
        if state[_STARTED] > 0.0:
            state[_MISSED] += 1.0
        return -1
    size, outputs, _, _, _, _, indices, cy, dy, kalman_t = _layout(p)
    ground = _zeroed_ground(state, p, sample[SAMPLE_GROUND])
    state[_ZEROED_GROUND] = ground
    force = sample[SAMPLE_FORCE]
    prior = ESTIMATE
    if state[_STARTED] > 0.0:
        last_force, last_ground = state[LAST_FORCE], state[_LAST_GROUND]
        for _ in range(int(state[_MISSED])):
            target = _other_block(prior, size)
            _predict(state, p, prior, target, last_force, last_ground, last_ground, True)
            prior = target
        target = _other_block(prior, size)
        _predict(state, p, prior, target, force, last_ground, ground, False)
        prior = target
    if 2 * sample_floors(sample) != int(p[3]):
        raise ValueError('the sample and the nominal structure differ in floors')
    innovation = ESTIMATE + 3 * size
    for i in range(outputs):
        # Cy s + dy f: for the ideal set's rows of the identity exactly the picked entry
        predicted = 0.0
        for j in range(size):
            predicted += p[cy + size * i + j] * state[prior + j]
        predicted += p[dy + i] * force
        state[innovation + i] = sample[int(p[indices + i])] - predicted
    estimate = _other_block(prior, size)
    for i in range(size):
        correction = 0.0
        for k in range(outputs):
            correction += p[kalman_t + size * k + i] * state[innovation + k]
        state[estimate + i] = state[prior + i] + correction
    return estimate


@kernel(inline='always')
def kalman_commit(state, p, estimate, sample):
    """Make the estimate at ``estimate`` s_hat; remember the inputs, count the zeroing's."""
    for i in range(int(p[0])):
        state[ESTIMATE + i] = state[estimate + i]
    if state[_GROUND_COUNT] < p[4]:
        state[_GROUND_SUM] += sample[SAMPLE_GROUND]
        state[_GROUND_COUNT] += 1.0
    state[_LAST_GROUND] = state[_ZEROED_GROUND]
    state[LAST_FORCE] = sample[SAMPLE_FORCE]
    state[_STARTED] = 1.0
    state[_MISSED] = 0.0


@kernel(error_model='numpy')
def observe(state, p, sample, out):
    """
    Filter a lab sample and write it to ``out`` with x, x' and the stroke rate estimated.

    The measured values are copied as they are, x''_g zeroed (module doc). Return whether the
    sample was accepted; a rejected one (see :func:`kalman_correct`; also one whose estimate
    overflows) is copied with its NaNs, so the controllers downstream reject it too.
    """
    for i in range(sample.size):
        out[i] = sample[i]
    estimate = kalman_correct(state, p, sample)
    size = int(p[0])
    if estimate < 0:
        return False
    if not all_finite(state, estimate, estimate + size):
        state[REJECTED] += 1.0
        return False
    kalman_commit(state, p, estimate, sample)
    out[SAMPLE_GROUND] = state[_LAST_GROUND]
    n = int(p[3]) // 2
    gamma = parameters_end(p)
    rate = 0.0
    for j in range(2 * n):
        out[SAMPLE_X + j] = state[ESTIMATE + j]
    for i in range(n):
        rate -= p[gamma + i] * state[ESTIMATE + n + i]
    out[SAMPLE_RATE] = rate
    return True


class StateObserver:
    """
    Estimates x, x' and the stroke rate from a sensor set; see the module docstring.

    ``structure``: the controllers' nominal ShearBuilding; ``dt``: sample time (s);
    ``sensors``: 'lab' (the lab filter) or 'ideal' (the filter of the ideal output map on
    every floor's x and x', with ``displacement_noise_std`` (m) and ``velocity_noise_std``
    (m/s); no offset states: the ideal set has no bias); ``process_noise_std`` (m/s^2),
    ``acceleration_noise_std`` (m/s^2) and ``stroke_noise_std`` (m): the lab filter's noise
    model, positive; ``acceleration_bias_drift`` (m/s^2/sqrt(s)) and ``stroke_bias_drift``
    (m/sqrt(s)): the random-walk drift of the sensor offsets it estimates (both 0: none, the
    readings taken as unbiased); ``ground_zeroing`` (s, >= 0; 0: off): the window of the
    table accelerometer zeroing of the module doc. ``update`` returns the sample as a
    :class:`Measurement` whose x, xd and stroke_rate are the estimates; ``rejected`` counts
    the samples it could not use (returned with their NaNs).
    """

    def __init__(self, structure, dt=1e-3, process_noise_std=0.3,
                 acceleration_noise_std=DEFAULT_ACCELERATION_NOISE_STD,
                 stroke_noise_std=DEFAULT_STROKE_NOISE_STD,
                 displacement_noise_std=DEFAULT_DISPLACEMENT_NOISE_STD,
                 velocity_noise_std=DEFAULT_VELOCITY_NOISE_STD,
                 acceleration_bias_drift=DEFAULT_ACCELERATION_BIAS_DRIFT,
                 stroke_bias_drift=DEFAULT_STROKE_BIAS_DRIFT, ground_zeroing=0.0,
                 sensors='lab'):
        if not isinstance(structure, ShearBuilding):
            raise check.ConfigError(
                f'structure must be a ShearBuilding, got {type(structure).__name__}')
        self.structure = structure
        self.dt = check.positive('dt', dt)
        n = structure.n
        if sensors == 'lab':
            filter_params, self.kalman_gain = lab_filter(
                structure, self.dt, process_noise_std, acceleration_noise_std,
                stroke_noise_std, acceleration_bias_drift, stroke_bias_drift, ground_zeroing)
        elif sensors == 'ideal':
            filter_params, self.kalman_gain = ideal_filter(
                structure, self.dt, process_noise_std, displacement_noise_std,
                velocity_noise_std, ground_zeroing)
        else:
            raise check.ConfigError(f'sensors must be one of {", ".join(SENSOR_SETS)}, '
                                    f'got {sensors!r}')
        self._params = np.concatenate((filter_params, structure.gamma))
        self._state = np.zeros(state_size(int(filter_params[0])))
        # load the kernel (from numba's cache) now, not at the first sample of a real-time run
        observe(self._state.copy(), self._params, np.zeros(SAMPLE_X + 3 * n),
                np.empty(SAMPLE_X + 3 * n))

    rejected = state_value(REJECTED, int, 'Return the number of rejected samples.')

    @property
    def estimate(self):
        """Return the current state estimate s_hat = [x; x'] (a copy)."""
        return self._state[ESTIMATE:ESTIMATE + 2 * self.structure.n].copy()

    @property
    def offsets(self):
        """Return the estimated sensor offsets: stroke (m), then each accelerometer (m/s^2)."""
        start = ESTIMATE + 2 * self.structure.n
        return self._state[start:ESTIMATE + int(self._params[0])].copy()

    @property
    def stroke_rate(self):
        """Return the estimated stroke rate -gamma^T x' (m/s)."""
        n = self.structure.n
        return float(-self.structure.gamma @ self._state[ESTIMATE + n:ESTIMATE + 2 * n])

    def reset(self):
        """Return to the zero prior estimate and no rejected samples."""
        self._state[:] = 0.0

    def update(self, measurement):
        """Return the Measurement with x, xd and stroke_rate estimated (NaNs if rejected)."""
        sample = measurement.vector
        out = np.empty(sample.size)
        observe(self._state, self._params, sample, out)
        return Measurement.from_vector(out)


class ObservedController(Controller):
    """A controller fed through a :class:`StateObserver`: what it reads is estimated."""

    def __init__(self, observer, controller):
        if not isinstance(observer, StateObserver):
            raise check.ConfigError(
                f'observer must be a StateObserver, got {type(observer).__name__}')
        self.observer = observer
        self.controller = controller

    def reset(self):
        """Reset the observer and the controller."""
        self.observer.reset()
        self.controller.reset()

    def update(self, measurement):
        """Estimate, then return the controller's voltage (``Controller.update_observed``)."""
        return self.controller.update_observed(self.observer.update(measurement), measurement)

    def telemetry(self):
        """Return the controller's telemetry and the estimated stroke rate (m/s)."""
        values = dict(self.controller.telemetry())
        values['estimated_stroke_rate'] = self.observer.stroke_rate
        return values
