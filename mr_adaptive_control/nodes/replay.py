"""
The ``replay`` node and ``mrac replay``: publish a bag's messages with their original timing.

Design note: the bag is streamed (``bag.reader``), never loaded whole, and its bytes are published
as they are (``Publisher.publish(bytes)`` is rclpy's raw publish): no deserialisation, so any
standard type the bag holds replays bit for bit. Message i is published at wall time
``t0 + (log_i - log_first) / rate``; ``start`` skips the first seconds of the bag, ``topics``
selects, ``remap`` renames (``FROM:=TO``), ``loop`` repeats, ``clock`` publishes
``rosgraph_msgs/Clock`` with the bag's log time at ``clock_hz`` (and before every message, so a
``use_sim_time`` node never sees data ahead of its clock; the bag's own ``/clock`` is then not
replayed). Each publisher takes its QoS from the bag's ``offered_qos_profiles`` (reliable only if
every offer was, transient-local likewise) with a deep queue. Topics whose type is not installed
or whose encoding is not ``cdr`` are skipped with a warning. ``wait_for_subscribers`` waits (up
to that many seconds) for every publisher to be matched before the first message, and the end
waits for reliable subscribers to acknowledge, so a short replay is not lost in discovery.

``pace_topic`` makes the replay lockstep: before the messages of the next header stamp it waits
(up to ``pace_timeout`` s, then warns) until the consumer has published that topic stamped with the
previous one, e.g. ``/damper/estimate`` for a fresh ``damper_identifier``: deterministic whatever
the load, as fast as the consumer goes (``rate`` is then ignored).

Errors are ``ReplayError``/``BagError`` with one line; the executable prints it and exits 2.
"""

import signal
import sys
import threading
import time

import rclpy
from rclpy.duration import Duration
from rclpy.exceptions import ParameterException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from mr_adaptive_control import params
from mr_adaptive_control import topics as contract
from mr_adaptive_control.bag import msgdefs
from mr_adaptive_control.bag.reader import BagError, open_bag
from mr_adaptive_control.cdr import header_stamp_ns
from mr_adaptive_control.nodes import parameters, process
from mr_adaptive_control.nodes.recorder import message_class, RecorderError
from mr_adaptive_control.nodes.runner import make_executor, run_main

REPLAY_DEPTH = 1000
CLOCK_TOPIC = '/clock'


class ReplayError(RuntimeError):
    """Replay settings that cannot work (bad rate, nothing to replay)."""


def parse_remaps(items):
    """Return ``{from: to}`` from ``['FROM:=TO', ...]``; raise ReplayError on a bad item."""
    remap = {}
    for item in items or ():
        if not item:
            continue
        source, sep, target = item.partition(':=')
        if not sep or not source or not target:
            raise ReplayError(f'bad remap {item!r} (expected FROM:=TO)')
        remap[source] = target
    return remap


def qos_from_offers(offers):
    """Return the publisher QoSProfile for a bag topic's ``offered_qos_profiles`` dicts."""
    reliable = bool(offers) and all(o.get('reliability') == 'reliable' for o in offers)
    latched = bool(offers) and all(o.get('durability') == 'transient_local' for o in offers)
    if not offers:
        reliable = True
    depth = max([int(o.get('depth') or 0) for o in offers] + [REPLAY_DEPTH])
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)


class _Pacer:
    """Lockstep replay: wait for a consumer's output stamped t before the sample after t."""

    def __init__(self, node, topic, timeout, warn):
        known = {t.name: t for t in contract.CONTRACT}.get(topic)
        if known is None:
            raise ReplayError(f'pace_topic {topic} is not a topic of the contract')
        if not timeout > 0:
            raise ReplayError(f'pace_timeout must be > 0, got {timeout}')
        self.topic = topic
        self.timeout = float(timeout)
        self.warn = warn
        self.latest = None
        self.timeouts = 0
        node.create_subscription(message_class(known.type), topic, self._on_message,
                                 QoSProfile(depth=REPLAY_DEPTH), raw=True)
        self.executor = make_executor(node.context)
        self.executor.add_node(node)

    def _on_message(self, data):
        stamp = header_stamp_ns(data)
        if stamp is not None and (self.latest is None or stamp > self.latest):
            self.latest = stamp

    def wait(self, stamp, stopped):
        """Spin until the pace topic reached ``stamp`` (at most ``timeout`` s, then warn)."""
        end = time.monotonic() + self.timeout
        while (self.latest is None or self.latest < stamp) and not stopped.is_set():
            if time.monotonic() > end:
                self.timeouts += 1
                if self.timeouts == 1:
                    self.warn(f'pace: no {self.topic} stamped {stamp} within {self.timeout} s;'
                              ' going on (further timeouts counted)')
                return
            self.executor.spin_once(timeout_sec=0.005)


class Player:
    """Publish a bag on ``node``; ``run()`` plays it and returns ``{output topic: count}``."""

    def __init__(self, node, bag_path, rate=1.0, start=0.0, topics=None, remap=None,
                 loop=False, clock=False, clock_hz=100.0, wait_for_subscribers=0.0,
                 warn=None, pace_topic=None, pace_timeout=2.0):
        """Open the bag and create the publishers; raise ReplayError or BagError."""
        if not rate > 0:
            raise ReplayError(f'rate must be > 0, got {rate}')
        if start < 0:
            raise ReplayError(f'start must be >= 0, got {start}')
        if clock and not clock_hz > 0:
            raise ReplayError(f'clock_hz must be > 0, got {clock_hz}')
        self.node = node
        self.warn = warn or (lambda text: node.get_logger().warning(text))
        self.bag = open_bag(bag_path, warn=self.warn)
        self.rate = float(rate)
        self.start = float(start)
        self.loop = bool(loop)
        self.clock_period = int(1e9 / clock_hz) if clock else 0
        self.wait_for_subscribers = float(wait_for_subscribers)
        remap = dict(remap or {})
        wanted = set(topics) if topics else None
        if wanted:
            for name in sorted(wanted - set(self.bag.topics)):
                self.warn(f'topic {name} is not in the bag')
        self.publishers = {}
        self.output = {}
        self.stamped = {}
        for name, info in sorted(self.bag.topics.items()):
            if wanted is not None and name not in wanted:
                continue
            if clock and name == CLOCK_TOPIC:
                continue
            if info.encoding != 'cdr':
                self.warn(f'skipping {name}: encoding {info.encoding!r} is not cdr')
                continue
            try:
                cls = message_class(info.type)
            except RecorderError:
                self.warn(f'skipping {name}: type {info.type or "(none)"} is not installed')
                continue
            target = remap.get(name, name)
            self.publishers[name] = node.create_publisher(cls, target, qos_from_offers(info.qos))
            self.output[name] = target
            self.stamped[name] = msgdefs.stamp_at_start(info.type)
        if not self.publishers:
            raise ReplayError(f'{self.bag.path}: nothing to replay (no selected topic'
                              ' of an installed type)')
        self.clock_pub = None
        if clock:
            self.clock_pub = node.create_publisher(
                Clock, remap.get(CLOCK_TOPIC, CLOCK_TOPIC), QoSProfile(depth=10))
        self.counts = {self.output[n]: 0 for n in self.publishers}
        self.pacer = _Pacer(node, pace_topic, pace_timeout, self.warn) if pace_topic else None
        self._stopped = False
        self._wake = threading.Event()

    def stop(self):
        """Ask ``run`` to return before the next message (a wait for the next one ends)."""
        self._stopped = True
        self._wake.set()

    def _publish_clock(self, stamp_ns):
        """Publish ``/clock`` = ``stamp_ns``."""
        msg = Clock()
        msg.clock.sec, msg.clock.nanosec = divmod(int(stamp_ns), 1_000_000_000)
        self.clock_pub.publish(msg)

    def _wait_matched(self):
        """Wait until every publisher has a subscriber, at most ``wait_for_subscribers`` s."""
        deadline = time.monotonic() + self.wait_for_subscribers
        while time.monotonic() < deadline and not self._stopped:
            if all(p.get_subscription_count() > 0 for p in self.publishers.values()):
                time.sleep(0.2)  # let the subscribers' side of discovery settle too
                return
            time.sleep(0.01)

    def run(self):
        """Play the bag (forever with ``loop``, until ``stop()``); return the counts."""
        if self.wait_for_subscribers > 0:
            self._wait_matched()
        first = self.bag.start_ns
        if first is None:
            self.warn(f'{self.bag.path} holds no message')
            return self.counts
        begin = first + int(self.start * 1e9)
        names = set(self.publishers)
        while not self._stopped:
            played = self._play_once(begin, names)
            if not self.loop or not played:
                break
        if not self._stopped:
            self._settle()
        return self.counts

    def _play_once(self, begin, names):
        """Play from bag time ``begin`` once; return the number of messages published."""
        t0 = time.monotonic()
        rate = self.rate
        last_clock = None
        played = 0
        group = None
        pacer = self.pacer
        for topic, log_time, _, data in self.bag.messages(names, start_ns=begin):
            if self._stopped:
                break
            if pacer is not None:
                # by header stamp: a real-time bag's publish time is the receipt time
                stamp = header_stamp_ns(data) if self.stamped[topic] else group
                if group is not None and stamp > group:
                    pacer.wait(group, self._wake)
                group = stamp
                if self.clock_pub is not None and (last_clock is None or log_time > last_clock):
                    self._publish_clock(log_time)
                    last_clock = log_time
            else:
                due = t0 + (log_time - begin) / 1e9 / rate
                if self.clock_pub is not None:
                    last_clock = self._clock_until(last_clock, log_time, begin, t0, due)
                delay = due - time.monotonic()
                if delay > 0:
                    self._wake.wait(delay)
            self.publishers[topic].publish(bytes(data))
            self.counts[self.output[topic]] += 1
            played += 1
        if pacer is not None and group is not None:
            pacer.wait(group, self._wake)
        return played

    def _clock_until(self, last_clock, log_time, begin, t0, due):
        """Publish the clock ticks due before ``log_time``; return the last clock published."""
        if last_clock is None:
            self._publish_clock(begin)
            last_clock = begin
        tick = last_clock + self.clock_period
        while tick < log_time and not self._stopped:
            delay = t0 + (tick - begin) / 1e9 / self.rate - time.monotonic()
            if delay > 0:
                self._wake.wait(delay)
            self._publish_clock(tick)
            last_clock = tick
            tick += self.clock_period
        if log_time > last_clock:
            delay = due - time.monotonic()
            if delay > 0:
                self._wake.wait(delay)
            self._publish_clock(log_time)
            last_clock = log_time
        return last_clock

    def _settle(self, timeout=2.0):
        """Wait (bounded) for reliable subscribers to acknowledge what was published."""
        for publisher in self.publishers.values():
            try:
                publisher.wait_for_all_acked(Duration(seconds=timeout))
            except Exception:  # noqa: B902 - not every rmw supports it; best effort
                pass


def replay(bag_path, rate=1.0, start=0.0, topics=None, remap=None, loop=False, clock=False,
           clock_hz=100.0, wait_for_subscribers=0.0, args=None, warn=None, pace_topic=None,
           pace_timeout=2.0):
    """
    Replay ``bag_path`` in a fresh rclpy context (``mrac replay``); return the counts.

    ``remap`` is ``{from: to}`` or a list of ``FROM:=TO``. SIGINT/SIGTERM stop it. Raises
    ReplayError or BagError with one line. Runs in any thread (signals only in the main one).
    """
    if isinstance(remap, (list, tuple)):
        remap = parse_remaps(remap)
    context = rclpy.Context()
    rclpy.init(args=args, context=context,
               signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
    node = rclpy.create_node('replay', context=context)
    player = None
    previous = {}
    try:
        player = Player(node, bag_path, rate=rate, start=start, topics=topics, remap=remap,
                        loop=loop, clock=clock, clock_hz=clock_hz,
                        wait_for_subscribers=wait_for_subscribers, warn=warn,
                        pace_topic=pace_topic, pace_timeout=pace_timeout)
        if threading.current_thread() is threading.main_thread():
            previous = {s: signal.signal(s, lambda *_: player.stop())
                        for s in (signal.SIGINT, signal.SIGTERM)}
        return player.run()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        node.destroy_node()
        context.try_shutdown()


def _replay(stack):
    """Replay the bag of the ROS parameters (the body of :func:`main`)."""
    node = rclpy.create_node('replay')
    stack.callback(node.destroy_node)
    values = parameters.declare(node, params.NODES['replay'])
    if not values['bag']:
        raise ReplayError('parameter bag (the bag to replay) is required')
    player = Player(
        node, values['bag'], rate=values['rate'], start=values['start'],
        topics=[t for t in values['topics'] if t] or None,
        remap=parse_remaps(values['remap']), loop=values['loop'], clock=values['clock'],
        clock_hz=values['clock_hz'], wait_for_subscribers=values['wait_for_subscribers'],
        pace_topic=values['pace_topic'] or None, pace_timeout=values['pace_timeout'],
        warn=lambda text: print(f'replay: warning: {text}', file=sys.stderr))
    process.quiet(on_stop=player.stop)
    counts = player.run()
    node.get_logger().info(f'replayed {sum(counts.values())} messages')


def main(args=None):
    """Run ``replay`` with ROS parameters (bag, rate, start, topics, remap, loop, clock...)."""
    return run_main('replay', _replay, (ReplayError, BagError, RecorderError,
                                        ParameterException, ValueError, TypeError), args)


if __name__ == '__main__':
    sys.exit(main())
