"""
The adaptive reference controller node (18)-(26): fc on /damper/force_command and its state.

Design note. For every plant sample it calls ``core.reference.AdaptiveReferenceController.
update`` as the offline loop does, publishes f_c (WrenchStamped, force.x, N) and the
controller's telemetry (xi_1, theta_S_1..5, force_command) on ``/reference_controller/state``,
both stamped t_k, while the node is active (a managed node: ``nodes/managed.py``). On a
non-finite sample, or a non-finite f_c, it publishes f_c = NaN (and no state) so the inverse
controller downstream falls to its fail-safe. It subscribes only to the sensor topics the
force law reads: ``/structure/state``, ``/ground/acceleration`` and ``/damper/force``; with
``reference.command_limit`` or ``reference.anti_windup`` also to ``/damper/estimate``, for the
forces the identified damper can give (``core.inverse.force_range``, with the inverse's
parameters, as ``core.adaptive.InverseControlLoop`` passes them offline).
"""

import math

from mr_adaptive_control import builders, cdr
from mr_adaptive_control import topics as T
from mr_adaptive_control.nodes.runner import main_for
from mr_adaptive_control.nodes.sample_node import Output, positions, SampleNode


class TelemetryEncoder:
    """A core object's telemetry dict as a JointState named by its keys."""

    def __init__(self):
        self._names = None
        self._encoder = None

    def message(self, telemetry):
        """Return the message of ``telemetry`` ({name: value}); :meth:`encode` names it."""
        names = tuple(telemetry)
        if names != self._names:
            self._names = names
            self._encoder = cdr.JointStateEncoder(names)
        return positions(telemetry.values())

    def encode(self, ns, message):
        """Return the CDR stamped ``ns`` of the last :meth:`message`, named by its keys."""
        return self._encoder.encode_message(ns, message)


class ReferenceControllerNode(SampleNode):
    """ROS shell of ``AdaptiveReferenceController``; see the module docstring."""

    SCHEMA = 'reference_controller'
    STATE_TOPIC = T.REFERENCE_STATE
    SENSORS = (T.STRUCTURE_STATE, T.GROUND_ACCELERATION, T.DAMPER_FORCE)
    #: the inverse (14) whose force range the force law reads, if it reads one
    inverse = None

    def build(self, values):
        """Return the AdaptiveReferenceController of the parameters (and the range's inverse)."""
        dt = T.SampleClock.from_rate(values['rate_hz']).dt
        core = builders.build_reference(values, dt)
        self.inverse = builders.build_inverse(values, dt) if core.uses_force_range else None
        return core

    def secondary_of(self, values):
        """/damper/estimate when the force law reads the damper's force range."""
        return (T.DAMPER_ESTIMATE,) if self.inverse is not None else ()

    def outputs_of(self, values):
        """f_c (NaN for an invalid sample) and the controller's state (nothing then)."""
        telemetry = TelemetryEncoder()
        return (Output(T.FORCE_COMMAND, float, cdr.Vector3StampedEncoder('damper').encode,
                       math.nan),
                Output(self.STATE_TOPIC, telemetry.message, telemetry.encode))

    def compute(self, k, meas, parts, held):
        """Return f_c and the telemetry of sample k (invalid if f_c is not finite)."""
        if self.inverse is None:
            fc = self.core.update(meas)
        else:
            estimate = T.estimate_from_values(parts, self.active_values['identifier.sigma_2'])
            if isinstance(estimate, str):
                return estimate
            fc = self.core.update(meas, self.inverse.force_range(meas, estimate))
        if not math.isfinite(fc):
            return None
        return float(fc), self.core.telemetry()


def main(args=None):
    """Entry point of the ``reference_controller`` executable."""
    raise SystemExit(main_for(ReferenceControllerNode, args=args))
