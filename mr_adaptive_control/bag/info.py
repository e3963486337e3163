"""
``mrac bag info``: what a bag holds, like ``ros2 bag info``, plus gaps and drops found.

Design note: ``bag_info`` streams every message once (``bag.reader``) and keeps per topic only
running numbers: count, first/last log time, the largest log-time gap, and, for stamped types,
the header-stamp intervals. A sample grid is inferred from the median stamp interval; an
interval of about k grid steps (k >= 2) counts k - 1 dropped samples, a stamp not after the
previous one counts as out of order. A topic whose intervals are mostly off that grid (fewer
than 90 % within 1 % of the median, e.g. event-driven ``/diagnostics``) has no grid and no
drops. ``format_info`` renders the dict as text.
"""

import os
import statistics

from mr_adaptive_control.bag import msgdefs
from mr_adaptive_control.bag.reader import open_bag
from mr_adaptive_control.cdr import header_stamp_ns

_MAX_INTERVALS = 200_000


class _TopicStats:
    """Running numbers of one topic."""

    def __init__(self, stamped):
        self.stamped = stamped
        self.count = 0
        self.first = None
        self.last = None
        self.max_gap = 0
        self.last_stamp = None
        self.intervals = []
        self.out_of_order = 0

    def add(self, log_time, data):
        """Account for one message."""
        self.count += 1
        if self.last is not None:
            self.max_gap = max(self.max_gap, log_time - self.last)
        else:
            self.first = log_time
        self.last = log_time
        if not self.stamped:
            return
        stamp = header_stamp_ns(data)
        if stamp is None:
            return
        if self.last_stamp is not None:
            if stamp <= self.last_stamp:
                self.out_of_order += 1
            elif len(self.intervals) < _MAX_INTERVALS:
                self.intervals.append(stamp - self.last_stamp)
        self.last_stamp = stamp

    def drops(self):
        """Return ``(sample period ns or None, samples missing)`` from the stamp intervals."""
        if len(self.intervals) < 3:
            return None, 0
        period = statistics.median(self.intervals)
        if period <= 0:
            return None, 0
        on_grid = sum(abs(i - period) <= 0.01 * period for i in self.intervals)
        if on_grid < 0.9 * len(self.intervals):
            return None, 0          # not a sampled signal (e.g. /diagnostics): no drops
        missing = 0
        for interval in self.intervals:
            steps = round(interval / period)
            if steps >= 2:
                missing += steps - 1
        return period, missing


def bag_info(path, warn=None):
    """Return a dict describing the bag at ``path`` (raises ``BagError``)."""
    bag = open_bag(path, warn=warn)
    stats = {name: _TopicStats(msgdefs.stamp_at_start(t.type) if t.type else False)
             for name, t in bag.topics.items()}
    for topic, log_time, _, data in bag.messages():
        stats[topic].add(log_time, data)
    topics = []
    for name, topic in sorted(bag.topics.items()):
        st = stats[name]
        span = (st.last - st.first) / 1e9 if st.count > 1 else 0.0
        period, missing = st.drops()
        topics.append({
            'name': name, 'type': topic.type, 'serialization_format': topic.encoding,
            'count': st.count, 'rate_hz': (st.count - 1) / span if span > 0 else 0.0,
            'max_gap_s': st.max_gap / 1e9, 'stamped': st.stamped,
            'sample_period_s': period / 1e9 if period else None,
            'dropped_samples': missing, 'out_of_order': st.out_of_order,
            'qos': topic.qos})
    duration = (bag.end_ns - bag.start_ns) / 1e9 if bag.start_ns is not None else 0.0
    return {
        'path': bag.path,
        'files': [{'path': os.path.basename(f), 'size': os.path.getsize(f)} for f in bag.files],
        'storage_identifier': 'mcap',
        'complete': bag.complete,
        'has_metadata_yaml': bag.metadata is not None,
        'start_ns': bag.start_ns, 'end_ns': bag.end_ns, 'duration_s': duration,
        'message_count': sum(t['count'] for t in topics),
        'topics': topics,
        'custom_data': dict(bag.custom_data),
        'warnings': list(bag.warnings),
    }


def _size(n):
    """Return a byte count as rosbag2 prints it (B, KiB, MiB, GiB)."""
    if n < 1024:
        return f'{n} B'
    for unit in ('KiB', 'MiB', 'GiB'):
        n /= 1024
        if n < 1024 or unit == 'GiB':
            break
    return f'{n:.1f} {unit}'


def format_info(info):
    """Return ``bag_info``'s dict as ``ros2 bag info``-like text."""
    size = sum(f['size'] for f in info['files'])
    start = info['start_ns']
    lines = [
        f"Files:             {', '.join(f['path'] for f in info['files'])}",
        f'Bag size:          {_size(size)}',
        f"Storage id:        {info['storage_identifier']}"
        + ('' if info['complete'] else ' (no summary: run `mrac bag repair`)'),
        f"Duration:          {info['duration_s']:.9f}s",
        'Start:             ' + ('-' if start is None else f'{start / 1e9:.9f}'),
        'End:               ' + ('-' if info['end_ns'] is None else f"{info['end_ns'] / 1e9:.9f}"),
        f"Messages:          {info['message_count']}",
        f"Topic information: {len(info['topics'])} topics",
    ]
    for t in info['topics']:
        line = (f"  Topic: {t['name']} | Type: {t['type']} | Count: {t['count']}"
                f" | Serialization Format: {t['serialization_format']}"
                f" | Rate: {t['rate_hz']:.1f} Hz | Max gap: {t['max_gap_s']:.4f} s")
        if t['stamped']:
            line += f" | Dropped: {t['dropped_samples']}"
            if t['out_of_order']:
                line += f" | Out of order: {t['out_of_order']}"
        lines.append(line)
    if info['custom_data']:
        lines.append('Custom data:')
        lines.extend(f'  {k}: {v}' for k, v in sorted(info['custom_data'].items()))
    lines.extend(f'Warning: {w}' for w in info['warnings'])
    return '\n'.join(lines)
