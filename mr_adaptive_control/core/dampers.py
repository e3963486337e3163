"""
MR damper models for the simulated plant.

Each model is a small class holding its parameters as a float64 vector ``params`` and an
internal state vector, and a numba-compiled right-hand side of the common signature::

    force = rhs(state, at, stroke, stroke_rate, voltage, params, pat, dstate_out, dat)

(reached through :func:`damper_rhs_at` with the class's ``model_id``, or :func:`damper_rhs`
for whole vectors), which reads the state from ``state[at:]`` and the parameters from
``params[pat:]``, writes d(state)/dt into ``dstate_out[dat:]`` and returns the damper force
(N) for the given state, damper displacement ``stroke`` (m), velocity ``stroke_rate`` (m/s)
and commanded voltage (V). The plant integrates structure and damper together through it, so
every model plugs into the same integrator. A positive force opposes a positive stroke rate.

Models: :class:`NoDamper` (``none``), the paper's model :class:`PaperDamper` (``seed``),
the Bouc-Wen damper of Dyke et al. 1996 :class:`BoucWenDamper` (``bouc-wen``) and the
modified Bouc-Wen damper of Spencer et al. 1997 :class:`SpencerDamper` (``spencer``).
:func:`prescribed_stroke_loop` drives any of them with a sinusoidal stroke (hysteresis loops).
"""

import inspect
import math

import numpy as np

from mr_adaptive_control.core import validation as check
from mr_adaptive_control.core.jit import kernel


#: Model ids of :func:`damper_rhs` (one per class, its ``model_id``).
NO_DAMPER_ID, PAPER_ID, BOUC_WEN_ID, SPENCER_ID = 0, 1, 2, 3


@kernel(inline='always')
def _no_damper_rhs(state, at, stroke, stroke_rate, voltage, params, pat, dstate, dat):
    dstate[dat] = 0.0
    return 0.0


@kernel(inline='always')
def _paper_rhs(state, at, stroke, stroke_rate, voltage, params, pat, dstate, dat):
    sigma_a, sigma_0, sigma_1 = params[pat], params[pat + 1], params[pat + 2]
    sigma_2, sigma_b, a_0 = params[pat + 3], params[pat + 4], params[pat + 5]
    z = state[at]
    zdot = stroke_rate - sigma_0 * a_0 * abs(stroke_rate) * z          # eq. (2)
    dstate[dat] = zdot
    return (sigma_a * z + sigma_0 * z * voltage + sigma_1 * zdot       # eq. (1)
            + sigma_2 * stroke_rate + sigma_b * stroke_rate * voltage)


class DamperModel:
    """Common parts of the damper models: voltage range, state size, integration hints."""

    name = ''
    model_id = NO_DAMPER_ID
    #: substeps per millisecond the plant's RK4 needs for < 0.1 % force change on halving
    substeps_per_ms = 1

    def __init__(self, params, v_max, n_states):
        self.params = np.ascontiguousarray(params, dtype=float)
        self.v_max = check.positive('v_max', v_max)
        self.n_states = n_states

    def initial_state(self, voltage=0.0):
        """Return the internal state at rest (a voltage filter, if any, settled at ``voltage``)."""
        return np.zeros(self.n_states)

    def force(self, state, stroke, stroke_rate, voltage):
        """Return the damper force in N and the state derivative (for tests and tools)."""
        dstate = np.zeros(self.n_states)
        f = damper_rhs(self.model_id, np.asarray(state, dtype=float), float(stroke),
                       float(stroke_rate), float(voltage), self.params, dstate)
        return f, dstate

    def advance(self, state, rate_start, rate_end, voltage, dt, substeps=10):
        """
        Return the state after ``dt`` under a prescribed stroke rate, RK4 with ``substeps``.

        The stroke rate goes linearly from ``rate_start`` to ``rate_end`` over the step and the
        voltage is held: a damper test rig driven by a velocity record (section III.C).
        """
        state = np.asarray(state, dtype=float)
        h = dt / substeps
        for s in range(substeps):
            def rate(frac, s=s):
                return rate_start + (rate_end - rate_start) * (s + frac) / substeps
            d1 = self.force(state, 0.0, rate(0.0), voltage)[1]
            d2 = self.force(state + 0.5 * h * d1, 0.0, rate(0.5), voltage)[1]
            d3 = self.force(state + 0.5 * h * d2, 0.0, rate(0.5), voltage)[1]
            d4 = self.force(state + h * d3, 0.0, rate(1.0), voltage)[1]
            state = state + h / 6.0 * (d1 + 2 * d2 + 2 * d3 + d4)
        return state


class NoDamper(DamperModel):
    """The uncontrolled structure: no damper at all (zero force)."""

    name = 'none'
    model_id = NO_DAMPER_ID

    def __init__(self, v_max=2.25):
        super().__init__(np.zeros(1), v_max, 1)


#: "True" parameters of the paper's model (1)-(2) that mimic the Dyke et al. 1996 Bouc-Wen
#: damper (n = 1, A = 1.2, gamma = beta = 300 1/m): z_paper = z_BW / A gives
#: sigma_0 a_0 = gamma + beta, sigma_a = alpha_a A, sigma_0 = alpha_b A, sigma_2 = c0a,
#: sigma_b = c0b. sigma_1 has no Bouc-Wen counterpart; 1000 N*s/m is chosen so it is
#: identifiable (theta_3 = sigma_0 sigma_1 a_0 must be non-zero for sigma_0 a_0 to be).
PAPER_TRUE = {
    'sigma_a': 1.0872e5 * 1.2,      # N/m
    'sigma_0': 4.9616e5 * 1.2,      # N/(m V)
    'sigma_1': 1000.0,              # N s/m
    'sigma_2': 440.0,               # N s/m
    'sigma_b': 4400.0,              # N s/(m V)
    'a_0': 600.0 / (4.9616e5 * 1.2),  # (sigma_0 a_0 = 600 1/m)
}


class PaperDamper(DamperModel):
    """
    The paper's model, eqs. (1)-(2): f = sa z + s0 z v + s1 z' + s2 x' + sb x' v.

    z' = x' - s0 a0 |x'| z. State: z (m). The voltage acts instantaneously (the model has no
    voltage filter). Defaults: :data:`PAPER_TRUE`, 0-2.25 V.
    """

    name = 'seed'
    model_id = PAPER_ID
    #: at 1 kHz with 1 substep, halving the step changes the force by <= 0.013 % RMS (strokes
    #: to 9 cm, bang-bang voltage); RK4 stays stable while sigma_0 a_0 |x'| h < 2.8 (4.6 m/s)
    substeps_per_ms = 1

    def __init__(self, sigma_a=PAPER_TRUE['sigma_a'], sigma_0=PAPER_TRUE['sigma_0'],
                 sigma_1=PAPER_TRUE['sigma_1'], sigma_2=PAPER_TRUE['sigma_2'],
                 sigma_b=PAPER_TRUE['sigma_b'], a_0=PAPER_TRUE['a_0'], v_max=2.25):
        values = [check.non_negative(name, value) for name, value in (
            ('sigma_a', sigma_a), ('sigma_0', sigma_0), ('sigma_1', sigma_1),
            ('sigma_2', sigma_2), ('sigma_b', sigma_b))]
        values.append(check.positive('a_0', a_0))
        super().__init__(values, v_max, 1)

    @property
    def theta(self):
        """Return the true theta_M of eq. (4): (sa, s0, s0 s1 a0, s1 + s2, sb)."""
        sa, s0, s1, s2, sb, a0 = self.params
        return np.array([sa, s0, s0 * s1 * a0, s1 + s2, sb])


@kernel(inline='always')
def _hysteretic_rate(z, rate, gamma, beta, a, n):
    """Bouc-Wen evolution z' = -gamma |r| z |z|^(n-1) - beta r |z|^n + A r for the rate r."""
    az = abs(z)
    if n == 1.0:
        zn1 = 1.0
    elif n == 2.0:
        zn1 = az
    else:
        zn1 = az ** (n - 1.0)
    return -gamma * abs(rate) * z * zn1 - beta * rate * zn1 * az + a * rate


@kernel(inline='always')
def _filtered_voltage(u, voltage, eta, filtered, dstate, dat):
    """Voltage the fluid sees and d(u)/dt into ``dstate[dat]``: u' = -eta (u - v) or u = v."""
    if filtered > 0.5:
        dstate[dat] = -eta * (u - voltage)
        return u
    dstate[dat] = 0.0
    return voltage


@kernel(inline='always')
def _bouc_wen_rhs(state, at, stroke, stroke_rate, voltage, params, pat, dstate, dat):
    # params: c0a, c0b, alpha_a, alpha_b, gamma, beta, A, n, eta, filtered; state: z, u
    u = _filtered_voltage(state[at + 1], voltage, params[pat + 8], params[pat + 9], dstate,
                          dat + 1)
    dstate[dat] = _hysteretic_rate(state[at], stroke_rate, params[pat + 4], params[pat + 5],
                                   params[pat + 6], params[pat + 7])
    return ((params[pat] + params[pat + 1] * u) * stroke_rate
            + (params[pat + 2] + params[pat + 3] * u) * state[at])


@kernel(inline='always')
def _spencer_rhs(state, at, stroke, stroke_rate, voltage, params, pat, dstate, dat):
    # params: c0a, c0b, k0, c1a, c1b, k1, x0 (0 without preload), alpha_a, alpha_b, gamma,
    # beta, A, n, eta, filtered; state: y, z, u
    u = _filtered_voltage(state[at + 2], voltage, params[pat + 13], params[pat + 14], dstate,
                          dat + 2)
    c0 = params[pat] + params[pat + 1] * u
    c1 = params[pat + 3] + params[pat + 4] * u
    alpha = params[pat + 7] + params[pat + 8] * u
    z = state[at + 1]
    ydot = (alpha * z + c0 * stroke_rate + params[pat + 2] * (stroke - state[at])) / (c0 + c1)
    dstate[dat] = ydot
    dstate[dat + 1] = _hysteretic_rate(z, stroke_rate - ydot, params[pat + 9],
                                       params[pat + 10], params[pat + 11], params[pat + 12])
    return c1 * ydot + params[pat + 5] * (stroke - params[pat + 6])


@kernel(inline='always')
def damper_rhs_at(model_id, state, at, stroke, stroke_rate, voltage, params, pat, dstate, dat):
    """
    Dispatch to the right-hand side of model ``model_id`` (the class attribute).

    The model's state is ``state[at:]``, its parameters ``params[pat:]``, and its derivative
    goes to ``dstate[dat:]``: offsets into flat vectors rather than views, so the plant's
    integrator makes no array per stage.
    One compiled entry point with the models' functions as globals (not as first-class
    function arguments) is what lets numba cache the plant's integrator between processes.
    """
    if model_id == PAPER_ID:
        return _paper_rhs(state, at, stroke, stroke_rate, voltage, params, pat, dstate, dat)
    if model_id == BOUC_WEN_ID:
        return _bouc_wen_rhs(state, at, stroke, stroke_rate, voltage, params, pat, dstate, dat)
    if model_id == SPENCER_ID:
        return _spencer_rhs(state, at, stroke, stroke_rate, voltage, params, pat, dstate, dat)
    return _no_damper_rhs(state, at, stroke, stroke_rate, voltage, params, pat, dstate, dat)


@kernel
def damper_rhs(model_id, state, stroke, stroke_rate, voltage, params, dstate):
    """:func:`damper_rhs_at` of a whole state vector: d(state)/dt into ``dstate``."""
    return damper_rhs_at(model_id, state, 0, stroke, stroke_rate, voltage, params, 0, dstate,
                         0)


def _bouc_wen_shape(gamma, beta, a, n):
    """Check the Bouc-Wen shape parameters (gamma, beta, A, n) and return them as floats."""
    gamma = check.non_negative('gamma', gamma)
    beta = check.non_negative('beta', beta)
    if gamma + beta <= 0.0:
        raise check.ConfigError(f'gamma + beta must be > 0 (bounded hysteresis), got '
                                f'{gamma!r} + {beta!r}')
    a = check.positive('A', a)
    n = check.finite('n', n)
    if n < 1.0:
        raise check.ConfigError(f'n must be >= 1, got {n!r}')
    return gamma, beta, a, n


class _FilteredDamper(DamperModel):
    """A damper whose last state is the first-order voltage filter u' = -eta (u - v)."""

    def initial_state(self, voltage=0.0):
        """Return the internal state at rest with the voltage filter settled at ``voltage``."""
        state = np.zeros(self.n_states)
        state[-1] = float(voltage)
        return state


#: Dyke, Spencer, Sain & Carlson 1996, "Modeling and control of magnetorheological dampers
#: for seismic response reduction", Smart Mater. Struct. 5:565-575 (0-2.25 V), converted to
#: SI. See :class:`BoucWenDamper` for what could be verified.
DYKE_1996 = {
    'c0a': 440.0,           # N s/m    (4.40 N s/cm)
    'c0b': 4400.0,          # N s/(m V) (44.0 N s/(cm V))
    'alpha_a': 1.0872e5,    # N/m
    'alpha_b': 4.9616e5,    # N/(m V)
    'gamma': 300.0,         # 1/m      (3 1/cm)
    'beta': 300.0,          # 1/m      (3 1/cm)
    'A': 1.2,               # -
    'n': 1.0,               # -
    'eta': 50.0,            # 1/s
}


class BoucWenDamper(_FilteredDamper):
    """
    Bouc-Wen MR damper of Dyke et al. 1996: f = c0 x' + alpha z.

    z' = -gamma |x'| z |z|^(n-1) - beta x' |z|^n + A x', alpha = alpha_a + alpha_b u,
    c0 = c0a + c0b u, and the coil/driver lag u' = -eta (u - v) between the commanded voltage
    v and the voltage u the fluid sees. State: (z (m), u (V)). ``voltage_filter=False`` drops
    the lag (u = v), as the paper's model (1)-(2) assumes.

    Defaults :data:`DYKE_1996`. Sources: the digits of alpha_a (1.0872) and the values A = 1.2,
    n = 1, eta = 50 1/s and gamma = beta = 300 were found in a public MATLAB script that says
    it takes its parameters from Dyke et al. 1996 (M. Azimi, "Structural Dynamics and Vibration
    Control"); that script's units are garbled (alpha_a = 1.0872e6 N/m, c0a = 44 and c0b = 440
    N s/m, alpha_b = 4.6916e6, gamma in 1/m^2), so it confirms the digits but not the units. The
    SI values here (alpha_a = 1.0872e5 N/m, alpha_b = 4.9616e5 N/(m V), c0a = 4.40 N s/cm,
    c0b = 44.0 N s/(cm V), gamma = beta = 3 1/cm) are as widely quoted from the paper and could
    not be checked against its text; they do reproduce the yield forces of the project notes,
    alpha A / (gamma + beta) = 217 N at 0 V and 2450 N at 2.25 V.
    """

    name = 'bouc-wen'
    model_id = BOUC_WEN_ID
    #: at 1 kHz with 1 substep, halving the step changes the force by <= 0.007 % RMS (strokes
    #: to 9 cm, bang-bang voltage); RK4 stays stable while (gamma + beta) |x'| h < 2.8
    substeps_per_ms = 1

    def __init__(self, c0a=DYKE_1996['c0a'], c0b=DYKE_1996['c0b'],
                 alpha_a=DYKE_1996['alpha_a'], alpha_b=DYKE_1996['alpha_b'],
                 gamma=DYKE_1996['gamma'], beta=DYKE_1996['beta'], A=DYKE_1996['A'],
                 n=DYKE_1996['n'], eta=DYKE_1996['eta'], v_max=2.25, voltage_filter=True):
        values = [check.non_negative(name, value) for name, value in (
            ('c0a', c0a), ('c0b', c0b), ('alpha_a', alpha_a), ('alpha_b', alpha_b))]
        values.extend(_bouc_wen_shape(gamma, beta, A, n))
        values.append(check.positive('eta', eta))
        self.voltage_filter = bool(voltage_filter)
        values.append(1.0 if self.voltage_filter else 0.0)
        super().__init__(values, v_max, 2)

    def yield_force(self, voltage):
        """Return the saturated hysteretic force alpha(v) (A / (gamma + beta))^(1/n) (N)."""
        alpha_a, alpha_b, gamma, beta, a, n = self.params[2:8]
        return (alpha_a + alpha_b * voltage) * (a / (gamma + beta)) ** (1.0 / n)


#: Spencer, Dyke, Sain & Carlson 1997, "Phenomenological model of a magnetorheological
#: damper", ASCE J. Eng. Mech. 123(3):230-238, the generalized model's parameters (table 1,
#: cgs units there), converted to SI: N/cm x 100 = N/m, N s/cm x 100 = N s/m, 1/cm^2 x 1e4 =
#: 1/m^2, cm / 100 = m. See :class:`SpencerDamper` for the source check.
SPENCER_1997 = {
    'c0a': 2100.0,          # N s/m     (21.0 N s/cm)
    'c0b': 350.0,           # N s/(m V)  (3.50 N s/(cm V))
    'k0': 4690.0,           # N/m       (46.9 N/cm)
    'c1a': 28300.0,         # N s/m     (283 N s/cm)
    'c1b': 295.0,           # N s/(m V)  (2.95 N s/(cm V))
    'k1': 500.0,            # N/m       (5.00 N/cm)
    'x0': 0.143,            # m         (14.3 cm)
    'alpha_a': 14000.0,     # N/m       (140 N/cm)
    'alpha_b': 69500.0,     # N/(m V)    (695 N/(cm V))
    'gamma': 3.63e6,        # 1/m^2     (363 1/cm^2)
    'beta': 3.63e6,         # 1/m^2     (363 1/cm^2)
    'A': 301.0,             # -
    'n': 2.0,               # -
    'eta': 190.0,           # 1/s
}


class SpencerDamper(_FilteredDamper):
    """
    Modified Bouc-Wen MR damper of Spencer et al. 1997: f = c1 y' + k1 (x - x0).

    z' = -gamma |x'-y'| z |z|^(n-1) - beta (x'-y') |z|^n + A (x'-y'),
    y' = (alpha z + c0 x' + k0 (x - y)) / (c0 + c1), alpha = alpha_a + alpha_b u,
    c1 = c1a + c1b u, c0 = c0a + c0b u, u' = -eta (u - v). State: (y (m), z (m), u (V)).

    The accumulator term k1 (x - x0) holds a constant preload -k1 x0 (-71.5 N with the
    defaults) at x = 0. A structure would feel it as a static load and settle at an offset,
    so by default (``include_preload=False``) the plant's force drops the constant part and
    keeps the spring: f = c1 y' + k1 x. ``include_preload=True`` gives the model as printed.
    ``voltage_filter=False`` drops the voltage lag (u = v).

    Defaults :data:`SPENCER_1997`. Source check: all fourteen values, in the paper's cgs units
    (c0a = 21.0, c0b = 3.50, k0 = 46.9, c1a = 283, c1b = 2.95, k1 = 5.00, x0 = 14.3,
    alpha_a = 140, alpha_b = 695, gamma = beta = 363, A = 301, n = 2, eta = 190), match a
    public MATLAB script that simulates this model; the paper itself could not be read. The
    model is stiff: |d z'/dz| ~ 2 (gamma + beta) |z| |x' - y'| ~ 1e5 |x'| 1/s (x' in m/s),
    hence the substeps; raise ``substeps_per_ms`` for stroke rates above 0.5 m/s.
    """

    name = 'spencer'
    model_id = SPENCER_ID
    #: RK4 is stable, and halving the step then changes the force by < 0.001 % RMS, while
    #: |x'| <~ substeps_per_ms / 30 m/s; 16 covers 0.5 m/s (twice the 1.5 cm, 2.5 Hz test's
    #: peak rate). Beyond that the force error jumps (1-3 % at 0.6-0.7 m/s), then diverges.
    substeps_per_ms = 16

    def __init__(self, c0a=SPENCER_1997['c0a'], c0b=SPENCER_1997['c0b'],
                 k0=SPENCER_1997['k0'], c1a=SPENCER_1997['c1a'], c1b=SPENCER_1997['c1b'],
                 k1=SPENCER_1997['k1'], x0=SPENCER_1997['x0'],
                 alpha_a=SPENCER_1997['alpha_a'], alpha_b=SPENCER_1997['alpha_b'],
                 gamma=SPENCER_1997['gamma'], beta=SPENCER_1997['beta'], A=SPENCER_1997['A'],
                 n=SPENCER_1997['n'], eta=SPENCER_1997['eta'], v_max=2.25,
                 include_preload=False, voltage_filter=True):
        values = [check.non_negative(name, value) for name, value in (
            ('c0a', c0a), ('c0b', c0b), ('k0', k0))]
        values.append(check.positive('c1a', c1a))
        values.extend(check.non_negative(name, value) for name, value in (
            ('c1b', c1b), ('k1', k1)))
        self.x0 = check.finite('x0', x0)
        self.include_preload = bool(include_preload)
        values.append(self.x0 if self.include_preload else 0.0)
        values.extend(check.non_negative(name, value) for name, value in (
            ('alpha_a', alpha_a), ('alpha_b', alpha_b)))
        values.extend(_bouc_wen_shape(gamma, beta, A, n))
        values.append(check.positive('eta', eta))
        self.voltage_filter = bool(voltage_filter)
        values.append(1.0 if self.voltage_filter else 0.0)
        super().__init__(values, v_max, 3)


MODELS = {'none': NoDamper, 'seed': PaperDamper, 'bouc-wen': BoucWenDamper,
          'spencer': SpencerDamper}


def make_damper(name, **params):
    """
    Build a damper model by name (``none``, ``seed``, ``bouc-wen``, ``spencer``).

    Keyword arguments override the model's constructor defaults; an unknown one raises
    :class:`ConfigError` naming it and the model's parameters.
    """
    try:
        cls = MODELS[name]
    except KeyError:
        raise check.ConfigError(
            f'damper must be one of {", ".join(sorted(MODELS))}, got {name!r}') from None
    allowed = list(inspect.signature(cls).parameters)
    unknown = sorted(set(params) - set(allowed))
    if unknown:
        raise check.ConfigError(f'{", ".join(unknown)} is not a parameter of damper {name!r}; '
                                f'use {", ".join(allowed)}')
    return cls(**params)


@kernel
def _drive_stroke(model_id, params, state, amplitude, omega, voltages, dt, substeps, forces):
    """RK4 of the damper state under x = amplitude sin(omega t); forces[i] at t = i dt."""
    q = state.size
    h = dt / substeps
    k = np.empty(4 * q)                     # the stages' derivatives, one after the other
    trial = np.empty(q)
    scratch = np.empty(q)
    offsets = (0.0, 0.5, 0.5, 1.0)
    forces[0] = damper_rhs(model_id, state, 0.0, amplitude * omega, voltages[0], params, scratch)
    for i in range(voltages.size):
        v = voltages[i]
        for step in range(substeps):
            t0 = i * dt + step * h
            for stage in range(4):
                frac = offsets[stage]
                for j in range(q):
                    trial[j] = (state[j] if stage == 0 else
                                state[j] + frac * h * k[(stage - 1) * q + j])
                t = t0 + frac * h
                damper_rhs_at(model_id, trial, 0, amplitude * math.sin(omega * t),
                              amplitude * omega * math.cos(omega * t), v, params, 0, k,
                              stage * q)
            for j in range(q):
                state[j] += h / 6.0 * (k[j] + 2.0 * k[q + j] + 2.0 * k[2 * q + j] + k[3 * q + j])
        t = (i + 1) * dt
        forces[i + 1] = damper_rhs(model_id, state, amplitude * math.sin(omega * t),
                                   amplitude * omega * math.cos(omega * t), v, params,
                                   scratch)


def prescribed_stroke_loop(model, amplitude, frequency, voltage, cycles, dt=1e-4):
    """
    Drive ``model`` with x = amplitude sin(2 pi f t) and return its last cycle.

    ``voltage`` is a constant (V) or one value per step of dt (held over that step, length
    ``cycles`` x steps per cycle). The state starts at rest with any voltage filter settled at
    the first voltage and is integrated by RK4 with the model's ``substeps_per_ms``; dt is
    shortened so a cycle holds a whole number of steps. Returns (t, x, x', f) over the last
    cycle, both ends included: the force-displacement and force-velocity hysteresis loops of
    the paper's section III.C (there a 1.5 cm sinusoid).
    """
    amplitude = check.positive('amplitude', amplitude)
    frequency = check.positive('frequency', frequency)
    cycles = check.positive_int('cycles', cycles)
    dt = check.positive('dt', dt)
    per_cycle = max(1, round(1.0 / (frequency * dt)))
    dt = 1.0 / (frequency * per_cycle)
    total = cycles * per_cycle
    if np.ndim(voltage) == 0:
        voltages = np.full(total, check.in_range('voltage', voltage, 0.0, model.v_max))
    else:
        voltages = check.finite_array('voltage', voltage, (total,))
        if voltages.min() < 0.0 or voltages.max() > model.v_max:
            raise check.ConfigError(f'voltage must be in [0, {model.v_max}] everywhere')
    substeps = max(1, math.ceil(model.substeps_per_ms * dt / 1e-3))
    forces = np.empty(total + 1)
    omega = 2.0 * math.pi * frequency
    _drive_stroke(model.model_id, model.params, model.initial_state(voltages[0]), amplitude,
                  omega, voltages, dt, substeps, forces)
    t = np.arange(total - per_cycle, total + 1) * dt
    return (t, amplitude * np.sin(omega * t), amplitude * omega * np.cos(omega * t),
            forces[total - per_cycle:])
