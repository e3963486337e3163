"""
The damper identifier node: the adaptive observer/identifier (8)-(13) on /damper/estimate.

Design note. For every plant sample (the five sensor topics of one stamp, assembled into a
core ``Measurement``) it calls ``core.identifier.AdaptiveIdentifier.update`` exactly as the
offline loop does and publishes ``DamperEstimate.as_vector()`` as a JointState named by
``ESTIMATE_FIELDS`` (theta_hat_M, physical parameters, z_hat, f_hat, epsilon, trace Gamma),
stamped t_k, while the node is active (a managed node: ``nodes/managed.py``). The measurement
carries the voltage the plant *applied* over [t_k-1, t_k]
(``/damper/applied_voltage``), which is what the regressor needs. On a non-finite sample it
publishes NaNs, so the inverse controller downstream falls to its fail-safe. A finite sample
beyond the identifier's plausibility gates (``identifier.force_max``, ``stroke_rate_max``,
``stroke_accel_max``) is rejected by the core, which holds its estimate: the node publishes
the held estimate, counts the rejection and reports it as WARN on /diagnostics. It subscribes
only to the sensor topics the identifier reads: ``/structure/state`` (stroke rate),
``/damper/force`` and ``/damper/applied_voltage``.
"""

import math

from mr_adaptive_control import builders, cdr
from mr_adaptive_control import topics as T
from mr_adaptive_control.core.identifier import ESTIMATE_FIELDS
from mr_adaptive_control.nodes.runner import main_for
from mr_adaptive_control.nodes.sample_node import Output, positions, SampleNode


class DamperIdentifierNode(SampleNode):
    """ROS shell of ``AdaptiveIdentifier``; see the module docstring."""

    SCHEMA = 'damper_identifier'
    SENSORS = (T.STRUCTURE_STATE, T.DAMPER_FORCE, T.APPLIED_VOLTAGE)

    def build(self, values):
        """Return the AdaptiveIdentifier of the parameters."""
        return builders.build_identifier(values, T.SampleClock.from_rate(values['rate_hz']).dt)

    def outputs_of(self, values):
        """/damper/estimate, named by ``ESTIMATE_FIELDS``; NaNs for an invalid sample."""
        fields = list(ESTIMATE_FIELDS)
        return (Output(T.DAMPER_ESTIMATE, positions, cdr.JointStateEncoder(fields).encode_message,
                       [math.nan] * len(fields)),)

    def compute(self, k, meas, parts, held):
        """Return the estimate of sample k (held if a plausibility gate rejected it)."""
        core = self.core
        gated = (core.force_gated, core.stroke_rate_gated)
        values = core.update(meas).as_vector().tolist()
        if core.force_gated != gated[0]:
            self.sample_warning = (
                f'implausible damper force {meas.force:.6g} N at sample {k} (identifier.'
                f'force_max {core.force_max:g} N): rejected, estimate held')
        elif core.stroke_rate_gated != gated[1]:
            self.sample_warning = (
                f'implausible stroke rate {meas.stroke_rate:.6g} m/s at sample {k} '
                f'(identifier.stroke_rate_max {core.stroke_rate_max:g} m/s, stroke_accel_max '
                f'{core.stroke_accel_max:g} m/s^2): rejected, estimate held')
        return (values,)

    def counters(self):
        """Counters reported on /diagnostics, with the identifier's rejected samples."""
        core = self.core
        return dict(super().counters(), rejected=core.rejected,
                    implausible_force=core.force_gated,
                    implausible_stroke_rate=core.stroke_rate_gated)


def main(args=None):
    """Entry point of the ``damper_identifier`` executable."""
    raise SystemExit(main_for(DamperIdentifierNode, args=args))
