"""The rosbag2 MCAP writer: read back by independent decoders, laid out as rosbag2 Jazzy does."""

import os
import shutil

from mcap.reader import make_reader
import pytest
import yaml

from mr_adaptive_control import topics as contract
from mr_adaptive_control.bag import msgdefs
from mr_adaptive_control.bag.reader import open_bag
from mr_adaptive_control.bag.samples import cdr_message, write_synthetic_bag
from mr_adaptive_control.bag.writer import BagWriteError, BagWriter
from mr_adaptive_control.cdr import header_stamp_ns

START = 1_700_000_000 * 10**9


def _mcap(path):
    """Return the single .mcap file of bag directory ``path``."""
    files = [f for f in os.listdir(path) if f.endswith('.mcap')]
    assert len(files) == 1
    return os.path.join(path, files[0])


def test_rosbags_decodes_every_message(tmp_path):
    """The rosbags reader (no custom types) decodes every message of every contract type."""
    from pathlib import Path
    from rosbags.highlevel import AnyReader
    bag = tmp_path / 'bag'
    counts = write_synthetic_bag(bag, duration=0.2, rate_hz=500, start_ns=START)
    decoded = {}
    with AnyReader([Path(bag)]) as reader:
        for connection, timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            decoded[connection.topic] = decoded.get(connection.topic, 0) + 1
            stamp = msg.clock if connection.msgtype == 'rosgraph_msgs/msg/Clock' else \
                msg.header.stamp
            assert stamp.sec * 10**9 + stamp.nanosec == timestamp
    assert decoded == counts
    assert set(counts) == {t.name for t in contract.CONTRACT}
    assert all(n == 100 for n in counts.values())


def test_metadata_yaml_is_rosbag2_v9(tmp_path):
    """metadata.yaml has the rosbag2 Jazzy fields, QoS as a list, type hashes, custom data."""
    bag = tmp_path / 'bag'
    write_synthetic_bag(bag, duration=0.05, rate_hz=100, start_ns=START,
                        custom_data={'scenario': 'el_centro'})
    with open(bag / 'metadata.yaml', encoding='utf-8') as stream:
        info = yaml.safe_load(stream)['rosbag2_bagfile_information']
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['relative_file_paths'] == ['bag_0.mcap']
    assert info['files'][0]['path'] == 'bag_0.mcap'
    assert info['message_count'] == 5 * len(contract.CONTRACT)
    assert info['starting_time']['nanoseconds_since_epoch'] == START
    assert info['duration']['nanoseconds'] == 4 * 10**7
    assert info['custom_data']['scenario'] == 'el_centro'
    entry = info['topics_with_message_count'][0]
    meta = entry['topic_metadata']
    assert meta['serialization_format'] == 'cdr'
    assert meta['type_description_hash'].startswith('RIHS01_')
    qos = meta['offered_qos_profiles'][0]
    assert qos['reliability'] == 'reliable' and qos['history'] == 'keep_last'
    assert set(qos) == {'history', 'depth', 'reliability', 'durability', 'deadline', 'lifespan',
                        'liveliness', 'liveliness_lease_duration',
                        'avoid_ros_namespace_conventions'}


def test_mcap_layout(tmp_path):
    """Profile ros2, ros2msg schemas with dependencies, cdr channels with QoS, summary."""
    bag = tmp_path / 'bag'
    write_synthetic_bag(bag, duration=0.05, rate_hz=100, start_ns=START)
    with open(_mcap(bag), 'rb') as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == 5 * len(contract.CONTRACT)
        assert summary.chunk_indexes and summary.chunk_indexes[0].compression == 'zstd'
        schemas = {s.name: s for s in summary.schemas.values()}
        joint = schemas['sensor_msgs/msg/JointState']
        assert joint.encoding == 'ros2msg'
        text = joint.data.decode()
        assert '\n' + '=' * 80 + '\nMSG: std_msgs/Header\n' in text
        assert '\n' + '=' * 80 + '\nMSG: builtin_interfaces/Time\n' in text
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            qos = yaml.safe_load(channel.metadata['offered_qos_profiles'])
            assert qos[0]['depth'] == contract.BY_NAME[channel.topic].qos.depth
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
        names = {m.name for m in reader.iter_metadata()}
        assert {'rosbag2', 'mr_adaptive_control'} <= names
        assert sum(1 for _ in reader.iter_messages()) == summary.statistics.message_count


def test_definitions_parse_in_rosbags():
    """Every schema text we write parses with rosbags' msg parser to the installed fields."""
    from rosbags.typesys import get_types_from_msg
    for topic in contract.CONTRACT:
        text = msgdefs.message_definition(topic.type)
        types = get_types_from_msg(text.split('\n' + msgdefs.SEPARATOR)[0], topic.type)
        assert topic.type in types
        assert msgdefs.type_hash(topic.type).startswith('RIHS01_')


def test_publish_time_is_header_stamp(tmp_path):
    """publish_time = header stamp; log_time = the time given."""
    data = cdr_message('sensor_msgs/msg/JointState', START + 123)
    assert header_stamp_ns(data) == START + 123
    with BagWriter(tmp_path / 'b') as writer:
        writer.add_topic('/x', 'sensor_msgs/msg/JointState')
        writer.write('/x', data, START + 999)
    with open(_mcap(tmp_path / 'b'), 'rb') as stream:
        (_, _, message), = list(make_reader(stream).iter_messages())
    assert (message.log_time, message.publish_time) == (START + 999, START + 123)
    assert message.data == data


def test_flush_interval_bounds_loss(tmp_path):
    """A file never closed (SIGKILL) holds every message older than one flush interval."""
    path = tmp_path / 'b'
    writer = BagWriter(path, chunk_size=1 << 30, flush_interval=1.0)
    writer.add_topic('/x', 'sensor_msgs/msg/JointState')
    last = 0
    for k in range(5500):
        last = START + k * 10**6
        writer.write('/x', cdr_message('sensor_msgs/msg/JointState', last, k), last)
    snapshot = tmp_path / 'killed'
    os.makedirs(snapshot)
    shutil.copy(_mcap(path), snapshot / 'killed_0.mcap')
    writer.close()
    warnings = []
    bag = open_bag(snapshot, warn=warnings.append)
    assert not bag.complete and warnings
    assert last - bag.end_ns <= 10**9
    assert bag.topics['/x'].count >= 4500


def test_split_by_duration(tmp_path):
    """max_duration splits the bag into several files listed in metadata.yaml."""
    counts = write_synthetic_bag(tmp_path / 'b', duration=1.0, rate_hz=100, start_ns=START,
                                 names={'/damper/force'}, max_duration=0.3)
    bag = open_bag(tmp_path / 'b')
    assert len(bag.files) == 4
    assert bag.topics['/damper/force'].count == counts['/damper/force'] == 100
    assert [t[1] for t in bag.messages()] == [START + k * 10**7 for k in range(100)]


def test_existing_output_refused(tmp_path):
    """The writer never overwrites: a non-empty output directory is refused."""
    (tmp_path / 'b').mkdir()
    (tmp_path / 'b' / 'f').write_text('x')
    with pytest.raises(BagWriteError, match='exists'):
        BagWriter(tmp_path / 'b')
