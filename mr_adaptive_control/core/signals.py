"""
The sample that passes from the plant to the controllers, and the controller interface.

A :class:`Measurement` is what the sensors report at sample time t_k. A controller turns it into
the voltage that is applied over [t_k, t_k+1] (one sample of zero-order hold), in the offline
runner and in the ROS graph alike.

The compiled kernels of the controllers read a sample as one float64 vector (``vector``):
``t, ground_acc, force, stroke, stroke_rate, voltage`` at the indices below, then ``x``, ``xd``
and ``abs_acc`` (n floors each, from ``SAMPLE_X``). The plant's kernel writes the same layout,
so the offline compiled loop and the nodes feed the controllers the very same numbers.
"""

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from mr_adaptive_control.core.jit import kernel

#: Indices of the scalars in a sample vector; the floors' x, xd, abs_acc follow from SAMPLE_X.
SAMPLE_T, SAMPLE_GROUND, SAMPLE_FORCE, SAMPLE_STROKE, SAMPLE_RATE, SAMPLE_VOLTAGE = range(6)
SAMPLE_X = 6


@kernel
def sample_floors(sample):
    """Return the number of floors n of a sample vector (6 + 3 n entries)."""
    return (sample.size - SAMPLE_X) // 3


@kernel(inline='always')
def finite_sample(sample):
    """
    Return whether every value of a sample vector is finite.

    One sum instead of a test per value: a NaN or inf anywhere makes it non-finite (so would
    values near 1e308 whose sum overflows, which no sensor reports).
    """
    total = 0.0
    for i in range(sample.size):
        total += sample[i]
    return np.isfinite(total)


@kernel(inline='always')
def all_finite(values, start, stop):
    """Return whether every entry of ``values[start:stop]`` is finite (a test per value)."""
    for i in range(start, stop):
        if not np.isfinite(values[i]):
            return False
    return True


@dataclass(frozen=True)
class Measurement:
    """
    Sensor outputs at sample time ``t`` (s), SI units, coordinates relative to the ground.

    ``x``/``xd``: floor displacements (m) and velocities (m/s); ``abs_acc``: absolute floor
    accelerations (m/s^2); ``ground_acc``: x''_g (m/s^2); ``force``: measured damper force (N);
    ``stroke``/``stroke_rate``: damper displacement (m) and velocity (m/s), the x and x' of
    eq. (1)-(2); ``voltage``: the voltage that was applied over [t_k-1, t_k] (V).
    """

    t: float
    x: np.ndarray
    xd: np.ndarray
    abs_acc: np.ndarray
    ground_acc: float
    force: float
    stroke: float
    stroke_rate: float
    voltage: float

    @classmethod
    def from_vector(cls, vector):
        """Return the Measurement of a sample vector (the module doc's layout; no copy)."""
        n = (vector.size - SAMPLE_X) // 3
        scalars = vector[:SAMPLE_X].tolist()
        meas = object.__new__(cls)
        # the fields set as the frozen dataclass's __init__ would, in one go (a controller
        # node makes one per sample); 'vector' seeds the cached_property below
        meas.__dict__.update(
            t=scalars[SAMPLE_T], x=vector[SAMPLE_X:SAMPLE_X + n],
            xd=vector[SAMPLE_X + n:SAMPLE_X + 2 * n], abs_acc=vector[SAMPLE_X + 2 * n:],
            ground_acc=scalars[SAMPLE_GROUND], force=scalars[SAMPLE_FORCE],
            stroke=scalars[SAMPLE_STROKE], stroke_rate=scalars[SAMPLE_RATE],
            voltage=scalars[SAMPLE_VOLTAGE], vector=vector)
        return meas

    @cached_property
    def vector(self):
        """Return the sample as one float64 array (layout in the module doc), made once."""
        vector = np.concatenate(((self.t, self.ground_acc, self.force, self.stroke,
                                  self.stroke_rate, self.voltage), self.x, self.xd, self.abs_acc))
        # float64 whatever the fields' types, so the kernels are compiled for one type only
        return vector if vector.dtype == np.float64 else vector.astype(np.float64)

    def is_finite(self):
        """Return whether every value is finite (a non-finite sample must not reach a state)."""
        return bool(finite_sample(self.vector))


class Controller:
    """
    Interface of everything the offline runner and the controller nodes drive.

    ``update`` receives the sample at t_k and returns the voltage for [t_k, t_k+1];
    ``telemetry`` returns named scalars of the controller's internal state after that update
    (for time histories, topics and bags); ``reset`` returns to the initial state.
    """

    def reset(self):
        """Return to the initial state."""

    def update(self, measurement):
        """Return the voltage (V) to apply over the next sample."""
        raise NotImplementedError

    def update_observed(self, estimated, measured):
        """
        Return the voltage for a sample read through a state observer.

        ``estimated`` has the observer's x, x' and stroke rate, ``measured`` is the sample as
        the sensors gave it; a controller reads the estimate unless it filters the sensors
        itself (:class:`adaptive.InverseControlLoop`).
        """
        return self.update(estimated)

    def telemetry(self):
        """Named internal signals after the last update (plain floats)."""
        return {}


class ConstantVoltage(Controller):
    """Passive baselines: a fixed voltage (0 V passive-off, Vmax passive-on)."""

    def __init__(self, voltage):
        self.voltage = float(voltage)

    def update(self, measurement):
        """Return the fixed voltage."""
        return self.voltage
