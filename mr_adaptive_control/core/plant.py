"""
Plant = shear building (15) + MR damper + ground motion, stepped at a fixed sample time.

One call of :meth:`Plant.step` advances from t_k to t_k+1 = t_k + dt with the voltage held
(zero-order hold). Inside, structure and damper are integrated together by classical RK4 with
``substeps`` equal substeps (the damper models are nonlinear and some are stiff); the ground
acceleration is interpolated linearly between samples. The integrator is compiled with numba
and reaches the damper through :func:`dampers.damper_rhs_at`, so every model shares it.
"""

import math

import numpy as np

from mr_adaptive_control.core import validation as check
from mr_adaptive_control.core.dampers import damper_rhs_at, NoDamper
from mr_adaptive_control.core.jit import kernel
from mr_adaptive_control.core.signals import (Measurement, SAMPLE_FORCE, SAMPLE_GROUND,
                                              SAMPLE_RATE, SAMPLE_STROKE, SAMPLE_T,
                                              SAMPLE_VOLTAGE, SAMPLE_X)
from mr_adaptive_control.core.structure import ShearBuilding


@kernel(inline='always')
def _layout(model):
    """
    Return the offsets (n, A, bf, bg, C, masses, gamma, damper parameters) into ``model``.

    The plant's model vector: n, then A (2n x 2n, row-major), bf and bg (2n each) of the state
    equation s' = A s + bf f + bg x''_g, C (n x n, row-major), the masses and gamma (n each)
    and the damper's parameters: one vector, so each kernel call passes one array for all.
    """
    n = int(model[0])
    a = 1
    bf = a + 4 * n * n
    bg = bf + 2 * n
    c = bg + 2 * n
    mass = c + n * n
    gamma = mass + n
    return n, a, bf, bg, c, mass, gamma, gamma + n


@kernel(inline='always')
def _stroke(model, s, at):
    """Return the stroke -gamma^T x and stroke rate -gamma^T x' of the state s[at:at + 2 n]."""
    n, _, _, _, _, _, gamma, _ = _layout(model)
    stroke = 0.0
    rate = 0.0
    for i in range(n):
        stroke -= model[gamma + i] * s[at + i]
        rate -= model[gamma + i] * s[at + n + i]
    return stroke, rate


@kernel(inline='always')
def _derivative(model_id, model, work, trial, out, voltage, ag):
    """
    Write d/dt of the (s, d) at ``work[trial:]`` to ``work[out:]``; return the powers.

    The powers: the damper's and the structural damping's. s has 2 n entries, d follows it.
    """
    n, a, bf, bg, c, _, _, params = _layout(model)
    m = 2 * n
    stroke, rate = _stroke(model, work, trial)
    force = damper_rhs_at(model_id, work, trial + m, stroke, rate, voltage, model, params, work,
                          out + m)
    for i in range(m):
        acc = model[bf + i] * force + model[bg + i] * ag
        for j in range(m):
            acc += model[a + m * i + j] * work[trial + j]
        work[out + i] = acc
    structural = 0.0
    for i in range(n):
        for j in range(n):
            structural += work[trial + n + i] * model[c + n * i + j] * work[trial + n + j]
    return force * rate, structural


@kernel(inline='always')
def _advance(model_id, model, s, d, voltage, ag0, ag1, dt, substeps, energy, work):
    """
    RK4 over one sample; s (structure) and d (damper) are updated in place.

    ``energy`` accumulates [energy dissipated by the damper, by structural damping, input by
    the ground] (J), integrated with the same RK4 weights so a run's energy balance closes.
    ``work`` (5 (s.size + d.size), allocated once by the caller: at 1 kHz an allocation costs
    as much as the step) holds the four stages' derivatives of (s, d) and then the trial
    state, each as one block of s.size + d.size.
    """
    h = dt / substeps
    m = s.size
    q = d.size
    n, _, _, _, _, mass, _, _ = _layout(model)
    width = m + q
    trial = 4 * width
    weights = (1.0, 2.0, 2.0, 1.0)
    offsets = (0.0, 0.5, 0.5, 1.0)
    for step in range(substeps):
        for stage in range(4):
            frac = offsets[stage]
            last = (stage - 1) * width
            for i in range(m):
                work[trial + i] = s[i] if stage == 0 else s[i] + frac * h * work[last + i]
            for i in range(q):
                work[trial + m + i] = (d[i] if stage == 0 else
                                       d[i] + frac * h * work[last + m + i])
            ag = ag0 + (ag1 - ag0) * (step + frac) / substeps
            damper_power, structural_power = _derivative(
                model_id, model, work, trial, stage * width, voltage, ag)
            ground_power = 0.0
            for i in range(n):
                ground_power -= model[mass + i] * ag * work[trial + n + i]
            w = weights[stage] * h / 6.0
            energy[0] += w * damper_power
            energy[1] += w * structural_power
            energy[2] += w * ground_power
        for i in range(width):
            delta = h / 6.0 * (work[i] + 2.0 * work[width + i] + 2.0 * work[2 * width + i]
                               + work[3 * width + i])
            if i < m:
                s[i] += delta
            else:
                d[i - m] += delta


@kernel(inline='always')
def ground_sample(samples, k):
    """x''_g at sample k of a record sampled on the plant's grid (zero after its end)."""
    return samples[k] if k < samples.size else 0.0


@kernel
def _measure(model_id, model, s, d, voltage, t, ag, sample, work):
    """
    Write the true sensor outputs at t_k into ``sample`` (the layout of :mod:`signals`).

    The force is the model's at the state and the voltage applied over [t_k-1, t_k]; the
    absolute accelerations are M^-1 (gamma f - C x' - K x), eq. (15), as the acceleration rows
    of A s + bf f (a loop, summed in index order). ``work`` is the step's scratch (see
    :func:`_advance`); the damper's derivative, not needed here, goes to its first block.
    """
    n, a, bf, _, _, _, _, params = _layout(model)
    m = 2 * n
    stroke, rate = _stroke(model, s, 0)
    force = damper_rhs_at(model_id, d, 0, stroke, rate, voltage, model, params, work, m)
    sample[SAMPLE_T] = t
    sample[SAMPLE_GROUND] = ag
    sample[SAMPLE_FORCE] = force
    sample[SAMPLE_STROKE] = stroke
    sample[SAMPLE_RATE] = rate
    sample[SAMPLE_VOLTAGE] = voltage
    for i in range(m):
        sample[SAMPLE_X + i] = s[i]
    for i in range(n):
        acc = 0.0
        for j in range(m):
            acc += model[a + m * (n + i) + j] * s[j]
        sample[SAMPLE_X + m + i] = acc + model[bf + n + i] * force


@kernel(inline='always')
def _step(model_id, model, s, d, energy, work, dt, substeps, control_start, fail_safe, v_max,
          k, voltage, ag0, ag1):
    """
    Apply ``voltage`` over [t_k, t_k+1] and advance s, d and energy one sample, in place.

    A non-finite voltage is replaced by the fail-safe one (and reported), so is any voltage
    before control_start; the result is clipped to [0, v_max]. Return (applied voltage,
    whether the voltage was rejected).
    """
    rejected = not np.isfinite(voltage)
    if rejected:
        voltage = fail_safe
    if k * dt < control_start - 1e-12:
        voltage = fail_safe
    voltage = min(max(voltage, 0.0), v_max)
    _advance(model_id, model, s, d, voltage, ag0, ag1, dt, substeps, energy, work)
    return voltage, rejected


class SensorNoise:
    """Gaussian sensor noise (standard deviations, SI units) and constant biases, seeded."""

    CHANNELS = ('x', 'xd', 'abs_acc', 'ground_acc', 'force')

    def __init__(self, std=None, bias=None, seed=0):
        self.std = {c: check.non_negative(f'noise std of {c}', (std or {}).get(c, 0.0))
                    for c in self.CHANNELS}
        self.bias = {c: check.finite(f'bias of {c}', (bias or {}).get(c, 0.0))
                     for c in self.CHANNELS}
        unknown = set(std or {}) | set(bias or {})
        unknown -= set(self.CHANNELS)
        if unknown:
            raise check.ConfigError(f'noise channel must be one of {", ".join(self.CHANNELS)},'
                                    f' got {", ".join(sorted(unknown))}')
        self.seed = int(seed)
        self.reset()

    def reset(self):
        """Restart the random sequence."""
        self._rng = np.random.default_rng(self.seed)

    @property
    def active(self):
        """Whether any noise or bias is configured."""
        return any(self.std.values()) or any(self.bias.values())

    def apply(self, channel, value):
        """Return ``value`` with this channel's bias and noise added."""
        std = self.std[channel]
        noisy = value + self.bias[channel]
        if std:
            noisy = noisy + self._rng.normal(0.0, std, np.shape(value))
        return noisy

    @staticmethod
    def entries(n):
        """
        Return each channel's indices in a sample vector of ``n`` floors (see :mod:`signals`).

        As {channel: list of indices}, in the order of CHANNELS, which is the order
        :meth:`Plant.measure` applies (and draws) them in.
        """
        return {'x': list(range(SAMPLE_X, SAMPLE_X + n)),
                'xd': list(range(SAMPLE_X + n, SAMPLE_X + 2 * n)),
                'abs_acc': list(range(SAMPLE_X + 2 * n, SAMPLE_X + 3 * n)),
                'ground_acc': [SAMPLE_GROUND], 'force': [SAMPLE_FORCE]}

    def draw(self, n, steps):
        """
        Draw the noise of the next ``steps`` measurements of ``n`` floors in one go.

        Return (bias, noisy, noise): ``bias``, per entry of a sample vector, the bias of its
        channel (zero outside the channels); ``noisy``, the indices of the entries with noise
        (std > 0), in draw order; ``noise`` (steps x noisy.size), row k the values
        :meth:`apply` adds to them at the k-th measurement, after the bias. The generator
        advances as ``steps`` calls of :meth:`Plant.measure` would advance it: the same
        standard normals, in the same order (``Generator.normal`` is loc + scale z, draw by
        draw).
        """
        entries = self.entries(n)
        bias = np.zeros(SAMPLE_X + 3 * n)
        noisy, scale = [], []
        for channel in self.CHANNELS:
            bias[entries[channel]] = self.bias[channel]
            if self.std[channel]:
                noisy += entries[channel]
                scale += [self.std[channel]] * len(entries[channel])
        standard = self._rng.standard_normal((steps, len(noisy)))
        return bias, np.array(noisy, dtype=np.int64), 0.0 + np.array(scale) * standard


class LabSensors:
    """
    A shaking-table lab's sensor set: what it measures, with each sensor's errors, seeded.

    Accelerometers on every floor (``abs_acc``, m/s^2) and on the table (``ground_acc``), a
    stroke transducer (``stroke``, m) and a load cell (``force``, N). Each reading is the true
    value plus the sensor's constant ``bias`` and Gaussian noise of standard deviation
    ``noise``, rounded to a multiple of its ``resolution`` (an ADC's step; 0: not rounded);
    all three are dicts by channel, SI units. What a lab does not measure, the floor
    displacements and velocities and the stroke rate, is NaN in the sample: the controllers
    estimate it (:mod:`observer`). Each sample draws n + 3 standard normals, in the order
    abs_acc (floors 1..n), stroke, force, ground_acc.
    """

    CHANNELS = ('abs_acc', 'stroke', 'force', 'ground_acc')
    #: a lab's readings always differ from the true values (the runner records the latter)
    active = True

    def __init__(self, noise=None, resolution=None, bias=None, seed=0):
        given = {'noise': noise or {}, 'resolution': resolution or {}, 'bias': bias or {}}
        unknown = set().union(*given.values()) - set(self.CHANNELS)
        if unknown:
            raise check.ConfigError(f'lab sensor must be one of {", ".join(self.CHANNELS)},'
                                    f' got {", ".join(sorted(unknown))}')
        self.noise = {c: check.non_negative(f'noise of {c}', given['noise'].get(c, 0.0))
                      for c in self.CHANNELS}
        self.resolution = {c: check.non_negative(f'resolution of {c}',
                                                 given['resolution'].get(c, 0.0))
                           for c in self.CHANNELS}
        self.bias = {c: check.finite(f'bias of {c}', given['bias'].get(c, 0.0))
                     for c in self.CHANNELS}
        self.seed = int(seed)
        self._layouts = {}
        self.reset()

    def reset(self):
        """Restart the random sequence."""
        self._rng = np.random.default_rng(self.seed)

    def _entries(self, size):
        """
        Return (indices, noise, resolution, bias) of the read entries of a sample of ``size``.

        The indices in draw order (abs_acc of floors 1..n, stroke, force, ground_acc), each
        with its channel's levels; made once per sample size (the plant node reads every
        sample).
        """
        if size not in self._layouts:
            n = (size - SAMPLE_X) // 3
            channels = ['abs_acc'] * n + ['stroke', 'force', 'ground_acc']
            indices = np.array(list(range(SAMPLE_X + 2 * n, SAMPLE_X + 3 * n))
                               + [SAMPLE_STROKE, SAMPLE_FORCE, SAMPLE_GROUND])
            self._layouts[size] = (indices, *(
                np.array([levels[c] for c in channels])
                for levels in (self.noise, self.resolution, self.bias)))
        return self._layouts[size]

    def read(self, sample):
        """Return the lab's sample vector of a true one (NaN where nothing is measured)."""
        indices, noise, resolution, bias = self._entries(sample.size)
        value = sample[indices] + bias + noise * self._rng.standard_normal(indices.size)
        rounded = resolution > 0.0
        value[rounded] = np.round(value[rounded] / resolution[rounded]) * resolution[rounded]
        out = np.full(sample.size, np.nan)
        out[SAMPLE_T] = sample[SAMPLE_T]
        out[SAMPLE_VOLTAGE] = sample[SAMPLE_VOLTAGE]
        out[indices] = value
        return out

    def draw(self, n, steps):
        """
        Draw the noise of the next ``steps`` readings of ``n`` floors in one go.

        Return (bias, indices, resolution, noise): ``indices``, the read entries of a sample
        vector in draw order, each with its channel's ``bias`` and ``resolution``; ``noise``
        (steps x indices.size), row k the values :meth:`read` adds at the k-th reading after
        the bias (the sensor's noise times a standard normal). The generator advances as ``steps``
        calls of :meth:`read` would advance it: the same standard normals, in the same order.
        """
        indices, noise, resolution, bias = self._entries(SAMPLE_X + 3 * n)
        return (bias, indices, resolution,
                noise * self._rng.standard_normal((steps, indices.size)))


class VoltageLink:
    """
    Transport faults between the controller and the damper, for robustness studies.

    A command sent at sample k reaches the damper ``delay`` samples later; with probability
    ``drop`` (seeded) a command is lost, and the damper keeps the last command that arrived
    (zero-order hold), as a driver does when a message is missing. ``delay = 0`` and
    ``drop = 0`` (the default) is a perfect link.
    """

    def __init__(self, delay=0, drop=0.0, seed=0):
        if isinstance(delay, bool) or int(delay) != delay or delay < 0:
            raise check.ConfigError(f'delay must be an integer >= 0 (samples), got {delay!r}')
        self.delay = int(delay)
        self.drop = check.in_range('drop', drop, 0.0, 1.0, high_open=True)
        self.seed = int(seed)
        self.reset()

    @property
    def perfect(self):
        """Whether the link neither delays nor drops."""
        return self.delay == 0 and self.drop == 0.0

    def reset(self, initial=0.0):
        """Empty the line; the damper holds ``initial`` until the first command arrives."""
        self._rng = np.random.default_rng(self.seed)
        self._line = [None] * self.delay
        self._held = float(initial)
        self.dropped = 0

    def transmit(self, voltage):
        """Send this sample's command; return the command the damper acts on now."""
        if self.drop and self._rng.random() < self.drop:
            self.dropped += 1
            voltage = None
        self._line.append(voltage)
        arrived = self._line.pop(0)
        if arrived is not None:
            self._held = arrived
        return self._held

    def draw_drops(self, steps):
        """
        Return whether each of the next ``steps`` commands is lost (a bool array).

        The generator advances as ``steps`` calls of :meth:`transmit` would advance it;
        ``dropped`` is not counted here.
        """
        if not self.drop:
            return np.zeros(steps, dtype=bool)
        return self._rng.random(steps) < self.drop


class Plant:
    """
    Structure + damper + ground motion, sampled every ``dt`` seconds.

    ``voltage`` passed to :meth:`step` is clipped to [0, damper.v_max]; a non-finite voltage is
    replaced by ``fail_safe_voltage`` and counted in ``rejected_voltages`` (a semi-active
    damper fails passive). ``ground_motion`` is any object with ``at(t)``; a
    :class:`GroundMotion` (which has ``time`` and a vectorised ``at``) is sampled once on the
    plant's grid.
    Before ``control_start`` (s) the plant applies ``fail_safe_voltage`` whatever it is sent,
    so controllers (and identifiers) may run from t = 0 while control starts later. ``link``
    (a :class:`VoltageLink`) injects delay and loss between controller and damper.
    ``noise``: the sensors' errors, a :class:`SensorNoise` (the ideal sensor set, every state
    measured) or a :class:`LabSensors` (a lab's set).
    """

    def __init__(self, structure=None, damper=None, ground_motion=None, dt=1e-3,
                 substeps=None, noise=None, fail_safe_voltage=0.0, control_start=0.0,
                 link=None):
        self.structure = structure if structure is not None else ShearBuilding()
        self.damper = damper if damper is not None else NoDamper()
        self.ground_motion = ground_motion
        self.dt = check.positive('dt', dt)
        if substeps is None:
            substeps = max(1, math.ceil(self.damper.substeps_per_ms * self.dt / 1e-3))
        self.substeps = check.positive_int('substeps', substeps)
        self.noise = noise if noise is not None else SensorNoise()
        self.link = link if link is not None else VoltageLink()
        self.fail_safe_voltage = check.in_range('fail_safe_voltage', fail_safe_voltage, 0.0,
                                                self.damper.v_max)
        self.control_start = check.non_negative('control_start', control_start)
        a, b = self.structure.state_matrices()
        n = self.structure.n
        # the kernels' model vector (layout in _layout)
        self._model = np.concatenate((
            [n], a.ravel(), b[:, 0], b[:, 1], self.structure.C.ravel(), self.structure.masses,
            self.structure.gamma, self.damper.params)).astype(float)
        self._ground_samples = self._sample_ground_motion()
        self._work = np.empty(5 * (2 * n + self.damper.n_states))
        self.reset()
        # load the kernels (from numba's cache) now, not at the first sample of a real-time run
        self.measure()
        self.step(0.0)
        self.reset()

    def _sample_ground_motion(self):
        """x''_g on the plant's sample grid, computed once (zero after the record ends)."""
        if self.ground_motion is None:
            return np.zeros(1)
        if not hasattr(self.ground_motion, 'time'):
            return None
        end = float(np.asarray(self.ground_motion.time)[-1])
        grid = np.arange(int(math.ceil(end / self.dt)) + 2) * self.dt
        return np.asarray(self.ground_motion.at(grid), dtype=float)

    def reset(self):
        """Return to rest at t = 0."""
        n = self.structure.n
        self.k = 0
        self.state = np.zeros(2 * n)
        self.damper_state = self.damper.initial_state()
        self.voltage = self.fail_safe_voltage
        self.rejected_voltages = 0
        #: [dissipated by the damper, by structural damping, input by the ground] (J)
        self.energy = np.zeros(3)
        self.noise.reset()
        self.link.reset(self.fail_safe_voltage)

    @property
    def t(self):
        """Time of the current sample (s)."""
        return self.k * self.dt

    def ground_acceleration(self, k):
        """x''_g at sample k (zero without a ground motion or after its end)."""
        if self._ground_samples is None:
            return float(self.ground_motion.at(k * self.dt))
        return ground_sample(self._ground_samples, k)

    def true_force(self):
        """Damper force (N) at the current state with the voltage currently applied."""
        stroke, rate = _stroke(self._model, self.state, 0)
        return self.damper.force(self.damper_state, stroke, rate, self.voltage)[0]

    def _sample_vector(self):
        """Return the true sensor outputs at t_k as a sample vector (see :mod:`signals`)."""
        sample = np.empty(SAMPLE_X + 3 * self.structure.n)
        _measure(self.damper.model_id, self._model, self.state, self.damper_state, self.voltage,
                 self.t, self.ground_acceleration(self.k), sample, self._work)
        return sample

    def measure(self, with_noise=True):
        """
        Sensor outputs at t_k (noise and bias applied when configured and asked for).

        With the lab sensor set (``noise`` a :class:`LabSensors`), what the lab reads, unless
        ``with_noise`` is false: then the true outputs of the ideal set.
        """
        sample = self._sample_vector()
        if not (with_noise and self.noise.active):
            return Measurement.from_vector(sample)
        if isinstance(self.noise, LabSensors):
            return Measurement.from_vector(self.noise.read(sample))
        n = self.structure.n
        x = self.noise.apply('x', sample[SAMPLE_X:SAMPLE_X + n])
        xd = self.noise.apply('xd', sample[SAMPLE_X + n:SAMPLE_X + 2 * n])
        abs_acc = self.noise.apply('abs_acc', sample[SAMPLE_X + 2 * n:])
        ag = float(self.noise.apply('ground_acc', sample[SAMPLE_GROUND]))
        force = float(self.noise.apply('force', sample[SAMPLE_FORCE]))
        return Measurement(t=self.t, x=x, xd=xd, abs_acc=abs_acc, ground_acc=ag, force=force,
                           stroke=self.structure.damper_displacement(x),
                           stroke_rate=self.structure.damper_velocity(xd),
                           voltage=self.voltage)

    def step(self, voltage):
        """Apply ``voltage`` over [t_k, t_k+1] and advance one sample."""
        voltage = float(voltage)
        if not self.link.perfect:
            voltage = self.link.transmit(voltage)
        self.voltage, rejected = _step(
            self.damper.model_id, self._model, self.state, self.damper_state, self.energy,
            self._work, self.dt, self.substeps, self.control_start, self.fail_safe_voltage,
            self.damper.v_max, self.k, voltage, self.ground_acceleration(self.k),
            self.ground_acceleration(self.k + 1))
        self.rejected_voltages += int(rejected)
        self.k += 1
