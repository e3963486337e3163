"""
The LQG baseline node: a drop-in replacement of reference_controller (same fc topic).

Design note. ``voltage_law: none`` publishes the LQG command force f_c on
``/damper/force_command`` for ``inverse_controller`` (the paper's "LQG + inverse model");
``voltage_law: clipped_optimal`` also publishes the clipped-optimal voltage of Dyke et al.
on ``/damper/voltage``, so it closes the loop alone (its outputs follow from the parameter:
``outputs_of``). Which comparison runs is a choice of
nodes and one parameter, not of code. Telemetry goes to ``/lqg_controller/state``. Like
``reference_controller`` it subscribes to ``/structure/state``, ``/ground/acceleration`` and
``/damper/force`` only (what the Kalman filter and the clipped-optimal law read).
"""

import math

from mr_adaptive_control import builders
from mr_adaptive_control import topics as T
from mr_adaptive_control.core.jit import carry_state
from mr_adaptive_control.nodes.reference_controller import ReferenceControllerNode
from mr_adaptive_control.nodes.runner import main_for


class LQGControllerNode(ReferenceControllerNode):
    """ROS shell of ``LQGForceCommand`` (+ ``ClippedOptimalController``)."""

    SCHEMA = 'lqg_controller'
    STATE_TOPIC = T.LQG_STATE
    # with the lab sensor set the law's own Kalman filter reads the lab's sensors
    OBSERVES = False

    def build(self, values):
        """Return (LQGForceCommand, ClippedOptimalController or None)."""
        return builders.build_lqg(values, T.SampleClock.from_rate(values['rate_hz']).dt)

    def outputs_of(self, values):
        """f_c and the state; with ``voltage_law: clipped_optimal`` also /damper/voltage."""
        outputs = super().outputs_of(values)
        if values['voltage_law'] != 'none':
            outputs += (self.make_voltage_output(),)
        return outputs

    def carried(self, core):
        """Return the rebuilt (command, clipped) continuing the current ones' state."""
        return tuple(None if new is None else carry_state(new, old)
                     for new, old in zip(core, self.core))

    def compute(self, k, meas, parts, held):
        """Return f_c, the state and (clipped-optimal) the voltage of sample k."""
        command, clipped = self.core
        if clipped is None:
            fc = command.update(meas)
            values = (float(fc), command.telemetry())
        else:
            voltage = clipped.update(meas)
            fc = command.force_command
            values = (float(fc), clipped.telemetry(), voltage)
        return values if math.isfinite(fc) else None


def main(args=None):
    """Entry point of the ``lqg_controller`` executable."""
    raise SystemExit(main_for(LQGControllerNode, args=args))
