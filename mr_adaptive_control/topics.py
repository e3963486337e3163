"""
The topic contract of the ROS graph: names, message types, QoS and field meanings.

This module is the single owner of the contract; the nodes, the harness, the recorder and the
README table all read it. Only standard ``common_interfaces`` messages are used, so a bag opens
in any ROS tool without custom types. Units are SI (REP 103); every message of sample k carries
the stamp t_k of the plant sample it was computed from.

``sensor_msgs/JointState`` serves as the stamped, named float64 vector: each entry of ``name``
labels the value at the same index of ``position`` (and, for ``/structure/state``, the floor
velocity in ``velocity``).

Design note (stamps and conversions): a stamp is the plant's sample time t_k = k dt held as
integer nanoseconds (``SampleClock``), in both time modes, so stamp <-> k is exact and a
node's t_k is bit-equal to the offline runner's ``k * dt``. Floats travel as float64, so the
conversions below are exact round trips; no conversion here serialises (``serialize_message``
of the PyPI wheels is not byte-exact). Nodes use the names without the leading slash (see
:func:`node_name_of`), so ``__ns`` and remapping apply; ``/clock`` and ``/diagnostics`` stay
global, as ROS tools expect.
"""

from dataclasses import dataclass
import math
import struct

from builtin_interfaces.msg import Time
from geometry_msgs.msg import AccelStamped, WrenchStamped
import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from mr_adaptive_control.core.signals import Measurement
from mr_adaptive_control.core.validation import ConfigError

#: Data topics at the sample rate: reliable (a lost sample would break lockstep and the
#: identifier's regressor), volatile, a queue deep enough to ride out a 50 ms scheduling stall.
SAMPLE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=50,
                        reliability=ReliabilityPolicy.RELIABLE,
                        durability=DurabilityPolicy.VOLATILE)
#: The data topics with best-effort delivery, for real time only (the shared parameter
#: ``sample_reliability``): a late sample is held there anyway, so a retransmission is only
#: load; a reliable DDS writer also wakes its event thread for each sample. Lockstep refuses
#: it (a lost sample would stall the graph). A reliable reader does not match a best-effort
#: writer, so a recorder of such a graph needs the same setting.
SAMPLE_QOS_BEST_EFFORT = QoSProfile(history=SAMPLE_QOS.history, depth=SAMPLE_QOS.depth,
                                    reliability=ReliabilityPolicy.BEST_EFFORT,
                                    durability=SAMPLE_QOS.durability)
#: Values of ``sample_reliability``.
RELIABILITIES = ('reliable', 'best_effort')
#: /diagnostics as ROS tools expect it: reliable, volatile, small queue.
DIAGNOSTICS_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
#: /plant/running: a state, not a stream: the newest value is kept for readers that join later.
RUN_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
#: /clock: only the newest time matters; reliable publishers also serve best-effort readers.
CLOCK_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)


def check_reliability(reliability, name='sample_reliability'):
    """Raise ConfigError unless ``reliability`` is one of :data:`RELIABILITIES`."""
    if reliability not in RELIABILITIES:
        raise ConfigError(f'{name} must be one of {", ".join(RELIABILITIES)}, '
                          f'got {reliability!r}')


def sample_qos(topic, reliability='reliable'):
    """Return the QoS of ``topic`` under ``sample_reliability``: only data topics change."""
    check_reliability(reliability)
    if reliability == 'best_effort' and topic.qos is SAMPLE_QOS:
        return SAMPLE_QOS_BEST_EFFORT
    return topic.qos


@dataclass(frozen=True)
class Topic:
    """One entry of the contract."""

    name: str
    type: str  # noqa: A003 - the ROS word for it
    qos: QoSProfile
    publisher: str
    content: str


GROUND_ACCELERATION = Topic(
    '/ground/acceleration', 'geometry_msgs/msg/AccelStamped', SAMPLE_QOS, 'plant',
    "ground acceleration x''_g in accel.linear.x (m/s^2)")
STRUCTURE_STATE = Topic(
    '/structure/state', 'sensor_msgs/msg/JointState', SAMPLE_QOS, 'plant',
    'floor displacements (position, m) and velocities (velocity, m/s) relative to the ground,'
    ' names floor_1..floor_n, then damper_stroke: the damper displacement (m) and stroke rate'
    ' (m/s), the x and dx/dt of eqs. (1)-(2)')
STRUCTURE_ACCELERATION = Topic(
    '/structure/acceleration', 'sensor_msgs/msg/JointState', SAMPLE_QOS, 'plant',
    'absolute floor accelerations in position (m/s^2), names floor_1..floor_n')
DAMPER_FORCE = Topic(
    '/damper/force', 'geometry_msgs/msg/WrenchStamped', SAMPLE_QOS, 'plant',
    'measured damper force f in wrench.force.x (N), positive opposing the stroke rate')
FORCE_COMMAND = Topic(
    '/damper/force_command', 'geometry_msgs/msg/WrenchStamped', SAMPLE_QOS,
    'reference_controller | lqg_controller', 'command damping force f_c in wrench.force.x (N)')
VOLTAGE = Topic(
    '/damper/voltage', 'sensor_msgs/msg/JointState', SAMPLE_QOS,
    'inverse_controller | lqg_controller (clipped-optimal)',
    'commanded damper voltage v in position[0] (V), name damper_voltage, always in [0, Vmax]')
APPLIED_VOLTAGE = Topic(
    '/damper/applied_voltage', 'sensor_msgs/msg/JointState', SAMPLE_QOS, 'plant',
    'voltage the plant actually applied over [t_k-1, t_k] in position[0] (V), name'
    ' damper_voltage (differs from the command by clipping, fail-safe, before control start)')
STRUCTURE_MEASUREMENT = Topic(
    '/structure/measurement', 'sensor_msgs/msg/JointState', SAMPLE_QOS,
    'plant (sensor_bundle: true)',
    'the five sensor topics of sample k in one message, for controllers in other processes'
    ' (sensor_bundle): in position ground_acceleration, damper_force, damper_stroke,'
    ' damper_stroke_rate, damper_applied_voltage, then floor_i_displacement, floor_i_velocity,'
    ' floor_i_absolute_acceleration for i = 1..n (SI units as on the five topics)')
DAMPER_ESTIMATE = Topic(
    '/damper/estimate', 'sensor_msgs/msg/JointState', SAMPLE_QOS, 'damper_identifier',
    'identifier output in position: theta_1..theta_5, sigma_a, sigma_0, sigma_1, sigma_0_a_0,'
    ' sigma_b, z_hat (m), f_hat (N), epsilon (N), trace_gamma')
REFERENCE_STATE = Topic(
    '/reference_controller/state', 'sensor_msgs/msg/JointState', SAMPLE_QOS,
    'reference_controller', 'xi_1 (m/s), theta_S_1..theta_S_5, force_command (N) in position')
LQG_STATE = Topic(
    '/lqg_controller/state', 'sensor_msgs/msg/JointState', SAMPLE_QOS, 'lqg_controller',
    'force_command (N), estimated_x1 (m), estimated_xd1 (m/s) [, voltage (V)] in position')
PLANT_RUNNING = Topic(
    '/plant/running', 'sensor_msgs/msg/JointState', RUN_QOS, 'plant',
    "the plant's run in position[0], name running: 1 from the run's first sample on (stamp"
    ' t_0), 0 once its last sample is out (stamp t_N: the run has ended); transient local')
DIAGNOSTICS = Topic(
    '/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', DIAGNOSTICS_QOS, 'every node',
    'OK / WARN / ERROR per node with the reason (stale, malformed, non-finite or implausible'
    ' input, fail-safe active, new run, idle after the end of a run)')
CLOCK = Topic(
    '/clock', 'rosgraph_msgs/msg/Clock', CLOCK_QOS, 'plant (lockstep)',
    'simulated time for use_sim_time nodes')

CONTRACT = (GROUND_ACCELERATION, STRUCTURE_STATE, STRUCTURE_ACCELERATION, DAMPER_FORCE,
            APPLIED_VOLTAGE, STRUCTURE_MEASUREMENT, FORCE_COMMAND, VOLTAGE, DAMPER_ESTIMATE,
            REFERENCE_STATE, LQG_STATE, PLANT_RUNNING, DIAGNOSTICS, CLOCK)
#: The plant's sensor topics: together they make one :class:`Measurement`.
MEASUREMENT_TOPICS = (GROUND_ACCELERATION, STRUCTURE_STATE, STRUCTURE_ACCELERATION,
                      DAMPER_FORCE, APPLIED_VOLTAGE)
BY_NAME = {topic.name: topic for topic in CONTRACT}
GLOBAL_TOPICS = (DIAGNOSTICS.name, CLOCK.name)
VOLTAGE_NAME = 'damper_voltage'
RUNNING_NAME = 'running'
STROKE_NAME = 'damper_stroke'


def node_name_of(topic):
    """Return the name a node uses for ``topic``: relative (so ``__ns`` applies) or global."""
    name = topic.name if isinstance(topic, Topic) else str(topic)
    return name if name in GLOBAL_TOPICS else name.lstrip('/')


def message_class(topic):
    """Return the Python message class of a contract topic."""
    import importlib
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
def floor_names(n):
    """Return the joint names floor_1..floor_n."""
    return [f'floor_{i + 1}' for i in range(n)]


def bundle_names(n):
    """Return the position names of /structure/measurement for n floors (its content)."""
    floors = floor_names(n)
    return (['ground_acceleration', 'damper_force', 'damper_stroke', 'damper_stroke_rate',
             'damper_applied_voltage']
            + [f'{f}_displacement' for f in floors] + [f'{f}_velocity' for f in floors]
            + [f'{f}_absolute_acceleration' for f in floors])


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
        joint_state = JointStateDecoder()

        def decode(data):
            ns, position, velocity = joint_state.decode(data)
            return ns, (position, velocity)
        return decode
    cls = message_class(topic)
    return lambda data: decode_vector3_stamped(data, cls)


_STATE = STRUCTURE_STATE.name
_ACC = STRUCTURE_ACCELERATION.name
_GROUND = GROUND_ACCELERATION.name
_FORCE = DAMPER_FORCE.name
_APPLIED = APPLIED_VOLTAGE.name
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
    ground = values.get(_GROUND, 0.0)
    force = values.get(_FORCE, 0.0)
    if len(acc) != n or not (all(map(_isfinite, position)) and all(map(_isfinite, velocity))
                             and all(map(_isfinite, acc)) and _isfinite(t)
                             and _isfinite(ground) and _isfinite(force)
                             and _isfinite(applied)):
        return None
    return Measurement(t=t, x=np.array(position[:n]), xd=np.array(velocity[:n]),
                       abs_acc=np.array(acc, dtype=float), ground_acc=ground, force=force,
                       stroke=position[n], stroke_rate=velocity[n], voltage=applied)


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


def ESTIMATE_NAMES():  # noqa: N802 - a constant of the core, read lazily
    """Return the JointState names of /damper/estimate (the core's ESTIMATE_FIELDS)."""
    from mr_adaptive_control.core.identifier import ESTIMATE_FIELDS
    return ESTIMATE_FIELDS


# -- the CDR fast path -----------------------------------------------------------------------
# Design note. Building a Python message, converting it to C and serialising it costs ~10 us
# per publish, and a typed take (deserialise, convert to Python, construct the message objects)
# ~10 us per subscriber; at 1 kHz with a dozen topics that is most of a sample's budget. The
# nodes therefore publish CDR they pack themselves (``Publisher.publish`` of ``bytes``) and take
# raw CDR (``create_subscription(..., raw=True)``) that they unpack with ``struct``/numpy.
# The wire format is the standard one (XCDR1, the encapsulation the rmw writes), so nothing
# changes for any other reader or writer: ``ros2 topic echo``, bags and typed nodes see the
# same messages. The encoders below are checked byte for byte against
# ``rclpy.serialization.deserialize_message`` in the tests; a payload the fast decoders do not
# recognise (another encapsulation, big endian) goes through ``deserialize_message``.
# Float64 values travel bit-exact either way.
_CDR_LE = b'\x00\x01\x00\x00'
_U32 = struct.Struct('<I')
_STAMP_LEN = struct.Struct('<iII')


def _cdr_string(text, offset):
    """Return the CDR of ``text`` written at data ``offset`` (alignment padding first)."""
    raw = text.encode('utf-8') + b'\x00'
    return b'\x00' * (-offset % 4) + _U32.pack(len(raw)) + raw


class _Blob:
    """Constant bytes of a CDR layout, tracking the data offset (after the encapsulation)."""

    def __init__(self, offset):
        self.offset = offset
        self.data = b''

    def add(self, data):
        self.data += data
        self.offset += len(data)

    def align(self, n):
        self.add(b'\x00' * (-self.offset % n))

    def take(self):
        data, self.data = self.data, b''
        return data


class JointStateEncoder:
    """
    Pack JointState CDR with fixed ``names``, ``frame_id`` and vector lengths.

    ``encode(ns, position, velocity=())`` returns the serialised message stamped ``ns``
    (integer nanoseconds); ``position`` has ``n_position`` entries, ``velocity`` ``n_velocity``
    (``effort`` is empty).
    """

    def __init__(self, names, frame_id='', n_position=None, n_velocity=0):
        names = list(names)
        n_position = len(names) if n_position is None else int(n_position)
        blob = _Blob(8)
        blob.add(_cdr_string(frame_id, blob.offset))
        blob.align(4)
        blob.add(_U32.pack(len(names)))
        for name in names:
            blob.add(_cdr_string(name, blob.offset))
        blob.align(4)
        blob.add(_U32.pack(n_position))
        if n_position:
            blob.align(8)
        head = blob.take()
        blob.offset += 8 * n_position
        blob.align(4)
        blob.add(_U32.pack(n_velocity))
        if n_velocity:
            blob.align(8)
        middle = blob.take()
        blob.offset += 8 * n_velocity
        blob.align(4)
        blob.add(_U32.pack(0))
        tail = blob.take()
        self._struct = struct.Struct(f'<4siI{len(head)}s{n_position}d{len(middle)}s'
                                     f'{n_velocity}d{len(tail)}s')
        self._head, self._middle, self._tail = head, middle, tail
        self.n_position = n_position
        self.n_velocity = n_velocity

    def encode(self, ns, position, velocity=()):
        """Return the CDR bytes of the message stamped ``ns`` with these vectors."""
        sec, nanosec = divmod(ns, 1_000_000_000)
        return self._struct.pack(_CDR_LE, sec, nanosec, self._head, *position, self._middle,
                                 *velocity, self._tail)


class Vector3StampedEncoder:
    """
    Pack WrenchStamped (force.x) or AccelStamped (linear.x) CDR with a fixed frame_id.

    Both are a header followed by two Vector3 (six float64); ``encode(ns, x)`` sets the first.
    """

    def __init__(self, frame_id=''):
        blob = _Blob(8)
        blob.add(_cdr_string(frame_id, blob.offset))
        blob.align(8)
        self._struct = struct.Struct(f'<4siI{len(blob.data)}s6d')
        self._head = blob.data

    def encode(self, ns, x):
        """Return the CDR bytes stamped ``ns`` with ``x`` in the first vector's x."""
        sec, nanosec = divmod(ns, 1_000_000_000)
        return self._struct.pack(_CDR_LE, sec, nanosec, self._head, x, 0.0, 0.0, 0.0, 0.0, 0.0)


_CLOCK = struct.Struct('<4siI')


def encode_clock(ns):
    """Return the CDR bytes of a ``rosgraph_msgs/Clock`` at ``ns`` integer nanoseconds."""
    sec, nanosec = divmod(ns, 1_000_000_000)
    return _CLOCK.pack(_CDR_LE, sec, nanosec)


def _header_end(data):
    """
    Return (stamp ns, data offset after the header) of little-endian XCDR1 ``data``.

    Raises ValueError for anything else (the caller then uses the typed deserialiser).
    """
    if data[:2] != b'\x00\x01':
        raise ValueError('not little-endian XCDR1')
    sec, nanosec, length = _STAMP_LEN.unpack_from(data, 4)
    return sec * 1_000_000_000 + nanosec, 16 + length


_FLOAT64 = struct.Struct('<d')
_DOUBLES = {}


def _doubles(count):
    """Return the cached little-endian Struct of ``count`` float64."""
    fmt = _DOUBLES.get(count)
    if fmt is None:
        fmt = _DOUBLES[count] = struct.Struct(f'<{count}d')
    return fmt


def _vector(data, offset):
    """Return (tuple of float64, next offset) of a sequence<double> at buffer ``offset``."""
    offset += -(offset - 4) % 4
    (count,) = _U32.unpack_from(data, offset)
    offset += 4
    if not count:
        return (), offset
    offset += -(offset - 4) % 8
    return _doubles(count).unpack_from(data, offset), offset + 8 * count


class JointStateDecoder:
    """
    Unpack serialised JointState: ``decode(data)`` -> (stamp ns, position, velocity).

    ``position`` and ``velocity`` are tuples of float. The name block of the last message is
    remembered, so a stream with constant names skips it with one comparison. Payloads other
    than little-endian XCDR1 go through ``rclpy.serialization.deserialize_message``; a payload
    neither can read raises ValueError.
    """

    def __init__(self):
        self._names_at = -1
        self._names = b''

    def fast(self, data):
        """Decode little-endian XCDR1 only (raises ValueError or struct.error otherwise)."""
        ns, offset = _header_end(data)
        offset += -(offset - 4) % 4
        if offset == self._names_at and data.startswith(self._names, offset):
            offset += len(self._names)
        else:
            start = offset
            (count,) = _U32.unpack_from(data, offset)
            offset += 4
            for _ in range(count):
                offset += -(offset - 4) % 4
                offset += 4 + _U32.unpack_from(data, offset)[0]
            if offset > len(data):
                raise ValueError('truncated name sequence')
            self._names_at, self._names = start, data[start:offset]
        position, offset = _vector(data, offset)
        velocity, _ = _vector(data, offset)
        return ns, position, velocity

    def decode(self, data):
        """Return (stamp ns, position, velocity) of any serialised JointState."""
        try:
            return self.fast(data)
        except (ValueError, struct.error):
            msg = _typed(data, JointState)
            return (stamp_to_ns(msg.header.stamp), tuple(msg.position), tuple(msg.velocity))


def _typed(data, cls):
    from rclpy.serialization import deserialize_message
    try:
        return deserialize_message(data, cls)
    except Exception as exc:  # noqa: B902 - rclpy raises several kinds
        raise ValueError(f'cannot deserialise {cls.__name__}: {exc}') from None


def fast_vector3_stamped(data):
    """Decode little-endian XCDR1 WrenchStamped/AccelStamped: (stamp ns, first float64)."""
    ns, offset = _header_end(data)
    offset += -(offset - 4) % 8
    return ns, _FLOAT64.unpack_from(data, offset)[0]


def decode_vector3_stamped(data, cls=WrenchStamped):
    """Return (stamp ns, force.x or accel.linear.x) of serialised WrenchStamped/AccelStamped."""
    try:
        return fast_vector3_stamped(data)
    except (ValueError, struct.error):
        msg = _typed(data, cls)
        x = msg.wrench.force.x if cls is WrenchStamped else msg.accel.linear.x
        return stamp_to_ns(msg.header.stamp), float(x)


class MeasurementEncoder:
    """
    Pack the plant's five sensor topics of one Measurement, as :func:`measurement_messages`.

    ``encode(ns, meas)`` returns the payloads in the order of :data:`MEASUREMENT_TOPICS`.
    """

    def __init__(self, n, frame_id='ground'):
        floors = floor_names(n)
        self._state = JointStateEncoder(floors + [STROKE_NAME], frame_id, n_velocity=n + 1)
        self._acc = JointStateEncoder(floors, frame_id)
        self._ground = Vector3StampedEncoder(frame_id)
        self._force = Vector3StampedEncoder('damper')
        self._voltage = JointStateEncoder([VOLTAGE_NAME])
        self._bundle = JointStateEncoder(bundle_names(n), frame_id)

    def encode_bundle(self, ns, meas):
        """Return the /structure/measurement CDR payload (the sample vector without t)."""
        return self._bundle.encode(ns, meas.vector[1:].tolist())

    def encode(self, ns, meas):
        """Return (ground, state, acceleration, force, applied voltage) CDR payloads."""
        position = meas.x.tolist()
        position.append(meas.stroke)
        velocity = meas.xd.tolist()
        velocity.append(meas.stroke_rate)
        return (self._ground.encode(ns, float(meas.ground_acc)),
                self._state.encode(ns, position, velocity),
                self._acc.encode(ns, meas.abs_acc.tolist()),
                self._force.encode(ns, float(meas.force)),
                self._voltage.encode(ns, (float(meas.voltage),)))
