"""
The inverse voltage controller node, eq. (14): fc + estimate + sample -> /damper/voltage.

Design note. A sample is complete when the plant's sensor topics, ``/damper/force_command``
and ``/damper/estimate`` of the same stamp have arrived (lockstep waits for all; real time
holds a late fc or estimate for up to ``timeout_periods`` samples and counts it). It decodes
the estimate with ``topics.estimate_from_values`` (``DamperEstimate.from_vector``, exact) and calls
``InverseVoltageController.update(fc, meas, estimate)`` as ``core.adaptive.InverseControlLoop``
does offline. Non-finite or stale inputs give ``fail_safe_voltage``; whatever happens the
published voltage is in [0, v_max]. Of the sensor topics it subscribes only to
``/structure/state`` (eq. (14) reads the stroke rate).
"""

import math

from mr_adaptive_control import builders
from mr_adaptive_control import topics as T
from mr_adaptive_control.nodes.runner import main_for
from mr_adaptive_control.nodes.sample_node import SampleNode

_FC = T.FORCE_COMMAND.name


class InverseControllerNode(SampleNode):
    """ROS shell of ``InverseVoltageController``; see the module docstring."""

    SCHEMA = 'inverse_controller'
    SENSORS = (T.STRUCTURE_STATE,)
    SECONDARY = (T.FORCE_COMMAND, T.DAMPER_ESTIMATE)

    def build(self, values):
        """Return the InverseVoltageController of the parameters."""
        return builders.build_inverse(values, T.SampleClock.from_rate(values['rate_hz']).dt)

    def outputs_of(self, values):
        """/damper/voltage."""
        return (self.make_voltage_output(),)

    def compute(self, k, meas, parts, held):
        """Return the voltage of sample k (else say what is wrong: fail-safe)."""
        fc = parts[_FC]
        if not math.isfinite(fc):
            return f'non-finite value in {_FC}'
        estimate = T.estimate_from_values(parts, self.active_values['identifier.sigma_2'])
        if isinstance(estimate, str):
            return estimate
        return (self.core.update(fc, meas, estimate),)


def main(args=None):
    """Entry point of the ``inverse_controller`` executable."""
    raise SystemExit(main_for(InverseControllerNode, args=args))
