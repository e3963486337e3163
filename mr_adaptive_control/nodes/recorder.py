"""
The ``recorder`` node: record chosen topics into a rosbag2 MCAP bag, bytes as on the wire.

Design note: one raw subscription per topic (``raw=True``: the callback gets the serialized CDR
bytes, nothing is deserialised) with the contract's reliability and durability (for a topic
outside the contract, one compatible with every publisher found in the graph) and history
KEEP_ALL (``queue_depth`` 0, the default; > 0 for KEEP_LAST of that depth), so a scheduling
stall of this process makes the reader queue grow instead of dropping samples. Log and
publish time are the sample's time, in one time base per bag (:class:`LogTimes`): under
``use_sim_time`` the message's header stamp, in real time the wall clock at receipt; log
times never decrease. A steady-clock timer
closes the open MCAP chunk at least every ``flush_interval`` seconds, which bounds what SIGKILL
can lose. ``close()`` finalises the bag (summary, ``metadata.yaml``) and returns the per-topic
counts; ``main`` stops on SIGINT/SIGTERM, drains what is still queued for ``drain_time`` seconds
and closes, so every message received is in the file.

In-process use (harness): ``RecorderNode('recorder', out=..., topics=[...], custom_data={...},
context=ctx)`` (or the same settings as ROS parameter overrides) added to any executor, then
``node.close()`` or ``node.destroy_node()``; or ``record(...)``, which runs its own context.
"""

import heapq
import importlib
import itertools
import json
import os
import signal
import sys
import threading
import time

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import ParameterException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from mr_adaptive_control import __version__, params
from mr_adaptive_control import topics as contract
from mr_adaptive_control.bag import msgdefs
from mr_adaptive_control.bag.writer import BagWriteError, BagWriter
from mr_adaptive_control.cdr import header_stamp_ns
from mr_adaptive_control.core.validation import ConfigError
from mr_adaptive_control.nodes import intra, parameters, process
from mr_adaptive_control.nodes.runner import make_executor, run_main


class RecorderError(RuntimeError):
    """A recorder configuration that cannot work (unknown topic, bad output)."""


def message_class(type_name):
    """Return the Python message class of ``pkg/msg/Type``; raise RecorderError if missing."""
    try:
        package, kind, name = type_name.split('/')
        return getattr(importlib.import_module(f'{package}.{kind}'), name)
    except (ValueError, ImportError, AttributeError):
        raise RecorderError(f'message type {type_name} is not installed') from None


def default_bag_name(scenario='record'):
    """Return ``bags/<scenario>_<YYYYmmdd-HHMMSS>`` (relative to the working directory)."""
    return os.path.join('bags', f'{scenario}_{time.strftime("%Y%m%d-%H%M%S")}')


def _contract_topic(name):
    """Return the contract Topic named ``name`` or None."""
    for topic in contract.CONTRACT:
        if topic.name == name:
            return topic
    return None


def _relative(topic):
    """Return the name to subscribe a contract topic by (relative, so ``__ns`` applies)."""
    node_name_of = getattr(contract, 'node_name_of', None)
    return node_name_of(topic) if node_name_of else topic.name


def _compatible_qos(offers):
    """Return a subscription QoS matching every offered profile (as rosbag2 adapts it)."""
    qos = QoSProfile(depth=10)
    if any(o.reliability == ReliabilityPolicy.BEST_EFFORT for o in offers):
        qos.reliability = ReliabilityPolicy.BEST_EFFORT
    if offers and all(o.durability == DurabilityPolicy.TRANSIENT_LOCAL for o in offers):
        qos.durability = DurabilityPolicy.TRANSIENT_LOCAL
    return qos


#: A header stamp further than this from the recorder's clock (ns) is not the sample's time.
STAMP_TRUST_NS = 1_000_000_000
#: Simulated time (ns) a message waits for messages of earlier samples that arrive after it.
REORDER_NS = 50_000_000


class LogTimeline:
    """
    Give each message its log and publish time (ns) and write it, in order, with ``write``.

    ``write(name, data, log_time, publish_time)`` is ``BagWriter.write``. Real time (``sim``
    false): both times are ``clock_ns()`` at receipt, and the message is written at once.
    Simulated time: both are the message's header stamp, the sample's exact time (the sim
    clock only advances with each ``/clock``); a stamp more than :data:`STAMP_TRUST_NS` from
    the clock (another time base, a glitch) and a type without a stamp get the clock instead.
    Messages from several publishers arrive a little out of sample order (``/clock`` and
    ``/diagnostics`` take another path than the samples), so they wait until the newest
    sample is :data:`REORDER_NS` past them (or :meth:`release`) and are written in sample
    order. A log time that would still go back is held at the last one, so log times never
    decrease; a clock that went back by more than :data:`STAMP_TRUST_NS` (a restarted
    simulation, a stepped wall clock) is followed.
    """

    def __init__(self, clock_ns, sim, write):
        self._clock_ns = clock_ns
        self._sim = bool(sim)
        self._write = write
        self._pending = []
        self._order = itertools.count()
        self._newest = None
        self._arrived = False
        self.last = None

    def put(self, name, data, stamped):
        """Take one serialized message of topic ``name`` (``stamped``: its type has a stamp)."""
        now = self._clock_ns()
        if not self._sim:
            self._emit(name, data, now, now)
            return
        sample = now
        if stamped:
            stamp = header_stamp_ns(data)
            if stamp is not None and abs(stamp - now) <= STAMP_TRUST_NS:
                sample = stamp
        newest = self._newest
        if newest is not None and newest - now > STAMP_TRUST_NS:
            self.release()
            newest = None
        if newest is None or sample > newest:
            newest = self._newest = sample
        heapq.heappush(self._pending, (sample, next(self._order), name, data))
        self._arrived = True
        self.release(newest - REORDER_NS)

    def tick(self):
        """Write what waits if no message arrived since the last call (a paused run)."""
        if not self._arrived:
            self.release()
        self._arrived = False

    def release(self, until=None):
        """Write the waiting messages of samples up to ``until`` ns (None: all), in order."""
        pending = self._pending
        if not pending:
            return
        now = self._clock_ns()
        while pending and (until is None or pending[0][0] <= until):
            sample, _, name, data = heapq.heappop(pending)
            self._emit(name, data, sample, now)

    def _emit(self, name, data, sample, now):
        last = self.last
        log = sample
        if last is not None and sample < last and last - now <= STAMP_TRUST_NS:
            log = last
        self.last = log
        self._write(name, data, log, sample)


class RecorderNode(Node):
    """Record topics into a bag; constructor keywords override the ROS parameters."""

    def __init__(self, node_name='recorder', *, out=None, topics=None, custom_data=None,
                 stop=None, **kwargs):
        """
        Declare parameters, open the bag and subscribe (``kwargs`` go to ``Node``).

        ``stop()`` true ends the wait for topics outside the contract to appear.
        """
        super().__init__(node_name, **kwargs)
        try:
            values = parameters.declare(self, params.NODES['recorder'])
        except ConfigError as exc:
            raise RecorderError(str(exc)) from None
        p_out, p_topics = values['out'], values['topics']
        depth, scenario = values['queue_depth'], values['scenario']
        self._reliability = values['sample_reliability']
        self.writer = None
        out = out or p_out or default_bag_name(scenario)
        names = list(topics) if topics else [t for t in p_topics if t]
        data = {'mr_adaptive_control.version': __version__, 'scenario': scenario,
                'run_parameters': values['run_parameters']}
        data.update({str(k): v if isinstance(v, str) else json.dumps(v)
                     for k, v in (custom_data or {}).items()})
        selected = self._select(names, stop or (lambda: False))
        try:
            self.writer = BagWriter(out, compression=values['compression'],
                                    flush_interval=values['flush_interval'], custom_data=data,
                                    max_bytes=values['max_bag_size'],
                                    max_duration=values['max_bag_duration'])
        except (BagWriteError, OSError) as exc:
            raise RecorderError(str(exc)) from None
        self.path = self.writer.path
        sim = self.get_parameter('use_sim_time').value
        clock = self.get_clock()
        self._timeline = LogTimeline((lambda: clock.now().nanoseconds) if sim else time.time_ns,
                                     sim, self.writer.write)
        self.received = {}
        self._raw_subscriptions = []
        try:
            for name, type_name, qos, offers in selected:
                self._subscribe(name, type_name, qos, depth, offers)
        except BaseException:
            self.writer.close()                 # a finalised bag, never a half-written one
            raise
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self._flush_timer = self.create_timer(values['flush_interval'] / 4, self._tick,
                                              clock=steady)
        self.get_logger().info(f'recording {len(selected)} topics to {self.path}')

    def _select(self, names, stop):
        """Return ``(name, type, qos)`` for each requested topic (default: the contract)."""
        qos = self._contract_qos
        if not names:
            return [(_relative(t), t.type, qos(t), [qos(t)]) for t in contract.CONTRACT]
        chosen = []
        graph = None
        for name in names:
            topic = _contract_topic(name)
            if topic is not None:
                chosen.append((_relative(topic), topic.type, qos(topic), [qos(topic)]))
                continue
            if graph is None:
                graph = dict(self._wait_for_graph(names, stop))
            types = graph.get(name)
            if not types:
                raise RecorderError(f'topic {name} is not in the contract and not in the graph')
            offers = [info.qos_profile for info in self.get_publishers_info_by_topic(name)]
            chosen.append((name, types[0], _compatible_qos(offers), offers))
        return chosen

    def _contract_qos(self, topic):
        """Return the QoS the graph offers on contract ``topic`` (``sample_reliability``)."""
        return contract.sample_qos(topic, self._reliability)

    def _wait_for_graph(self, names, stop, timeout=5.0):
        """Return the graph's topic names and types, waiting up to ``timeout`` for ``names``."""
        deadline = time.monotonic() + timeout
        while True:
            found = self.get_topic_names_and_types()
            known = {n for n, _ in found}
            if all(n in known or _contract_topic(n) for n in names) or (
                    time.monotonic() > deadline) or stop():
                return found
            time.sleep(0.05)

    def _subscribe(self, name, type_name, qos, depth, offers):
        """Create the raw subscription of one topic and declare it in the bag."""
        history = HistoryPolicy.KEEP_LAST if depth else HistoryPolicy.KEEP_ALL
        profile = QoSProfile(history=history, depth=max(depth, qos.depth, 1),
                             reliability=qos.reliability, durability=qos.durability)
        cls = message_class(type_name)
        received = self.received
        put = self._timeline.put
        stamped = msgdefs.stamp_at_start(type_name)

        def on_message(data):
            put(resolved, data, stamped)
            received[resolved] += 1

        sub = intra.subscribe(self, cls, name, on_message, profile)
        resolved = sub.topic_name
        received[resolved] = 0
        self.writer.add_topic(resolved, type_name, offers or [qos])
        self._raw_subscriptions.append(sub)

    def _tick(self):
        """Write what waits since the last tick; close the chunk if older than the interval."""
        if self.writer is not None and not self.writer.closed:
            self._timeline.tick()
            self.writer.tick()

    def close(self):
        """Finalise the bag; return ``{topic: count}``. Idempotent."""
        if self.writer is None:
            return {}
        if not self.writer.closed:
            self._timeline.release()
            self.writer.close()
            total = sum(self.received.values())
            self.get_logger().info(
                f'bag {self.path} closed: {total} messages ('
                + ', '.join(f'{k} {v}' for k, v in self.received.items()) + ')')
        return dict(self.received)

    def destroy_node(self):
        """Close the bag, then destroy the node."""
        intra.release(self)
        self.close()
        super().destroy_node()


def record(out, topics=None, duration=None, custom_data=None, args=None, compression='zstd',
           max_bag_size=0, max_bag_duration=0.0, use_sim_time=False, stop=None):
    """
    Record until SIGINT/SIGTERM, ``duration`` seconds or ``stop()`` is true; return counts.

    This is ``mrac record``: it runs its own rclpy context. Raises RecorderError.
    """
    context = rclpy.Context()
    rclpy.init(args=args, context=context,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    stopped = []
    previous = {}
    if threading.current_thread() is threading.main_thread():
        previous = {s: signal.signal(s, lambda *_: stopped.append(1))
                    for s in (signal.SIGINT, signal.SIGTERM)}
    node = None
    executor = None
    try:
        overrides = [Parameter('compression', value=compression),
                     Parameter('max_bag_size', value=int(max_bag_size)),
                     Parameter('max_bag_duration', value=float(max_bag_duration)),
                     Parameter('use_sim_time', value=bool(use_sim_time))]
        node = RecorderNode(out=out, topics=topics, custom_data=custom_data, context=context,
                            parameter_overrides=overrides)
        executor = make_executor(context)
        executor.add_node(node)
        deadline = None if duration is None else time.monotonic() + duration
        while not stopped and (deadline is None or time.monotonic() < deadline) and not (
                stop and stop()):
            executor.spin_once(timeout_sec=0.05)
        _drain(executor)
        return node.close()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        if node is not None:
            node.destroy_node()
        if executor is not None:
            executor.shutdown(timeout_sec=1.0)
        context.try_shutdown()


def _drain(executor, drain_time=0.3):
    """Spin for up to ``drain_time`` seconds to take what is still queued."""
    end = time.monotonic() + drain_time
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.02)


def _record(stack):
    """Record until SIGINT/SIGTERM (the body of :func:`main`)."""
    # the bag is opened now: from here a signal must not cut its writing short
    process.quiet()
    executor = make_executor()
    stack.callback(executor.shutdown, timeout_sec=1.0)
    node = RecorderNode(stop=process.requested)
    stack.callback(node.destroy_node)
    executor.add_node(node)
    while not process.requested() and rclpy.ok():
        executor.spin_once(timeout_sec=0.05)
    _drain(executor)
    node.close()


def main(args=None):
    """
    Run the recorder as a process; exit 0 on SIGINT/SIGTERM, 2 on a bad configuration.

    Stopped while it waits for its topics is not an error: exit 0 and no message.
    """
    return run_main('recorder', _record,
                    (RecorderError, ParameterException, ValueError, TypeError), args)


if __name__ == '__main__':
    sys.exit(main())
