"""Reading bags: other tools' bags, bare .mcap files, and every kind of bad bag; repair; info."""

import hashlib
import os
from pathlib import Path
import shutil

import pytest
import yaml

from mr_adaptive_control.bag.info import bag_info, format_info
from mr_adaptive_control.bag.msgdefs import typestore
from mr_adaptive_control.bag.reader import BagError, open_bag
from mr_adaptive_control.bag.repair import repair
from mr_adaptive_control.bag.samples import cdr_message, write_synthetic_bag

START = 1_700_000_000 * 10**9


def _digest(path):
    """Return {relative path: sha256} of every file under ``path``."""
    out = {}
    for root, _, files in os.walk(path):
        for name in files:
            full = os.path.join(root, name)
            with open(full, 'rb') as stream:
                out[os.path.relpath(full, path)] = hashlib.sha256(stream.read()).hexdigest()
    return out


@pytest.fixture
def good_bag(tmp_path):
    """Return a small bag of every contract topic (1 s at 200 Hz)."""
    path = tmp_path / 'good'
    write_synthetic_bag(path, duration=1.0, rate_hz=200, start_ns=START, chunk_size=16 * 1024)
    return path


def _mcap(path):
    return next(p for p in Path(path).iterdir() if p.suffix == '.mcap')


def test_rosbags_writer_bag(tmp_path):
    """A rosbag2 MCAP bag written by rosbags' writer opens with its topics and messages."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    path = tmp_path / 'rb'
    store = typestore()
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection('/damper/force', 'geometry_msgs/msg/WrenchStamped',
                                     typestore=store)
        extra = writer.add_connection('/note', 'std_msgs/msg/String', typestore=store)
        for k in range(50):
            writer.write(conn, START + k * 10**6,
                         cdr_message('geometry_msgs/msg/WrenchStamped', START + k * 10**6, k))
        note = store.types['std_msgs/msg/String'](data='extra topic')
        writer.write(extra, START, bytes(store.serialize_cdr(note, 'std_msgs/msg/String')))
    bag = open_bag(path)
    assert bag.topics['/damper/force'].count == 50
    assert bag.topics['/note'].type == 'std_msgs/msg/String'
    assert len(list(bag.messages({'/damper/force'}))) == 50


def test_bare_mcap_file(good_bag):
    """A bare .mcap (no directory, no metadata.yaml) opens."""
    bag = open_bag(_mcap(good_bag))
    assert bag.message_count == sum(t.count for t in bag.topics.values()) > 0
    assert bag.complete and not bag.warnings


def _write(path, data):
    path.write_bytes(data)
    return path


@pytest.mark.parametrize('make, match', [
    (lambda p: p / 'nothing', 'no such bag'),
    (lambda p: (p / 'empty').mkdir() or p / 'empty', 'not a bag'),
    (lambda p: _write(p / 'x.mcap', b'SQLite format 3\x00' + bytes(100)), 'sqlite3'),
    (lambda p: _write(p / 'x.mcap', b'#ROSBAG V2.0\n' + bytes(100)), 'ROS 1'),
    (lambda p: _write(p / 'x.mcap', bytes(range(256))), 'not an MCAP'),
    (lambda p: _write(p / 'x.mcap', b''), 'empty file'),
])
def test_unusable_inputs(tmp_path, make, match):
    """Missing, empty and foreign inputs: a one-line BagError."""
    with pytest.raises(BagError, match=match) as info:
        open_bag(make(tmp_path))
    assert '\n' not in str(info.value)


def test_foreign_storage_and_missing_files(good_bag):
    """metadata.yaml naming sqlite3 storage, or listing only missing files: BagError."""
    meta = good_bag / 'metadata.yaml'
    doc = yaml.safe_load(meta.read_text())
    doc['rosbag2_bagfile_information']['storage_identifier'] = 'sqlite3'
    meta.write_text(yaml.safe_dump(doc))
    with pytest.raises(BagError, match='sqlite3'):
        open_bag(good_bag)
    doc['rosbag2_bagfile_information']['storage_identifier'] = 'mcap'
    doc['rosbag2_bagfile_information']['relative_file_paths'] = ['gone_0.mcap']
    meta.write_text(yaml.safe_dump(doc))
    with pytest.raises(BagError, match='none of the files'):
        open_bag(good_bag)


def test_metadata_disagreeing_warns(good_bag):
    """A metadata.yaml whose counts and topics disagree: warnings, the .mcap wins."""
    meta = good_bag / 'metadata.yaml'
    doc = yaml.safe_load(meta.read_text())
    info = doc['rosbag2_bagfile_information']
    info['topics_with_message_count'][0]['message_count'] = 7
    info['topics_with_message_count'].pop()
    meta.write_text(yaml.safe_dump(doc))
    warnings = []
    bag = open_bag(good_bag, warn=warnings.append)
    assert any('counts 7 messages' in w for w in warnings)
    assert any('does not list topic' in w for w in warnings)
    assert bag.topics['/ground/acceleration'].count == 200


def test_unreadable_metadata_yaml(good_bag):
    """A garbage metadata.yaml: warning, the .mcap files are read."""
    (good_bag / 'metadata.yaml').write_text('{{{ not yaml')
    warnings = []
    bag = open_bag(good_bag, warn=warnings.append)
    assert bag.message_count == 200 * len(bag.topics)
    assert any('unreadable' in w for w in warnings)


def test_truncated_and_corrupt(good_bag, tmp_path):
    """Truncated: warning + readable part; a corrupt chunk: skipped with a warning."""
    data = _mcap(good_bag).read_bytes()
    cut = tmp_path / 'cut'
    cut.mkdir()
    (cut / 'cut_0.mcap').write_bytes(data[:len(data) // 2])
    warnings = []
    bag = open_bag(cut, warn=warnings.append)
    assert 0 < bag.message_count < 2400 and not bag.complete
    assert any('truncated' in w for w in warnings)
    bad = tmp_path / 'bad'
    bad.mkdir()
    middle = len(data) // 3
    (bad / 'bad_0.mcap').write_bytes(data[:middle] + bytes(64) + data[middle + 64:])
    warnings = []
    bag = open_bag(bad, warn=warnings.append)
    assert list(bag.messages()) and warnings


def test_repair_truncated_copy(good_bag, tmp_path):
    """Repair rebuilds summary and metadata.yaml into a copy; the input is untouched."""
    from rosbags.highlevel import AnyReader
    data = _mcap(good_bag).read_bytes()
    cut = tmp_path / 'cut'
    cut.mkdir()
    (cut / 'cut_0.mcap').write_bytes(data[:int(len(data) * 0.6)])
    before = _digest(cut)
    readable = open_bag(cut).message_count
    out = repair(cut)
    assert _digest(cut) == before
    assert out == str(tmp_path / 'cut_repaired')
    fixed = open_bag(out)
    assert fixed.complete and not fixed.warnings
    assert fixed.message_count == readable
    with AnyReader([Path(out)]) as reader:
        assert sum(1 for _ in reader.messages()) == readable
    assert fixed.custom_data['mr_adaptive_control.version']
    with pytest.raises(BagError, match='exists'):
        repair(cut, out=out)


def test_info_counts_gaps_and_drops(tmp_path):
    """Bag info: counts, rate, and samples missing from a stamped topic are found."""
    from mr_adaptive_control.bag.writer import BagWriter
    path = tmp_path / 'gappy'
    with BagWriter(path) as writer:
        writer.add_topic('/damper/force', 'geometry_msgs/msg/WrenchStamped')
        for k in range(1000):
            if 500 <= k < 510:
                continue
            stamp = START + k * 10**6
            writer.write('/damper/force',
                         cdr_message('geometry_msgs/msg/WrenchStamped', stamp, k), stamp)
    info = bag_info(path)
    (topic,) = info['topics']
    assert topic['count'] == 990 and topic['dropped_samples'] == 10
    assert abs(topic['max_gap_s'] - 0.011) < 1e-9
    assert abs(topic['rate_hz'] - 989 / 0.999) < 1e-6
    text = format_info(info)
    assert 'Dropped: 10' in text and 'Messages:          990' in text


def test_reading_never_writes(good_bag):
    """Opening, iterating and info leave the bag byte-identical."""
    before = _digest(good_bag)
    bag = open_bag(good_bag)
    list(bag.messages())
    bag_info(good_bag)
    assert _digest(good_bag) == before
    shutil.rmtree(good_bag)
