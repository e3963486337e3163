"""
The plant's sensor topics of one stamp, assembled into complete samples handed on in order.

Design note. Stamps are integer nanoseconds on the plant's sample grid (``topics.SampleClock``),
so a node's t_k is bit-equal to the offline runner's and a message's sample index is exact.
Two time modes, one code path. *Lockstep*: a sample is handed on only when every input of that
stamp has arrived; nothing is held, so the run is deterministic. *Real time*: the same, except
that when the plant's next sample is complete while an older one still misses a secondary
input (fc, estimate), the older one goes on with the last value of that input (zero-order
hold) and the late input is counted. A stamp far beyond the last sample is implausible
(rejected, counted), a plant stamp back at the start is a new run, and consistent jumps are
followed (:class:`SampleAssembler`).
"""

import math

from mr_adaptive_control import topics as T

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
