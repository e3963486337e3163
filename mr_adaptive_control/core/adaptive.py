"""
The fully adaptive loop of fig. 2: identifier (8)-(13) + force law + inverse (14).

:class:`InverseControlLoop` composes any force law (the adaptive reference controller (26),
or the LQG baseline) with the adaptive identifier and the inverse voltage controller, so the
paper's comparison of section V.C changes only the force law. The compiled closed loop
(:mod:`compiled`) calls the three parts' kernels in the same order as :meth:`update`. A force
law whose ``uses_force_range`` is true also gets the forces the inverse can command now
(:meth:`InverseVoltageController.force_range`). Read through a state observer, the identifier
and the inverse read its estimate, and so does the force law unless it filters the sensors
itself (``FILTERS_SENSORS``: the LQG law), which reads the sample as measured, as its node does.
"""

from mr_adaptive_control.core.signals import Controller


class InverseControlLoop(Controller):
    """v_k = inverse(f_c(k), sample k, identifier estimate at t_k)."""

    def __init__(self, force_law, identifier, inverse):
        self.force_law = force_law
        self.identifier = identifier
        self.inverse = inverse
        self._law_reads_measured = force_law.FILTERS_SENSORS

    def reset(self):
        """Reset all three parts."""
        self.force_law.reset()
        self.identifier.reset()
        self.inverse.reset()

    def update(self, measurement):
        """Identify, command, invert: the voltage for [t_k, t_k+1]."""
        return self.update_observed(measurement, measurement)

    def update_observed(self, estimated, measured):
        """As :meth:`update` on ``estimated``; a force law filtering itself reads ``measured``."""
        estimate = self.identifier.update(estimated)
        law_reads = measured if self._law_reads_measured else estimated
        if self.force_law.uses_force_range:
            force_command = self.force_law.update(
                law_reads, self.inverse.force_range(estimated, estimate))
        else:
            force_command = self.force_law.update(law_reads)
        return self.inverse.update(force_command, estimated, estimate)

    def telemetry(self):
        """Return the force law's and the identifier's telemetry, and the unclipped v_c."""
        out = dict(self.force_law.telemetry())
        out.update(self.identifier.telemetry())
        out['voltage_command'] = self.inverse.voltage_unclipped
        return out
