"""
The topic contract bound to rclpy: QoS profiles, message classes, stamps and messages.

The contract itself (names, types, QoS, what each field means) is data in
:mod:`mr_adaptive_control.contract`, which imports no ROS package; this module holds the same
entries with each QoS as an rclpy ``QoSProfile`` built from it, and the names of the contract
module that the nodes, the harness and the recorder read through here.

Design note (stamps and conversions): a stamp is the plant's sample time t_k = k dt held as
integer nanoseconds (``SampleClock``), in both time modes, so stamp <-> k is exact and a
node's t_k is bit-equal to the offline runner's ``k * dt``. Floats travel as float64, so the
conversions below are exact round trips; no conversion here serialises (``serialize_message``
of the PyPI wheels is not byte-exact).

The nodes publish and take raw CDR: the codec is :mod:`mr_adaptive_control.cdr` (no ROS
imports); :func:`raw_decoder` and :class:`MeasurementEncoder` bind it to the contract's types
and names.
"""

import dataclasses
import importlib
import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import AccelStamped, WrenchStamped
import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from mr_adaptive_control import cdr
from mr_adaptive_control import contract
# the contract's plain data, read by the nodes through this module
from mr_adaptive_control.contract import (  # noqa: F401
    bundle_names, check_reliability, ESTIMATE_NAMES, floor_names, GLOBAL_TOPICS, node_name_of,
    RELIABILITIES, RUNNING_NAME, STROKE_NAME, Topic, VOLTAGE_NAME)
from mr_adaptive_control.core.identifier import DamperEstimate, ESTIMATE_FIELDS
from mr_adaptive_control.core.signals import Measurement
from mr_adaptive_control.core.validation import ConfigError


def qos_profile(qos):
    """Return the rclpy ``QoSProfile`` of a :class:`~mr_adaptive_control.contract.Qos`."""
    return QoSProfile(history=HistoryPolicy[qos.history.upper()], depth=qos.depth,
                      reliability=ReliabilityPolicy[qos.reliability.upper()],
                      durability=DurabilityPolicy[qos.durability.upper()])


SAMPLE_QOS = qos_profile(contract.SAMPLE_QOS)
SAMPLE_QOS_BEST_EFFORT = qos_profile(contract.SAMPLE_QOS_BEST_EFFORT)
DIAGNOSTICS_QOS = qos_profile(contract.DIAGNOSTICS_QOS)
RUN_QOS = qos_profile(contract.RUN_QOS)
CLOCK_QOS = qos_profile(contract.CLOCK_QOS)
_PROFILES = {contract.SAMPLE_QOS: SAMPLE_QOS, contract.DIAGNOSTICS_QOS: DIAGNOSTICS_QOS,
             contract.RUN_QOS: RUN_QOS, contract.CLOCK_QOS: CLOCK_QOS}


def sample_qos(topic, reliability='reliable'):
    """Return the QoS of ``topic`` under ``sample_reliability``: only data topics change."""
    check_reliability(reliability)
    if reliability == 'best_effort' and topic.qos is SAMPLE_QOS:
        return SAMPLE_QOS_BEST_EFFORT
    return topic.qos


def _bound(topic):
    """Return the contract entry ``topic`` with its rclpy QoSProfile."""
    return dataclasses.replace(topic, qos=_PROFILES[topic.qos])


CONTRACT = tuple(_bound(topic) for topic in contract.CONTRACT)
BY_NAME = {topic.name: topic for topic in CONTRACT}
GROUND_ACCELERATION = BY_NAME[contract.GROUND_ACCELERATION.name]
STRUCTURE_STATE = BY_NAME[contract.STRUCTURE_STATE.name]
STRUCTURE_ACCELERATION = BY_NAME[contract.STRUCTURE_ACCELERATION.name]
DAMPER_FORCE = BY_NAME[contract.DAMPER_FORCE.name]
FORCE_COMMAND = BY_NAME[contract.FORCE_COMMAND.name]
VOLTAGE = BY_NAME[contract.VOLTAGE.name]
APPLIED_VOLTAGE = BY_NAME[contract.APPLIED_VOLTAGE.name]
STRUCTURE_MEASUREMENT = BY_NAME[contract.STRUCTURE_MEASUREMENT.name]
DAMPER_ESTIMATE = BY_NAME[contract.DAMPER_ESTIMATE.name]
REFERENCE_STATE = BY_NAME[contract.REFERENCE_STATE.name]
LQG_STATE = BY_NAME[contract.LQG_STATE.name]
PLANT_RUNNING = BY_NAME[contract.PLANT_RUNNING.name]
DIAGNOSTICS = BY_NAME[contract.DIAGNOSTICS.name]
CLOCK = BY_NAME[contract.CLOCK.name]
#: The plant's sensor topics: together they make one :class:`Measurement`.
MEASUREMENT_TOPICS = tuple(BY_NAME[topic.name] for topic in contract.MEASUREMENT_TOPICS)


def message_class(topic):
    """Return the Python message class of a contract topic."""
    package, _, name = topic.type.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


# -- stamps ----------------------------------------------------------------------------------
def ns_to_stamp(ns):
    """Return a ``builtin_interfaces/Time`` for integer nanoseconds ``ns`` >= 0."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return Time(sec=sec, nanosec=nanosec)


def stamp_to_ns(stamp):
    """Return the integer nanoseconds of a ``builtin_interfaces/Time``."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


class SampleClock:
    """
    Exact mapping between sample index k, stamp nanoseconds k*dt_ns and t_k = k*dt.

    ``dt`` must be a whole number of nanoseconds (1 kHz: 1,000,000 ns). ``t(k)`` is computed
    as ``k * dt`` in float, exactly as :class:`~mr_adaptive_control.core.plant.Plant` does,
    so every node's t_k is bit-equal to the offline runner's.
    """

    def __init__(self, dt):
        dt = float(dt)
        if not (math.isfinite(dt) and dt > 0.0):
            raise ConfigError(f'dt must be > 0, got {dt!r}')
        dt_ns = round(dt * 1e9)
        if dt_ns < 1 or abs(dt_ns - dt * 1e9) > 1e-3:
            raise ConfigError(f'dt must be a whole number of nanoseconds, got {dt!r} s')
        self.dt = dt
        self.dt_ns = dt_ns

    @classmethod
    def from_rate(cls, rate_hz):
        """Return the clock of a sample rate in Hz (1e9 / rate_hz must be an integer)."""
        rate_hz = float(rate_hz)
        if not (math.isfinite(rate_hz) and rate_hz > 0.0):
            raise ConfigError(f'rate_hz must be > 0, got {rate_hz!r}')
        period_ns = 1e9 / rate_hz
        if abs(period_ns - round(period_ns)) > 1e-6:
            raise ConfigError(f'rate_hz must divide 1e9 ns into a whole period, got {rate_hz!r}')
        return cls(round(period_ns) / 1e9)

    def t(self, k):
        """Return t_k (s) as the plant computes it."""
        return k * self.dt

    def ns(self, k):
        """Return the stamp of sample k in integer nanoseconds."""
        return k * self.dt_ns

    def stamp(self, k):
        """Return the ``builtin_interfaces/Time`` of sample k."""
        return ns_to_stamp(k * self.dt_ns)

    def index(self, stamp):
        """Return k of a stamp (Time or int ns), or None if it is not on the sample grid."""
        ns = stamp if isinstance(stamp, int) else stamp_to_ns(stamp)
        k, rest = divmod(ns, self.dt_ns)
        return k if rest == 0 and k >= 0 else None


# -- message builders ------------------------------------------------------------------------
def vector_message(stamp, names, values, velocity=None, frame_id=''):
    """Return a JointState with ``names`` and ``values`` in position (and velocity)."""
    msg = JointState()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.name = list(names)
    msg.position = [float(v) for v in values]
    if velocity is not None:
        msg.velocity = [float(v) for v in velocity]
    return msg


def vector_values(msg):
    """Return the position entries of a JointState as a float64 array."""
    return np.array(msg.position, dtype=float)


def named_values(msg):
    """Return {name: position value} of a JointState."""
    return dict(zip(msg.name, (float(v) for v in msg.position)))


def scalar_wrench(stamp, value, frame_id='damper'):
    """Return a WrenchStamped carrying ``value`` (N) in wrench.force.x."""
    msg = WrenchStamped()
    msg.header.stamp = stamp
    msg.header.frame_id = frame_id
    msg.wrench.force.x = float(value)
    return msg


def voltage_message(stamp, voltage):
    """Return a /damper/voltage (or applied_voltage) JointState for ``voltage`` (V)."""
    return vector_message(stamp, [VOLTAGE_NAME], [voltage])


def voltage_of(msg):
    """Return the voltage (V) of a /damper/voltage JointState (NaN when empty)."""
    return float(msg.position[0]) if len(msg.position) else math.nan


def force_of(msg):
    """Return wrench.force.x (N) of a WrenchStamped."""
    return float(msg.wrench.force.x)


def measurement_messages(meas, stamp, frame_id='ground'):
    """Return {topic name: message} of the plant's sensor topics for one Measurement."""
    n = len(meas.x)
    floors = floor_names(n)
    ground = AccelStamped()
    ground.header.stamp = stamp
    ground.header.frame_id = frame_id
    ground.accel.linear.x = float(meas.ground_acc)
    state = vector_message(stamp, floors + [STROKE_NAME],
                           list(meas.x) + [meas.stroke], list(meas.xd) + [meas.stroke_rate],
                           frame_id)
    acc = vector_message(stamp, floors, meas.abs_acc, frame_id=frame_id)
    return {GROUND_ACCELERATION.name: ground,
            STRUCTURE_STATE.name: state,
            STRUCTURE_ACCELERATION.name: acc,
            DAMPER_FORCE.name: scalar_wrench(stamp, meas.force),
            APPLIED_VOLTAGE.name: voltage_message(stamp, meas.voltage)}


def message_value(topic_name, msg):
    """
    Return the value the nodes use of a typed message of a contract topic.

    JointState: (position tuple, velocity tuple); WrenchStamped: force.x; AccelStamped:
    linear.x (floats). The raw decoders (:func:`raw_decoder`) return the same values.
    """
    if hasattr(msg, 'position'):
        return tuple(msg.position), tuple(msg.velocity)
    if hasattr(msg, 'wrench'):
        return float(msg.wrench.force.x)
    return float(msg.accel.linear.x)


def raw_decoder(topic):
    """
    Return ``decode(data) -> (stamp ns, value)`` for serialised messages of ``topic``.

    The value is that of :func:`message_value`; raises ValueError for unreadable data.
    """
    if topic.type == 'sensor_msgs/msg/JointState':
        joint_state = cdr.JointStateDecoder()

        def decode(data):
            ns, position, velocity = joint_state.decode(data)
            return ns, (position, velocity)
        return decode
    cls = message_class(topic)
    return lambda data: cdr.decode_vector3_stamped(data, cls)


_STATE = STRUCTURE_STATE.name
_ACC = STRUCTURE_ACCELERATION.name
_GROUND = GROUND_ACCELERATION.name
_FORCE = DAMPER_FORCE.name
_APPLIED = APPLIED_VOLTAGE.name
_ESTIMATE = DAMPER_ESTIMATE.name
_isfinite = math.isfinite
_BUNDLE_SCALARS = 5
_MALFORMED_BUNDLE = {_GROUND: math.nan, _FORCE: math.nan, _STATE: ((), ()), _ACC: ((), ()),
                     _APPLIED: ((), ())}


def bundle_values(position):
    """
    Return {sensor topic name: value} of a /structure/measurement ``position`` vector.

    The values are those the five sensor topics give (:func:`message_value`), so a node's
    samples are the same from either form. A vector of the wrong length gives values that
    :func:`measurement_from_values` refuses, so the node's fail-safe takes over.
    """
    n, rest = divmod(len(position) - _BUNDLE_SCALARS, 3)
    if rest or n < 1:
        return _MALFORMED_BUNDLE
    ground, force, stroke, rate, voltage = position[:_BUNDLE_SCALARS]
    x = position[_BUNDLE_SCALARS:_BUNDLE_SCALARS + n]
    xd = position[_BUNDLE_SCALARS + n:_BUNDLE_SCALARS + 2 * n]
    return {_GROUND: ground, _FORCE: force, _STATE: (x + (stroke,), xd + (rate,)),
            _ACC: (position[_BUNDLE_SCALARS + 2 * n:], ()), _APPLIED: ((voltage,), ())}


def measurement_from_values(t, values):
    """
    Return the Measurement at ``t`` from {topic name: value} of the sensor topics, or None.

    ``/structure/state`` is needed; a sensor topic missing from ``values`` (a node that does
    not subscribe to it because its algorithm does not read it) gives 0 in its fields. None
    means malformed (wrong lengths) or non-finite input: the node's fail-safe takes over.
    """
    position, velocity = values[_STATE]
    n = len(position) - 1
    if n < 1 or len(velocity) != n + 1:
        return None
    acc = values.get(_ACC)
    acc = acc[0] if acc is not None else (0.0,) * n
    applied = values.get(_APPLIED)
    applied = (applied[0][0] if len(applied[0]) == 1 else math.nan) if applied is not None \
        else 0.0
    if len(acc) != n:
        return None
    sample = (t, values.get(_GROUND, 0.0), values.get(_FORCE, 0.0), position[n], velocity[n],
              applied, *position[:n], *velocity[:n], *acc)
    # one sum instead of a test per value, as core.signals.finite_sample
    if not _isfinite(sum(sample)):
        return None
    # the sample vector of the kernels, made once (the Measurement's arrays are its views)
    return Measurement.from_vector(np.array(sample, dtype=float))


def lab_measurement_from_values(t, values):
    """
    Return the Measurement at ``t`` of the lab sensor set's topics, or None.

    The lab's ``/structure/state`` carries the stroke only (from the bundle: its last
    position); the floors come from ``/structure/acceleration``, which is needed, as are
    ``/ground/acceleration`` and ``/damper/force``. The sample has NaN where a lab measures
    nothing (x, x', the stroke rate: :class:`core.observer.StateObserver` estimates them).
    None means malformed or non-finite input.
    """
    position = values[_STATE][0]
    acc = values.get(_ACC)
    if not position or acc is None or not acc[0] or _GROUND not in values \
            or _FORCE not in values:
        return None
    acc = acc[0]
    n = len(acc)
    applied = values.get(_APPLIED)
    applied = (applied[0][0] if len(applied[0]) == 1 else math.nan) if applied is not None \
        else 0.0
    measured = (t, values[_GROUND], values[_FORCE], position[-1], applied, *acc)
    if not _isfinite(sum(measured)):
        return None
    unmeasured = (math.nan,) * n
    return Measurement.from_vector(np.array(
        (*measured[:4], math.nan, applied, *unmeasured, *unmeasured, *acc), dtype=float))


def lab_measurement_problem(values):
    """Return what is wrong with values :func:`lab_measurement_from_values` refused."""
    missing = [name for name in (_ACC, _GROUND, _FORCE) if name not in values]
    if missing:
        return f'the lab sensor set needs {", ".join(missing)} too'
    position = values[_STATE][0]
    if not position:
        return f'malformed {_STATE}: no damper_stroke position'
    if not values[_ACC][0]:
        return f'malformed {_ACC}: no floor'
    applied = values.get(_APPLIED)
    if applied is not None and len(applied[0]) != 1:
        return f'malformed {_APPLIED}: {len(applied[0])} positions (wanted 1)'
    finite = {_STATE: _isfinite(position[-1]), _ACC: all(map(_isfinite, values[_ACC][0])),
              _APPLIED: applied is None or _isfinite(applied[0][0]),
              _GROUND: _isfinite(values[_GROUND]), _FORCE: _isfinite(values[_FORCE])}
    return _non_finite(finite)


def estimate_from_values(values, sigma_2):
    """
    Return the DamperEstimate in {topic name: value}, or what is wrong with it (a phrase).

    ``values`` holds the /damper/estimate message; ``sigma_2`` is the identifier's known
    viscous coefficient (assumption i), which the message does not carry.
    """
    position = values[_ESTIMATE][0]
    if len(position) != len(ESTIMATE_FIELDS):
        return (f'malformed {_ESTIMATE}: {len(position)} positions (wanted '
                f'{len(ESTIMATE_FIELDS)})')
    if not all(map(_isfinite, position)):
        return f'non-finite value in {_ESTIMATE}'
    return DamperEstimate.from_vector(np.array(position, dtype=float), sigma_2)


def measurement_problem(values, bundle=False):
    """
    Return what is wrong with {topic name: value} that :func:`measurement_from_values` refused.

    One phrase naming the topic and the rule (a vector of the wrong length, a non-finite
    value); ``bundle``: the values came from ``/structure/measurement``.
    """
    position, velocity = values[_STATE]
    n = len(position) - 1
    if bundle and n < 1:
        return (f'malformed {STRUCTURE_MEASUREMENT.name} (wanted {_BUNDLE_SCALARS} + 3 n '
                f'positions, n >= 1)')
    if len(position) == 1 and not velocity:
        return (f'{_STATE} has the stroke only: the plant has the lab sensor set (set '
                'sensors: lab here too)')
    if n < 1 or len(velocity) != n + 1:
        return (f'malformed {_STATE}: {len(position)} positions and {len(velocity)} '
                f'velocities (wanted n + 1 of each, n >= 1 floors)')
    acc = values.get(_ACC)
    if acc is not None and len(acc[0]) != n:
        return f'malformed {_ACC}: {len(acc[0])} positions (wanted {n}, one per floor)'
    applied = values.get(_APPLIED)
    if applied is not None and len(applied[0]) != 1:
        return f'malformed {_APPLIED}: {len(applied[0])} positions (wanted 1)'
    finite = {_STATE: all(map(_isfinite, position)) and all(map(_isfinite, velocity)),
              _ACC: acc is None or all(map(_isfinite, acc[0])),
              _APPLIED: applied is None or _isfinite(applied[0][0]),
              _GROUND: _isfinite(values.get(_GROUND, 0.0)),
              _FORCE: _isfinite(values.get(_FORCE, 0.0))}
    return _non_finite(finite)


def _non_finite(finite):
    """Return the phrase naming the topics whose {name: finite} flag is false."""
    bad = [name for name, ok in finite.items() if not ok]
    return f'non-finite value in {", ".join(bad) or "the sample time"}'


def measurement_from_messages(t, parts):
    """
    Return the Measurement at time ``t`` from {topic name: message} of the sensor topics.

    Malformed messages (wrong lengths) give NaN entries, so ``Measurement.is_finite`` fails
    and the node's fail-safe takes over instead of an exception.
    """
    state = parts[STRUCTURE_STATE.name]
    pos = np.array(state.position, dtype=float)
    vel = np.array(state.velocity, dtype=float)
    acc = np.array(parts[STRUCTURE_ACCELERATION.name].position, dtype=float)
    n = pos.size - 1
    if n < 1 or vel.size != pos.size or acc.size != n:
        n = max(n, 1)
        nan = np.full(n, math.nan)
        return Measurement(t=t, x=nan, xd=nan.copy(), abs_acc=nan.copy(), ground_acc=math.nan,
                           force=math.nan, stroke=math.nan, stroke_rate=math.nan,
                           voltage=math.nan)
    return Measurement(t=t, x=pos[:n], xd=vel[:n], abs_acc=acc,
                       ground_acc=float(parts[GROUND_ACCELERATION.name].accel.linear.x),
                       force=force_of(parts[DAMPER_FORCE.name]),
                       stroke=float(pos[n]), stroke_rate=float(vel[n]),
                       voltage=voltage_of(parts[APPLIED_VOLTAGE.name]))


class MeasurementEncoder(cdr.SensorEncoder):
    """
    Pack the plant's five sensor topics of one Measurement, as :func:`measurement_messages`.

    ``encode(ns, meas)`` returns the payloads in the order of :data:`MEASUREMENT_TOPICS`,
    ``encode_bundle(ns, meas)`` the /structure/measurement payload; ``messages(meas)`` and
    ``bundle_message(meas)`` the same messages as :func:`raw_decoder` decodes those payloads
    (what this process's subscriptions get); ``n`` floors.
    """

    def __init__(self, n, frame_id='ground', lab=False):
        super().__init__(floor_names(n), STROKE_NAME, VOLTAGE_NAME, bundle_names(n), frame_id,
                         lab)
