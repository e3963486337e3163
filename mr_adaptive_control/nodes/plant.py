"""
The simulated plant node: structure + MR damper + ground motion, owner of the sample rate.

Design note. The node wraps one core ``Plant``. Sample k is published as the five sensor
topics of the contract stamped t_k = k dt (``/ground/acceleration``, ``/structure/state``,
``/structure/acceleration``, ``/damper/force``, ``/damper/applied_voltage``); in lockstep the
``/clock`` message t_k goes out first, every ``clock_period`` simulated seconds (default
10 ms; 0: every sample). No node computes with ROS time (every output carries the stamp of
its sample), so /clock only serves ROS tools and the nodes' log and diagnostics stamps, and
a /clock per sample would cost the graph a publish and one take per ``use_sim_time`` node.
The plant is the time source, so in lockstep its own ROS clock is simulated time too, set to
t_k as it publishes sample k: its ``/diagnostics`` share the time base of everything else.
The voltage on ``/damper/voltage`` stamped t_k is what the plant applies over [t_k, t_k+1]
(clipped into [0, v_max] by the core). Sensor messages go out as CDR packed by
``topics.MeasurementEncoder`` (to the nodes of this process as their decoded values,
``nodes/intra.py``); the voltage is taken raw and unpacked. With ``sensor_bundle``
the same values also go out first as one ``/structure/measurement`` message, which is what
the controllers then read (the five topics are written to DDS only if something reads them).

- Lockstep (``lockstep: true``): after publishing sample k the plant waits until the voltage
  stamped t_k arrives, steps, and publishes k+1 from inside that callback; the controllers see
  exactly the offline runner's sequence. If no such voltage comes within ``lockstep_timeout``
  wall seconds the plant applies the fail-safe voltage, counts a timeout and reports ERROR.
- Real time: a steady-clock timer at ``rate_hz`` steps the plant. The voltage of sample k is
  used if it has arrived; otherwise the newest one is held (late, counted) for up to
  ``timeout_periods`` samples, then the fail-safe voltage is applied (ERROR). Arrival latency
  (publish of sample k -> voltage stamped t_k) is recorded per sample. Periods the timer
  skipped (``skipped_periods``) and ticks longer than a period (``overruns``) are counted and
  reported on ``/diagnostics`` with a WARN that lasts at least one diagnostics period.
- With ``duration`` > 0 the plant publishes samples 0..N (N = duration/dt; sample N closes the
  record of applied voltages) and then stops; ``finished`` turns true. ``/plant/running``
  (transient local) says 1 stamped t_0 when a run starts and 0 stamped t_N when it has
  ended, so the controllers go idle instead of failing safe for ever; after the end nothing
  is integrated, so no voltage acts (a hardware driver would apply the fail-safe here).
- Lifecycle (a managed node: ``nodes/managed.py``): configure builds the core plant, the
  sample publishers and the voltage subscription; activate starts the sample timer (real time)
  or the lockstep watch, and the autostart check; deactivate pauses the run (no sample
  published, no voltage applied; a lockstep run resumes with the voltage that came meanwhile,
  real time does not count the pause as skipped periods); cleanup drops the run.
- Start: with ``autostart`` the active plant starts once ``/damper/voltage`` has a publisher and
  ``/structure/state`` (the one sensor topic every controller reads; controllers subscribe only
  to what they use; ``/structure/measurement`` with ``sensor_bundle``) ``min_subscribers``
  subscribers, after ``start_delay`` s; the harness instead calls :meth:`PlantNode.start`
  when the whole graph is matched.
"""

import math
import time

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.time import Time
from rclpy.time_source import TimeSource
from rosgraph_msgs.msg import Clock as ClockMsg

from mr_adaptive_control import builders, cdr
from mr_adaptive_control import topics as T
from mr_adaptive_control.nodes import intra, parameters
from mr_adaptive_control.nodes.diagnostics import ERROR, OK, WARN
from mr_adaptive_control.nodes.managed import ManagedNode
from mr_adaptive_control.nodes.runner import main_for


class PlantNode(ManagedNode):
    """ROS shell of :class:`mr_adaptive_control.core.plant.Plant`; see the module docstring."""

    def __init__(self, name='plant', **kwargs):
        super().__init__(name, 'plant', **kwargs)
        self.parameters = parameters.LiveParameters(self, self.param_names, self.params,
                                                    apply=self._apply_live)
        self.sample_clock = T.SampleClock.from_rate(self.params['rate_hz'])
        self.lockstep = bool(self.params['lockstep'])
        self.timeout_periods = int(self.params['timeout_periods'])
        duration = self.params['duration']
        self.steps = int(math.floor(duration / self.sample_clock.dt + 1e-9)) if duration else 0
        if self.lockstep:
            # a time source without a node (no /clock subscription): the clock reads what is set
            source = TimeSource()
            source.attach_clock(self.get_clock())
            source.ros_time_is_active = True
        self._steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._unconfigured()
        self.finished_and_exit = False
        self.autostart()

    def _unconfigured(self):
        """Set what configure makes to nothing (as made, and after release)."""
        self.plant = None
        self.pubs = {}
        self._sensor_pubs = ()
        self._bundle_pub = None
        self.clock_pub = self.run_pub = self.voltage_sub = None
        self._timer = self._start_timer = None
        self.started = False
        self.finished = False

    # lifecycle -----------------------------------------------------------------------------
    def configure(self):
        """Build the core plant, the sample publishers and the voltage subscription."""
        self.plant = builders.build_plant(self.params, self.sample_clock.dt)
        reliability = self.params['sample_reliability']
        # with sensor_bundle the controllers read the bundle only; the five still serve others
        published = T.MEASUREMENT_TOPICS + (
            (T.STRUCTURE_MEASUREMENT,) if self.params['sensor_bundle'] else ())
        self.pubs = {topic.name: intra.publisher(self, T.message_class(topic),
                                                 T.node_name_of(topic),
                                                 T.sample_qos(topic, reliability))
                     for topic in published}
        self._sensor_pubs = tuple(self.pubs[topic.name] for topic in T.MEASUREMENT_TOPICS)
        self._bundle_pub = self.pubs.get(T.STRUCTURE_MEASUREMENT.name)
        self._encoder = T.MeasurementEncoder(self.plant.structure.n,
                                             lab=self.params['sensors'] == 'lab')
        if self.lockstep:
            self.clock_pub = self.create_publisher(ClockMsg, T.CLOCK.name, T.CLOCK.qos)
        self.run_pub = self.create_publisher(T.message_class(T.PLANT_RUNNING),
                                             T.node_name_of(T.PLANT_RUNNING),
                                             T.PLANT_RUNNING.qos)
        self._clock_every = max(1, round(self.params['clock_period'] / self.sample_clock.dt))
        self._decode_voltage = cdr.JointStateDecoder().decode
        self.voltage_sub = intra.subscribe(self, T.message_class(T.VOLTAGE),
                                           T.node_name_of(T.VOLTAGE), self._on_voltage,
                                           T.sample_qos(T.VOLTAGE, reliability),
                                           take=self._take_voltage)
        self.started = False
        self.finished = False
        self.waiting = False
        # voltage bookkeeping
        self.latest_voltage = None          # (k, value) of the newest stamp received
        self.received = {}                  # k -> value for the sample not yet stepped
        self.on_time = 0
        self.late = 0
        self.held = 0
        self.missing = 0
        self.timeouts = 0
        self.fail_safe_samples = 0
        self.future = 0
        capacity = self.steps + 1 if self.steps else 1 << 16
        self.publish_wall = np.full(capacity, np.nan)
        self.arrive_wall = np.full(capacity, np.nan)
        self._sent_wall = 0.0
        self._match_since = None
        # real time kept? ticks since the first one against wall periods since then
        self.skipped_periods = 0
        self.overruns = 0
        self.longest_tick = 0.0
        self._first_tick = None
        self._ticks = 0
        self._missed_until = -math.inf
        self._missed_reason = (f'real time not kept at {self.params["rate_hz"]:g} Hz '
                               f'(skipped_periods, overruns)')

    def activate(self):
        """
        Start the timers: the sample timer (real time) or the lockstep watch, and autostart.

        A lockstep run paused by deactivate goes on with the voltage that came meanwhile
        (else the lockstep timeout counts from now); a real-time one does not count the pause
        as skipped periods.
        """
        steady = self._steady
        if self.lockstep:
            self._timer = intra.timer(self, min(0.05, self.params['lockstep_timeout'] / 4),
                                      self._lockstep_watch, steady)
        else:
            self._first_tick = None
            self._ticks = 0
            self._timer = self.create_timer(self.sample_clock.dt,
                                            self._timed(intra.delivering(self, self._tick)),
                                            clock=steady)
        if self.params['autostart'] and not self.started:
            self._match_since = None
            self._start_timer = intra.timer(self, 0.02, self._try_autostart, steady)
        if not self.started:
            self.diag.report(OK, 'waiting to start')
        elif self.finished:
            self.diag.report(OK, f'finished {self.steps} samples')
        else:
            self._resume()

    def _resume(self):
        self._report_running()
        if self.lockstep and self.waiting:
            value = self.received.get(self.plant.k)
            if value is None:
                self._sent_wall = time.monotonic()
            else:
                self.on_time += 1
                self._step(value)

    def deactivate(self):
        """Stop the timers: no sample is published, no voltage applied, until activated."""
        for timer in (self._timer, self._start_timer):
            if timer is not None:
                self.destroy_entity(timer)
        self._timer = self._start_timer = None
        where = f': paused at sample {self.plant.k}' if self.started else ''
        self.diag.report(OK, f'inactive{where}')

    def release(self):
        """Destroy the timers, publishers, subscription and the core plant."""
        for entity in [self._timer, self._start_timer, self.voltage_sub, self.clock_pub,
                       self.run_pub] + list(self.pubs.values()):
            if entity is not None:
                self.destroy_entity(entity)
        self._unconfigured()

    # parameters ---------------------------------------------------------------------------
    def _apply_live(self, values, prepared):
        self.diag.period = values['diagnostics_period']

    # start / stop --------------------------------------------------------------------------
    def _try_autostart(self):
        if self.started or not self.active:
            self._start_timer.cancel()
            return
        need = self.params['min_subscribers']
        sample_pub = self._bundle_pub or self.pubs[T.STRUCTURE_STATE.name]
        matched = (self.voltage_sub.get_publisher_count() >= 1
                   and sample_pub.get_subscription_count() >= need)
        now = time.monotonic()
        if not matched:
            self._match_since = None
            return
        if self._match_since is None:
            self._match_since = now
        if now - self._match_since >= self.params['start_delay']:
            self._start_timer.cancel()
            self.start()

    def start(self):
        """Reset the plant and publish sample 0 (idempotent; the node must be active)."""
        if self.started:
            return
        if not self.active:
            raise RuntimeError(f'{self.get_name()} is not active: configure and activate it '
                               'before starting a run')
        self.started = True
        self.plant.reset()
        self.diag.report(OK, 'running')
        self._announce_run(1.0)
        self._publish_sample()

    def _finish(self):
        self.finished = True
        self.waiting = False
        self._timer.cancel()
        self.diag.report(OK, f'finished {self.steps} samples')
        self._announce_run(0.0)

    def _announce_run(self, running):
        """Publish /plant/running: 1 at the run's first sample, 0 after its last one."""
        self.run_pub.publish(T.vector_message(self.sample_clock.stamp(self.plant.k),
                                              [T.RUNNING_NAME], [running]))

    # samples -------------------------------------------------------------------------------
    def _publish_sample(self):
        k = self.plant.k
        ns = self.sample_clock.ns(k)
        if self.clock_pub is not None:
            self.get_clock().set_ros_time_override(Time(nanoseconds=ns))
            if k % self._clock_every == 0:
                self.clock_pub.publish(cdr.encode_clock(ns))
        meas = self.plant.measure()
        encoder = self._encoder
        messages = encoder.messages(meas)
        now = time.monotonic()
        if k < self.publish_wall.size:
            self.publish_wall[k] = now
        self._sent_wall = now
        if self._bundle_pub is not None:
            intra.publish_value(self._bundle_pub, ns, encoder.bundle_message(meas),
                                encoder.bundle_encoder)
        for pub, message, encode in zip(self._sensor_pubs, messages, encoder.encoders):
            intra.publish_value(pub, ns, message, encode)
        if self.steps and k >= self.steps:
            self._finish()
            return
        self.waiting = True

    def _on_voltage(self, data):
        arrived = time.monotonic()
        try:
            ns, position, _ = self._decode_voltage(data)
        except ValueError:
            self.future += 1
            return
        self._voltage_arrived(arrived, ns, position)

    def _take_voltage(self, ns, message):
        """Take a voltage from a node of this process, decoded already (``nodes/intra.py``)."""
        self._voltage_arrived(time.monotonic(), ns, message[0])

    def _voltage_arrived(self, arrived, ns, position):
        k = self.sample_clock.index(ns)
        if k is None:
            self.future += 1
            return
        value = position[0] if len(position) == 1 else math.nan    # malformed: refused
        if k < self.arrive_wall.size and math.isnan(self.arrive_wall[k]):
            self.arrive_wall[k] = arrived
        if not self.started or self.finished:
            return
        current = self.plant.k
        if k > current:
            self.future += 1
            return
        if self.latest_voltage is None or k >= self.latest_voltage[0]:
            self.latest_voltage = (k, value)
        if k < current:
            self.late += 1
            return
        self.received[k] = value
        if self.lockstep and self.waiting and self.active:
            self.on_time += 1
            self._step(value)

    def _step(self, value):
        self.waiting = False
        self.received.pop(self.plant.k, None)
        self.plant.step(value)
        self._publish_sample()

    def _lockstep_watch(self):
        if not (self.started and self.waiting and self.active):
            return
        if time.monotonic() - self._sent_wall > self.params['lockstep_timeout']:
            self.timeouts += 1
            self.fail_safe_samples += 1
            k = self.plant.k
            self.diag.report(ERROR, f'lockstep timeout: no voltage for sample {k} within '
                             f'{self.params["lockstep_timeout"]} s: fail-safe applied')
            self._step(self.params['fail_safe_voltage'])

    def _timed(self, tick):
        """
        Return ``tick`` counting the periods real time did not keep.

        The steady timer does not catch up: a period whose tick could not run is skipped, so
        the wall periods since the first tick minus the ticks since then are the skipped
        periods (rounded: jitter below half a period is no skip). A tick whose callback
        (step, publication and, composed, the intra-process deliveries it caused) took longer
        than a period is an overrun. Either one turns the status to WARN.
        """
        dt = self.sample_clock.dt
        monotonic = time.monotonic

        def timed():
            if not self.started or self.finished or not self.active:
                return
            begin = monotonic()
            if self._first_tick is None:
                self._first_tick = begin
            else:
                self._ticks += 1
                skipped = int((begin - self._first_tick) / dt + 0.5) - self._ticks
                if skipped > self.skipped_periods:
                    self.skipped_periods = skipped
                    self._real_time_missed()
            tick()
            took = monotonic() - begin
            if took > dt:
                self.overruns += 1
                self._real_time_missed()
            if took > self.longest_tick:
                self.longest_tick = took
        return timed

    def _real_time_missed(self):
        """WARN for at least one diagnostics period from now (unless something is worse)."""
        self._missed_until = time.monotonic() + self.params['diagnostics_period']
        # the tick that ended the run: counted, but the status stays 'finished'
        if self.diag.level <= WARN and not self.finished:
            self.diag.report(WARN, self._missed_reason)

    def _report_running(self):
        """Report OK, or the real-time WARN while it stands."""
        if time.monotonic() < self._missed_until:
            self.diag.report(WARN, self._missed_reason)
        else:
            self.diag.report(OK, 'running')

    def _tick(self):
        if not self.started or self.finished:
            return
        k = self.plant.k
        if k in self.received:
            value = self.received[k]
            self.on_time += 1
            if self.diag.level != OK:
                self._report_running()
        else:
            latest = self.latest_voltage
            if latest is not None and k - latest[0] <= self.timeout_periods:
                value = latest[1]
                self.held += 1
            else:
                value = self.params['fail_safe_voltage']
                self.fail_safe_samples += 1
                self.diag.report(ERROR, f'no voltage for {self.timeout_periods} periods: '
                                 f'fail-safe {value} V')
        self.received = {j: v for j, v in self.received.items() if j > k}
        self.plant.step(value)
        self._publish_sample()

    def counters(self):
        """Counters of the voltage stream (reported on /diagnostics while configured)."""
        applied = min(self.plant.k, self.arrive_wall.size)
        return {'k': self.plant.k, 'on_time': self.on_time, 'late': self.late,
                'held': self.held, 'timeouts': self.timeouts,
                'with_voltage': int(np.count_nonzero(np.isfinite(self.arrive_wall[:applied]))),
                'fail_safe_samples': self.fail_safe_samples, 'off_grid_or_future': self.future,
                'rejected_voltages': self.plant.rejected_voltages,
                'skipped_periods': self.skipped_periods, 'overruns': self.overruns,
                'longest_tick_ms': round(self.longest_tick * 1e3, 3)}

    def latencies(self):
        """Return the publish->voltage latency (s) of every sample that got a voltage."""
        n = min(self.plant.k + 1, self.publish_wall.size)
        lat = self.arrive_wall[:n] - self.publish_wall[:n]
        return lat[np.isfinite(lat)]


def main(args=None):
    """Entry point of the ``plant`` executable."""
    raise SystemExit(main_for(PlantNode, args=args))


__all__ = ['PlantNode', 'main', 'WARN']
