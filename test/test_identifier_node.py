"""
The damper identifier node with glitching sensors, in one process (nothing is spun).

The identifier and inverse controller nodes are driven as the executor drives them: their
subscription callbacks get CDR payloads of a simulated damper (the prescribed stroke of
``test_identifier``), the identifier's /damper/estimate goes on to the inverse controller, and
their publishers are replaced by recorders. A few samples carry a 1e7 N force or a 1e3 m/s
stroke rate.
"""

import math

import numpy as np
import pytest
import rclpy
from rclpy.parameter import Parameter
from test_identifier import stroke_record

from mr_adaptive_control import cdr
from mr_adaptive_control import topics as T
from mr_adaptive_control.nodes.diagnostics import WARN

N_FLOORS = 3
DT_NS = 1_000_000
V_MAX = 2.25
_STATE = cdr.JointStateEncoder(T.floor_names(N_FLOORS) + [T.STROKE_NAME], 'ground',
                               n_velocity=N_FLOORS + 1)
_SCALAR = cdr.Vector3StampedEncoder('damper')
_VOLTAGE = cdr.JointStateEncoder([T.VOLTAGE_NAME])


class _Recorder:
    """Stands for a publisher: keeps every message."""

    def __init__(self, forward=None):
        self.sent = []
        self.forward = forward

    def publish(self, data):
        self.sent.append(data)
        if self.forward is not None:
            self.forward(data)


@pytest.fixture
def context():
    """Yield an rclpy Context for the nodes (nothing is spun)."""
    ctx = rclpy.Context()
    rclpy.init(context=ctx, domain_id=None,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    try:
        yield ctx
    finally:
        ctx.try_shutdown()


def _node(context, cls):
    return cls(context=context, use_global_arguments=False, start_parameter_services=False,
               parameter_overrides=[Parameter('lockstep', value=True)])


@pytest.mark.ros
def test_glitching_force_and_stroke_rate_are_rejected_reported_and_harmless(context):
    """1e7 N and 1e3 m/s samples: rejected, counted, WARN; theta held; voltage in [0, v_max]."""
    from mr_adaptive_control.nodes.damper_identifier import DamperIdentifierNode
    from mr_adaptive_control.nodes.inverse_controller import InverseControllerNode
    _, rate, force, voltage = stroke_record(4.0, 1e-3)
    glitches = {3000: ('force', 1e7), 3001: ('force', -1e7), 3200: ('rate', 1e3),
                3201: ('rate', -1e3), 3400: ('force', 1e7)}
    ident = _node(context, DamperIdentifierNode)
    inverse = _node(context, InverseControllerNode)
    try:
        to_inverse = {sub.topic_name: sub.callback for sub in inverse._subs}
        ident.output(T.DAMPER_ESTIMATE).pub = _Recorder(to_inverse[T.DAMPER_ESTIMATE.name])
        ident.diag.pub = _Recorder()
        voltages = inverse.output(T.VOLTAGE).pub = _Recorder()
        to_ident = {sub.topic_name: sub.callback for sub in ident._subs}
        theta = np.empty((rate.size, 5))
        reasons = {}
        for k in range(rate.size):
            ns = k * DT_NS
            f, r = force[k], rate[k]
            kind, value = glitches.get(k, (None, None))
            f = value if kind == 'force' else f
            r = value if kind == 'rate' else r
            state = _STATE.encode(ns, [0.0] * (N_FLOORS + 1), [0.0] * N_FLOORS + [r])
            for callback in (to_ident, to_inverse):
                callback[T.STRUCTURE_STATE.name](state)
            to_ident[T.DAMPER_FORCE.name](_SCALAR.encode(ns, f))
            fc = 800.0 * math.sin(7.0 * k * 1e-3)
            to_inverse[T.FORCE_COMMAND.name](_SCALAR.encode(ns, fc))
            to_ident[T.APPLIED_VOLTAGE.name](_VOLTAGE.encode(ns, (voltage[k],)))
            theta[k] = ident.core.theta
            if kind is not None:
                reasons[k] = (ident.diag.level, ident.diag.reason)
        core = ident.core
        assert core.rejected == 5
        assert (core.force_gated, core.stroke_rate_gated) == (3, 2)
        # theta held across the glitches, and it keeps identifying after them
        assert np.abs(theta[2999:3500] / theta[2999] - 1.0).max() < 0.02
        assert np.all(np.abs(theta[-1] / theta[2999] - 1.0) < 0.05)
        # WARN naming the gate at each glitch; the first is on /diagnostics at once (later
        # ones within DIAGNOSTICS_MIN_GAP_S go with the next period), with the counters
        for k, (kind, _) in glitches.items():
            level, reason = reasons[k]
            assert level == WARN
            assert reason.startswith('implausible damper force' if kind == 'force' else
                                     'implausible stroke rate'), reason
        warned = [msg.status[0].message for msg in ident.diag.pub.sent
                  if msg.status[0].level == WARN]
        assert warned and warned[0] == reasons[3000][1]
        ident.diag.publish()
        values = {kv.key: kv.value for kv in ident.diag.pub.sent[-1].status[0].values}
        assert (values['rejected'], values['implausible_force'],
                values['implausible_stroke_rate']) == ('5', '3', '2')
        decode = cdr.JointStateDecoder().decode
        volts = [decode(data)[1][0] for data in voltages.sent]
        assert len(volts) == rate.size
        assert all(0.0 <= v <= V_MAX for v in volts)
        assert inverse.fail_safe_samples == 0
    finally:
        ident.destroy_node()
        inverse.destroy_node()
