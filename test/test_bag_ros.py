"""
Recorder and replay with live ROS: SIGINT/SIGKILL, round trip, foreign bags, bad bags, rate.

The recorder runs as a separate process (``python -m mr_adaptive_control.nodes.recorder``, what
the ``recorder`` executable runs); publishers and the replay run in the test process, each in
its own rclpy context. Published bytes come from rosbags' CDR encoder, so what the bag holds is
compared byte for byte with what went on the wire. Every wait is bounded.
"""

import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time

import pytest

from mr_adaptive_control import topics as contract
from mr_adaptive_control.bag.msgdefs import typestore
from mr_adaptive_control.bag.reader import open_bag
from mr_adaptive_control.bag.repair import repair
from mr_adaptive_control.bag.samples import cdr_message, write_synthetic_bag

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VENV_PY = os.path.join(REPO, '.venv', 'bin', 'python')
PYTHON = VENV_PY if os.path.exists(VENV_PY) else sys.executable
START = 1_700_000_000 * 10**9

pytestmark = pytest.mark.ros


def _env():
    """Return the subprocess environment: this repo first on PYTHONPATH, localhost DDS."""
    env = dict(os.environ)
    env['PYTHONPATH'] = REPO + os.pathsep + env.get('PYTHONPATH', '')
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    env['PYTHONUNBUFFERED'] = '1'
    return env


def _start(module, *params):
    """Start ``python -m module --ros-args -p ...``; return the Popen."""
    cmd = [PYTHON, '-m', module, '--ros-args']
    for param in params:
        cmd += ['-p', param]
    return subprocess.Popen(cmd, env=_env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def _finish(proc, sig=signal.SIGINT, timeout=20.0):
    """Send ``sig`` to ``proc`` and return ``(returncode, stdout, stderr)`` (killed if stuck)."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, err = proc.communicate(timeout=5)
    return proc.returncode, out, err


class _Publishers:
    """Raw publishers of contract topics in their own rclpy context."""

    def __init__(self, names, depth=1000):
        import rclpy
        from rclpy.qos import QoSProfile
        from mr_adaptive_control.nodes.recorder import message_class
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('bag_test_publisher', context=self.context)
        self.topics = [t for t in contract.CONTRACT if t.name in names]
        self.pubs = {}
        for topic in self.topics:
            qos = QoSProfile(history=topic.qos.history, depth=max(depth, topic.qos.depth),
                             reliability=topic.qos.reliability,
                             durability=topic.qos.durability)
            self.pubs[topic.name] = self.node.create_publisher(
                message_class(topic.type), topic.name, qos)
        self.sent = {t.name: [] for t in self.topics}

    def wait_matched(self, timeout=20.0, names=None):
        """Wait until every publisher (of ``names``) has a subscriber; return whether it has."""
        deadline = time.monotonic() + timeout
        pubs = [p for n, p in self.pubs.items() if names is None or n in names]
        while time.monotonic() < deadline:
            if all(p.get_subscription_count() > 0 for p in pubs):
                time.sleep(0.3)
                return True
            time.sleep(0.02)
        return False

    def publish(self, name, data, keep=True):
        """Publish raw ``data`` on ``name``."""
        self.pubs[name].publish(data)
        if keep:
            self.sent[name].append(data)

    def close(self):
        """Destroy the node and the context."""
        self.node.destroy_node()
        self.context.try_shutdown()


def _payloads(path):
    """Return ``{topic: [bytes, ...]}`` of a bag."""
    out = {}
    for topic, _, _, data in open_bag(path).messages():
        out.setdefault(topic, []).append(bytes(data))
    return out


@pytest.mark.parametrize('sig', [signal.SIGINT, signal.SIGTERM])
def test_recorder_stops_with_every_message_decoded(tmp_path, sig):
    """SIGINT/SIGTERM: the bag holds every message published, decoded by rosbags, same bytes."""
    from rosbags.highlevel import AnyReader
    out = tmp_path / 'run'
    names = [t.name for t in contract.CONTRACT]
    pubs = _Publishers(names)
    rec = _start('mr_adaptive_control.nodes.recorder', f'out:={out}')
    try:
        assert pubs.wait_matched(), 'recorder did not subscribe'
        for k in range(400):
            stamp = START + k * 10**6
            for topic in pubs.topics:
                pubs.publish(topic.name, cdr_message(topic.type, stamp, k))
            time.sleep(0.002)
        time.sleep(0.5)
        code, _, err = _finish(rec, sig=sig)
    finally:
        pubs.close()
        if rec.poll() is None:
            rec.kill()
    assert code == 0, err
    assert _payloads(out) == pubs.sent
    decoded = {}
    with AnyReader([Path(out)]) as reader:
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            decoded[connection.topic] = decoded.get(connection.topic, 0) + 1
    assert decoded == {name: len(v) for name, v in pubs.sent.items()}
    assert open_bag(out).custom_data['mr_adaptive_control.version']


def test_recorder_sigkill_readable_to_last_second(tmp_path):
    """SIGKILL while recording: after repair the bag holds all but at most the last second."""
    out = tmp_path / 'killed'
    names = ['/damper/force', '/structure/state']
    pubs = _Publishers(names)
    rec = _start('mr_adaptive_control.nodes.recorder', f'out:={out}',
                 'topics:=[/damper/force,/structure/state]')
    try:
        assert pubs.wait_matched(), 'recorder did not subscribe'
        end = time.monotonic() + 3.0
        k = 0
        while time.monotonic() < end:
            stamp = time.time_ns()
            for topic in pubs.topics:
                pubs.publish(topic.name, cdr_message(topic.type, stamp, k), keep=False)
            k += 1
            time.sleep(0.001)
        killed_at = time.time_ns()
        rec.send_signal(signal.SIGKILL)
        rec.communicate(timeout=10)
    finally:
        pubs.close()
        if rec.poll() is None:
            rec.kill()
    fixed = repair(out)
    bag = open_bag(fixed)
    assert bag.complete
    last = max(pt for _, _, pt, _ in bag.messages())
    print(f'SIGKILL: the repaired bag ends {(killed_at - last) / 1e9:.3f} s before the kill')
    assert killed_at - last <= 1.0e9, f'lost {(killed_at - last) / 1e9:.3f} s'
    assert bag.topics['/damper/force'].count > 500


def test_replay_round_trip_identical(tmp_path):
    """Record -> replay -> record gives the same payloads on every topic, original timing."""
    from mr_adaptive_control.nodes.replay import replay
    first = tmp_path / 'first'
    write_synthetic_bag(first, duration=1.0, rate_hz=200, start_ns=START)
    second = tmp_path / 'second'
    rec = _start('mr_adaptive_control.nodes.recorder', f'out:={second}')
    try:
        t0 = time.monotonic()
        counts = replay(str(first), rate=2.0, wait_for_subscribers=20.0)
        took = time.monotonic() - t0
        time.sleep(0.5)
        code, _, err = _finish(rec)
    finally:
        if rec.poll() is None:
            rec.kill()
    assert code == 0, err
    assert sum(counts.values()) == 200 * len(contract.CONTRACT)
    assert _payloads(second) == _payloads(first)
    bag = open_bag(second)
    span = (bag.end_ns - bag.start_ns) / 1e9  # receipt times: loose (scheduling jitter)
    assert 0.2 < span < 1.0 and 0.49 < took < 25.0


def test_rosbags_bag_with_extra_topics_replays(tmp_path):
    """A rosbags-written MCAP bag replays; other standard types pass, unknown types skip."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from mr_adaptive_control.nodes.replay import replay
    path = tmp_path / 'rb'
    store = typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        force = writer.add_connection('/damper/force', 'geometry_msgs/msg/WrenchStamped',
                                      typestore=store)
        note = writer.add_connection('/note', 'std_msgs/msg/String', typestore=store)
        alien = writer.add_connection('/alien', 'alien_msgs/msg/Thing', msgdef='int32 x\n',
                                      rihs01='RIHS01_' + '0' * 64)
        for k in range(100):
            stamp = START + k * 10**6
            writer.write(force, stamp, cdr_message('geometry_msgs/msg/WrenchStamped', stamp, k))
        text = store.types['std_msgs/msg/String'](data='hello')
        raw = bytes(store.serialize_cdr(text, 'std_msgs/msg/String'))
        writer.write(note, START, raw + bytes(-len(raw) % 4))  # padded, as on the wire
        writer.write(alien, START, b'\x00\x01\x00\x00\x07\x00\x00\x00')
    out = tmp_path / 'again'
    rec = _start('mr_adaptive_control.nodes.recorder', f'out:={out}',
                 'topics:=[/damper/force,/renamed]')
    warnings = []
    try:
        counts = replay(str(path), remap={'/note': '/renamed'}, wait_for_subscribers=20.0,
                        warn=warnings.append)
        time.sleep(0.5)
        code, _, err = _finish(rec)
    finally:
        if rec.poll() is None:
            rec.kill()
    assert code == 0, err
    assert counts == {'/damper/force': 100, '/renamed': 1}
    assert any('/alien' in w for w in warnings)
    again, original = _payloads(out), _payloads(path)
    assert again['/damper/force'] == original['/damper/force']
    assert again['/renamed'] == original['/note']
    assert open_bag(out).topics['/renamed'].type == 'std_msgs/msg/String'


@pytest.mark.parametrize('kind', ['missing', 'foreign', 'unknown_types', 'bad_rate'])
def test_replay_bad_bag_one_line_exit_2(tmp_path, kind):
    """The replay executable on a bad bag: one error line, exit 2, no traceback."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    bag = tmp_path / 'bag'
    params = []
    if kind == 'foreign':
        bag.mkdir()
        (bag / 'bag_0.mcap').write_bytes(b'SQLite format 3\x00' + bytes(64))
    elif kind == 'unknown_types':
        with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
            conn = writer.add_connection('/alien', 'alien_msgs/msg/Thing', msgdef='int32 x\n',
                                         rihs01='RIHS01_' + '0' * 64)
            writer.write(conn, START, b'\x00\x01\x00\x00\x07\x00\x00\x00')
    elif kind == 'bad_rate':
        write_synthetic_bag(bag, duration=0.01, rate_hz=100, start_ns=START)
        params = ['rate:=-1.0']
    proc = _start('mr_adaptive_control.nodes.replay', f'bag:={bag}', *params)
    code = proc.wait(timeout=30)
    _, err = proc.communicate(timeout=5)
    lines = [line for line in err.splitlines() if line.startswith('replay: ')
             and 'warning' not in line]
    assert code == 2, err
    assert len(lines) == 1 and 'Traceback' not in err, err


def test_replay_truncated_bag_plays_readable_part(tmp_path):
    """A truncated bag: warnings, the readable part is replayed, exit 0, input untouched."""
    good = tmp_path / 'good'
    write_synthetic_bag(good, duration=0.5, rate_hz=200, start_ns=START, chunk_size=8192,
                        names={'/damper/force'})
    cut = tmp_path / 'cut'
    cut.mkdir()
    data = (good / 'good_0.mcap').read_bytes()
    (cut / 'cut_0.mcap').write_bytes(data[:len(data) // 2])
    before = (cut / 'cut_0.mcap').read_bytes()
    proc = _start('mr_adaptive_control.nodes.replay', f'bag:={cut}', 'rate:=5.0')
    code = proc.wait(timeout=30)
    _, err = proc.communicate(timeout=5)
    assert code == 0, err
    assert 'truncated' in err and 'Traceback' not in err
    assert (cut / 'cut_0.mcap').read_bytes() == before


@pytest.mark.slow
def test_recorder_keeps_up_at_20k_messages_per_second(tmp_path):
    """Every contract topic at ~1.7 kHz (>= 20,000 messages/s) for 5 s: zero drops per topic."""
    out = tmp_path / 'fast'
    names = [t.name for t in contract.CONTRACT]
    pubs = _Publishers(names)
    seconds = 5.0
    rate = 20000.0 / len(pubs.topics)
    blocks = {t.name: [cdr_message(t.type, START + k * 10**6, k) for k in range(100)]
              for t in pubs.topics}
    rec = _start('mr_adaptive_control.nodes.recorder', f'out:={out}')
    sent = {t.name: 0 for t in pubs.topics}
    try:
        assert pubs.wait_matched(), 'recorder did not subscribe'
        t0 = time.monotonic()
        k = 0
        while k < int(seconds * rate):
            for topic in pubs.topics:
                pubs.publish(topic.name, blocks[topic.name][k % 100], keep=False)
                sent[topic.name] += 1
            k += 1
            delay = t0 + k / rate - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        achieved = sum(sent.values()) / (time.monotonic() - t0)
        time.sleep(1.0)
        code, _, err = _finish(rec)
    finally:
        pubs.close()
        if rec.poll() is None:
            rec.kill()
    assert code == 0, err
    got = {name: info.count for name, info in open_bag(out).topics.items()}
    print(f'recorder: {achieved:.0f} messages/s offered, {sum(got.values())} of'
          f' {sum(sent.values())} recorded')
    assert got == sent
    assert achieved >= 18000


def test_recorder_bad_configuration_exit_2(tmp_path):
    """An unknown topic or an existing output: one line, exit 2."""
    (tmp_path / 'full').mkdir()
    (tmp_path / 'full' / 'x').write_text('x')
    proc = _start('mr_adaptive_control.nodes.recorder', f'out:={tmp_path / "full"}')
    code = proc.wait(timeout=30)
    _, err = proc.communicate(timeout=5)
    assert code == 2 and 'Traceback' not in err
    assert err.strip().splitlines()[-1].startswith('recorder: ')


def test_recorder_in_process_and_record_function(tmp_path):
    """The recorder node in a caller's executor (the harness way), and ``record``."""
    import rclpy
    from rclpy.parameter import Parameter
    from mr_adaptive_control.nodes.runner import make_executor
    from mr_adaptive_control.nodes.recorder import record, RecorderNode
    names = ['/damper/voltage', '/damper/force']
    pubs = _Publishers(names)
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = RecorderNode(out=tmp_path / 'inproc', topics=names, context=context,
                            custom_data={'scenario': 'unit', 'gains': [1, 2]},
                            parameter_overrides=[Parameter('flush_interval', value=0.2)])
        executor = make_executor(context)
        executor.add_node(node)
        deadline = time.monotonic() + 20.0
        while not all(p.get_subscription_count() for p in pubs.pubs.values()) and (
                time.monotonic() < deadline):
            executor.spin_once(timeout_sec=0.05)
        for k in range(50):
            for topic in pubs.topics:
                pubs.publish(topic.name, cdr_message(topic.type, START + k * 10**6, k))
            executor.spin_once(timeout_sec=0.001)
        end = time.monotonic() + 1.0
        while time.monotonic() < end and sum(node.received.values()) < 100:
            executor.spin_once(timeout_sec=0.05)
        counts = node.close()
        executor.shutdown(timeout_sec=1.0)
        node.destroy_node()
    finally:
        context.try_shutdown()
    assert counts == {'/damper/voltage': 50, '/damper/force': 50}
    bag = open_bag(tmp_path / 'inproc')
    assert bag.custom_data['scenario'] == 'unit' and bag.custom_data['gains'] == '[1, 2]'
    assert _payloads(tmp_path / 'inproc') == pubs.sent

    stop_at = time.monotonic() + 30.0
    publisher_done = []

    def feed():
        if not pubs.wait_matched(timeout=20.0, names={'/damper/force'}):
            publisher_done.append('unmatched')
            return
        for k in range(50):
            pubs.publish('/damper/force', cdr_message('geometry_msgs/msg/WrenchStamped',
                                                      START + k * 10**6, k), keep=False)
            time.sleep(0.002)
        time.sleep(0.5)
        publisher_done.append('ok')

    thread = threading.Thread(target=feed)
    thread.start()
    try:
        counts = record(str(tmp_path / 'func'), topics=['/damper/force'],
                        stop=lambda: bool(publisher_done) or time.monotonic() > stop_at)
    finally:
        thread.join(timeout=30.0)
        pubs.close()
    assert publisher_done == ['ok']
    assert counts == {'/damper/force': 50}


def test_sim_time_recording_follows_replayed_clock(tmp_path):
    """use_sim_time recorder + replay with /clock: log times are the bag's, not wall time."""
    from mr_adaptive_control.nodes.replay import replay
    first = tmp_path / 'first'
    write_synthetic_bag(first, duration=0.5, rate_hz=100, start_ns=START,
                        names={'/damper/force', '/clock'})
    second = tmp_path / 'second'
    rec = _start('mr_adaptive_control.nodes.recorder', f'out:={second}', 'use_sim_time:=true',
                 'topics:=[/damper/force]')
    try:
        counts = replay(str(first), clock=True, clock_hz=100.0, wait_for_subscribers=20.0)
        time.sleep(0.5)
        code, _, err = _finish(rec)
    finally:
        if rec.poll() is None:
            rec.kill()
    assert code == 0, err
    assert counts == {'/damper/force': 50}
    logged = [(lt, pt) for _, lt, pt, _ in open_bag(second).messages()]
    assert len(logged) == 50
    end = START + 49 * 10**7
    assert all(START <= lt <= end for lt, _ in logged)
    # A log time is the newest /clock the recorder has taken when it handles the message;
    # /clock is keep-last 1 (as ROS's time source takes it), so a stalled recorder (a host
    # stealing its CPU: a fresh-clone run logged one message more than 2 ticks late) logs a
    # few messages late. Typically it is within one 10 ms tick.
    lags = sorted(abs(lt - pt) for lt, pt in logged)
    assert lags[len(lags) // 2] <= 10**7, lags
