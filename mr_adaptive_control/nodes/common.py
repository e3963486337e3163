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

import gc
import math
import os
import sys
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from mr_adaptive_control import params
from mr_adaptive_control import topics as T
from mr_adaptive_control.core.jit import carry_state
from mr_adaptive_control.core.validation import ConfigError
from mr_adaptive_control.nodes import intra, parameters, process

OK = DiagnosticStatus.OK
WARN = DiagnosticStatus.WARN
ERROR = DiagnosticStatus.ERROR
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR'}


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

    @property
    def period(self):
        """Seconds between two periodic publications (settable: takes effect at once)."""
        return self._timer.timer_period_ns / 1e9

    @period.setter
    def period(self, seconds):
        self._timer.timer_period_ns = round(seconds * 1e9)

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
#: Live parameters the node itself takes (the core objects do not read them).
NODE_LEVEL = frozenset({'diagnostics_period', 'max_stamp_jump'})


def max_jump(values):
    """Return the assembler's ``max_jump`` (samples) of a node's parameter values."""
    return max(int(values['timeout_periods']),
               round(values['max_stamp_jump'] * values['rate_hz']))


class SampleNode(Node):
    """
    Base of the sample-driven controller nodes.

    Subclasses give ``SCHEMA`` (their name in :data:`mr_adaptive_control.params.NODES`), ``SENSORS`` (the plant's sensor topics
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

    SCHEMA = None
    SENSORS = T.MEASUREMENT_TOPICS
    SECONDARY = ()
    PUBLISHES_VOLTAGE = False
    WANTS_MEASUREMENT = True

    def __init__(self, name, **kwargs):
        self._destroyed = False
        super().__init__(name, **kwargs)
        names = params.NODES[self.SCHEMA]
        self.params = parameters.declare(self, names)
        # what the core objects are built from: next_run rows wait here for the next run
        self.active = dict(self.params)
        self.core = self.build(self.params)
        self.parameters = parameters.LiveParameters(self, names, self.params, self._prepare,
                                                    self._apply)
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
        self._voltage_encoder = T.JointStateEncoder([T.VOLTAGE_NAME])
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
    def _prepare(self, values, changed):
        """
        Return (values, core objects) for a live change, None if the core is not concerned.

        A live change rebuilds the core objects from the active values and the new ones and
        carries their run-time state over: the algorithm continues with what it has learned.
        A next_run change is checked by building the next run's objects now.
        """
        algorithm = [name for name in changed if name not in NODE_LEVEL]
        if any(params.PARAMETERS[name].change == 'next_run' for name in algorithm):
            self.build(values)
        live = [name for name in algorithm if params.PARAMETERS[name].change == 'live']
        if not live:
            return None
        active = dict(self.active, **{name: values[name] for name in live})
        return active, self.carried(self.build(active))

    def _apply(self, values, prepared):
        """Take an accepted set: the core prepared for it, the node-level live values."""
        if prepared is not None:
            self.active, self.core = prepared
            self.get_logger().info('parameters changed: the algorithm continues with them')
        for name in NODE_LEVEL:
            self.active[name] = values[name]
        self.assembler.max_jump = max_jump(values)
        self.diag.period = values['diagnostics_period']

    def carried(self, core):
        """Return ``core`` continuing the current core objects' run-time state."""
        return carry_state(core, self.core)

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
        self.active = dict(self.params)
        self.core = self.build(self.active)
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
