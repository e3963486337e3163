"""
A lean MCAP file writer whose per-message cost is one struct pack and two appends.

Design note: the ``mcap`` package's ``Writer`` builds a record object per message (about 9 us
here), too much next to rclpy's own ~20 us per raw callback at 20,000 messages/s on two cores.
This writer keeps the open chunk as a ``bytearray``: a message is the packed 31-byte record
header plus its bytes, and its index entry goes into a per-channel ``array('Q')``. Every record
that is not a message (header, schema, channel, chunk, message index, metadata, summary, footer)
is written with the ``mcap`` package's own record classes, so the file layout is the library's:
chunks (zstd, lz4 or uncompressed, with CRC) followed by their message indexes, then on
``finish`` the data end, the summary (schemas, channels, statistics, chunk and metadata indexes,
summary offsets) and the footer with its CRC. A schema or channel is written into the first chunk
after its registration, ahead of its messages, so the chunks alone suffice for repair.
"""

from array import array
import struct
import zlib

import lz4.frame
from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Channel, Chunk, ChunkIndex, DataEnd, Footer, Header, MessageIndex,
                          Metadata, MetadataIndex, Schema, Statistics, SummaryOffset)
import zstandard

MAGIC = b'\x89MCAP0\r\n'
_MESSAGE = struct.Struct('<BQHIQQ')
_MESSAGE_OVERHEAD = _MESSAGE.size - 9


def _compressor(name):
    """Return ``(name, function)`` of a chunk compression."""
    if name == 'zstd':
        return 'zstd', zstandard.ZstdCompressor(level=1).compress
    if name == 'lz4':
        return 'lz4', lz4.frame.compress
    return '', bytes


class McapFileWriter:
    """Write one MCAP file to the binary ``stream``; see the module note."""

    def __init__(self, stream, profile, library, compression='zstd', chunk_size=1 << 20):
        """Write the magic and header."""
        self._stream = stream
        self._compression, self._compress = _compressor(compression)
        self.chunk_size = chunk_size
        self._schemas = {}
        self._channels = {}
        self._chunk_indexes = []
        self._metadata_indexes = []
        self._counts = {}
        self._message_count = 0
        self._start = None
        self._end = 0
        self._chunk = bytearray()
        self._chunk_index = {}
        self._chunk_start = None
        self._chunk_end = 0
        self._pending_defs = []
        self._pos = 0
        self._write(MAGIC)
        self._write_record(Header(profile=profile, library=library))

    def _write(self, data):
        """Write raw bytes and track the offset."""
        self._stream.write(data)
        self._pos += len(data)

    def _write_record(self, record):
        """Write one mcap record object; return its offset and length."""
        builder = RecordBuilder()
        record.write(builder)
        data = builder.end()
        offset = self._pos
        self._write(data)
        return offset, len(data)

    def tell(self):
        """Return the bytes written so far, including the open chunk."""
        return self._pos + len(self._chunk)

    def add_schema(self, name, encoding, data):
        """Register a schema; return its id."""
        schema = Schema(id=len(self._schemas) + 1, name=name, encoding=encoding, data=data)
        self._schemas[schema.id] = schema
        self._pending_defs.append(schema)
        return schema.id

    def add_channel(self, topic, encoding, schema_id, metadata):
        """Register a channel; return its id."""
        channel = Channel(id=len(self._channels) + 1, topic=topic, message_encoding=encoding,
                          schema_id=schema_id, metadata=dict(metadata))
        self._channels[channel.id] = channel
        self._counts[channel.id] = 0
        self._pending_defs.append(channel)
        return channel.id

    def _put_definitions(self):
        """Copy schemas/channels registered since the last chunk into the open chunk."""
        builder = RecordBuilder()
        for record in self._pending_defs:
            record.write(builder)
        self._chunk += builder.end()
        self._pending_defs = []

    def add_message(self, channel_id, log_time, publish_time, sequence, data):
        """Append one message to the open chunk (closing it when full)."""
        chunk = self._chunk
        if self._pending_defs:
            self._put_definitions()
        if self._chunk_start is None:
            self._chunk_start = log_time
            self._chunk_end = log_time
        elif log_time < self._chunk_start:
            self._chunk_start = log_time
        if log_time > self._chunk_end:
            self._chunk_end = log_time
        index = self._chunk_index.get(channel_id)
        if index is None:
            index = self._chunk_index[channel_id] = array('Q')
        index.append(log_time)
        index.append(len(chunk))
        chunk += _MESSAGE.pack(Opcode.MESSAGE, len(data) + _MESSAGE_OVERHEAD, channel_id,
                               sequence & 0xFFFFFFFF, log_time, publish_time)
        chunk += data
        self._counts[channel_id] += 1
        if len(chunk) >= self.chunk_size:
            self.close_chunk()

    def close_chunk(self):
        """Compress and write the open chunk and its message indexes (if it has messages)."""
        if self._chunk_start is None:
            return
        raw = bytes(self._chunk)
        data = self._compress(raw)
        chunk = Chunk(message_start_time=self._chunk_start, message_end_time=self._chunk_end,
                      uncompressed_size=len(raw), uncompressed_crc=zlib.crc32(raw),
                      compression=self._compression, data=data)
        chunk_offset, chunk_length = self._write_record(chunk)
        builder = RecordBuilder()
        offsets = {}
        base = self._pos
        for channel_id, flat in self._chunk_index.items():
            offsets[channel_id] = base + builder.count
            records = list(zip(flat[0::2], flat[1::2]))
            records.sort()
            MessageIndex(channel_id=channel_id, records=records).write(builder)
        index_data = builder.end()
        self._write(index_data)
        self._chunk_indexes.append(ChunkIndex(
            message_start_time=self._chunk_start, message_end_time=self._chunk_end,
            chunk_start_offset=chunk_offset, chunk_length=chunk_length,
            message_index_offsets=offsets, message_index_length=len(index_data),
            compression=self._compression, compressed_size=len(data),
            uncompressed_size=len(raw)))
        count = sum(len(flat) // 2 for flat in self._chunk_index.values())
        self._message_count += count
        if self._start is None or self._chunk_start < self._start:
            self._start = self._chunk_start
        self._end = max(self._end, self._chunk_end)
        self._chunk = bytearray()
        self._chunk_index = {}
        self._chunk_start = None
        self._stream.flush()

    def add_metadata(self, name, data):
        """Write a metadata record (outside chunks) and index it."""
        offset, length = self._write_record(Metadata(name=name, metadata=dict(data)))
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=length, name=name))

    def finish(self):
        """Close the open chunk, write data end, summary and footer; flush the stream."""
        self.close_chunk()
        self._write_record(DataEnd(data_section_crc=0))
        summary_start = self._pos
        builder = RecordBuilder()
        offsets = []

        def group(opcode, records):
            start = builder.count
            for record in records:
                record.write(builder)
            if records:
                offsets.append(SummaryOffset(group_opcode=opcode,
                                             group_start=summary_start + start,
                                             group_length=builder.count - start))

        group(Opcode.SCHEMA, list(self._schemas.values()))
        group(Opcode.CHANNEL, list(self._channels.values()))
        group(Opcode.STATISTICS, [Statistics(
            message_count=self._message_count, schema_count=len(self._schemas),
            channel_count=len(self._channels), attachment_count=0,
            metadata_count=len(self._metadata_indexes), chunk_count=len(self._chunk_indexes),
            message_start_time=self._start or 0, message_end_time=self._end,
            channel_message_counts=dict(self._counts))])
        group(Opcode.CHUNK_INDEX, self._chunk_indexes)
        group(Opcode.METADATA_INDEX, self._metadata_indexes)
        offset_start = summary_start + builder.count
        for offset in offsets:
            offset.write(builder)
        summary = builder.end()
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack('<BQQQ', Opcode.FOOTER, 20, summary_start, offset_start),
                         crc)
        self._write(summary)
        self._write_record(Footer(summary_start=summary_start,
                                  summary_offset_start=offset_start, summary_crc=crc))
        self._write(MAGIC)
        self._stream.flush()
