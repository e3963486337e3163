"""
One time base per bag, and a log time per sample (what Foxglove and PlotJuggler plot against).

Every message's header stamp, log time and publish time are read back with independent readers
(``mcap`` for the record times, ``rosbags`` for the stamps): in a lockstep bag all are simulated
time, the log times never decrease in file order and each is within one period of its header
stamp, so a 1 kHz topic has a distinct log time per sample; in a real-time bag log and publish
time are the receipt time. ``LogTimeline`` (the recorder's rule) is checked on its own too.
"""

import glob
import os

import pytest

from mr_adaptive_control import cli
from mr_adaptive_control import shipped_bags as shipped
from mr_adaptive_control.bag.samples import cdr_message
from mr_adaptive_control.nodes.recorder import LogTimeline, REORDER_NS, STAMP_TRUST_NS

BAGS = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'bags')
MS = 1_000_000
#: The graph's sample period, and each slower topic's own (clock_period, diagnostics_period).
PERIOD_NS = {'/clock': 10 * MS, '/diagnostics': 1000 * MS}
SAMPLE_NS = MS


def _records(path):
    """Return [(topic, log_time, publish_time, header stamp or None)] in file order."""
    from mcap.reader import make_reader
    from rosbags.typesys import get_typestore, Stores
    store = get_typestore(Stores.ROS2_JAZZY)
    rows = []
    for name in sorted(glob.glob(os.path.join(str(path), '*.mcap'))):
        with open(name, 'rb') as stream:
            for schema, channel, message in make_reader(stream).iter_messages(
                    log_time_order=False):
                msg = store.deserialize_cdr(message.data, schema.name)
                header = getattr(msg, 'header', None)
                stamp = header.stamp if header is not None else getattr(msg, 'clock', None)
                ns = None if stamp is None else stamp.sec * 10**9 + stamp.nanosec
                rows.append((channel.topic, message.log_time, message.publish_time, ns))
    return rows


def _lockstep_problems(path, seconds):
    """Return what breaks one simulated time base and a log time per sample, as lines."""
    rows = _records(path)
    assert len(rows) > 1000
    problems = []
    end = int((seconds + 1.0) * 1e9)
    outside = [r for r in rows if not all(0 <= t <= end for t in r[1:] if t is not None)]
    if outside:
        problems.append(f'{len(outside)} messages with a time outside 0..{end / 1e9} s, '
                        f'first {outside[0]}')
    back = [(a, b) for a, b in zip(rows, rows[1:]) if b[1] < a[1]]
    if back:
        problems.append(f'{len(back)} log times go back in file order, first {back[0]}')
    by_topic = {}
    for topic, log, publish, stamp in rows:
        by_topic.setdefault(topic, []).append((log, publish, stamp))
    for topic, times in by_topic.items():
        period = PERIOD_NS.get(topic, SAMPLE_NS)
        off = [t for t in times if abs(t[0] - t[2]) > period or abs(t[1] - t[2]) > period]
        if off:
            problems.append(f'{topic}: {len(off)} of {len(times)} log/publish times more '
                            f'than {period / 1e6} ms from the stamp, first {off[0]}')
        if topic not in PERIOD_NS:
            distinct = len({t[0] for t in times})
            if distinct != len(times):
                problems.append(f'{topic}: {distinct} distinct log times for {len(times)} '
                                'samples')
    return problems


@pytest.mark.ros
def test_lockstep_graph_run_bag_is_all_simulated_time_with_a_log_time_per_sample(
        capsys, tmp_path):
    """`mrac simulate --graph` (1 s): stamps, log and publish times all simulated time."""
    code = cli.main(['simulate', '--graph', '--controller', 'adaptive', '--duration', '1.0',
                     '--bag', str(tmp_path), '--json'])
    capsys.readouterr()
    assert code == 0
    bag, = [p for p in glob.glob(os.path.join(str(tmp_path), '*')) if os.path.isdir(p)]
    assert any(topic == '/diagnostics' for topic, *_ in _records(bag))
    assert _lockstep_problems(bag, 1.0) == []


@pytest.mark.parametrize('name', shipped.NAMES)
def test_shipped_bag_is_all_simulated_time_with_a_log_time_per_sample(name):
    """The shipped bags: the same single time base and log time per sample."""
    seconds = shipped.SECTION_3C_SECONDS if name == shipped.SECTION_3C else shipped.SECONDS
    assert _lockstep_problems(os.path.join(BAGS, name), seconds) == []


@pytest.mark.ros
def test_real_time_recording_logs_and_publishes_at_receipt(tmp_path):
    """A real-time graph recorded: log time = publish time = wall time at receipt, in order."""
    import time
    from mr_adaptive_control.harness import Graph
    from mr_adaptive_control.nodes.recorder import RecorderNode
    with Graph(['plant', 'constant_voltage'], params={'rate_hz': 1000.0}, lockstep=False,
               collect=[]) as graph:
        recorder = graph.add_node('recorder', RecorderNode(
            out=tmp_path / 'rt', context=graph.context, use_global_arguments=False,
            start_parameter_services=False))
        begin = time.time_ns()
        graph.run(duration=0.5)
        graph.spin(0.2)
        recorder.close()
        end = time.time_ns()
    rows = _records(tmp_path / 'rt')
    data = [r for r in rows if r[0] == '/structure/state']
    assert len(data) > 100
    assert all(begin <= log <= end and publish == log for _, log, publish, _ in rows), \
        next(r for r in rows if not (begin <= r[1] <= end and r[2] == r[1]))
    assert all(b[1] >= a[1] for a, b in zip(rows, rows[1:]))


class _Clock:
    """A settable clock for LogTimeline."""

    def __init__(self, ns=0):
        self.ns = ns

    def __call__(self):
        return self.ns


def _timeline(sim, ns=0):
    clock = _Clock(ns)
    written = []
    timeline = LogTimeline(clock, sim, lambda *record: written.append(record))
    return timeline, clock, written


def _force(stamp):
    return cdr_message('geometry_msgs/msg/WrenchStamped', stamp, 0)


def test_sim_time_messages_are_written_in_sample_order_at_their_stamps():
    """Arrivals out of sample order come out sorted, log = publish = stamp, distinct."""
    timeline, clock, written = _timeline(sim=True)
    for k in (0, 2, 1, 3, 5, 4):
        timeline.put(f'/t{k % 2}', _force(k * MS), True)
    assert written == []          # nothing is REORDER_NS older than the newest sample yet
    timeline.put('/t', _force(REORDER_NS + 5 * MS), True)
    assert [(log, publish) for _, _, log, publish in written] == [(k * MS, k * MS)
                                                                  for k in range(6)]
    timeline.release()
    assert written[-1][2:] == (REORDER_NS + 5 * MS,) * 2


def test_sim_time_untrusted_stamp_and_unstamped_type_get_the_clock():
    """A stamp 100 s ahead does not move the log times of the samples after it."""
    timeline, clock, written = _timeline(sim=True, ns=7 * MS)
    timeline.put('/glitch', _force(100 * 10**9), True)
    timeline.put('/plain', b'\x00\x01\x00\x00\x01\x00\x00\x00', False)
    timeline.put('/t', _force(8 * MS), True)
    timeline.release()
    assert [(n, log, publish) for n, _, log, publish in written] == [
        ('/glitch', 7 * MS, 7 * MS), ('/plain', 7 * MS, 7 * MS), ('/t', 8 * MS, 8 * MS)]


def test_sim_time_very_late_message_is_held_and_a_restart_is_followed():
    """Later than REORDER_NS: logged at the last log time; a clock back by > 1 s: followed."""
    timeline, clock, written = _timeline(sim=True)
    late = 2 * REORDER_NS
    timeline.put('/t', _force(late), True)
    timeline.put('/t', _force(2 * late), True)
    timeline.put('/late', _force(late - MS), True)
    assert written[-1][0] == '/late' and written[-1][2:] == (late, late - MS)
    clock.ns = 3 * STAMP_TRUST_NS
    timeline.put('/t', _force(clock.ns), True)
    clock.ns = 0
    timeline.put('/t', _force(0), True)
    timeline.release()
    assert [log for _, _, log, _ in written][-2:] == [3 * STAMP_TRUST_NS, 0]


def test_sim_time_tick_writes_what_waits_when_nothing_arrives():
    """A paused or ended run: the waiting messages are written at the next quiet tick."""
    timeline, clock, written = _timeline(sim=True)
    timeline.put('/t', _force(MS), True)
    timeline.tick()
    assert written == []
    timeline.tick()
    assert len(written) == 1


def test_real_time_log_time_is_receipt_and_never_decreases():
    """Real time: log = publish = clock at receipt; a small step back is held, a big one not."""
    timeline, clock, written = _timeline(sim=False)
    for ns in (10 * MS, 9 * MS, 20 * MS, 20 * MS - 2 * STAMP_TRUST_NS):
        clock.ns = ns
        timeline.put('/t', _force(123), True)
    assert [(log, publish) for _, _, log, publish in written] == [
        (10 * MS, 10 * MS), (10 * MS, 9 * MS), (20 * MS, 20 * MS),
        (20 * MS - 2 * STAMP_TRUST_NS,) * 2]
