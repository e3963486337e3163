"""
The base of the sample-driven controller nodes: lifecycle, sample, compute, outputs, fail-safe.

Design note. Each node is a thin, managed shell over ``core`` (a ``LifecycleNode``, see
``nodes/managed.py``): it declares the rows the parameter schema lists for it
(``mr_adaptive_control.params``, ``nodes/parameters.py``) when constructed; configure builds
its core objects from them in one place (``mr_adaptive_control.builders``, kernels warmed up)
with its publishers and subscriptions; while active it assembles the plant's sensor topics of
one stamp into a core ``Measurement`` (``nodes/assembler.py``) and its ``compute`` calls the
core object exactly as the offline runner does and returns the outputs' values, which the base
class publishes stamped with the sample's own t_k (as a ros2_control ``update()`` writes its
command interfaces: ``compute`` runs without publishers).

- Lifecycle: inactive, a node ignores samples and publishes nothing; deactivate publishes the
  fail-safe voltage once (voltage nodes: stamped with the sample the plant is at, as the
  watchdog reckons it, the next one in lockstep) and reports it on /diagnostics (WARN
  'inactive: fail-safe voltage ... published'); a re-activated node starts afresh, as at a new
  run (ros2_controllers' controllers reset their state on activate).

- Fail-safe: a voltage-publishing node publishes ``fail_safe_voltage`` for a sample whose
  inputs are malformed, non-finite or older than ``timeout_periods`` samples, and, in real
  time, on a steady-clock watchdog when no sample at all has come for ``timeout_periods``
  periods; the reason goes to ``/diagnostics`` as ERROR and the node recovers on the next good
  sample. The published voltage is always clipped into [0, v_max] (NaN -> fail-safe). While
  samples come the watchdog looks every ``timeout_periods`` periods, so it speaks 1 to 2
  timeouts after the last sample; once it has spoken, every period until a sample comes (a
  check every period costs the node wake-ups at the sample rate; the plant applies its own
  fail-safe after exactly ``timeout_periods`` periods without a voltage).
- Runs: a plant stamp back at the start is a new run (core objects rebuilt from the current
  parameters); after the plant's ``/plant/running`` says the run has ended the node is idle
  (no watchdog fail-safe) until the next run's first sample.
- Parameters: a live change rebuilds the core objects and carries their run-time state over
  (``core.jit.carry_state``), so the algorithm continues with what it has learned; a
  next_run change waits for the next run (or configure); the rest is read-only.
- Cost per sample: subscriptions take raw CDR and publishers send CDR packed in Python
  (``topics`` encoders/decoders; the wire format is unchanged), each node subscribes only to
  the sensor topics its algorithm reads (or, with ``sensor_bundle``, to the one
  ``/structure/measurement`` that carries them all, whose values go into the same assembler
  under the same topic names), and counters reach ``/diagnostics`` only when it is published.
"""

import functools
import math
import time

from rclpy.clock import Clock, ClockType

from mr_adaptive_control import builders, cdr, params
from mr_adaptive_control import topics as T
from mr_adaptive_control.core.jit import carry_state
from mr_adaptive_control.nodes import intra, parameters
from mr_adaptive_control.nodes.assembler import SampleAssembler
from mr_adaptive_control.nodes.diagnostics import ERROR, OK, WARN
from mr_adaptive_control.nodes.managed import ManagedNode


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


class Output:
    """
    One output topic of a sample node, like a ros2_control command interface.

    ``topic``: the contract topic; ``message(value)``: the message of one value as
    :func:`topics.raw_decoder` decodes it (JointState: a (position, velocity) pair of float
    tuples; WrenchStamped: a float), what this process's subscriptions get without CDR;
    ``encode(ns, message)``: its CDR stamped ``ns``; ``fail_safe``: the value published for
    an invalid sample (None: nothing is published on this topic then). ``pub`` is the
    publisher, set while the node is configured.
    """

    __slots__ = ('topic', 'message', 'encode', 'fail_safe', 'pub')

    def __init__(self, topic, message, encode, fail_safe=None):
        self.topic = topic
        self.message = message
        self.encode = encode
        self.fail_safe = fail_safe
        self.pub = None

    def publish(self, ns, value):
        """Publish ``value`` stamped ``ns``."""
        intra.publish_value(self.pub, ns, self.message(value), self.encode)


def positions(values):
    """Return the JointState message of ``values`` in its position vector (floats)."""
    return tuple(map(float, values)), ()


class SampleNode(ManagedNode):
    """
    Base of the sample-driven controller nodes, managed (see ``nodes/managed.py``).

    Subclasses give ``SCHEMA`` (their name in :data:`mr_adaptive_control.params.NODES`, also
    the default node name), ``SENSORS`` (the plant's sensor topics their algorithm reads;
    default all five), ``SECONDARY`` (contract topics besides the plant's sensors, or
    ``secondary_of(values)`` when they depend on the parameters), and
    implement ``build(values)`` (returns the core objects, raising ConfigError),
    ``outputs_of(values)`` (the :class:`Output` s, in the order of compute's values; a
    ``/damper/voltage`` one, from :meth:`make_voltage_output`, gives the node the voltage fail-safe
    and, in real time, the watchdog) and ``compute(k, meas, parts, held)``, which returns the
    values and publishes nothing: the base class encodes and publishes them stamped t_k.

    Sensors: with ``sensors: lab`` the node reads all five sensor topics of the lab set (the
    stroke only on ``/structure/state``) and, if ``OBSERVES``, hands ``compute`` the sample
    with x, x' and the stroke rate estimated by the state observer (``core.observer``; reset
    at each new run), as the offline runner does; with ``observe_ideal_sensors`` it does the
    same with the ideal set's five topics.

    Lifecycle: configure builds the core objects, the outputs' publishers and the
    subscriptions; activate starts the watchdog and lets samples through (a re-activated node
    starts afresh, as at a new run); deactivate publishes the fail-safe voltage once (voltage
    nodes) and from then on ignores samples; cleanup and shutdown destroy all that.

    Runs: a new run (see :class:`SampleAssembler`) rebuilds the core objects from the current
    parameters; when the plant announces the end of its run on ``/plant/running``, the node
    goes idle once it has the run's last sample (or its inputs stop): no watchdog fail-safe,
    OK 'idle' on /diagnostics, until the next run's first sample.

    ``parts`` maps topic names to values (:func:`topics.message_value`): a JointState is
    (position, velocity) tuples, a WrenchStamped/AccelStamped its scalar. Subscriptions take
    raw CDR and decode it with :func:`topics.raw_decoder`; the outputs' encoders pack CDR as
    the encoders of :mod:`mr_adaptive_control.topics` do.
    """

    SCHEMA = None
    SENSORS = T.MEASUREMENT_TOPICS
    SECONDARY = ()
    WANTS_MEASUREMENT = True
    OBSERVES = True

    def __init__(self, name=None, **kwargs):
        super().__init__(name or self.SCHEMA, self.SCHEMA, **kwargs)
        self.parameters = parameters.LiveParameters(self, self.param_names, self.params,
                                                    self._prepare, self._apply)
        self.sample_clock = T.SampleClock.from_rate(self.params['rate_hz'])
        self.lockstep = bool(self.params['lockstep'])
        self.timeout_periods = int(self.params['timeout_periods'])
        self.fail_safe = float(self.params['fail_safe_voltage'])
        self.core = None
        self.assembler = None
        self.outputs = ()
        self.voltage_output = None
        self._subs = []
        self._run_sub = None
        self._watchdog = None
        self.autostart()

    # subclasses -------------------------------------------------------------------------
    def build(self, values):
        """Return the core objects for ``values`` (raise ConfigError on a bad configuration)."""
        raise NotImplementedError

    def outputs_of(self, values):
        """Return the node's :class:`Output` s for ``values``, in the order of compute's."""
        raise NotImplementedError

    def secondary_of(self, values):
        """Return the contract topics besides the sensors a sample needs (after build)."""
        return self.SECONDARY

    def compute(self, k, meas, parts, held):
        """
        Return the output values of sample k (a tuple, one per :attr:`outputs`), or None.

        None, or a phrase saying what is wrong with the inputs, makes the sample invalid: the
        outputs' fail-safe values are published instead. A valid sample the core refused in
        part sets ``sample_warning`` (reported as WARN).
        """
        raise NotImplementedError

    def make_voltage_output(self):
        """
        Return the ``/damper/voltage`` output: clipped into [0, v_max], fail-safe if invalid.

        A non-finite voltage is published as ``fail_safe_voltage``, and so is an invalid
        sample's.
        """
        v_max, fail_safe = float(self.params['v_max']), self.fail_safe

        def message(voltage):
            return (clip_voltage(voltage, v_max, fail_safe),), ()
        return Output(T.VOLTAGE, message, cdr.JointStateEncoder([T.VOLTAGE_NAME]).encode_message,
                      fail_safe)

    # lifecycle ---------------------------------------------------------------------------
    def configure(self):
        """Build the core objects (kernels warmed up), the outputs and the subscriptions."""
        self.active_values = dict(self.params)
        self.core = self.build(self.active_values)
        self.lab = self.active_values.get('sensors') == 'lab'
        self.observer = (builders.build_observer(self.active_values, self.sample_clock.dt)
                         if self.OBSERVES else None)
        self.outputs = tuple(self.outputs_of(self.active_values))
        for output in self.outputs:
            output.pub = self.publisher_for(output.topic)
        self.voltage_output = self.output(T.VOLTAGE)
        # an observer reads the whole sample: its inputs (x''_g, f) and every output
        sensors = [] if not self.WANTS_MEASUREMENT else list(
            T.MEASUREMENT_TOPICS if self.lab or self.observer is not None else self.SENSORS)
        if sensors and T.STRUCTURE_STATE not in sensors:
            sensors.insert(0, T.STRUCTURE_STATE)
        required = [t.name for t in sensors]
        extra = tuple(self.secondary_of(self.active_values))
        secondary = [t.name for t in extra]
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
        self._watch_stale = False
        if sensors and self.params['sensor_bundle']:
            self._subscribe_bundle([t.name for t in sensors])
            sensors = []
        for topic in sensors + list(extra):
            self._subscribe(topic)
        self._run_sub = self.create_subscription(
            T.message_class(T.PLANT_RUNNING), T.node_name_of(T.PLANT_RUNNING), self._on_run,
            T.PLANT_RUNNING.qos)

    def activate(self):
        """Start the watchdog (real time, voltage nodes); samples are processed from now."""
        assembler = self.assembler
        if assembler.emitted or assembler.pending:
            # re-activated: the next plant sample, whatever its stamp, starts the node afresh
            assembler.end_run()
        self.last_sample_wall = None
        if self.voltage_output is not None and not self.lockstep:
            self._watch_stale = False
            self._watchdog = intra.timer(self, self._watch_period(False), self._watch,
                                         Clock(clock_type=ClockType.STEADY_TIME))
        self.diag.report(OK, 'waiting for samples')

    def deactivate(self):
        """Stop the watchdog; a voltage node publishes its fail-safe voltage once."""
        self.destroy_entity(self._watchdog)
        self._watchdog = None
        if self.voltage_output is None:
            self.diag.report(OK, 'inactive')
            return
        if self.lockstep or self.last_sample_wall is None:
            k = self.last_k + 1         # the sample the plant waits for
        else:                           # the plant's sample now, as the watchdog reckons it
            silent = time.monotonic() - self.last_sample_wall
            k = self.last_k + int(silent / self.sample_clock.dt)
        self.publish_fail_safe_voltage(max(k, 0))
        self.diag.report(WARN, f'inactive: fail-safe voltage {self.fail_safe:g} V published')

    def release(self):
        """Destroy the subscriptions, publishers, watchdog and core objects."""
        for entity in self._subs + [self._run_sub, self._watchdog] + [
                output.pub for output in self.outputs]:
            if entity is not None:
                self.destroy_entity(entity)
        self._subs = []
        self._run_sub = self._watchdog = None
        self.outputs = ()
        self.voltage_output = None
        self.core = None
        self.assembler = None

    def output(self, topic):
        """Return the :class:`Output` of contract topic ``topic`` (None if not one)."""
        return next((output for output in self.outputs if output.topic is topic), None)

    # machinery ---------------------------------------------------------------------------
    def _prepare(self, values, changed):
        """
        Return (values, core objects) for a live change, None if the core is not concerned.

        A live change rebuilds the core objects from the active values and the new ones and
        carries their run-time state over: the algorithm continues with what it has learned.
        A next_run change is checked by building the next run's objects now. Unconfigured,
        a change is checked the same way and configure builds from it.
        """
        algorithm = [name for name in changed if name not in NODE_LEVEL]
        if self.core is None:                    # unconfigured: configure will build them
            if algorithm:
                self.build(values)
            return None
        if any(params.PARAMETERS[name].change == 'next_run' for name in algorithm):
            self.build(values)
        live = [name for name in algorithm if params.PARAMETERS[name].change == 'live']
        if not live:
            return None
        active = dict(self.active_values, **{name: values[name] for name in live})
        return active, self.carried(self.build(active))

    def _apply(self, values, prepared):
        """Take an accepted set: the core prepared for it, the node-level live values."""
        self.diag.period = values['diagnostics_period']
        if self.core is None:
            return
        if prepared is not None:
            self.active_values, self.core = prepared
            self.get_logger().info('parameters changed: the algorithm continues with them')
        for name in NODE_LEVEL:
            self.active_values[name] = values[name]
        self.assembler.max_jump = max_jump(values)

    def carried(self, core):
        """Return ``core`` continuing the current core objects' run-time state."""
        return carry_state(core, self.core)

    def _on_timeline(self, event, topic, k, last):
        """Report a stamp the assembler refused or a timeline it took up (see its class)."""
        t, t_last = self.sample_clock.t(k), self.sample_clock.t(last)
        diag = self.diag
        if event == 'implausible':
            # at most one report a second (each is counted): a stream of them, even during a
            # fail-safe, costs no /diagnostics message per sample; published at once, since
            # at an unchanged level (a late input held, say) the next sample's report would
            # replace it before the next period
            now = time.monotonic()
            if now - self._implausible_reported >= 1.0:
                self._implausible_reported = now
                diag.report(WARN, f'implausible stamp {t:.9g} s on {topic} (last sample '
                            f'{t_last:.9g} s): rejected')
                diag.publish()
            return
        if event == 'resync':
            diag.report(WARN, f'stamps jumped from {t_last:.9g} s to {t:.9g} s: following the '
                        'plant')
            return
        self.active_values = dict(self.params)
        self.core = self.build(self.active_values)
        if self.observer is not None:
            self.observer.reset()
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
        if not self.active or len(msg.position) != 1 or msg.position[0] != 0.0:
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
        # a partial, not a lambda: one Python call less per message
        self._subscribe_raw(topic, functools.partial(self.assembler.put, topic.name))

    def _subscribe_bundle(self, names):
        """Take the sensor topics ``names`` of each sample from one /structure/measurement."""
        put = self.assembler.put

        def take(ns, value):
            values = T.bundle_values(value[0])
            for name in names:
                put(name, ns, values[name])
        self._subscribe_raw(T.STRUCTURE_MEASUREMENT, take)

    def _subscribe_raw(self, topic, take):
        """
        Subscribe to ``topic`` as raw CDR; ``take(stamp ns, value)`` gets what decodes.

        Messages of this process's nodes come decoded already (``nodes/intra.py``).
        """
        decode = T.raw_decoder(topic)

        def callback(data):
            if not self.active:         # inactive: samples are ignored
                return
            try:
                ns, value = decode(data)
            except ValueError:
                self.assembler.off_grid += 1
                return
            take(ns, value)

        def take_local(ns, value):
            if self.active:
                take(ns, value)

        self._subs.append(intra.subscribe(self, T.message_class(topic), T.node_name_of(topic),
                                          callback, self.qos(topic), take=take_local))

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
            meas, reason = self._measurement(k, parts)
        self.sample_warning = None
        values = None
        if reason is None:
            try:
                values = self.compute(k, meas, parts, held)
            except Exception as exc:  # noqa: B902 - a core failure must fail passive, not crash
                self.errors += 1
                reason = f'{type(exc).__name__} in {self.get_name()} at sample {k}: {exc}'
        diag = self.diag
        if isinstance(values, tuple):
            ns = self.sample_clock.ns(k)
            for output, value in zip(self.outputs, values):
                output.publish(ns, value)
            if self.sample_warning is not None:
                diag.report(WARN, self.sample_warning)
            elif held:
                diag.report(WARN, f'late input held ({", ".join(sorted(held))})')
            elif diag.level != OK or diag.reason != 'running':
                diag.report(OK, 'running')
        else:
            self.fail_safe_samples += 1
            if isinstance(values, str):
                reason = f'{values} at sample {k}: fail-safe'
            elif reason is None:
                reason = f'non-finite input or output at sample {k}: fail-safe'
            self.publish_outputs(k, [output.fail_safe for output in self.outputs])
            diag.report(ERROR, reason)
        if self.run_end_k is not None and k >= self.run_end_k:
            self._end_run()

    def _measurement(self, k, parts):
        """Return (the Measurement of sample k, None) or (None, why it is refused)."""
        t = self.sample_clock.t(k)
        if not self.lab:
            meas = T.measurement_from_values(t, parts)
            if meas is None:
                problem = T.measurement_problem(parts, self.params['sensor_bundle'])
                return None, f'{problem} at sample {k}: fail-safe'
        else:
            meas = T.lab_measurement_from_values(t, parts)
            if meas is None:
                return None, f'{T.lab_measurement_problem(parts)} at sample {k}: fail-safe'
        if self.observer is not None:
            meas = self.observer.update(meas)
            if not meas.is_finite():
                return None, f'the state observer could not use sample {k}: fail-safe'
        return meas, None

    def publish_outputs(self, k, values):
        """Publish ``values`` (one per output; None: nothing on that one) stamped t_k."""
        ns = self.sample_clock.ns(k)
        for output, value in zip(self.outputs, values):
            if value is not None:
                output.publish(ns, value)

    def publish_fail_safe_voltage(self, k):
        """Publish ``fail_safe_voltage`` on /damper/voltage stamped t_k."""
        self.voltage_output.publish(self.sample_clock.ns(k), self.fail_safe)

    def _watch(self):
        if not self.active or self.last_sample_wall is None:
            return
        silent = time.monotonic() - self.last_sample_wall
        periods = int(silent / self.sample_clock.dt)
        if periods >= self.timeout_periods:
            if self.run_end_k is not None:       # the run has ended: its last samples are lost
                self._end_run()
                return
            if not self._watch_stale:
                self._set_watch(True)
            self.publish_fail_safe_voltage(self.last_k + periods)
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
