"""
The topic contract of the ROS graph as data: names, message types, QoS and field meanings.

This module is the single owner of the contract and imports no ROS package, so offline code
(the bag writers of offline runs) reads the same table as the nodes. :mod:`topics` binds it
to rclpy: the same entries with each QoS as an rclpy ``QoSProfile``, the message classes and
the message builders. Only standard ``common_interfaces`` messages are used, so a bag opens in
any ROS tool without custom types. Units are SI (REP 103); every message of sample k carries
the stamp t_k of the plant sample it was computed from.

``sensor_msgs/JointState`` serves as the stamped, named float64 vector: each entry of ``name``
labels the value at the same index of ``position`` (and, for ``/structure/state``, the floor
velocity in ``velocity``).

Nodes use the names without the leading slash (see :func:`node_name_of`), so ``__ns`` and
remapping apply; ``/clock`` and ``/diagnostics`` stay global, as ROS tools expect.
"""

from dataclasses import dataclass

from mr_adaptive_control.core.identifier import ESTIMATE_FIELDS
from mr_adaptive_control.core.validation import ConfigError


@dataclass(frozen=True)
class Qos:
    """
    A QoS profile as data: the policies by their rmw names, as rosbag2 writes them.

    The attributes are those of rclpy's ``QoSProfile`` (durations in integer ns), so the bag
    writer reads either; the ones after ``durability`` keep the rmw defaults everywhere here.
    """

    history: str               # 'keep_last' | 'keep_all'
    depth: int
    reliability: str           # 'reliable' | 'best_effort'
    durability: str            # 'volatile' | 'transient_local'
    deadline: int = 0
    lifespan: int = 0
    liveliness: str = 'system_default'
    liveliness_lease_duration: int = 0
    avoid_ros_namespace_conventions: bool = False


#: Data topics at the sample rate: reliable (a lost sample would break lockstep and the
#: identifier's regressor), volatile, a queue deep enough to ride out a 50 ms scheduling stall.
SAMPLE_QOS = Qos('keep_last', 50, 'reliable', 'volatile')
#: The data topics with best-effort delivery, for real time only (the shared parameter
#: ``sample_reliability``): a late sample is held there anyway, so a retransmission is only
#: load; a reliable DDS writer also wakes its event thread for each sample. Lockstep refuses
#: it (a lost sample would stall the graph). A reliable reader does not match a best-effort
#: writer, so a recorder of such a graph needs the same setting.
SAMPLE_QOS_BEST_EFFORT = Qos(SAMPLE_QOS.history, SAMPLE_QOS.depth, 'best_effort',
                             SAMPLE_QOS.durability)
#: Values of ``sample_reliability``.
RELIABILITIES = ('reliable', 'best_effort')
#: /diagnostics as ROS tools expect it: reliable, volatile, small queue.
DIAGNOSTICS_QOS = Qos('keep_last', 10, 'reliable', 'volatile')
#: /plant/running: a state, not a stream: the newest value is kept for readers that join later.
RUN_QOS = Qos('keep_last', 1, 'reliable', 'transient_local')
#: /clock: only the newest time matters; reliable publishers also serve best-effort readers.
CLOCK_QOS = Qos('keep_last', 1, 'reliable', 'volatile')


def check_reliability(reliability, name='sample_reliability'):
    """Raise ConfigError unless ``reliability`` is one of :data:`RELIABILITIES`."""
    if reliability not in RELIABILITIES:
        raise ConfigError(f'{name} must be one of {", ".join(RELIABILITIES)}, '
                          f'got {reliability!r}')


@dataclass(frozen=True)
class Topic:
    """
    One entry of the contract.

    ``qos`` is a :class:`Qos` here; :mod:`topics` holds the same entries with the rclpy
    ``QoSProfile`` built from it.
    """

    name: str
    type: str  # noqa: A003 - the ROS word for it
    qos: object
    publisher: str
    content: str


GROUND_ACCELERATION = Topic(
    '/ground/acceleration', 'geometry_msgs/msg/AccelStamped', SAMPLE_QOS, 'plant',
    "ground acceleration x''_g in accel.linear.x (m/s^2)")
STRUCTURE_STATE = Topic(
    '/structure/state', 'sensor_msgs/msg/JointState', SAMPLE_QOS, 'plant',
    'floor displacements (position, m) and velocities (velocity, m/s) relative to the ground,'
    ' names floor_1..floor_n, then damper_stroke: the damper displacement (m) and stroke rate'
    ' (m/s), the x and dx/dt of eqs. (1)-(2); with sensors: lab only damper_stroke, position'
    ' only (what a lab measures)')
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
    ' floor_i_absolute_acceleration for i = 1..n (SI units as on the five topics; with'
    ' sensors: lab NaN where the lab measures nothing)')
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
#: The plant's sensor topics: together they make one ``core.signals.Measurement``.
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


def ESTIMATE_NAMES():  # noqa: N802 - named as the constant it returns
    """Return the JointState names of /damper/estimate (the core's ESTIMATE_FIELDS)."""
    return ESTIMATE_FIELDS
