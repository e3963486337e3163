"""Shared node machinery: sample assembly, voltage clipping, parameter validation, fail-safe."""

import math

import pytest

from mr_adaptive_control import cdr
from mr_adaptive_control import topics as T
from mr_adaptive_control.core.validation import ConfigError
from mr_adaptive_control.nodes.assembler import SampleAssembler
from mr_adaptive_control.nodes.diagnostics import ERROR
from mr_adaptive_control.nodes.sample_node import clip_voltage


class _Msg:
    def __init__(self, k, clock):
        self.header = type('H', (), {'stamp': clock.stamp(k)})()


def _assembler(hold):
    clock = T.SampleClock.from_rate(1000.0)
    out = []
    asm = SampleAssembler(clock, ['a', 'b'], ['c'], lambda k, p, h: out.append((k, h)),
                          hold=hold)
    return clock, asm, out


def test_lockstep_assembler_waits_for_every_input_and_keeps_order():
    clock, asm, out = _assembler(hold=False)
    asm.add('a', _Msg(0, clock))
    asm.add('c', _Msg(0, clock))
    assert out == []
    asm.add('b', _Msg(0, clock))
    assert out == [(0, frozenset())]
    asm.add('a', _Msg(0, clock))          # duplicate: counted, dropped
    assert asm.late['a'] == 1 and out == [(0, frozenset())]


def test_real_time_assembler_holds_a_late_secondary_input():
    clock, asm, out = _assembler(hold=True)
    for name in ('a', 'b', 'c'):
        asm.add(name, _Msg(0, clock))
    asm.add('a', _Msg(1, clock))
    asm.add('b', _Msg(1, clock))          # c of sample 1 is late
    asm.add('a', _Msg(2, clock))
    asm.add('b', _Msg(2, clock))          # sample 2's plant part complete: flush 1 held
    assert out == [(0, frozenset()), (1, frozenset({'c'}))]
    asm.add('c', _Msg(1, clock))          # the late one: counted
    assert asm.late['c'] == 1
    asm.add('c', _Msg(2, clock))
    assert out[-1] == (2, frozenset())


def test_off_grid_stamps_are_counted_not_used():
    clock, asm, out = _assembler(hold=False)
    msg = _Msg(0, clock)
    msg.header.stamp = T.ns_to_stamp(1_500_000)
    asm.add('a', msg)
    assert asm.off_grid == 1 and not asm.pending


@pytest.mark.parametrize('value,expected', [(-1.0, 0.0), (5.0, 2.25), (1.0, 1.0),
                                            (math.nan, 0.5), (math.inf, 0.5), ('x', 0.5)])
def test_published_voltage_is_always_inside_the_range(value, expected):
    assert clip_voltage(value, 2.25, 0.5) == expected


def test_param_validation_names_the_parameter_and_rule():
    from mr_adaptive_control.nodes.parameters import descriptor
    from mr_adaptive_control.params import Param
    spec = Param('rate_hz', 1000.0, 'Hz', 'rate', 1.0, 10.0)
    with pytest.raises(ConfigError, match=r'rate_hz must be in \[1.0, 10.0\]'):
        spec.validate(20.0)
    assert descriptor(spec).floating_point_range[0].to_value == 10.0


@pytest.fixture
def voltage_node():
    """Return make(**parameters) -> a ConstantVoltageNode in this test's own context."""
    import rclpy
    from rclpy.parameter import Parameter
    from mr_adaptive_control.nodes.constant_voltage import ConstantVoltageNode
    context = rclpy.Context()
    rclpy.init(context=context)
    made = []

    def make(**values):
        node = ConstantVoltageNode(context=context, use_global_arguments=False,
                                   parameter_overrides=[Parameter(k, value=v)
                                                        for k, v in values.items()])
        made.append(node)
        return node
    make.context = context
    yield make
    for node in made:
        node.destroy_node()
    rclpy.shutdown(context=context)


def _record_voltages(node, clock=None):
    """
    Replace ``node``'s /damper/voltage publisher by a recorder; return its list of (k, volts).

    With ``clock`` (a callable), each entry starts with ``clock()`` at the publication.
    """
    sent = []
    decode = cdr.JointStateDecoder().decode
    index = node.sample_clock.index

    class Recorder:
        def publish(self, data):
            ns, position, _ = decode(data)
            entry = (index(ns), position[0])
            sent.append(entry if clock is None else (clock(),) + entry)

    node.output(T.VOLTAGE).pub = Recorder()
    return sent


def _feed(node, k, rate=1000.0, ground_acc=0.0):
    """Hand sample k (all zeros but ``ground_acc``) to ``node``'s assembler."""
    import numpy as np
    from mr_adaptive_control.core.signals import Measurement
    meas = Measurement(t=k / rate, x=np.zeros(3), xd=np.zeros(3), abs_acc=np.zeros(3),
                       ground_acc=ground_acc, force=0.0, stroke=0.0, stroke_rate=0.0,
                       voltage=0.0)
    for name, msg in T.measurement_messages(
            meas, T.ns_to_stamp(round(k * 1e9 / rate))).items():
        node.assembler.add(name, msg)


@pytest.mark.ros
def test_a_bad_set_is_refused_with_the_rule_and_a_nan_sample_fails_safe(voltage_node):
    from rclpy.parameter import Parameter
    node = voltage_node(lockstep=True)
    result = node.set_parameters([Parameter('rate_hz', value=3000.0)])[0]
    assert not result.successful and 'rate_hz' in result.reason
    result = node.set_parameters([Parameter('timeout_periods', value=0)])[0]
    assert not result.successful
    assert node.set_parameters([Parameter('voltage', value=1.5)])[0].successful
    sent = _record_voltages(node)
    _feed(node, 0, ground_acc=math.nan)
    assert sent == [(0, 0.0)]
    assert node.diag.level == ERROR and 'non-finite' in node.diag.reason
    _feed(node, 1)
    assert sent[-1] == (1, 1.5) and node.diag.level != ERROR   # recovered


def test_diagnostics_publish_a_rise_at_once_and_a_flicker_at_a_bounded_rate(voltage_node):
    import time
    import rclpy
    from mr_adaptive_control.nodes.diagnostics import Diagnostics, DIAGNOSTICS_MIN_GAP_S, OK, WARN
    node = rclpy.create_node('diag_rate', context=voltage_node.context)
    try:
        diag = Diagnostics(node, 10.0)
        sent = []
        diag.pub.publish = lambda msg: sent.append(
            (msg.status[0].level, msg.status[0].message))
        diag.report(ERROR, 'fail-safe at sample 0')
        assert sent == [(ERROR, 'fail-safe at sample 0')]      # a rise: published at once
        start = time.monotonic()
        for k in range(2000):                       # a late input every other sample
            diag.report(WARN if k % 2 else OK, f'sample {k}')
        elapsed = time.monotonic() - start
        assert len(sent) <= 2 + 2 * elapsed / DIAGNOSTICS_MIN_GAP_S, len(sent)
        assert (diag.level, diag.reason) == (WARN, 'sample 1999')   # the state is current
        diag.report(ERROR, 'stale input')
        assert sent[-1] == (ERROR, 'stale input')                 # rises are never delayed
        diag.publish()                                              # the periodic report
        assert sent[-1] == (ERROR, 'stale input')
    finally:
        node.destroy_node()


def test_real_time_watchdog_speaks_within_two_timeouts_then_every_period_until_a_sample(
        voltage_node):
    import time
    from mr_adaptive_control.nodes.runner import make_executor
    rate, timeout = 50.0, 3          # 20 ms periods: room for a loaded machine's stalls
    node = voltage_node(rate_hz=rate, timeout_periods=timeout, voltage=1.0)
    executor = make_executor(voltage_node.context)
    executor.add_node(node)

    def spin(seconds):
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            executor.spin_once(timeout_sec=0.01)

    try:
        sent = _record_voltages(node, time.monotonic)
        spin(0.2)
        assert sent == []                          # no sample yet: nothing to guard
        slow = node._watchdog.timer_period_ns
        assert slow == round(timeout * 1e9 / rate)
        _feed(node, 0, rate)
        fed = time.monotonic()
        spin(1.0)
        fail_safe = [(t, v) for t, _, v in sent[1:]]
        assert fail_safe and all(v == 0.0 for _, v in fail_safe)
        first = fail_safe[0][0] - fed
        assert timeout / rate <= first <= (2 * timeout + 2) / rate, first
        span = fail_safe[-1][0] - fail_safe[0][0]
        assert len(fail_safe) >= 0.7 * span * rate, (len(fail_safe), span)   # every period
        assert node.diag.level == ERROR
        _feed(node, 1, rate)
        assert node._watchdog.timer_period_ns == slow and sent[-1][2] == 1.0
    finally:
        executor.shutdown(timeout_sec=1.0)


def test_best_effort_applies_to_the_data_topics_only_and_is_refused_in_lockstep(
        voltage_node):
    from rclpy.parameter import Parameter
    from rclpy.qos import ReliabilityPolicy
    node = voltage_node(sample_reliability='best_effort')
    best_effort = ReliabilityPolicy.BEST_EFFORT
    assert all(sub.qos_profile.reliability == best_effort for sub in node._subs)
    voltage = node.output(T.VOLTAGE).pub
    voltage = getattr(voltage, 'dds', voltage)
    assert voltage.qos_profile.reliability == best_effort
    assert node.diag.pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    assert not node.set_parameters(
        [Parameter('sample_reliability', value='reliable')])[0].successful   # read-only
    with pytest.raises(ConfigError, match='sample_reliability: best_effort needs lockstep'):
        voltage_node(sample_reliability='best_effort', lockstep=True)
    with pytest.raises(ConfigError, match="one of reliable, best_effort, got 'maybe'"):
        voltage_node(sample_reliability='maybe')


@pytest.mark.ros
def test_sensor_bundle_replaces_the_sensor_subscriptions_and_is_read_only(voltage_node):
    from rclpy.parameter import Parameter
    five = {t.name for t in T.MEASUREMENT_TOPICS}
    plain = voltage_node()
    assert {sub.topic_name for sub in plain._subs} == five
    node = voltage_node(sensor_bundle=True)
    assert [sub.topic_name for sub in node._subs] == [T.STRUCTURE_MEASUREMENT.name]
    assert not node.set_parameters([Parameter('sensor_bundle', value=False)])[0].successful


# -- the timeline: implausible stamps, new runs, resynchronisation, end of run ---------------
DT_NS = 1_000_000


def _timeline(max_jump=10):
    """Return (assembler with required 'a', secondary 'c', real time), its output, events."""
    clock = T.SampleClock.from_rate(1000.0)
    out, events = [], []
    asm = SampleAssembler(clock, ['a'], ['c'],
                          lambda k, parts, held: out.append((k, parts['c'], held)),
                          hold=True, max_jump=max_jump,
                          on_timeline=lambda *event: events.append(event))
    return asm, out, events


def _sample(asm, k, topics=('a', 'c')):
    for topic in topics:
        asm.put(topic, k * DT_NS, k)


def test_a_future_stamp_is_implausible_counted_and_never_held():
    asm, out, events = _timeline()
    for k in range(5):
        _sample(asm, k)
    future = 100_000                                  # 100 s ahead at 1 kHz
    asm.put('a', future * DT_NS, 'future')
    asm.put('c', future * DT_NS, 'future')
    assert asm.implausible == 2
    assert events == [('implausible', 'a', future, 4), ('implausible', 'c', future, 4)]
    _sample(asm, 5, ('a',))                           # c of sample 5 is late ...
    _sample(asm, 6)
    assert out[5:] == [(5, 4, frozenset({'c'})), (6, 6, frozenset())]   # ... held from 4
    for k in range(7, 20):
        _sample(asm, k)
    assert [k for k, _, _ in out] == list(range(20)) and asm.last_emitted == 19


def test_a_plant_stamp_back_at_the_start_is_a_new_run_a_late_one_is_not():
    asm, out, events = _timeline()
    for k in range(6):
        _sample(asm, k)
    _sample(asm, 0)                                   # within max_jump of the last: late
    assert asm.late == {'a': 1, 'c': 1} and not events
    for k in range(6, 50):
        _sample(asm, k)
    asm.put('c', 0, 'old fc')                         # a secondary never starts a run
    assert not events
    _sample(asm, 0, ('a',))
    assert events == [('new_run', 'a', 0, 49)] and asm.new_runs == 1
    _sample(asm, 1)                                   # nothing from the old run is held
    assert out[-1] == (1, 1, frozenset()) and asm.dropped == 1
    _sample(asm, 2)
    assert out[-1] == (2, 2, frozenset())


def test_consistent_stamps_far_off_become_the_timeline_one_stray_does_not():
    asm, out, events = _timeline()
    for k in range(5):
        _sample(asm, k)
    for k, stray in ((5, 1000), (6, 1001), (7, 1002)):  # strays between regular samples
        asm.put('a', stray * DT_NS, 'stray')
        _sample(asm, k)
    assert asm.implausible == 3 and asm.resyncs == 0 and out[-1][0] == 7
    for k in (2000, 2001, 2002, 2003):                # the plant really jumped (a stall)
        _sample(asm, k)
    assert asm.resyncs == 1 and events[-1] == ('resync', 'a', 2002, 7)
    assert [k for k, _, _ in out[-2:]] == [2002, 2003]
    for k in (500, 501, 502, 503):                    # far behind, not at the start
        _sample(asm, k)
    assert events[-1] == ('new_run', 'a', 502, 2003)
    assert [k for k, _, _ in out[-2:]] == [502, 503]


def test_after_the_end_of_a_run_the_next_plant_stamp_starts_a_new_one():
    asm, out, events = _timeline()
    for k in range(5):
        _sample(asm, k)
    asm.end_run()
    asm.put('c', 3 * DT_NS, 'late fc')                # the ended run's: dropped
    _sample(asm, 3)                                   # any stamp: a short run restarted
    assert events == [('new_run', 'a', 3, 4)] and out[-1] == (3, 3, frozenset())


def test_the_first_sample_may_be_anywhere_and_a_far_one_waiting_is_never_completed():
    asm, out, events = _timeline()
    asm.put('a', 10 ** 6 * DT_NS, 'future')           # before any sample: taken, waits
    _sample(asm, 500)                                 # a node started mid-run
    assert out == [(500, 500, frozenset())] and asm.implausible == 0
    asm.put('c', 10 ** 6 * DT_NS, 'future')
    _sample(asm, 501)
    assert out[-1] == (501, 501, frozenset()) and asm.implausible == 1


def _run_message(k, running):
    return T.vector_message(T.SampleClock.from_rate(1000.0).stamp(k), [T.RUNNING_NAME],
                            [running])


@pytest.mark.ros
def test_a_node_rejects_a_future_sample_resets_on_a_new_run_and_idles_after_the_end(
        voltage_node):
    from mr_adaptive_control.nodes.diagnostics import OK, WARN
    node = voltage_node(voltage=1.0)
    sent = _record_voltages(node)
    published = []
    node.diag.pub.publish = lambda msg: published.append(msg.status[0].message)
    for k in range(150):
        _feed(node, k)
    _feed(node, 100_149)                               # 100 s ahead
    assert node.diag.level == WARN and 'implausible' in node.diag.reason
    assert sent[-1] == (149, 1.0) and node.assembler.implausible == 5   # five topics
    _feed(node, 150)
    assert sent[-1] == (150, 1.0) and node.diag.level == OK
    core = node.core
    _feed(node, 0)                                     # the plant restarted
    assert node.core is not core and sent[-1] == (0, 1.0)
    assert node.counters()['new_runs'] == 1
    assert published[-1].startswith('new run from 0 s (last sample was 0.15 s)'), published
    for k in range(1, 4):
        _feed(node, k)
    node._on_run(_run_message(5, 0.0))                 # the run ends at sample 5
    assert node.diag.reason == 'running'
    _feed(node, 4)
    _feed(node, 5)
    assert (node.diag.level, node.diag.reason) == (OK, 'idle: run ended at 0.005 s')
    node._watch()                                      # no fail-safe once the run has ended
    assert sent[-1] == (5, 1.0) and node.last_sample_wall is None
    _feed(node, 0)
    assert sent[-1] == (0, 1.0) and published[-1].startswith('new run from 0 s'), published


def _malformed(topic):
    """Return a change that makes a message of ``topic`` the wrong length, and the reason."""
    return {
        T.APPLIED_VOLTAGE.name: (lambda m: setattr(m, 'position', [1.0, 2.0]),
                                 'malformed /damper/applied_voltage: 2 positions (wanted 1)'),
        T.STRUCTURE_STATE.name: (lambda m: setattr(m, 'velocity', [0.0]),
                                 'malformed /structure/state: 4 positions and 1 velocities'),
        T.STRUCTURE_ACCELERATION.name: (
            lambda m: setattr(m, 'position', [0.0]),
            'malformed /structure/acceleration: 1 positions (wanted 3, one per floor)'),
    }[topic]


@pytest.mark.ros
@pytest.mark.parametrize('topic', [T.APPLIED_VOLTAGE.name, T.STRUCTURE_STATE.name,
                                   T.STRUCTURE_ACCELERATION.name])
def test_a_wrong_length_input_is_refused_and_named(voltage_node, topic):
    node = voltage_node(voltage=1.0)
    sent = _record_voltages(node)
    change, reason = _malformed(topic)
    for name, msg in T.measurement_messages(_zero(0), T.ns_to_stamp(0)).items():
        if name == topic:
            change(msg)
        node.assembler.add(name, msg)
    assert sent == [(0, 0.0)]                               # fail-safe
    assert node.diag.level == ERROR and reason in node.diag.reason, node.diag.reason


@pytest.mark.ros
def test_a_wrong_length_estimate_is_refused_and_named(voltage_node):
    from mr_adaptive_control.nodes.inverse_controller import InverseControllerNode
    node = InverseControllerNode(context=voltage_node.context, use_global_arguments=False)
    try:
        sent = _record_voltages(node)
        stamp = T.ns_to_stamp(0)
        node.assembler.add(T.STRUCTURE_STATE.name, T.measurement_messages(
            _zero(0), stamp)[T.STRUCTURE_STATE.name])
        node.assembler.add(T.FORCE_COMMAND.name, T.scalar_wrench(stamp, 10.0))
        node.assembler.add(T.DAMPER_ESTIMATE.name,
                           T.vector_message(stamp, ['x'] * 5, [1.0] * 5))
        assert sent == [(0, 0.0)]
        assert node.diag.reason == ('malformed /damper/estimate: 5 positions (wanted 14) at '
                                    'sample 0: fail-safe')
    finally:
        node.destroy_node()


def _zero(k):
    import numpy as np
    from mr_adaptive_control.core.signals import Measurement
    return Measurement(t=k * 1e-3, x=np.zeros(3), xd=np.zeros(3), abs_acc=np.zeros(3),
                       ground_acc=0.0, force=0.0, stroke=0.0, stroke_rate=0.0, voltage=0.0)
