"""
The adaptive reference controller node (18)-(26): fc on /damper/force_command and its state.

Design note. For every plant sample it calls ``core.reference.AdaptiveReferenceController.
update`` as the offline loop does, publishes f_c (WrenchStamped, force.x, N) and the
controller's telemetry (xi_1, theta_S_1..5, force_command) on ``/reference_controller/state``,
both stamped t_k. On a non-finite sample it publishes f_c = NaN so the inverse controller
downstream falls to its fail-safe. It subscribes only to the sensor topics the force law
reads: ``/structure/state``, ``/ground/acceleration`` and ``/damper/force``.
"""

import math

from mr_adaptive_control import builders, cdr
from mr_adaptive_control import topics as T
from mr_adaptive_control.nodes.runner import main_for
from mr_adaptive_control.nodes.sample_node import SampleNode


class ReferenceControllerNode(SampleNode):
    """ROS shell of ``AdaptiveReferenceController``; see the module docstring."""

    SCHEMA = 'reference_controller'
    STATE_TOPIC = T.REFERENCE_STATE
    SENSORS = (T.STRUCTURE_STATE, T.GROUND_ACCELERATION, T.DAMPER_FORCE)

    def __init__(self, name='reference_controller', **kwargs):
        super().__init__(name, **kwargs)
        self.fc_pub = self.publisher_for(T.FORCE_COMMAND)
        self.state_pub = self.publisher_for(self.STATE_TOPIC)
        self._fc_encoder = cdr.Vector3StampedEncoder('damper')
        self._state_names = None
        self._state_encoder = None

    def build(self, values):
        """Return the AdaptiveReferenceController of the parameters."""
        return builders.build_reference(values, T.SampleClock.from_rate(values['rate_hz']).dt)

    def force_command(self, meas):
        """Return f_c of sample ``meas`` and the telemetry dict."""
        fc = self.core.update(meas)
        return fc, self.core.telemetry()

    def compute(self, k, meas, parts, held):
        """Publish f_c and the state of sample k stamped t_k."""
        fc, telemetry = self.force_command(meas)
        ns = self.sample_clock.ns(k)
        self.fc_pub.publish(self._fc_encoder.encode(ns, float(fc)))
        names = tuple(telemetry)
        if names != self._state_names:
            self._state_names = names
            self._state_encoder = cdr.JointStateEncoder(names)
        self.state_pub.publish(self._state_encoder.encode(
            ns, [float(v) for v in telemetry.values()]))
        return math.isfinite(fc)

    def on_invalid(self, k, parts):
        """Publish f_c = NaN for sample k (downstream fails safe)."""
        super().on_invalid(k, parts)
        self.fc_pub.publish(self._fc_encoder.encode(self.sample_clock.ns(k), math.nan))


def main(args=None):
    """Entry point of the ``reference_controller`` executable."""
    raise SystemExit(main_for(ReferenceControllerNode, args=args))
