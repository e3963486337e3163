"""
Adaptive inverse voltage controller, eq. (14).

Solving the identified model (1) with the observer's z' (9) for the voltage that makes the
force equal the command f_c over the next sample:

    f_c = sa z + s1 (x' - s0a0 |x'| z - L eps) + s2 x' + v (s0 z + sb x')

so, with beta = s0_hat z_hat + sb_hat x' (the voltage's gain on the force),

    v_c = (f_c - {sa_hat z_hat - theta3_hat |x'| z_hat + theta4_hat x' - s1_hat L eps}) / d_beta

where theta3 = s0 s1 a0 and theta4 = s1 + s2 (4). This is the printed (14) with the two slips
the notes found corrected: the printed "sigma_1 a0_hat |x'| z_hat" is theta3_hat |x'| z_hat, and
"-L eps" comes from sigma_1 z', so it is -s1_hat L eps. d_beta replaces beta by delta inside the
dead band |beta| <= delta (no division by a vanishing gain), and v is clipped to [0, Vmax].
The compiled kernel :func:`inverse_update` holds this math, for the class and for the compiled
closed loop (:mod:`compiled`) alike.

With ``voltage_filter`` tau > 0 the voltage sent is that clipped v low-pass filtered,
v_k = e^(-dt/tau) v_k-1 + (1 - e^(-dt/tau)) v (a first-order lag, exact for v held over a
sample): noisy stroke rates and forces make (14) switch between 0 and Vmax from sample to
sample, and each switch is a force step on floor 1; the lag smooths them, at a cost in the
noise-free response (the README's noise rows; 0, the default, is the paper's law).

Read the other way, the same model gives the forces the inverse can command over the next
sample, f = passive + d_beta v for v in [0, Vmax] (:func:`force_range`): what the identified
damper can produce at the current state, which a force law may respect (the reference
controller's ``command_limit`` and ``anti_windup``). The range is the damper's, not the lag's:
with ``voltage_filter`` one sample reaches only part of it.
"""

import math

import numpy as np

from mr_adaptive_control.core import validation as check
from mr_adaptive_control.core.identifier import sigma_1_hat
from mr_adaptive_control.core.jit import kernel, state_value
from mr_adaptive_control.core.signals import all_finite

# Layout of the state vector (voltage, unclipped v_c, rejected count) and of the parameters.
_VOLTAGE, _UNCLIPPED, _REJECTED = range(3)
_V_MAX, _DELTA, _OBSERVER_GAIN, _FILTER_DECAY = range(4)


@kernel(inline='always')
def _identified_model(p, rate, theta, at, z_hat, eps, sigma_1):
    """Return (passive force, d_beta) of (14): f = passive + d_beta v over the next sample."""
    beta = theta[at + 1] * z_hat + theta[at + 4] * rate
    d_beta = beta if abs(beta) > p[_DELTA] else p[_DELTA]
    passive = (theta[at] * z_hat - theta[at + 2] * abs(rate) * z_hat + theta[at + 3] * rate
               - sigma_1 * p[_OBSERVER_GAIN] * eps)
    return passive, d_beta


@kernel(error_model='numpy')
def force_range(p, rate, theta, at, z_hat, eps, sigma_1):
    """
    Return (low, high): the forces (14) can command over the next sample, v in [0, v_max].

    The inputs as :func:`inverse_update`'s; (-inf, inf) when one is not finite (no limit is
    known then), and for a range that overflows.
    """
    if not (np.isfinite(rate) and np.isfinite(z_hat) and np.isfinite(eps)
            and np.isfinite(sigma_1) and all_finite(theta, at, at + 5)):
        return -np.inf, np.inf
    passive, d_beta = _identified_model(p, rate, theta, at, z_hat, eps, sigma_1)
    span = d_beta * p[_V_MAX]
    low, high = passive + min(span, 0.0), passive + max(span, 0.0)
    if not (np.isfinite(low) and np.isfinite(high)):
        return -np.inf, np.inf
    return low, high


@kernel(error_model='numpy')
def inverse_update(state, p, force_command, rate, theta, at, z_hat, eps, sigma_1):
    """
    Eq. (14): return v in [0, v_max] for f_c given x' and the estimate (theta, z_hat, eps).

    theta_M is ``theta[at:at + 5]`` (an offset, so the compiled loop passes the identifier's
    state, no view). In place on the state; a non-finite input, or one whose v_c overflows,
    is rejected (counted) and the last voltage returned.
    """
    if not (np.isfinite(force_command) and np.isfinite(rate) and np.isfinite(z_hat)
            and np.isfinite(eps) and all_finite(theta, at, at + 5)):
        state[_REJECTED] += 1.0
        return state[_VOLTAGE]
    passive, d_beta = _identified_model(p, rate, theta, at, z_hat, eps, sigma_1)
    v_c = (force_command - passive) / d_beta
    if not np.isfinite(v_c):
        # overflow of huge-but-finite inputs (or a non-finite sigma_2): hold, as for NaN
        state[_REJECTED] += 1.0
        return state[_VOLTAGE]
    state[_UNCLIPPED] = v_c
    voltage = min(max(v_c, 0.0), p[_V_MAX])
    decay = p[_FILTER_DECAY]
    if decay > 0.0:
        voltage = decay * state[_VOLTAGE] + (1.0 - decay) * voltage
    state[_VOLTAGE] = voltage
    return voltage


@kernel
def voltage_command(state):
    """Return the last v_c before clipping (V), the loop's ``voltage_command`` telemetry."""
    return state[_UNCLIPPED]


class InverseVoltageController:
    """
    Eq. (14): the voltage that makes the identified damper produce f_c.

    ``v_max`` (V) > 0, dead band ``delta`` > 0 (N/V: the unit of beta), ``observer_gain`` L of
    (9) (the identifier's), ``fail_safe_voltage`` in [0, v_max] used until a first valid
    sample (the filter starts from it), ``voltage_filter`` tau >= 0 (s; 0: off) and the sample
    time ``dt`` (s) of the module doc's voltage lag. A non-finite input, or one so large that
    v_c overflows, is rejected (counted in ``rejected``) and the last voltage held.
    """

    def __init__(self, v_max=2.25, delta=10.0, observer_gain=0.0, fail_safe_voltage=0.0,
                 voltage_filter=0.0, dt=1e-3):
        self.v_max = check.positive('v_max', v_max)
        self.delta = check.positive('delta', delta)
        self.observer_gain = check.non_negative('observer_gain', observer_gain)
        self.fail_safe_voltage = check.in_range('fail_safe_voltage', fail_safe_voltage, 0.0,
                                                self.v_max)
        self.voltage_filter = check.non_negative('voltage_filter', voltage_filter)
        self.dt = check.positive('dt', dt)
        decay = math.exp(-self.dt / self.voltage_filter) if self.voltage_filter > 0.0 else 0.0
        self._params = np.array([self.v_max, self.delta, self.observer_gain, decay])
        self._state = np.zeros(3)
        self.reset()
        # load the kernels (from numba's cache) now, not at the first sample of a real-time run
        inverse_update(self._state.copy(), self._params, 0.0, 0.0, np.zeros(5), 0, 0.0, 0.0,
                       0.0)
        voltage_command(self._state)
        force_range(self._params, 0.0, np.zeros(5), 0, 0.0, 0.0, 0.0)
        sigma_1_hat(0.0, 0.0)                   # estimate.sigma_1 of the first update

    def reset(self):
        """Start at the fail-safe voltage."""
        self._state[:] = (self.fail_safe_voltage, self.fail_safe_voltage, 0.0)

    voltage = state_value(_VOLTAGE, float, 'Return the last voltage, clipped to [0, v_max] (V).')

    @property
    def voltage_unclipped(self):
        """Return the last v_c before clipping (V)."""
        return float(voltage_command(self._state))

    rejected = state_value(_REJECTED, int, 'Return the number of rejected inputs.')

    def force_range(self, measurement, estimate):
        """Return (low, high) N: the forces :meth:`update` can command now (module doc)."""
        low, high = force_range(self._params, float(measurement.stroke_rate),
                                np.ascontiguousarray(estimate.theta, dtype=float), 0,
                                float(estimate.z_hat), float(estimate.epsilon), estimate.sigma_1)
        return float(low), float(high)

    def update(self, force_command, measurement, estimate):
        """Return v in [0, v_max] for f_c given the sample and the identifier's estimate."""
        return float(inverse_update(
            self._state, self._params, float(force_command), float(measurement.stroke_rate),
            np.ascontiguousarray(estimate.theta, dtype=float), 0, float(estimate.z_hat),
            float(estimate.epsilon), estimate.sigma_1))
