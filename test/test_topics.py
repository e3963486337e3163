"""The topic contract's conversions: exact stamps and exact float64 round trips."""

import math

import numpy as np
import pytest

from mr_adaptive_control import cdr
from mr_adaptive_control import topics as T
from mr_adaptive_control.core.signals import Measurement
from mr_adaptive_control.core.validation import ConfigError


def test_sample_clock_is_exact_over_long_runs():
    clock = T.SampleClock.from_rate(1000.0)
    assert clock.dt_ns == 1_000_000 and clock.dt == 1e-3
    for k in (0, 1, 999, 123_456_789):
        assert clock.index(clock.stamp(k)) == k
        assert clock.t(k) == k * 1e-3
    assert clock.index(1_500_000) is None


@pytest.mark.parametrize('rate', [0.0, -1.0, 3000.0, math.nan])
def test_sample_clock_rejects_rates_off_the_nanosecond_grid(rate):
    with pytest.raises(ConfigError, match='rate_hz'):
        T.SampleClock.from_rate(rate)


def test_measurement_round_trip_is_bit_exact():
    rng = np.random.default_rng(1)
    meas = Measurement(t=0.123, x=rng.normal(size=3), xd=rng.normal(size=3),
                       abs_acc=rng.normal(size=3), ground_acc=0.1 / 3, force=1e3 / 7,
                       stroke=-1e-3 / 3, stroke_rate=2.0 / 3, voltage=2.25 / 7)
    msgs = T.measurement_messages(meas, T.ns_to_stamp(123_000_000))
    assert set(msgs) == {t.name for t in T.MEASUREMENT_TOPICS}
    back = T.measurement_from_messages(0.123, msgs)
    for field in ('x', 'xd', 'abs_acc'):
        assert np.array_equal(getattr(back, field), getattr(meas, field))
    for field in ('ground_acc', 'force', 'stroke', 'stroke_rate', 'voltage'):
        assert getattr(back, field) == getattr(meas, field)
    assert list(msgs['/structure/state'].name) == ['floor_1', 'floor_2', 'floor_3',
                                                   'damper_stroke']


def test_malformed_state_gives_a_non_finite_measurement():
    meas = Measurement(t=0.0, x=np.zeros(3), xd=np.zeros(3), abs_acc=np.zeros(3),
                       ground_acc=0.0, force=0.0, stroke=0.0, stroke_rate=0.0, voltage=0.0)
    msgs = T.measurement_messages(meas, T.ns_to_stamp(0))
    msgs['/structure/state'].velocity = [0.0]
    assert not T.measurement_from_messages(0.0, msgs).is_finite()


def test_contract_has_applied_voltage_and_relative_names():
    assert T.BY_NAME['/damper/applied_voltage'].type == 'sensor_msgs/msg/JointState'
    assert T.node_name_of(T.VOLTAGE) == 'damper/voltage'
    assert T.node_name_of(T.CLOCK) == '/clock'
    for topic in T.CONTRACT:
        assert T.message_class(topic).__name__ == topic.type.split('/')[-1]


@pytest.mark.parametrize('names,frame_id,n_velocity', [
    (['floor_1', 'floor_2', 'floor_3', 'damper_stroke'], 'ground', 4),
    (['damper_voltage'], '', 0), (['a' * 5, 'bc'], 'xy', 1), ([], '', 0)])
def test_packed_joint_state_is_standard_cdr_and_decodes_exactly(names, frame_id, n_velocity):
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState
    rng = np.random.default_rng(2)
    position = rng.normal(size=len(names)).tolist()
    velocity = rng.normal(size=n_velocity).tolist()
    data = cdr.JointStateEncoder(names, frame_id, n_velocity=n_velocity).encode(
        123_456_789_012, position, velocity)
    msg = deserialize_message(data, JointState)
    assert list(msg.name) == names and msg.header.frame_id == frame_id
    assert T.stamp_to_ns(msg.header.stamp) == 123_456_789_012
    assert list(msg.position) == position and list(msg.velocity) == velocity
    assert len(msg.effort) == 0
    decoder = cdr.JointStateDecoder()
    for _ in range(2):        # the second time through the remembered name block
        assert decoder.fast(data) == (123_456_789_012, tuple(position), tuple(velocity))
    typed = T.vector_message(T.ns_to_stamp(5_000_000_001), names, position,
                             velocity if n_velocity else None, frame_id)
    assert decoder.fast(serialize_message(typed)) == (5_000_000_001, tuple(position),
                                                      tuple(velocity))


@pytest.mark.parametrize('frame_id', ['', 'damper', 'abcdefgh'])
def test_packed_wrench_accel_and_clock_are_standard_cdr(frame_id):
    from geometry_msgs.msg import AccelStamped, WrenchStamped
    from rclpy.serialization import deserialize_message, serialize_message
    from rosgraph_msgs.msg import Clock
    data = cdr.Vector3StampedEncoder(frame_id).encode(7_000_000_003, 1.0 / 3)
    wrench = deserialize_message(data, WrenchStamped)
    assert wrench.wrench.force.x == 1.0 / 3 and wrench.header.frame_id == frame_id
    assert deserialize_message(data, AccelStamped).accel.linear.x == 1.0 / 3
    assert cdr.fast_vector3_stamped(data) == (7_000_000_003, 1.0 / 3)
    typed = serialize_message(T.scalar_wrench(T.ns_to_stamp(9), 2.5, frame_id))
    assert cdr.fast_vector3_stamped(typed) == (9, 2.5)
    clock = deserialize_message(cdr.encode_clock(3_000_000_005), Clock)
    assert (clock.clock.sec, clock.clock.nanosec) == (3, 5)


def test_packed_measurement_round_trips_through_the_raw_decoders():
    rng = np.random.default_rng(3)
    meas = Measurement(t=0.5, x=rng.normal(size=3), xd=rng.normal(size=3),
                       abs_acc=rng.normal(size=3), ground_acc=0.1 / 3, force=1e3 / 7,
                       stroke=-1e-3 / 3, stroke_rate=2.0 / 3, voltage=2.25 / 7)
    encoder = T.MeasurementEncoder(3)
    payloads = encoder.encode(500_000_000, meas)
    values = {}
    for topic, data, message in zip(T.MEASUREMENT_TOPICS, payloads, encoder.messages(meas)):
        ns, values[topic.name] = T.raw_decoder(topic)(data)
        assert ns == 500_000_000
        # what intra-process delivery hands over instead of the bytes
        assert values[topic.name] == message and type(message) is type(values[topic.name])
    bundle = T.raw_decoder(T.STRUCTURE_MEASUREMENT)(encoder.encode_bundle(500_000_000, meas))
    assert bundle == (500_000_000, encoder.bundle_message(meas))
    back = T.measurement_from_values(0.5, values)
    for field in ('x', 'xd', 'abs_acc'):
        assert np.array_equal(getattr(back, field), getattr(meas, field))
    for field in ('ground_acc', 'force', 'stroke', 'stroke_rate', 'voltage'):
        assert getattr(back, field) == getattr(meas, field)
    values[T.STRUCTURE_STATE.name] = (values[T.STRUCTURE_STATE.name][0], (math.nan,) * 4)
    assert T.measurement_from_values(0.5, values) is None


@pytest.mark.parametrize('n', [1, 3, 5])
def test_bundle_carries_the_five_sensor_topics_values_exactly(n):
    """/structure/measurement: a standard JointState whose values equal the five topics'."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    rng = np.random.default_rng(n)
    meas = Measurement(t=0.25, x=rng.normal(size=n), xd=rng.normal(size=n),
                       abs_acc=rng.normal(size=n), ground_acc=0.1 / 3, force=1e3 / 7,
                       stroke=-1e-3 / 3, stroke_rate=2.0 / 3, voltage=2.25 / 7)
    encoder = T.MeasurementEncoder(n)
    data = encoder.encode_bundle(250_000_000, meas)
    msg = deserialize_message(data, JointState)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 250_000_000)
    named = T.named_values(msg)
    assert list(named) == T.bundle_names(n) and len(named) == 5 + 3 * n
    assert named['damper_force'] == meas.force and named['damper_stroke_rate'] == 2.0 / 3
    assert named[f'floor_{n}_absolute_acceleration'] == meas.abs_acc[-1]
    assert named['floor_1_velocity'] == meas.xd[0]
    ns, (position, _) = T.raw_decoder(T.STRUCTURE_MEASUREMENT)(data)
    five = {topic.name: T.raw_decoder(topic)(payload)[1]
            for topic, payload in zip(T.MEASUREMENT_TOPICS, encoder.encode(ns, meas))}
    assert ns == 250_000_000 and T.bundle_values(position) == five


@pytest.mark.parametrize('length', [0, 4, 5, 7, 13])
def test_a_bundle_of_the_wrong_length_gives_no_measurement(length):
    values = T.bundle_values((0.0,) * length)
    assert set(values) == {t.name for t in T.MEASUREMENT_TOPICS}
    assert T.measurement_from_values(0.0, values) is None


def test_a_refused_measurement_says_what_is_wrong():
    meas = Measurement(t=0.0, x=np.zeros(3), xd=np.zeros(3), abs_acc=np.zeros(3),
                       ground_acc=0.0, force=0.0, stroke=0.0, stroke_rate=0.0, voltage=0.0)
    values = {name: T.message_value(name, msg)
              for name, msg in T.measurement_messages(meas, T.ns_to_stamp(0)).items()}
    assert T.measurement_from_values(0.0, values) is not None
    applied = dict(values, **{T.APPLIED_VOLTAGE.name: ((1.0, 2.0), ())})
    assert T.measurement_from_values(0.0, applied) is None      # several positions: refused
    assert T.measurement_problem(applied) == ('malformed /damper/applied_voltage: 2 '
                                              'positions (wanted 1)')
    nan = dict(values, **{T.DAMPER_FORCE.name: math.nan})
    assert T.measurement_problem(nan) == 'non-finite value in /damper/force'
    bundle = T.bundle_values(tuple(meas.vector[1:-1]))            # one entry short
    assert T.measurement_from_values(0.0, bundle) is None
    assert T.measurement_problem(bundle, bundle=True).startswith(
        'malformed /structure/measurement')
