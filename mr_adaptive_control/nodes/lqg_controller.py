"""
The LQG baseline node: a drop-in replacement of reference_controller (same fc topic).

Design note. ``voltage_law: none`` publishes the LQG command force f_c on
``/damper/force_command`` for ``inverse_controller`` (the paper's "LQG + inverse model");
``voltage_law: clipped_optimal`` also publishes the clipped-optimal voltage of Dyke et al.
on ``/damper/voltage``, so it closes the loop alone. Which comparison runs is a choice of
nodes and one parameter, not of code. Telemetry goes to ``/lqg_controller/state``. Like
``reference_controller`` it subscribes to ``/structure/state``, ``/ground/acceleration`` and
``/damper/force`` only (what the Kalman filter and the clipped-optimal law read).
"""

from mr_adaptive_control import builders
from mr_adaptive_control import topics as T
from mr_adaptive_control.core.jit import carry_state
from mr_adaptive_control.nodes.reference_controller import ReferenceControllerNode
from mr_adaptive_control.nodes.runner import main_for


class LQGControllerNode(ReferenceControllerNode):
    """ROS shell of ``LQGForceCommand`` (+ ``ClippedOptimalController``)."""

    SCHEMA = 'lqg_controller'
    STATE_TOPIC = T.LQG_STATE

    def __init__(self, name='lqg_controller', **kwargs):
        super().__init__(name, **kwargs)

    def build(self, values):
        """Return (LQGForceCommand, ClippedOptimalController or None)."""
        core = builders.build_lqg(values, T.SampleClock.from_rate(values['rate_hz']).dt)
        if not hasattr(self, 'voltage_pub'):
            self.PUBLISHES_VOLTAGE = core[1] is not None
        return core

    def carried(self, core):
        """Return the rebuilt (command, clipped) continuing the current ones' state."""
        return tuple(None if new is None else carry_state(new, old)
                     for new, old in zip(core, self.core))

    def force_command(self, meas):
        """Run the LQG (and the clipped-optimal law) on the sample."""
        command, clipped = self.core
        if clipped is None:
            fc = command.update(meas)
            return fc, command.telemetry()
        self._voltage = clipped.update(meas)
        return command.force_command, clipped.telemetry()

    def compute(self, k, meas, parts, held):
        """Publish f_c, the state and (clipped-optimal) the voltage of sample k."""
        ok = super().compute(k, meas, parts, held)
        if self.core[1] is not None:
            self.publish_voltage(k, self._voltage)
        return ok


def main(args=None):
    """Entry point of the ``lqg_controller`` executable."""
    raise SystemExit(main_for(LQGControllerNode, args=args))
