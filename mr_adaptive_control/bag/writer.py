"""
A rosbag2-compatible MCAP bag writer (what ``ros2 bag record -s mcap`` writes in Jazzy).

Design note: a bag is a directory holding ``metadata.yaml`` (``rosbag2_bagfile_information``,
version 9) and one or more ``<dir>_<i>.mcap`` files. Each MCAP file has profile ``ros2``, one
``ros2msg`` schema per type with the full definition text (``msgdefs``), one ``cdr`` channel per
topic with the ``offered_qos_profiles`` (YAML string) and ``topic_type_hash`` metadata rosbag2
puts there, zstd-compressed chunks with message indexes, a summary with statistics and chunk
indexes, a ``rosbag2`` metadata record (``serialized_metadata``, as rosbag2's ``update_metadata``
writes) and a ``mr_adaptive_control`` metadata record with the run's parameters.

Bytes are written as they came off the wire; nothing here (de)serialises a message. A chunk is
closed when it reaches ``chunk_size`` bytes or when ``flush_interval`` seconds (wall clock or log
time, whichever comes first) have passed since it was opened, so after SIGKILL every message
older than about one flush interval is on disk and ``repair`` can rebuild the summary. The
optional ``max_bytes`` / ``max_duration`` split the bag into several files as ``ros2 bag record
--max-bag-size/--max-bag-duration`` do.
"""

import os
import time

import yaml

from mr_adaptive_control import __version__
from mr_adaptive_control.bag import msgdefs
from mr_adaptive_control.bag.mcap_file import McapFileWriter
from mr_adaptive_control.cdr import header_stamp_ns

#: rosbag2's metadata format version in Jazzy.
METADATA_VERSION = 9
#: The MCAP storage identifier rosbag2 uses.
STORAGE_ID = 'mcap'

_COMPRESSIONS = ('zstd', 'lz4', 'none')


class BagWriteError(RuntimeError):
    """The bag cannot be written (existing output, unknown type, closed writer)."""


def _duration_dict(duration):
    """Return rosbag2's ``{sec, nsec}`` for an rclpy Duration, a number of ns or None."""
    nanoseconds = getattr(duration, 'nanoseconds', duration) or 0
    return {'sec': int(nanoseconds // 1_000_000_000), 'nsec': int(nanoseconds % 1_000_000_000)}


def _policy_name(policy):
    """Return the rmw string of a QoS policy enum (``keep_last``, ``best_effort``...)."""
    return getattr(policy, 'name', str(policy)).lower()


def qos_to_dict(qos):
    """Return an rclpy QoSProfile (or an equal dict) as rosbag2 v9 writes one QoS entry."""
    if isinstance(qos, dict):
        return dict(qos)
    return {
        'history': _policy_name(qos.history),
        'depth': int(qos.depth),
        'reliability': _policy_name(qos.reliability),
        'durability': _policy_name(qos.durability),
        'deadline': _duration_dict(qos.deadline),
        'lifespan': _duration_dict(qos.lifespan),
        'liveliness': _policy_name(qos.liveliness),
        'liveliness_lease_duration': _duration_dict(qos.liveliness_lease_duration),
        'avoid_ros_namespace_conventions': bool(qos.avoid_ros_namespace_conventions),
    }


def _dump_yaml(data):
    """Return block-style YAML as yaml-cpp writes it (keys in insertion order)."""
    return yaml.safe_dump(data, default_flow_style=False, sort_keys=False)


class _TopicState:
    """What the writer knows of one topic."""

    __slots__ = ('name', 'type', 'qos', 'channel_id', 'count', 'stamped', 'file_count')

    def __init__(self, name, type_name, qos_dicts):
        self.name = name
        self.type = type_name
        self.qos = qos_dicts
        self.channel_id = 0
        self.count = 0
        self.file_count = 0
        self.stamped = msgdefs.stamp_at_start(type_name)


class BagWriter:
    """
    Write a rosbag2 MCAP bag directory; see the module note.

    ``add_topic`` declares a topic, ``write`` appends one serialized message, ``close`` (or the
    context manager) finalises the MCAP summary and writes ``metadata.yaml``.
    """

    def __init__(self, path, *, compression='zstd', chunk_size=1024 * 1024, flush_interval=1.0,
                 custom_data=None, max_bytes=0, max_duration=0.0, library=None):
        """Create the bag directory ``path`` (which must not exist or be empty)."""
        self.path = os.path.abspath(os.fspath(path))
        if os.path.exists(self.path) and (not os.path.isdir(self.path) or os.listdir(self.path)):
            raise BagWriteError(f'output {self.path} exists and is not an empty directory')
        if compression not in _COMPRESSIONS:
            raise BagWriteError(f'unknown compression {compression!r} (zstd, lz4 or none)')
        os.makedirs(self.path, exist_ok=True)
        self.compression = compression
        self.chunk_size = int(chunk_size)
        self.flush_interval_ns = int(flush_interval * 1e9)
        self.max_bytes = int(max_bytes)
        self.max_duration_ns = int(max_duration * 1e9)
        self.custom_data = {'mr_adaptive_control.version': __version__}
        self.custom_data.update({str(k): str(v) for k, v in (custom_data or {}).items()})
        if library is None:
            library = f'mr_adaptive_control {__version__} (python mcap writer)'
        self.library = library
        self._topics = {}
        self._files = []
        self._writer = None
        self._stream = None
        self._schemas = {}
        self._file_start = None
        self._file_end = None
        self._file_count = 0
        self._chunk_log_start = None
        self._chunk_wall_start = 0.0
        self.start_ns = None
        self.end_ns = None
        self.closed = False
        self._open_file()

    # -- files ------------------------------------------------------------------------------
    def _open_file(self):
        """Start the next ``<dir>_<i>.mcap`` and register every known topic in it."""
        name = f'{os.path.basename(self.path)}_{len(self._files)}.mcap'
        self._stream = open(os.path.join(self.path, name), 'wb')
        self._writer = McapFileWriter(self._stream, 'ros2', self.library,
                                      compression=self.compression, chunk_size=self.chunk_size)
        self._files.append({'path': name, 'starting_time': None, 'duration': 0,
                            'message_count': 0})
        self._schemas = {}
        self._file_start = self._file_end = None
        self._file_count = 0
        self._chunk_log_start = None
        self._chunk_wall_start = time.monotonic()
        self._writer.add_metadata('mr_adaptive_control', dict(self.custom_data))
        for topic in self._topics.values():
            self._register(topic)

    def _register(self, topic):
        """Register ``topic``'s schema (once per file) and channel in the current file."""
        schema_id = self._schemas.get(topic.type)
        if schema_id is None:
            text = msgdefs.message_definition(topic.type)
            schema_id = self._writer.add_schema(topic.type, 'ros2msg', text.encode())
            self._schemas[topic.type] = schema_id
        metadata = {'offered_qos_profiles': _dump_yaml(topic.qos) if topic.qos else '',
                    'topic_type_hash': msgdefs.type_hash(topic.type)}
        topic.channel_id = self._writer.add_channel(topic.name, 'cdr', schema_id, metadata)
        topic.file_count = 0

    def _close_file(self):
        """Finish the current MCAP file with its summary and rosbag2 metadata record."""
        entry = self._files[-1]
        entry['starting_time'] = self._file_start or 0
        entry['duration'] = (self._file_end - self._file_start) if self._file_start else 0
        entry['message_count'] = self._file_count
        counts = {t.name: t.file_count for t in self._topics.values()}
        file_info = self._metadata(
            [entry], entry['starting_time'], entry['duration'], self._file_count, counts)
        self._writer.add_metadata(
            'rosbag2',
            {'serialized_metadata': _dump_yaml(file_info['rosbag2_bagfile_information'])})
        self._writer.finish()
        self._stream.close()

    # -- public API -------------------------------------------------------------------------
    def add_topic(self, name, type_name, qos_profiles=()):
        """Declare topic ``name`` of ``type_name``, offered with ``qos_profiles`` (rclpy/dict)."""
        if self.closed:
            raise BagWriteError('bag writer is closed')
        if name in self._topics:
            return
        msgdefs.split_type(type_name)
        topic = _TopicState(name, type_name, [qos_to_dict(q) for q in qos_profiles])
        self._register(topic)
        self._topics[name] = topic

    @property
    def counts(self):
        """Return ``{topic: messages written}`` over the whole bag."""
        return {t.name: t.count for t in self._topics.values()}

    def write(self, name, data, log_time, publish_time=None):
        """
        Append one serialized (CDR) message of topic ``name`` received at ``log_time`` ns.

        ``publish_time`` defaults to the header stamp for stamped types, else ``log_time``.
        """
        topic = self._topics[name]
        if publish_time is None:
            publish_time = header_stamp_ns(data) if topic.stamped else None
            if publish_time is None or publish_time < 0:
                publish_time = log_time
        if self._file_start is None:
            self._file_start = self._file_end = log_time
            self._chunk_log_start = log_time
            if self.start_ns is None:
                self.start_ns = self.end_ns = log_time
        elif self._split_due(log_time):
            self._close_file()
            self._open_file()
            self._file_start = self._file_end = self._chunk_log_start = log_time
            topic = self._topics[name]
        self._writer.add_message(topic.channel_id, log_time, publish_time, topic.file_count,
                                 data)
        topic.count += 1
        topic.file_count += 1
        self._file_count += 1
        if log_time < self.start_ns:
            self.start_ns = log_time
        if log_time > self.end_ns:
            self.end_ns = log_time
        if log_time < self._file_start:
            self._file_start = log_time
        if log_time > self._file_end:
            self._file_end = log_time
        if log_time - self._chunk_log_start >= self.flush_interval_ns:
            self.flush()

    def _split_due(self, log_time):
        """Return whether the current file has reached its size or duration limit."""
        if self.max_duration_ns and log_time - self._file_start >= self.max_duration_ns:
            return True
        return bool(self.max_bytes) and self._writer.tell() >= self.max_bytes

    def flush(self):
        """Close the open chunk and push it to the OS (called at least every flush interval)."""
        if self.closed:
            return
        self._writer.close_chunk()
        self._chunk_log_start = self._file_end
        self._chunk_wall_start = time.monotonic()

    def tick(self):
        """Flush if the open chunk is older than the flush interval in wall-clock time."""
        if time.monotonic() - self._chunk_wall_start >= self.flush_interval_ns / 1e9:
            self.flush()

    def _metadata(self, files, start, duration, count, counts):
        """Return the ``rosbag2_bagfile_information`` mapping for the given files."""
        topics = [{'topic_metadata': {'name': t.name, 'type': t.type,
                                      'serialization_format': 'cdr',
                                      'offered_qos_profiles': t.qos,
                                      'type_description_hash': msgdefs.type_hash(t.type)},
                   'message_count': counts[t.name]} for t in self._topics.values()]
        return build_metadata(files, start, duration, count, topics, self.custom_data)

    def close(self):
        """Finalise the last file and write ``metadata.yaml``; return its path."""
        if self.closed:
            return os.path.join(self.path, 'metadata.yaml')
        self._close_file()
        self.closed = True
        start = self.start_ns or 0
        duration = (self.end_ns - self.start_ns) if self.start_ns is not None else 0
        return write_metadata(self.path, self._metadata(
            self._files, start, duration, sum(self.counts.values()), self.counts))

    def __enter__(self):
        """Return the writer."""
        return self

    def __exit__(self, *exc):
        """Close the bag."""
        self.close()


def build_metadata(files, start, duration, count, topics, custom_data):
    """Return the ``metadata.yaml`` mapping of ``files`` (path, starting_time, duration, count)."""
    return {'rosbag2_bagfile_information': {
        'version': METADATA_VERSION,
        'storage_identifier': STORAGE_ID,
        'duration': {'nanoseconds': int(duration)},
        'starting_time': {'nanoseconds_since_epoch': int(start)},
        'message_count': int(count),
        'topics_with_message_count': topics,
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f['path'] for f in files],
        'files': [{'path': f['path'],
                   'starting_time': {'nanoseconds_since_epoch': int(f['starting_time'] or 0)},
                   'duration': {'nanoseconds': int(f['duration'])},
                   'message_count': int(f['message_count'])} for f in files],
        'custom_data': dict(custom_data),
        'ros_distro': 'jazzy',
    }}


def write_metadata(directory, metadata):
    """Write ``metadata`` to ``directory/metadata.yaml`` atomically; return the path."""
    path = os.path.join(directory, 'metadata.yaml')
    tmp = path + '.tmp'
    with open(tmp, 'w', encoding='utf-8') as stream:
        stream.write(_dump_yaml(metadata))
    os.replace(tmp, path)
    return path
