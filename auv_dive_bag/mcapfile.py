"""MCAP file writer for the bag writer: chunked, indexed, and failure-aware.

Writes what the ``mcap`` package's Writer writes (header, chunks holding the schemas,
channels and messages, a message index per channel after each chunk, metadata and
attachment records, DataEnd, a summary with schemas, channels, statistics, chunk,
metadata and attachment indexes and summary offsets, footer with the summary CRC), with
three differences the recorder needs:

* a chunk is written only by :meth:`McapFile.flush_chunk`, and the file offset and the
  statistics after the last complete chunk are kept (``committed``): when a write fails
  (ENOSPC, EFBIG), :meth:`McapFile.close_after_failure` truncates the file to the last
  complete chunk and finishes it (summary if it fits, else a summary-less DataEnd +
  footer, which every MCAP reader scans), so what was written stays readable;
* memory is bounded: per chunk only its serialized chunk index stays in memory (about
  200 bytes; 1.4 MB for a 1 h recording flushed every 0.5 s);
* the hot path (one message) packs the record directly into the open chunk.

Record layouts: https://mcap.dev/spec (all integers little endian).
"""
from __future__ import annotations

import errno
import struct
import sys
import zlib
from array import array
from dataclasses import dataclass, field
from typing import IO, Callable, Mapping

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (Attachment, AttachmentIndex, Channel, ChunkIndex, DataEnd,
                          Footer, Header, Metadata, MetadataIndex, Schema, Statistics,
                          SummaryOffset)

MAGIC = b'\x89MCAP0\r\n'
_MSG = struct.Struct('<BQHIQQ')           # opcode, length, channel, sequence, log, publish
_MSG_BODY = 2 + 4 + 8 + 8
_INDEX_HEAD = struct.Struct('<BQHI')      # opcode, length, channel, records byte length
#: chunk record head: opcode, length, start, end, uncompressed size, CRC, compression length
_CHUNK_HEAD = struct.Struct('<BQQQQII')


@dataclass
class Committed:
    """What the file holds up to its last complete chunk (statistics of the summary)."""

    offset: int = 0
    message_count: int = 0
    start: int = 0
    end: int = 0
    chunk_count: int = 0
    channel_counts: dict[int, int] = field(default_factory=dict)


def _compress(data: bytes | bytearray, compression: str) -> bytes | bytearray:
    """Compress a chunk's records (the buffer itself for no compression)."""
    if compression == 'zstd':
        import zstandard    # lazy: only the chosen compressor is loaded
        return zstandard.compress(data)
    if compression == 'lz4':
        import lz4.frame    # lazy, as above
        return bytes(lz4.frame.compress(data))
    return data


class McapFile:
    """An MCAP file being written to ``stream`` (a binary file opened for writing).

    Args:
        stream: the file, positioned at 0, unbuffered (``open(path, 'wb', buffering=0)``:
            a failed write must leave nothing in a Python buffer).
        compression: 'zstd', 'lz4' or '' (none).
        profile, library: header fields.

    Every method may raise OSError from the file; after one, call
    :meth:`close_after_failure`.
    """

    def __init__(self, stream: IO[bytes], compression: str, profile: str,
                 library: str) -> None:
        self._f = stream
        self.compression = compression
        self.schemas: dict[int, Schema] = {}
        self.channels: dict[int, Channel] = {}
        self._chunk = bytearray()
        self._chunk_start = 2**63 - 1
        self._chunk_end = 0
        self._chunk_msgs = 0
        self._index: dict[int, array[int]] = {}
        self._pending_defs: list[bytes] = []   # schema/channel records for the next chunk
        self._chunk_indexes = bytearray()       # serialized ChunkIndex records
        self._metadata_indexes: list[MetadataIndex] = []
        self._attachment_indexes: list[AttachmentIndex] = []
        self.committed = Committed()
        self.uncommitted_messages = 0
        self.failed = False
        self.finished = False
        b = RecordBuilder()
        Header(profile=profile, library=library).write(b)
        self._write(MAGIC + b.end())
        self.committed.offset = self._f.tell()

    # -- low level ------------------------------------------------------------------------
    def _write(self, data: bytes | bytearray) -> None:
        view = memoryview(data)
        while len(view):
            n = self._f.write(view)     # a raw file may write part of it (disk full)
            if not n:
                raise OSError(errno.ENOSPC, 'no space left on device')
            view = view[n:]

    @staticmethod
    def _record(record: object) -> bytes:
        b = RecordBuilder()
        record.write(b)         # type: ignore[attr-defined]
        return bytes(b.end())

    # -- definitions ----------------------------------------------------------------------
    def add_schema(self, schema_id: int, name: str, encoding: str, data: bytes) -> None:
        """Register a schema; its record goes into the next chunk (and the summary)."""
        schema = Schema(id=schema_id, name=name, encoding=encoding, data=data)
        self.schemas[schema_id] = schema
        self._pending_defs.append(self._record(schema))

    def add_channel(self, channel_id: int, schema_id: int, topic: str, encoding: str,
                    metadata: Mapping[str, str]) -> None:
        """Register a channel; its record goes into the next chunk (and the summary)."""
        channel = Channel(id=channel_id, schema_id=schema_id, topic=topic,
                          message_encoding=encoding, metadata=dict(metadata))
        self.channels[channel_id] = channel
        self.committed.channel_counts.setdefault(channel_id, 0)
        self._pending_defs.append(self._record(channel))

    # -- messages -------------------------------------------------------------------------
    def add_message(self, channel_id: int, log_time: int, publish_time: int,
                    sequence: int, data: bytes) -> None:
        """Append a message to the open chunk (memory only until :meth:`flush_chunk`)."""
        chunk = self._chunk
        if self._pending_defs:
            for rec in self._pending_defs:
                chunk += rec
            self._pending_defs.clear()
        idx = self._index.get(channel_id)
        if idx is None:
            idx = self._index[channel_id] = array('Q')
        idx.append(log_time)
        idx.append(len(chunk))
        chunk += _MSG.pack(Opcode.MESSAGE, _MSG_BODY + len(data), channel_id,
                           sequence & 0xFFFFFFFF, log_time, publish_time)
        chunk += data
        if log_time < self._chunk_start:
            self._chunk_start = log_time
        if log_time > self._chunk_end:
            self._chunk_end = log_time
        self._chunk_msgs += 1
        self.uncommitted_messages += 1

    @property
    def open_chunk_bytes(self) -> int:
        """Uncompressed bytes of the open chunk."""
        return len(self._chunk)

    def flush_chunk(self) -> None:
        """Write the open chunk and its message indexes (nothing if it has no message).

        The chunk record is written from the open buffer and the compressed bytes as
        they are (no copy into a record builder), so a 1 MB chunk allocates only its
        compressed form.
        """
        if not self._chunk_msgs:
            return
        data = self._chunk
        compressed = _compress(data, self.compression)
        comp = self.compression.encode()
        body = 8 + 8 + 8 + 4 + 4 + len(comp) + 8 + len(compressed)
        head = _CHUNK_HEAD.pack(Opcode.CHUNK, body, self._chunk_start, self._chunk_end,
                                len(data), zlib.crc32(data), len(comp)) + comp + \
            struct.pack('<Q', len(compressed))
        start = self.committed.offset
        chunk_length = len(head) + len(compressed)
        indexes = bytearray()
        offsets: dict[int, int] = {}
        counts: dict[int, int] = {}
        for cid, idx in self._index.items():
            offsets[cid] = start + chunk_length + len(indexes)
            records = idx.tobytes() if sys.byteorder == 'little' else _swapped(idx)
            indexes += _INDEX_HEAD.pack(Opcode.MESSAGE_INDEX, 2 + 4 + len(records), cid,
                                        len(records))
            indexes += records
            counts[cid] = len(idx) // 2
        self._write(head)
        self._write(compressed)
        self._write(indexes)
        self._f.flush()
        del compressed
        index = self._record(_chunk_index(
            self._chunk_start, self._chunk_end, start, chunk_length, offsets,
            len(indexes), self.compression, body - (8 + 8 + 8 + 4 + 4 + len(comp) + 8),
            len(data)))
        c = self.committed
        if not c.message_count:
            c.start = self._chunk_start
        c.start = min(c.start, self._chunk_start)
        c.end = max(c.end, self._chunk_end)
        c.message_count += self._chunk_msgs
        c.chunk_count += 1
        for cid, n in counts.items():
            c.channel_counts[cid] = c.channel_counts.get(cid, 0) + n
        c.offset = start + chunk_length + len(indexes)
        self._chunk_indexes += index
        self._reset_chunk()

    def _reset_chunk(self) -> None:
        self._chunk = bytearray()
        self._index = {}
        self._chunk_start = 2**63 - 1
        self._chunk_end = 0
        self._chunk_msgs = 0
        self.uncommitted_messages = 0

    # -- metadata, attachments ------------------------------------------------------------
    def add_metadata(self, name: str, metadata: Mapping[str, str]) -> None:
        """Write a metadata record now (after the open chunk, which is flushed first)."""
        self.flush_chunk()
        rec = self._record(Metadata(name=name, metadata=dict(metadata)))
        offset = self.committed.offset
        self._write(rec)
        self._f.flush()
        self.committed.offset = offset + len(rec)
        self._metadata_indexes.append(MetadataIndex(offset=offset, length=len(rec),
                                                    name=name))

    def add_attachment(self, log_time: int, create_time: int, name: str, media_type: str,
                       data: bytes) -> None:
        """Write an attachment record now (the open chunk is flushed first)."""
        self.flush_chunk()
        rec = self._record(Attachment(log_time=log_time, create_time=create_time,
                                      name=name, media_type=media_type, data=data))
        offset = self.committed.offset
        self._write(rec)
        self._f.flush()
        self.committed.offset = offset + len(rec)
        self._attachment_indexes.append(AttachmentIndex(
            offset=offset, length=len(rec), log_time=log_time, create_time=create_time,
            data_size=len(data), name=name, media_type=media_type))

    # -- end ------------------------------------------------------------------------------
    def _summary(self, summary_start: int) -> bytes:
        c = self.committed
        out = bytearray()
        offsets = []

        def group(opcode: int, records: list[bytes] | bytes) -> None:
            start = len(out)
            for rec in ([records] if isinstance(records, (bytes, bytearray)) else records):
                out.extend(rec)
            if len(out) > start:
                offsets.append(SummaryOffset(group_opcode=opcode,
                                             group_start=summary_start + start,
                                             group_length=len(out) - start))

        group(Opcode.SCHEMA, [self._record(s) for s in self.schemas.values()])
        group(Opcode.CHANNEL, [self._record(ch) for ch in self.channels.values()])
        group(Opcode.STATISTICS, self._record(Statistics(
            message_count=c.message_count, schema_count=len(self.schemas),
            channel_count=len(self.channels), attachment_count=len(self._attachment_indexes),
            metadata_count=len(self._metadata_indexes), chunk_count=c.chunk_count,
            message_start_time=c.start if c.message_count else 0,
            message_end_time=c.end if c.message_count else 0,
            channel_message_counts=dict(c.channel_counts))))
        group(Opcode.CHUNK_INDEX, bytes(self._chunk_indexes))
        group(Opcode.ATTACHMENT_INDEX, [self._record(a) for a in self._attachment_indexes])
        group(Opcode.METADATA_INDEX, [self._record(m) for m in self._metadata_indexes])
        summary_offset_start = summary_start + len(out)
        for so in offsets:
            out += self._record(so)
        footer_head = struct.pack('<BQQQ', Opcode.FOOTER, 8 + 8 + 4, summary_start,
                                  summary_offset_start)
        crc = zlib.crc32(bytes(out) + footer_head)
        return bytes(out) + footer_head + struct.pack('<I', crc) + MAGIC

    def finish(self) -> None:
        """Write the open chunk, DataEnd, summary, footer and closing magic."""
        self.flush_chunk()
        end = self._record(DataEnd(data_section_crc=0))
        self._write(end + self._summary(self.committed.offset + len(end)))
        self._f.flush()
        self.finished = True

    def close_after_failure(self) -> str:
        """After a failed write: keep every complete chunk and finish the file if possible.

        The file is truncated to the last complete chunk (``committed.offset``); the
        messages of the open chunk are dropped (``uncommitted_messages`` says how many).
        Then the summary is written; if that does not fit either, a summary-less end
        (DataEnd + footer, 46 bytes); if even that fails the file stays unfinished at
        the last complete chunk (``bag recover`` reads it). Returns what was done.
        """
        self.failed = True
        end = self._record(DataEnd(data_section_crc=0))
        minimal = end + self._record(Footer(summary_start=0, summary_offset_start=0,
                                            summary_crc=0)) + MAGIC

        def with_summary() -> bytes:
            return end + self._summary(self.committed.offset + len(end))

        def without_summary() -> bytes:
            return minimal

        attempts: tuple[tuple[str, Callable[[], bytes]], ...] = (
            ('with summary', with_summary), ('without summary', without_summary))
        for what, build in attempts:
            try:
                self._truncate()
                self._write(build())
                self._f.flush()
                self.finished = True
                return f'finished {what} at the last complete chunk'
            except OSError:
                continue
        try:
            self._truncate()
        except OSError:
            pass
        return 'left unfinished at the last complete chunk (run `bag recover`)'

    def _truncate(self) -> None:
        self._f.seek(self.committed.offset)
        self._f.truncate(self.committed.offset)


def _chunk_index(start: int, end: int, offset: int, length: int, offsets: dict[int, int],
                 index_length: int, compression: str, compressed: int,
                 uncompressed: int) -> ChunkIndex:
    return ChunkIndex(message_start_time=start, message_end_time=end,
                      chunk_start_offset=offset, chunk_length=length,
                      message_index_offsets=offsets, message_index_length=index_length,
                      compression=compression, compressed_size=compressed,
                      uncompressed_size=uncompressed)


def _swapped(idx: array[int]) -> bytes:
    copy = array('Q', idx)
    copy.byteswap()
    return copy.tobytes()
