"""
A constant-voltage controller node: the passive baselines (0 V passive-off, Vmax passive-on).

Design note. While active (a managed node: ``nodes/managed.py``) it answers every plant
sample with ``core.signals.ConstantVoltage`` stamped t_k, so passive runs go through the same
lockstep protocol as the active ones, and it is the smallest controller for testing the plant
node, the harness and the lifecycle.
"""

from mr_adaptive_control.core.signals import ConstantVoltage
from mr_adaptive_control.nodes.runner import main_for
from mr_adaptive_control.nodes.sample_node import SampleNode


class ConstantVoltageNode(SampleNode):
    """Publish ``voltage`` on /damper/voltage for every plant sample."""

    SCHEMA = 'constant_voltage'
    # its voltage reads no sensor (it still checks the lab set's samples it answers)
    OBSERVES = False

    def build(self, values):
        """Return the ConstantVoltage controller."""
        return ConstantVoltage(values['voltage'])

    def outputs_of(self, values):
        """/damper/voltage."""
        return (self.make_voltage_output(),)

    def compute(self, k, meas, parts, held):
        """Return the constant voltage."""
        return (self.core.update(meas),)


def main(args=None):
    """Run the node as a process."""
    raise SystemExit(main_for(ConstantVoltageNode, args=args))
