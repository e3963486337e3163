"""
What every node of the graph shares: parameters, sample assembly, fail-safe, diagnostics, main.

Design note. Each node is a thin shell over ``core``: it declares its parameters from a table
(:class:`Param`), builds its core objects from them in one place (``mr_adaptive_control.nodes.
builders``), assembles the plant's sensor topics of one stamp into a core ``Measurement``
(:class:`SampleAssembler`), calls the core object exactly as the offline runner does, and
publishes the result stamped with the sample's own t_k.

- Stamps are integer nanoseconds on the plant's sample grid (``topics.SampleClock``), so the
  node's t_k is bit-equal to the offline runner's and a message's sample index is exact.
- Two time modes, one code path. *Lockstep* (parameter ``lockstep``, with ``use_sim_time``):
  a sample is processed only when every input of that stamp has arrived; nothing is held, so
  the run is deterministic. *Real time*: the same, except that when the plant's next sample is
  complete while an older one still misses a secondary input (fc, estimate), the older one is
  processed with the last value of that input (zero-order hold) and the late input is counted.
- Fail-safe: a voltage-publishing node publishes ``fail_safe_voltage`` for a sample whose
  inputs are non-finite or older than ``timeout_periods`` samples, and, in real time, on a
  steady-clock watchdog when no sample at all has come for ``timeout_periods`` periods; the
  reason goes to ``/diagnostics`` as ERROR and the node recovers on the next good sample. The
  published voltage is always clipped into [0, v_max] (NaN -> fail-safe). While samples come
  the watchdog looks every ``timeout_periods`` periods, so it speaks 1 to 2 timeouts after
  the last sample; once it has spoken, every period until a sample comes. (A check every
  period cost the inverse controller about a fifth of its CPU in wake-ups at 1 kHz, 35-39 %
  of a core against 27-30 % without; the plant applies its own fail-safe after exactly
  ``timeout_periods`` periods without a voltage.)
- Runs: a stamp far beyond the last sample is implausible (rejected, counted, WARN), a plant
  stamp back at the start is a new run (core objects rebuilt), consistent jumps are followed
  (:class:`SampleAssembler`); after the plant's ``/plant/running`` says the run has ended
  the node is idle (no watchdog fail-safe) until the next run's first sample.
- Parameters: every value is checked when declared and when set (``Param.check`` plus a dry
  run of the node's core-object builder), so a bad value is refused with the core's
  ``ConfigError`` message naming the parameter and the rule. ``main`` prints one line and
  exits 2 on an invalid configuration, exits 0 on SIGINT/SIGTERM.
- Executor: ``rclpy.experimental.EventsExecutor`` (several times cheaper per callback), with
  a clean fallback to ``SingleThreadedExecutor`` if it cannot be created.
- Cost per sample: subscriptions take raw CDR and publishers send CDR packed in Python
  (``topics`` encoders/decoders; the wire format is unchanged), each node subscribes only to
  the sensor topics its algorithm reads (or, with ``sensor_bundle``, to the one
  ``/structure/measurement`` that carries them all, whose values go into the same
  assembler under the same topic names), and counters reach ``/diagnostics`` only when it is
  published. A process started by :func:`run_nodes` freezes the garbage collector's view of
  the start-up objects (``gc.freeze``) and, with ``MRAC_RT_PRIORITY=<1..99>`` in the
  environment, runs under SCHED_FIFO at that priority, set before ``rclpy.init`` so the
  middleware's threads inherit it (refused quietly where the machine does not allow it).
"""

from dataclasses import dataclass
import gc
import math
import os
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rcl_interfaces.msg import SetParametersResult
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidParameterTypeException, InvalidParameterValueException
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter

from mr_adaptive_control import cdr
from mr_adaptive_control import topics as T
from mr_adaptive_control.core.validation import ConfigError
from mr_adaptive_control.nodes import intra, process

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR'}


# -- parameters ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Param:
    """
    One row of a node's parameter table.

    ``default`` fixes the ROS type (float, int, bool, str or a homogeneous list of them);
    ``low``/``high`` become a ROS FloatingPointRange/IntegerRange (both ends needed, as ROS
    requires); ``check(name, value)`` raises ConfigError for rules ROS cannot express.
    """

    name: str
    default: object
    description: str
    low: object = None
    high: object = None
    check: object = None
    read_only: bool = False

    def descriptor(self):
        """Return the ParameterDescriptor of this row."""
        desc = ParameterDescriptor(name=self.name, description=self.description,
                                   read_only=self.read_only)
        rules = []
        if self.low is not None and self.high is not None:
            if isinstance(self.default, float):
                desc.floating_point_range = [FloatingPointRange(
                    from_value=float(self.low), to_value=float(self.high), step=0.0)]
            elif isinstance(self.default, int) and not isinstance(self.default, bool):
                desc.integer_range = [IntegerRange(
                    from_value=int(self.low), to_value=int(self.high), step=1)]
        if self.check is not None and self.check.__doc__:
            rules.append(self.check.__doc__.strip().splitlines()[0])
        desc.additional_constraints = '; '.join(rules)
        return desc

    def validate(self, value):
        """Raise ConfigError unless ``value`` satisfies this row's range and rule."""
        if self.low is not None and isinstance(value, (int, float)) and not isinstance(
                value, bool):
            if not (self.low <= value <= (self.high if self.high is not None else math.inf)):
                high = self.high if self.high is not None else 'inf'
                raise ConfigError(f'{self.name} must be in [{self.low}, {high}], got {value!r}')
        if isinstance(value, float) and not math.isfinite(value):
            raise ConfigError(f'{self.name} must be finite, got {value!r}')
        if self.check is not None:
            self.check(self.name, value)


def one_of(*choices):
    """Return a check accepting only ``choices``."""
    def check(name, value):
        if value not in choices:
            raise ConfigError(f'{name} must be one of {", ".join(map(str, choices))}, '
                              f'got {value!r}')
    check.__doc__ = f'one of {", ".join(map(str, choices))}'
    return check


def _coerce_override(node, spec):
    """
    Turn an integer override of a float parameter into a float (YAML writes 1000, not 1000.0).

    Only the node's own overrides are touched; anything else is left to ROS's type check.
    """
    override = node._parameter_overrides.get(spec.name)
    if override is None:
        return
    value = override.value
    if isinstance(spec.default, float) and isinstance(value, int) and not isinstance(
            value, bool):
        node._parameter_overrides[spec.name] = Parameter(spec.name, value=float(value))
    elif isinstance(spec.default, list) and spec.default and isinstance(
            spec.default[0], float) and isinstance(value, list) and all(
            isinstance(v, int) and not isinstance(v, bool) for v in value):
        node._parameter_overrides[spec.name] = Parameter(spec.name,
                                                         value=[float(v) for v in value])


def declare_table(node, table):
    """
    Declare every row of ``table`` on ``node``; return {name: value} after validation.

    Raises ConfigError naming the parameter for a wrong type, a range or a rule violation.
    """
    values = {}
    for spec in table:
        _coerce_override(node, spec)
        try:
            node.declare_parameter(spec.name, spec.default, spec.descriptor())
        except InvalidParameterTypeException as exc:
            raise ConfigError(f'{spec.name} must be of type {type(spec.default).__name__} '
                              f'({exc})') from None
        except InvalidParameterValueException:
            override = node._parameter_overrides.get(spec.name)
            got = override.value if override is not None else None
            raise ConfigError(f'{spec.name} must be in [{spec.low}, {spec.high}], '
                              f'got {got!r}') from None
        except ParameterException as exc:
            raise ConfigError(f'{spec.name}: {exc}') from None
        value = node.get_parameter(spec.name).value
        if isinstance(value, (list, tuple)) or type(value).__name__ == 'array':
            value = list(value)
        spec.validate(value)
        values[spec.name] = value
    return values


class ParameterGuard:
    """
    Refuse bad parameter sets with the rule's message; apply good ones through ``apply``.

    ``build(values)`` is the node's core-object builder: it is run on the would-be values,
    and any ConfigError it raises refuses the whole set. ``apply(values)`` is called after an
    accepted set.
    """

    def __init__(self, node, table, values, build, apply=None):
        self.node = node
        self.table = {spec.name: spec for spec in table}
        self.values = values
        self.build = build
        self.apply = apply
        node.add_on_set_parameters_callback(self._on_set)

    def _on_set(self, params):
        candidate = dict(self.values)
        try:
            for param in params:
                spec = self.table.get(param.name)
                if spec is None:
                    continue
                value = param.value
                if isinstance(value, (list, tuple)) or type(value).__name__ == 'array':
                    value = list(value)
                spec.validate(value)
                candidate[param.name] = value
            self.build(candidate)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        except Exception as exc:  # noqa: B902 - a builder bug must not kill the node
            return SetParametersResult(successful=False, reason=f'{type(exc).__name__}: {exc}')
        self.values.update(candidate)
        if self.apply is not None:
            self.apply(dict(self.values))
        return SetParametersResult(successful=True)


def shared_table():
    """Parameters every sample-driven node declares (shared keys of the params files)."""
    return [
        Param('rate_hz', 1000.0, 'sample rate of the plant and the graph (Hz); 1e9/rate_hz '
              'must be a whole number of nanoseconds', 1.0, 100000.0,
              check=_rate_check),
        Param('lockstep', False, 'lockstep simulated time: process a sample only when every '
              'input of its stamp has arrived (use with use_sim_time)'),
        Param('timeout_periods', 3, 'inputs older than this many sample periods are stale: '
              'fail-safe', 1, 100000),
        Param('fail_safe_voltage', 0.0, 'voltage (V) applied or published on stale or '
              'non-finite input (0 V = passive-off)', 0.0, 1000.0),
        Param('diagnostics_period', 1.0, 'period (s, wall clock) of /diagnostics reports',
              0.01, 3600.0),
        Param('intra_process', True, 'deliver contract topics between nodes composed in one '
              'process directly, writing to DDS only for readers elsewhere (nodes/intra.py)'),
        Param('sample_reliability', 'reliable', 'QoS reliability of the sample-rate data '
              'topics: reliable (no sample lost; lockstep needs it) or best_effort (real time '
              'only: nothing retransmitted, less work per sample; a recorder needs the same)',
              check=_reliability_check, read_only=True),
        Param('sensor_bundle', False, 'the plant also publishes the five sensor topics of each '
              'sample as one /structure/measurement message, and the controllers read that '
              'instead: one delivery per sample instead of up to three (for controllers in '
              'other processes)', read_only=True),
    ]


def _reliability_check(name, value):
    """One of reliable, best_effort."""
    T.check_reliability(value, name)


def check_time_mode(values):
    """Raise ConfigError if ``values`` ask for best-effort samples in lockstep."""
    if values['lockstep'] and values['sample_reliability'] == 'best_effort':
        raise ConfigError('sample_reliability: best_effort needs lockstep false (lockstep '
                          'waits for every sample, so a lost one would stall the graph)')


def _rate_check(name, value):
    """1e9 / rate_hz must be a whole number of nanoseconds."""
    try:
        T.SampleClock.from_rate(value)
    except ConfigError as exc:
        raise ConfigError(str(exc).replace('rate_hz', name)) from None


# -- diagnostics -----------------------------------------------------------------------------
#: Seconds between two /diagnostics publications caused by changes that are not a rise.
DIAGNOSTICS_MIN_GAP_S = 0.1


class Diagnostics:
    """
    One DiagnosticStatus per node on ``/diagnostics``: level, reason and counters.

    Published every ``period`` seconds (steady clock), and at once when the level rises above
    the one last published (a fail-safe is visible without waiting for the period). Other
    changes (a lower level, a new reason) are published at once only when the last
    publication is :data:`DIAGNOSTICS_MIN_GAP_S` old, else with the next period: a late
    input that flips a node between OK and WARN every few samples costs no message per flip
    (at 1 kHz such flips once cost more than the samples and made them later still).
    WARN and ERROR reasons are logged when the level changes, at most once a second each.
    ``counters`` (a callable returning a dict) is read at each publication, so counting costs
    nothing per sample.
    """

    def __init__(self, node, period, counters=None):
        self.node = node
        self.counters = counters
        self.pub = node.create_publisher(DiagnosticArray, T.DIAGNOSTICS.name,
                                         T.DIAGNOSTICS.qos)
        self.level = OK
        self.reason = 'starting'
        self.values = {}
        self._published_level = OK
        self._published_at = -math.inf
        self._timer = node.create_timer(period, self.publish,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))

    def report(self, level, reason):
        """Set the level and reason; publish at once if the level rose (see the class)."""
        if level == self.level and reason == self.reason:
            return
        if level != self.level:
            if level == ERROR:
                self.node.get_logger().error(reason, throttle_duration_sec=1.0)
            elif level == WARN:
                self.node.get_logger().warning(reason, throttle_duration_sec=1.0)
        self.level = level
        self.reason = reason
        if (level > self._published_level
                or time.monotonic() - self._published_at >= DIAGNOSTICS_MIN_GAP_S):
            self.publish()

    def publish(self):
        """Publish the current status."""
        status = DiagnosticStatus(level=self.level, name=self.node.get_fully_qualified_name(),
                                  message=self.reason, hardware_id='mr_adaptive_control')
        values = dict(self.values)
        if self.counters is not None:
            values.update(self.counters())
        status.values = [KeyValue(key=str(k), value=str(v)) for k, v in values.items()]
        msg = DiagnosticArray(status=[status])
        msg.header.stamp = self.node.get_clock().now().to_msg()
        self._published_level = self.level
        self._published_at = time.monotonic()
        try:
            self.pub.publish(msg)
        except Exception:  # noqa: B902 - the context may be shutting down
            pass


# -- sample assembly -------------------------------------------------------------------------
#: Distinct, consecutive stamps of the plant's own topics, off the current timeline and with no
#: sample of that timeline completed in between, that make them the new timeline: one stray
#: stamp cannot move it, a plant that really jumped (a stall, lost samples) is followed.
NEW_TIMELINE_SAMPLES = 3


class SampleAssembler:
    """
    Collect the messages of one stamp from several topics; hand complete samples on in order.

    ``required``: topic names every sample must have from its own stamp (the plant's sensor
    topics); ``secondary``: topics that, when ``hold`` is on (real time), may be replaced by
    their last value if the next sample's required topics are already complete. ``on_sample(k,
    parts, held)`` receives the sample index, {topic: value} and the set of held topics.
    Messages older than the last emitted sample, duplicates and off-grid stamps are counted
    and dropped; at most ``max_pending`` samples wait.

    The timeline (``max_jump`` samples; None: no limit). A stamp more than ``max_jump``
    samples past the last emitted one is implausible: counted and dropped, and no held value
    comes from it. Stamps of the required topics that leave the timeline by more than
    ``max_jump`` (ahead or behind) become the new timeline after
    :data:`NEW_TIMELINE_SAMPLES` distinct consecutive ones (each within ``max_jump`` of the
    one before) with no sample completed in between: ahead, the run goes on from there (a
    resynchronisation); behind, a new run starts. A required stamp at most ``max_jump`` from
    0 and more than ``max_jump`` behind is a new run at once (the plant restarted), and so is
    the first required stamp after :meth:`end_run`. A new run forgets every pending and held
    value. ``on_timeline(event, topic, k, last)`` hears of each: ``'implausible'``,
    ``'resync'``, ``'new_run'``. Before the first emitted sample any stamp is taken (a node
    may start mid-run); a far one taken then waits, and its later messages are implausible.

    :meth:`put` takes a value with its stamp in integer nanoseconds (the nodes' raw-CDR
    path); :meth:`add` takes a typed message (stamp from its header) and stores
    ``convert(topic, msg)`` (the message itself if ``convert`` is None).
    """

    def __init__(self, clock, required, secondary=(), on_sample=None, hold=False,
                 max_pending=64, convert=None, max_jump=None, on_timeline=None):
        self.clock = clock
        self.required = tuple(required)
        self.secondary = tuple(secondary)
        self.topics = self.required + self.secondary
        self._count = len(set(self.topics))
        self._required = frozenset(self.required)
        self._secondary = frozenset(self.secondary)
        self._dt_ns = clock.dt_ns
        self.on_sample = on_sample
        self.hold = hold
        self.max_pending = max_pending
        self.convert = convert
        self.max_jump = math.inf if max_jump is None else int(max_jump)
        self.on_timeline = on_timeline
        self.pending = {}
        self.last_emitted = -1
        self.last_value = {}
        self.last_index = {}
        self.late = dict.fromkeys(self.topics, 0)
        self.dropped = 0
        self.off_grid = 0
        self.unknown = 0
        self.held = 0
        self.emitted = 0
        self.implausible = 0
        self.resyncs = 0
        self.new_runs = 0
        self._candidate = None      # (last k, count) of required stamps off the timeline
        self._ended = False

    def add(self, topic, msg):
        """Take one typed message of ``topic``; emit every sample this completes."""
        value = self.convert(topic, msg) if self.convert is not None else msg
        self.put(topic, T.stamp_to_ns(msg.header.stamp), value)

    def put(self, topic, ns, value):
        """Take the value of ``topic`` stamped ``ns``; emit every sample this completes."""
        k, rest = divmod(ns, self._dt_ns)
        if rest or k < 0:
            self.off_grid += 1
            return
        if topic not in self.late:
            self.unknown += 1
            return
        last = self.last_emitted
        jump = self.max_jump
        if (self._ended or k > last + jump or (k < last - jump and topic in self._required)) \
                and not self._admit(topic, k):
            return
        if topic in self._secondary and k > self.last_index.get(topic, -1):
            self.last_value[topic] = value
            self.last_index[topic] = k
        if k <= self.last_emitted:
            self.late[topic] += 1
            return
        pending = self.pending
        parts = pending.get(k)
        if parts is None:
            parts = pending[k] = {}
            if len(pending) > self.max_pending:
                del pending[min(pending)]
                self.dropped += 1
                if k not in pending:
                    return
        parts[topic] = value
        if len(parts) == self._count:
            # complete: every older incomplete sample is overtaken, flush it with held values
            if len(pending) > 1:
                for j in sorted(j for j in pending if j < k):
                    self._emit_held(j)
            del pending[k]
            self._emit(k, parts, frozenset())
        elif self.hold and len(pending) > 1 and self._required.issubset(parts):
            for j in sorted(j for j in pending if j < k):
                self._emit_held(j)

    def end_run(self):
        """End the run: drop what is pending; the next required stamp starts a new run."""
        self.pending.clear()
        self._candidate = None
        self._ended = True

    def _admit(self, topic, k):
        """Apply the timeline rules (see the class) to a stamp off it; return whether to use it."""
        last = self.last_emitted
        required = topic in self._required
        if self._ended:
            if required:
                self._start_run('new_run', topic, k)
                return True
            self.late[topic] += 1
            return False
        if last < 0:
            return True
        if required:
            if k < last and k <= self.max_jump:
                self._start_run('new_run', topic, k)
                return True
            candidate = self._candidate
            count = 1
            if candidate is not None and 0 <= k - candidate[0] <= self.max_jump:
                count = candidate[1] + (k > candidate[0])
            self._candidate = (k, count)
            if count >= NEW_TIMELINE_SAMPLES:
                self._start_run('resync' if k > last else 'new_run', topic, k)
                return True
        if k < last:
            return True         # late: counted as such by the caller
        self.implausible += 1
        if self.on_timeline is not None:
            self.on_timeline('implausible', topic, k, last)
        return False

    def _start_run(self, event, topic, k):
        last = self.last_emitted
        self.pending.clear()
        self._candidate = None
        self._ended = False
        if event == 'resync':
            self.resyncs += 1
            self.last_emitted = k - 1
        else:
            self.new_runs += 1
            self.last_emitted = -1
            self.last_value.clear()
            self.last_index.clear()
        if self.on_timeline is not None:
            self.on_timeline(event, topic, k, last)

    def _complete(self, parts, topics):
        return all(topic in parts for topic in topics)

    def _emit_held(self, j):
        parts = self.pending.pop(j)
        if not self.hold or not self._required.issubset(parts):
            self.dropped += 1
            return
        held = set()
        for topic in self.secondary:
            if topic not in parts:
                # Only a value from an earlier sample may be held, never one from the future.
                if topic not in self.last_value or self.last_index.get(topic, j) >= j:
                    self.dropped += 1
                    return
                parts[topic] = self.last_value[topic]
                held.add(topic)
        self.held += 1
        self._emit(j, parts, frozenset(held))

    def _emit(self, k, parts, held):
        self.last_emitted = k
        self._candidate = None
        self.emitted += 1
        if self.on_sample is not None:
            self.on_sample(k, parts, held)

    def input_age(self, topic, k):
        """Return the samples between ``k`` and the stamp of the value of ``topic``."""
        return k - self.last_index.get(topic, -10 ** 12)


def clip_voltage(value, v_max, fail_safe):
    """Return ``value`` inside [0, v_max]; a non-finite value gives ``fail_safe``."""
    try:
        value = float(value)
    except (TypeError, ValueError):
        return fail_safe
    if not math.isfinite(value):
        return fail_safe
    return min(max(value, 0.0), v_max)


# -- base class of the controller nodes ------------------------------------------------------
#: Parameters every sample-driven node declares besides :func:`shared_table`.
SAMPLE_TABLE = (
    Param('max_stamp_jump', 0.1, 'a sample stamp more than this (s; at least timeout_periods '
          'periods) past the last processed sample is implausible: rejected, counted, WARN. '
          f'{NEW_TIMELINE_SAMPLES} consecutive plant samples that far off become the new '
          'timeline, and a plant stamp back within it of 0 starts a new run (algorithm reset)',
          0.0, 3600.0),
)


def max_jump(values):
    """Return the assembler's ``max_jump`` (samples) of a node's parameter values."""
    return max(int(values['timeout_periods']),
               round(values['max_stamp_jump'] * values['rate_hz']))


class SampleNode(Node):
    """
    Base of the sample-driven controller nodes.

    Subclasses give ``TABLE`` (their own parameters), ``SENSORS`` (the plant's sensor topics
    their algorithm reads; default all five), ``SECONDARY`` (contract topics besides the
    plant's sensors), implement ``build(values)`` (returns the core objects, raising
    ConfigError) and ``compute(k, meas, parts, held)``; set ``PUBLISHES_VOLTAGE`` to get the
    voltage fail-safe and watchdog.

    Runs: a new run (see :class:`SampleAssembler`) rebuilds the core objects from the current
    parameters; when the plant announces the end of its run on ``/plant/running``, the node
    goes idle once it has the run's last sample (or its inputs stop): no watchdog fail-safe,
    OK 'idle' on /diagnostics, until the next run's first sample.

    ``parts`` maps topic names to values (:func:`topics.message_value`): a JointState is
    (position, velocity) tuples, a WrenchStamped/AccelStamped its scalar. Subscriptions take
    raw CDR and decode it with :func:`topics.raw_decoder`; publishers send CDR packed by the
    encoders of :mod:`mr_adaptive_control.topics` (:meth:`publish_raw`).
    """

    TABLE = ()
    SENSORS = T.MEASUREMENT_TOPICS
    SECONDARY = ()
    PUBLISHES_VOLTAGE = False
    WANTS_MEASUREMENT = True

    def __init__(self, name, **kwargs):
        self._destroyed = False
        super().__init__(name, **kwargs)
        table = shared_table() + list(SAMPLE_TABLE) + list(self.TABLE)
        self.params = declare_table(self, table)
        check_time_mode(self.params)
        self.core = self.build(self.params)
        self.guard = ParameterGuard(self, table, self.params, self.build, self._rebuild)
        self.sample_clock = T.SampleClock.from_rate(self.params['rate_hz'])
        self.lockstep = bool(self.params['lockstep'])
        self.timeout_periods = int(self.params['timeout_periods'])
        self.fail_safe = float(self.params['fail_safe_voltage'])
        self.diag = Diagnostics(self, self.params['diagnostics_period'], self.counters)
        sensors = list(self.SENSORS) if self.WANTS_MEASUREMENT else []
        if sensors and T.STRUCTURE_STATE not in sensors:
            sensors.insert(0, T.STRUCTURE_STATE)
        required = [t.name for t in sensors]
        secondary = [t.name for t in self.SECONDARY]
        if not required:
            required, secondary = secondary, []
        self.assembler = SampleAssembler(self.sample_clock, required, secondary,
                                         self._on_sample, hold=not self.lockstep,
                                         convert=T.message_value,
                                         max_jump=max_jump(self.params),
                                         on_timeline=self._on_timeline)
        self.run_end_k = None
        self._implausible_reported = -math.inf
        self.samples = 0
        self.fail_safe_samples = 0
        self.errors = 0
        self.last_sample_wall = None
        self.last_k = -1
        self.sample_warning = None
        self._subs = []
        if sensors and self.params['sensor_bundle']:
            self._subscribe_bundle([t.name for t in sensors])
            sensors = []
        for topic in sensors + list(self.SECONDARY):
            self._subscribe(topic)
        self._run_sub = self.create_subscription(
            T.message_class(T.PLANT_RUNNING), T.node_name_of(T.PLANT_RUNNING), self._on_run,
            T.PLANT_RUNNING.qos)
        self.voltage_pub = None
        self._watch_stale = False
        self._voltage_encoder = cdr.JointStateEncoder([T.VOLTAGE_NAME])
        if self.PUBLISHES_VOLTAGE:
            self.voltage_pub = self.publisher_for(T.VOLTAGE)
            if not self.lockstep:
                self._watchdog = intra.timer(self, self._watch_period(False), self._watch,
                                             Clock(clock_type=ClockType.STEADY_TIME))
        self.diag.report(OK, 'waiting for samples')

    # subclasses -------------------------------------------------------------------------
    def build(self, values):
        """Return the core objects for ``values`` (raise ConfigError on a bad configuration)."""
        raise NotImplementedError

    def compute(self, k, meas, parts, held):
        """
        Process sample k (publishing outputs stamped t_k); return True if it was valid.

        False, or a phrase saying what is wrong with the inputs, makes it invalid.
        A valid sample the core refused in part sets ``sample_warning`` (reported as WARN).
        """
        raise NotImplementedError

    # machinery ---------------------------------------------------------------------------
    def _rebuild(self, values):
        self.core = self.build(values)
        self.assembler.max_jump = max_jump(values)
        self.get_logger().info('parameters changed: algorithm rebuilt and reset')

    def _on_timeline(self, event, topic, k, last):
        """Report a stamp the assembler refused or a timeline it took up (see its class)."""
        t, t_last = self.sample_clock.t(k), self.sample_clock.t(last)
        diag = self.diag
        if event == 'implausible':
            # at most one report a second (each is counted): a stream of them, even during a
            # fail-safe, costs no /diagnostics message per sample
            now = time.monotonic()
            if now - self._implausible_reported >= 1.0:
                self._implausible_reported = now
                diag.report(WARN, f'implausible stamp {t:.9g} s on {topic} (last sample '
                            f'{t_last:.9g} s): rejected')
            return
        if event == 'resync':
            diag.report(WARN, f'stamps jumped from {t_last:.9g} s to {t:.9g} s: following the '
                        'plant')
            return
        self.core = self.build(self.params)
        self.run_end_k = None
        self.last_k = k - 1
        self.last_sample_wall = time.monotonic()    # the watchdog guards the new run from now
        if self._watch_stale:
            self._set_watch(False)
        since = f' (last sample was {t_last:.9g} s)' if last >= 0 else ''
        diag.report(OK, f'new run from {t:.9g} s{since}: algorithm reset')
        diag.publish()

    def _on_run(self, msg):
        """Take the plant's /plant/running: at the end of a run, go idle after its last sample."""
        if self._destroyed or len(msg.position) != 1 or msg.position[0] != 0.0:
            return
        k = self.sample_clock.index(msg.header.stamp)
        if k is None:
            return
        self.run_end_k = k
        if self.last_k >= k or self.last_sample_wall is None:
            self._end_run()

    def _end_run(self):
        """Go idle until the next run's first sample (no fail-safe: there is no plant run)."""
        k, self.run_end_k = self.run_end_k, None
        self.assembler.end_run()
        self.last_sample_wall = None
        if self._watch_stale:
            self._set_watch(False)
        self.diag.report(OK, f'idle: run ended at {self.sample_clock.t(k):.9g} s')
        self.diag.publish()

    def _subscribe(self, topic):
        name = topic.name
        put = self.assembler.put
        self._subscribe_raw(topic, lambda ns, value: put(name, ns, value))

    def _subscribe_bundle(self, names):
        """Take the sensor topics ``names`` of each sample from one /structure/measurement."""
        put = self.assembler.put

        def take(ns, value):
            values = T.bundle_values(value[0])
            for name in names:
                put(name, ns, values[name])
        self._subscribe_raw(T.STRUCTURE_MEASUREMENT, take)

    def _subscribe_raw(self, topic, take):
        """Subscribe to ``topic`` as raw CDR; ``take(stamp ns, value)`` gets what decodes."""
        decode = T.raw_decoder(topic)

        def callback(data):
            if self._destroyed:
                return
            try:
                ns, value = decode(data)
            except ValueError:
                self.assembler.off_grid += 1
                return
            take(ns, value)

        self._subs.append(intra.subscribe(self, T.message_class(topic), T.node_name_of(topic),
                                          callback, self.qos(topic)))

    def qos(self, topic):
        """Return the QoS of ``topic`` under this node's ``sample_reliability``."""
        return T.sample_qos(topic, self.params['sample_reliability'])

    def publisher_for(self, topic):
        """Create a publisher of a contract topic under the node's namespace."""
        return intra.publisher(self, T.message_class(topic), T.node_name_of(topic),
                               self.qos(topic))

    def _watch_period(self, stale):
        """Watchdog period (s): every period once stale, else every ``timeout_periods``."""
        return self.sample_clock.dt * (1 if stale else self.timeout_periods)

    def _set_watch(self, stale):
        self._watch_stale = stale
        self._watchdog.timer_period_ns = round(self._watch_period(stale) * 1e9)

    def _on_sample(self, k, parts, held):
        if self._watch_stale:
            self._set_watch(False)
        self.samples += 1
        self.last_k = k
        self.last_sample_wall = time.monotonic()
        meas = None
        reason = None
        if held:
            stale = [topic for topic in held
                     if self.assembler.input_age(topic, k) > self.timeout_periods]
            if stale:
                reason = f'stale input {", ".join(sorted(stale))} at sample {k}: fail-safe'
        if self.WANTS_MEASUREMENT and reason is None:
            meas = T.measurement_from_values(self.sample_clock.t(k), parts)
            if meas is None:
                problem = T.measurement_problem(parts, self.params['sensor_bundle'])
                reason = f'{problem} at sample {k}: fail-safe'
        self.sample_warning = None
        try:
            valid = self.compute(k, meas, parts, held) if reason is None else False
        except Exception as exc:  # noqa: B902 - a core failure must fail passive, not crash
            self.errors += 1
            valid = False
            reason = f'{type(exc).__name__} in {self.get_name()} at sample {k}: {exc}'
        if isinstance(valid, str):
            reason = f'{valid} at sample {k}: fail-safe'
            valid = False
        diag = self.diag
        if valid:
            if self.sample_warning is not None:
                diag.report(WARN, self.sample_warning)
            elif held:
                diag.report(WARN, f'late input held ({", ".join(sorted(held))})')
            elif diag.level != OK or diag.reason != 'running':
                diag.report(OK, 'running')
        else:
            self.fail_safe_samples += 1
            if reason is None:
                reason = f'non-finite input or output at sample {k}: fail-safe'
            self.on_invalid(k, parts)
            diag.report(ERROR, reason)
        if self.run_end_k is not None and k >= self.run_end_k:
            self._end_run()

    def on_invalid(self, k, parts):
        """Publish the fail-safe outputs of sample k (voltage nodes: the fail-safe voltage)."""
        if self.voltage_pub is not None:
            self.publish_voltage(k, self.fail_safe)

    def publish_voltage(self, k, voltage):
        """Publish ``voltage`` (clipped into [0, v_max]) stamped t_k; return what was sent."""
        value = clip_voltage(voltage, self.v_max, self.fail_safe)
        self.voltage_pub.publish(self._voltage_encoder.encode(self.sample_clock.ns(k),
                                                              (value,)))
        return value

    @property
    def v_max(self):
        """Highest voltage this node may publish (V)."""
        return float(self.params.get('v_max', 2.25))

    def destroy_node(self):
        """Stop handling samples (queued callbacks are ignored), then destroy the node."""
        self._destroyed = True
        intra.release(self)
        return super().destroy_node()

    def _watch(self):
        if self._destroyed or self.last_sample_wall is None:
            return
        silent = time.monotonic() - self.last_sample_wall
        periods = int(silent / self.sample_clock.dt)
        if periods >= self.timeout_periods:
            if self.run_end_k is not None:       # the run has ended: its last samples are lost
                self._end_run()
                return
            if not self._watch_stale:
                self._set_watch(True)
            k = self.last_k + periods
            self.publish_voltage(k, self.fail_safe)
            self.fail_safe_samples += 1
            self.diag.values['silent_periods'] = periods
            self.diag.report(ERROR, f'no sample for >= {self.timeout_periods} periods: '
                             f'fail-safe {self.fail_safe} V')

    def counters(self):
        """Counters reported on /diagnostics."""
        a = self.assembler
        return {'samples': self.samples, 'fail_safe_samples': self.fail_safe_samples,
                'held': a.held, 'dropped': a.dropped, 'late': sum(a.late.values()),
                'off_grid': a.off_grid, 'implausible': a.implausible, 'resyncs': a.resyncs,
                'new_runs': a.new_runs, 'errors': self.errors}


# -- executors and main ----------------------------------------------------------------------
def make_executor(context=None):
    """Return an EventsExecutor for ``context``, or a SingleThreadedExecutor if unavailable."""
    if os.environ.get('MRAC_EXECUTOR', '').lower() != 'single':
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor(context=context)
        except Exception:  # noqa: B902 - any failure means: use the portable executor
            pass
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor(context=context)


def check_params_files(args):
    """
    Return None, or one line naming the first ``--params-file`` that is missing or not YAML.

    rcl would print its own multi-line error for a malformed file; checking first keeps the
    node's promise of one clear line.
    """
    import yaml
    for flag, path in zip(args, args[1:]):
        if flag != '--params-file':
            continue
        try:
            with open(path) as handle:
                content = yaml.safe_load(handle)
        except OSError as exc:
            return f'params file {path}: {exc.strerror}'
        except yaml.YAMLError as exc:
            return f'params file {path} is not valid YAML: {str(exc).splitlines()[0]}'
        if not isinstance(content, dict):
            return f'params file {path} must map node names to ros__parameters'
    return None


def real_time_priority(env=None):
    """
    Apply SCHED_FIFO at ``MRAC_RT_PRIORITY`` (1..99) to this process; return it or None.

    Threads created afterwards (the middleware's) inherit the policy. Nothing happens when the
    variable is unset, invalid, or the machine refuses (no CAP_SYS_NICE).
    """
    value = (os.environ if env is None else env).get('MRAC_RT_PRIORITY', '')
    try:
        priority = int(value)
    except ValueError:
        return None
    if not 1 <= priority <= 99 or not hasattr(os, 'sched_setscheduler'):
        return None
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError:
        return None
    return priority


def run_nodes(factories, args=None, prog=None):
    """
    Create the nodes of ``factories`` (callables taking no argument) and spin them.

    Returns the process exit code: 0 on SIGINT/SIGTERM (at any moment, start-up included: see
    ``nodes/process.py``) or when a node asks to finish, 2 on an invalid configuration (one
    line on stderr, no traceback).
    """
    prog = prog or os.path.basename(sys.argv[0])
    args = sys.argv if args is None else args
    previous = process.install()
    try:
        return _run_nodes(factories, args, prog)
    except BaseException:
        if process.requested():                 # StopRequested, or what it broke on its way
            return 0
        raise
    finally:
        process.restore(previous)


def _run_nodes(factories, args, prog):
    problem = check_params_files(list(args))
    if problem:
        print(f'{prog}: invalid configuration: {problem}', file=sys.stderr)
        return 2
    real_time_priority()
    nodes = []
    executor = None
    code = 0
    try:
        try:
            rclpy.init(args=args, signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
        except Exception as exc:  # noqa: B902 - bad --ros-args etc.
            print(f'{prog}: invalid arguments: {exc}'.splitlines()[0], file=sys.stderr)
            return 2
        for factory in factories:
            if process.requested():
                return 0
            nodes.append(factory())
        executor = make_executor()
        for node in nodes:
            executor.add_node(node)
        gc.collect()
        gc.freeze()
        process.quiet()
        while (rclpy.ok() and not process.requested()
               and not any(getattr(n, 'finished_and_exit', False) for n in nodes)):
            executor.spin_once(timeout_sec=0.1)
    except ConfigError as exc:
        if not process.requested():
            print(f'{prog}: invalid configuration: {exc}', file=sys.stderr)
            code = 2
    except (ParameterException, ValueError, TypeError) as exc:
        if not process.requested():
            print(f'{prog}: invalid configuration: {exc}'.splitlines()[0], file=sys.stderr)
            code = 2
    finally:
        process.quiet()
        if executor is not None:
            try:
                executor.shutdown(timeout_sec=1.0)
            except Exception:  # noqa: B902
                pass
        for node in nodes:
            try:
                node.destroy_node()
            except Exception:  # noqa: B902
                pass
        if rclpy.ok():
            rclpy.shutdown()
    return code


def main_for(node_class, args=None):
    """Return the exit code of running one node class as a process (``ros2 run``)."""
    return run_nodes([node_class], args=args)
