"""
Intra-process delivery of the contract topics between nodes composed in one process.

rclcpp composes nodes with intra-process communication; rclpy has none, so a message between
two nodes of one process costs a DDS write and a take (about 10 us each here). This module
gives the package's nodes the same shortcut: a publisher made by :func:`publisher` hands its
messages straight to the callbacks of the same context's subscriptions made by
:func:`subscribe` on the same topic, and writes to DDS only when a reader outside this
registry (another process, a typed subscription, a tool) is matched. A message sent with
:func:`publish_value` goes as its decoded value (stamp, value) to the subscriptions that take
values, as rclcpp hands over the message itself: it is serialised only for a subscription
that takes raw bytes or for DDS, and the value is the one decoding those bytes would give.

Delivery stays asynchronous, as over DDS: :meth:`LocalPublisher.publish` queues the bytes and
wakes the executor with one tiny message on a hidden per-node topic (the EventsExecutor has no
guard conditions, and a re-armed zero-period timer starves its other timers); that callback
delivers the queue in publishing order, each callback after the previous one returned, for
at most :data:`DRAIN_BUDGET_S` of wall time before it yields to the executor (a lockstep
graph would otherwise run inside one callback). One wake serves every message queued before
it is handled, so a sample's fan-out costs one DDS round trip instead of one per message.
A node gets its wake topic when a topic it subscribes to first has a publisher in this
process too (whichever of the two is made second makes it, so it exists before the first
message on that route): a process whose nodes exchange nothing locally, a node alone in its
process for one, has no hidden topic.
Callbacks made here (:func:`subscribe`, :func:`timer`) need no wake at all: what they publish
is delivered as soon as they return, in the same executor turn (a real-time sample goes from
the plant's timer through the controllers back to the plant without waiting in between).
Each subscription keeps at most its QoS depth of undelivered messages (keep-last). A
subscription also keeps its DDS reader, for publishers in other processes; the DDS copy of a
message it already got here is recognised by its bytes and dropped.

Limits: a publisher counts matched DDS readers beyond its local subscriptions as readers
elsewhere, so while a local subscription's own reader is still being discovered (start-up),
a reader elsewhere may miss messages, as it would miss them before its own discovery; it
reads that count once per drain or delivering callback, so a reader matched during one (at
most :data:`DRAIN_BUDGET_S`) gets the messages from the next one on; a lockstep graph
paces itself on its controllers only, so a slow reader elsewhere (another process) must
keep up or lose messages to its keep-last queue.

``intra_process: false`` (a shared parameter) turns the shortcut off for a node.
"""

import collections
import itertools
import os
import time
import weakref

from rclpy.qos import HistoryPolicy, QoSProfile
from std_msgs.msg import Empty

#: Wall seconds one delivery callback may run before it yields to the executor.
DRAIN_BUDGET_S = 0.002
#: DDS copies remembered per subscription: more than one drain's worth of messages in flight.
_EXPECTED = 4096

_BUSES = weakref.WeakKeyDictionary()   # rclpy Context -> _Bus
_WAKE_QOS = QoSProfile(depth=1)
_WAKE_TOPICS = itertools.count()     # one wake topic per node, unique in the process
_EMPTY_CDR = b'\x00\x01\x00\x00\x00\x00\x00\x00'


class _Waker:
    """A node's hidden wake topic: publishing to it makes the executor call ``drain``."""

    def __init__(self, node, drain):
        name = f'/_mrac_intra/wake_{os.getpid()}_{next(_WAKE_TOPICS)}'
        self.pub = node.create_publisher(Empty, name, _WAKE_QOS)
        self.sub = node.create_subscription(Empty, name, lambda _: drain(), _WAKE_QOS,
                                            raw=True)

    def trigger(self):
        self.pub.publish(_EMPTY_CDR)


class _Bus:
    """The registry and the delivery queue of one rclpy context."""

    def __init__(self):
        self.subscriptions = {}          # resolved topic -> [LocalSubscription]
        # resolved topics with a LocalPublisher (never forgotten: at worst a wake topic made
        # for a publisher that is gone, never a local route without one)
        self.published = set()
        self.queue = collections.deque()
        self.wakers = {}                 # node -> _Waker
        self.armed = None                # the waker whose wake is in flight
        self.draining = False
        self.in_callback = False         # a callback of :func:`delivering` is running
        self.pushed = 0                  # messages ever queued
        self.turn = 0                    # drains and delivering callbacks ever started

    def route(self, topic_name):
        """Give the local subscriptions of ``topic_name`` their wake once it has a publisher."""
        if topic_name not in self.published:
            return
        for sub in self.subscriptions.get(topic_name, ()):
            if sub.wake is None:
                if sub.node not in self.wakers:
                    self.wakers[sub.node] = _Waker(sub.node, self.drain)
                sub.wake = self.wakers[sub.node]

    def arm(self, subscription):
        # a drain or a delivering callback running now takes what is queued when it ends
        if self.armed is None and not self.draining and not self.in_callback:
            self.armed = subscription.wake
            self.armed.trigger()

    def drain(self):
        """Deliver queued messages in order, for at most DRAIN_BUDGET_S."""
        self.armed = None
        self.draining = True
        self.turn += 1
        queue = self.queue
        end = time.monotonic() + DRAIN_BUDGET_S
        try:
            while queue:
                sub = queue.popleft()
                if not sub.pending or sub.closed:
                    continue
                item = sub.pending.popleft()
                if item.__class__ is bytes:
                    sub.callback(item)
                else:
                    sub.take(*item)
                if time.monotonic() > end:
                    break
        finally:
            self.draining = False
            self.arm_backlog()

    def arm_backlog(self):
        """Arm the wake for what is still queued (through a live subscription's node)."""
        if self.armed is None:
            live = next((s for s in self.queue if not s.closed), None)
            if live is not None:
                self.arm(live)


class LocalSubscription:
    """
    One raw callback registered for intra-process delivery (see :func:`subscribe`).

    ``take(stamp ns, value)``, if given, receives the messages sent as values
    (:meth:`LocalPublisher.publish_value`); ``callback(data)`` everything else.
    """

    def __init__(self, bus, node, callback, depth, take=None):
        self.bus = bus
        self.node = node
        self.callback = callback
        self.take = take
        self.pending = collections.deque(maxlen=depth)
        self.expected = collections.OrderedDict()
        self.closed = False
        self.wake = None                 # the node's _Waker, once a local publisher exists

    def push(self, item):
        self.pending.append(item)
        self.bus.queue.append(self)
        self.bus.pushed += 1
        self.bus.arm(self)

    def expect(self, data):
        """Remember that the DDS copy of ``data`` will come and must be dropped."""
        self.expected[data] = None
        if len(self.expected) > _EXPECTED:
            self.expected.popitem(last=False)

    def from_dds(self, data):
        """DDS callback: deliver unless it is the copy of a message delivered here."""
        if self.closed:
            return
        if self.expected and data in self.expected:     # (hashing costs only then)
            del self.expected[data]
            return
        self.callback(data)


class LocalPublisher:
    """A contract publisher that delivers to this process's subscriptions directly."""

    def __init__(self, bus, publisher):
        self.bus = bus
        self.dds = publisher
        self.topic_name = publisher.topic_name
        self._local = bus.subscriptions.setdefault(self.topic_name, [])
        bus.published.add(self.topic_name)
        bus.route(self.topic_name)
        #: messages also written to DDS (for readers outside the registry)
        self.dds_writes = 0
        self._readers = (-1, 0)          # (bus turn, matched DDS readers then)

    def _elsewhere(self):
        """
        Return whether a DDS reader outside the registry is matched.

        The DDS readers of local subscriptions are matched too, so only a count beyond them
        is (a volatile topic's message reaches only readers matched now: none, no write; a
        DDS write costs 20-40 us, and a graph has topics nobody reads, e.g. in bench). Read
        once per drain or delivering callback: rclpy's count costs 1 us a call.
        """
        bus = self.bus
        if bus.draining or bus.in_callback:
            turn, count = self._readers
            if turn != bus.turn:
                count = self.dds.get_subscription_count()
                self._readers = (bus.turn, count)
        else:
            count = self.dds.get_subscription_count()
        return count > len(self._local)

    def publish(self, data):
        """Send CDR ``data`` (bytes) to local subscriptions, and to DDS if anyone else reads."""
        local = self._local
        for sub in local:
            sub.push(data)
        if self._elsewhere():
            for sub in local:
                sub.expect(data)
            self.dds_writes += 1
            self.dds.publish(data)

    def publish_value(self, ns, value, encode):
        """
        Send the message whose decoded value is ``value`` stamped ``ns`` (see the module doc).

        ``encode(ns, value)`` returns its CDR bytes, called only if a subscription takes bytes
        or a DDS reader elsewhere is matched.
        """
        data = None
        local = self._local
        for sub in local:
            if sub.take is not None:
                sub.push((ns, value))
            else:
                if data is None:
                    data = encode(ns, value)
                sub.push(data)
        if self._elsewhere():
            if data is None:
                data = encode(ns, value)
            for sub in local:
                sub.expect(data)
            self.dds_writes += 1
            self.dds.publish(data)

    def get_subscription_count(self):
        """Return the matched DDS readers (local ones included once their reader matched)."""
        return self.dds.get_subscription_count()


def _bus(node):
    return _BUSES.setdefault(node.context, _Bus())


def enabled(node):
    """Whether ``node`` uses intra-process delivery (unless its ``intra_process`` is false)."""
    return (not node.has_parameter('intra_process')
            or bool(node.get_parameter('intra_process').value))


def delivering(node, callback):
    """
    Return ``callback`` wrapped to deliver what it published as soon as it returns.

    Without intra-process delivery for ``node``, ``callback`` itself.
    """
    if not enabled(node):
        return callback
    bus = _bus(node)

    def wrapped(*args):
        if bus.in_callback or bus.draining:
            return callback(*args)
        bus.in_callback = True
        bus.turn += 1
        pushed = bus.pushed
        try:
            return callback(*args)
        finally:
            bus.in_callback = False
            # only for what this callback published: a backlog left by a drain's budget
            # waits for its wake, behind the DDS events queued meanwhile (fairness)
            if bus.pushed != pushed:
                bus.drain()
            else:
                bus.arm_backlog()
    return wrapped


def timer(node, period, callback, clock):
    """Create a timer of ``node`` whose callback's publications are delivered at its end."""
    return node.create_timer(period, delivering(node, callback), clock=clock)


def publisher(node, msg_class, name, qos):
    """Create a publisher of raw CDR bytes on ``name`` (a :class:`LocalPublisher` if enabled)."""
    pub = node.create_publisher(msg_class, name, qos)
    return LocalPublisher(_bus(node), pub) if enabled(node) else pub


def publish_value(pub, ns, value, encode):
    """Publish the message of decoded ``value`` stamped ``ns`` on ``pub`` (local or rclpy)."""
    if pub.__class__ is LocalPublisher:
        pub.publish_value(ns, value, encode)
    else:
        pub.publish(encode(ns, value))


def subscribe(node, msg_class, name, callback, qos, take=None):
    """
    Subscribe ``callback(data: bytes)`` to ``name``; return the rclpy subscription.

    With intra-process delivery enabled, messages of this process's :class:`LocalPublisher`
    come through the registry (those sent as values to ``take(stamp ns, value)``, if given)
    and the rest through DDS.
    """
    if not enabled(node):
        return node.create_subscription(msg_class, name, callback, qos, raw=True)
    bus = _bus(node)
    depth = None if qos.history == HistoryPolicy.KEEP_ALL else max(1, qos.depth)
    local = LocalSubscription(bus, node, callback, depth, take)
    sub = node.create_subscription(msg_class, name, delivering(node, local.from_dds), qos,
                                   raw=True)
    bus.subscriptions.setdefault(sub.topic_name, []).append(local)
    bus.route(sub.topic_name)
    return sub


def release(node):
    """Unregister ``node``'s subscriptions (call before destroying it)."""
    bus = _BUSES.get(node.context)
    if bus is None:
        return
    for subs in bus.subscriptions.values():
        for sub in [s for s in subs if s.node is node]:
            sub.closed = True
            subs.remove(sub)
            if sub.wake is not None and bus.armed is sub.wake:
                bus.armed = None
    waker = bus.wakers.pop(node, None)
    if waker is not None:                   # a configure after a cleanup makes a new one
        node.destroy_publisher(waker.pub)
        node.destroy_subscription(waker.sub)
    if all(s.closed for s in bus.queue):
        bus.queue.clear()
    bus.arm_backlog()
