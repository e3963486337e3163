"""
A constant-voltage controller node: the passive baselines (0 V passive-off, Vmax passive-on).

Design note. It answers every plant sample with ``core.signals.ConstantVoltage`` stamped
t_k, so passive runs go through the same lockstep protocol as the active ones, and it is the
smallest controller for testing the plant node and the harness.
"""

from mr_adaptive_control.core.signals import ConstantVoltage
from mr_adaptive_control.nodes.runner import main_for
from mr_adaptive_control.nodes.sample_node import SampleNode


class ConstantVoltageNode(SampleNode):
    """Publish ``voltage`` on /damper/voltage for every plant sample."""

    SCHEMA = 'constant_voltage'
    PUBLISHES_VOLTAGE = True

    def __init__(self, name='constant_voltage', **kwargs):
        super().__init__(name, **kwargs)

    def build(self, values):
        """Return the ConstantVoltage controller."""
        return ConstantVoltage(values['voltage'])

    def compute(self, k, meas, parts, held):
        """Publish the constant voltage stamped t_k."""
        self.publish_voltage(k, self.core.update(meas))
        return True


def main(args=None):
    """Run the node as a process."""
    raise SystemExit(main_for(ConstantVoltageNode, args=args))
