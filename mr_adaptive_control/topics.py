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

The nodes publish and take raw CDR: the codec is :mod:`mr_adaptive_control.cdr` (no ROS
imports); :func:`raw_decoder` and :class:`MeasurementEncoder` bind it to the contract's types
and names.
"""

from dataclasses import dataclass
import importlib
import math

from builtin_interfaces.msg import Time
from geometry_msgs.msg import AccelStamped, WrenchStamped
import numpy as np
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from mr_adaptive_control import cdr
from mr_adaptive_control.core.identifier import ESTIMATE_FIELDS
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
    ' input, fail-safe active, new run, idle after the end of a run, real time not kept by'
    ' the plant)')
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


def ESTIMATE_NAMES():  # noqa: N802 - named as the constant it returns
    """Return the JointState names of /damper/estimate (the core's ESTIMATE_FIELDS)."""
    return ESTIMATE_FIELDS


class MeasurementEncoder(cdr.SensorEncoder):
    """
    Pack the plant's five sensor topics of one Measurement, as :func:`measurement_messages`.

    ``encode(ns, meas)`` returns the payloads in the order of :data:`MEASUREMENT_TOPICS`,
    ``encode_bundle(ns, meas)`` the /structure/measurement payload; ``n`` floors.
    """

    def __init__(self, n, frame_id='ground'):
        super().__init__(floor_names(n), STROKE_NAME, VOLTAGE_NAME, bundle_names(n), frame_id)
