"""Robust reading of rosbag2 MCAP bags, finished or not (truncated, killed recorder).

The MCAP file is scanned record by record with every length checked against the bytes
left in the file, so a cut anywhere (inside the magic/header, mid-chunk, before the
footer) gives either a :class:`BagReadError` naming the offset (nothing usable) or the
readable prefix with ``Bag.truncated`` set and ``Bag.problem`` saying where and why.
Scanning never seeks past the end and never waits for data, so it cannot hang.
"""
from __future__ import annotations

import os
import re
import struct
import warnings
import zlib
from dataclasses import dataclass, field
from io import BytesIO
from pathlib import Path
from typing import Any, Iterable, Iterator, NamedTuple

import yaml
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import (Attachment, Channel, Chunk, DataEnd, Footer, Header, Message,
                          Metadata, Schema)
from mcap.stream_reader import breakup_chunk

from .errors import BagReadError, MissingTopicsError, TruncatedBagError
from .msgdefs import deserialize, register_schema, typestore
from .writer import RUN_CONFIG_RECORD

MAGIC = bytes([137, 77, 67, 65, 80, 48, 13, 10])
MAX_METADATA_BYTES = 16 * 1024 * 1024   # a metadata.yaml is a few kB; refuse absurd ones
_RECORD_HEAD = struct.Struct('<BQ')


class RawMessage(NamedTuple):
    """One serialized message of a bag (times in ns)."""

    topic: str
    msgtype: str
    log_time: int
    publish_time: int
    data: bytes
    sequence: int


@dataclass
class TopicInfo:
    """A topic of a bag: type, message count, offered QoS (rosbag2 v9 dicts), schema."""

    name: str
    msgtype: str
    count: int = 0
    qos: list[dict[str, Any]] = field(default_factory=list)
    definition: str = ''
    rihs01: str = ''


@dataclass
class ScanResult:
    """What a scan of an MCAP file found."""

    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    counts: dict[int, int] = field(default_factory=dict)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    header: Header | None = None
    start: int = 0
    end: int = 0
    data_end: bool = False
    finished: bool = False
    good_offset: int = 0        # bytes up to the last complete record of the data section
    problem: str | None = None  # why scanning stopped early (None: complete file)
    #: damaged byte ranges skipped (start, end, reason); end = where reading resumed
    damaged: list[tuple[int, int, str]] = field(default_factory=list)
    #: record offsets known from the summary (chunks, metadata, attachments, DataEnd)
    offsets: list[int] = field(default_factory=list)


_RECORD_CLASSES: dict[int, Any] = {
    Opcode.HEADER: Header, Opcode.SCHEMA: Schema, Opcode.CHANNEL: Channel,
    Opcode.CHUNK: Chunk, Opcode.METADATA: Metadata, Opcode.ATTACHMENT: Attachment,
    Opcode.DATA_END: DataEnd, Opcode.FOOTER: Footer}


def _parse(opcode: int, body: bytes) -> Any:
    stream = ReadDataStream(BytesIO(body))
    cls = _RECORD_CLASSES.get(opcode)
    if opcode == Opcode.MESSAGE:
        return Message.read(stream, len(body))
    return cls.read(stream) if cls is not None else None


_MSG_HEAD = struct.Struct('<HIQQ')


def _chunk_records(chunk: Chunk) -> list[Any]:
    """Decompress a chunk, check its CRC and return its records (fast message path)."""
    if chunk.compression in ('zstd', 'lz4'):
        data = _decompress(chunk)
    elif not chunk.compression:
        data = chunk.data
    else:
        return breakup_chunk(chunk, validate_crc=True)
    if chunk.uncompressed_crc and zlib.crc32(data) != chunk.uncompressed_crc:
        msg = f'chunk CRC mismatch ({zlib.crc32(data)} != {chunk.uncompressed_crc})'
        raise ValueError(msg)
    out: list[Any] = []
    view = memoryview(data)
    pos, end = 0, len(data)
    head = _RECORD_HEAD
    mhead = _MSG_HEAD
    while pos < end:
        opcode, length = head.unpack_from(view, pos)
        start = pos + 9
        pos = start + length
        if pos > end:
            msg = 'record runs past the end of its chunk'
            raise ValueError(msg)
        if opcode == Opcode.MESSAGE:
            cid, seq, log_time, pub_time = mhead.unpack_from(view, start)
            out.append(Message(channel_id=cid, sequence=seq, log_time=log_time,
                               publish_time=pub_time, data=bytes(view[start + 22:pos])))
        elif opcode in (Opcode.CHANNEL, Opcode.SCHEMA):
            out.append(_parse(opcode, bytes(view[start:pos])))
    return out


def _decompress(chunk: Chunk) -> bytes:
    if chunk.compression == 'zstd':
        import zstandard    # lazy: the codec of the chunks at hand only
        out: bytes = zstandard.decompress(chunk.data, chunk.uncompressed_size)
        return out
    import lz4.frame        # lazy, as above
    data: bytes = lz4.frame.decompress(chunk.data)
    return data


# A record head whose opcode may start the data section after damage, with a length
# below 2**40 (the top three length bytes zero); zero-width, so candidates may overlap.
_CANDIDATE = re.compile(rb'(?=[\x06\x09\x0c\x0f][\x00-\xff]{5}\x00\x00\x00)')
_RESYNC_OPCODES = (Opcode.CHUNK, Opcode.ATTACHMENT, Opcode.METADATA, Opcode.DATA_END)
_SCAN_BLOCK = 4 * 1024 * 1024


def _read_record(f: Any, offset: int, size: int) -> tuple[int, Any, list[Any] | None]:
    """Parse the record at ``offset``: (length, record, chunk records or None).

    Raises:
        ValueError: cut off, corrupt, or a chunk whose CRC does not match.
    """
    f.seek(offset)
    head = f.read(9)
    if len(head) < 9:
        msg = f'file ends at byte {size} inside a record head'
        raise EOFError(msg)
    opcode, length = _RECORD_HEAD.unpack(head)
    if length > size - offset - 9:
        msg = (f'record (opcode 0x{opcode:02x}, {length} bytes) at byte {offset} is cut '
               f'off: file ends at byte {size}')
        raise EOFError(msg)
    body = f.read(length)
    record = _parse(opcode, body)
    inner = _chunk_records(record) if isinstance(record, Chunk) else None
    if isinstance(record, DataEnd) and length != 4:
        msg = 'DataEnd record of the wrong length'
        raise ValueError(msg)
    return length, record, inner


def _resync(f: Any, size: int, start: int, known: list[int]) -> int | None:
    """Offset of the next intact record at or after ``start`` (None: none left).

    With the summary's record offsets (``known``) the next one that parses is taken;
    without, the file is scanned for a chunk (CRC-checked), attachment, metadata or
    DataEnd record that parses completely.
    """
    def valid(p: int) -> bool:
        try:
            _, rec, _ = _read_record(f, p, size)
        except Exception:  # noqa: BLE001 - any failure: not a record start
            return False
        return isinstance(rec, (Chunk, Attachment, Metadata, DataEnd))

    if known:
        return next((p for p in known if p >= start and valid(p)), None)
    pos = start
    while pos < size:
        f.seek(pos)
        block = f.read(_SCAN_BLOCK + 8)
        for m in _CANDIDATE.finditer(block):
            p = pos + m.start()
            if p >= pos + _SCAN_BLOCK:
                break
            if block[m.start()] in _RESYNC_OPCODES and valid(p):
                return p
        pos += _SCAN_BLOCK
    return None


def iter_records(path: Path, result: ScanResult, resync: bool = True) -> Iterator[Any]:
    """Yield the data-section records of an MCAP file (chunks expanded) in file order.

    A corrupt record (bad CRC, garbage, a length past the end) is skipped: reading goes
    on at the next intact record, found through ``result.offsets`` (the summary's
    indexes) or by scanning, and the skipped range goes to ``result.damaged``. Reading
    stops at DataEnd or where nothing intact follows (a truncated file); ``result``
    receives the offset of the last good record and, if it stopped early, why
    (``problem``). With ``resync=False`` it stops at the first corrupt record.

    Raises:
        BagReadError: the file is not MCAP or is cut inside its magic/header.
    """
    size = path.stat().st_size
    known = sorted(result.offsets)
    with open(path, 'rb') as f:
        magic = f.read(8)
        if len(magic) < 8 or magic != MAGIC[:len(magic)] or size < 8:
            what = 'truncated inside the MCAP magic' if magic == MAGIC[:len(magic)] \
                else 'not an MCAP file (bad magic)'
            msg = f'{str(path)!r}: {what} ({size} bytes); nothing is readable'
            raise BagReadError(msg)
        offset = 8
        first = True
        while True:
            try:
                length, record, inner = _read_record(f, offset, size)
            except Exception as exc:  # noqa: BLE001 - corrupt or cut record
                if first:
                    msg = f'{str(path)!r}: truncated inside the MCAP header ({size} bytes)'
                    raise BagReadError(msg) from exc
                cut = isinstance(exc, EOFError)
                reason = str(exc) if cut else \
                    f'corrupt record at byte {offset}: {exc}'
                nxt = _resync(f, size, offset + 1, known) if resync else None
                if nxt is None:
                    result.problem = reason if cut or not resync else \
                        f'{reason}; nothing intact after it'
                    if cut and offset >= size - 9 and not result.damaged:
                        result.problem = (f'file ends at byte {size} before the end of '
                                          f'the data section (unfinished or truncated bag)')
                    if offset < size:
                        result.damaged.append((offset, size, reason))
                    break
                result.damaged.append((offset, nxt, reason))
                offset = nxt
                continue
            if first:
                if not isinstance(record, Header):
                    msg = f'{str(path)!r}: first record is not an MCAP header'
                    raise BagReadError(msg)
                first = False
            offset += 9 + length
            if inner is not None:
                yield from inner
            elif isinstance(record, DataEnd):
                result.good_offset = offset
                result.data_end = True
                break
            elif record is not None:
                yield record
            result.good_offset = offset
        if result.data_end:
            f.seek(max(0, size - 8))
            tail = f.read(8)
            result.finished = tail == MAGIC and size >= 8 + 37
            if not result.finished:
                result.problem = f'summary/footer is incomplete (file ends at byte {size})'
        skipped = [(a, b) for a, b, _ in result.damaged if b < size]
        if skipped:
            where = 'damaged, skipped ' + ', '.join(f'bytes {a}-{b}' for a, b in skipped)
            result.problem = where if result.problem is None else \
                f'{where}; {result.problem}'


def summary_scan(path: Path) -> ScanResult | None:
    """Read a finished MCAP's summary (no data pass); None if it has no usable one."""
    size = path.stat().st_size
    if size < 8 + 37:
        return None
    try:
        with open(path, 'rb') as f:
            f.seek(size - 8)
            if f.read(8) != MAGIC:
                return None
            f.seek(0)
            reader = make_reader(f)
            summary = reader.get_summary()
            if summary is None or summary.statistics is None:
                return None
            res = ScanResult(schemas=dict(summary.schemas), channels=dict(summary.channels),
                             counts=dict(summary.statistics.channel_message_counts),
                             header=reader.get_header(), data_end=True, finished=True)
            res.metadata = list(reader.iter_metadata())
            res.offsets = sorted(
                [c.chunk_start_offset for c in summary.chunk_indexes]
                + [m.offset for m in summary.metadata_indexes]
                + [a.offset for a in summary.attachment_indexes])
            footer = _footer(f, size)
            if footer is not None and footer.summary_start > 13:
                res.offsets.append(footer.summary_start - 13)     # the DataEnd record
            if res.counts:
                res.start = summary.statistics.message_start_time
                res.end = summary.statistics.message_end_time
            res.good_offset = size
            return res
    except Exception:  # any inconsistency: fall back to the sequential scan
        return None


def _footer(f: Any, size: int) -> Footer | None:
    f.seek(size - 8 - 29)
    raw = f.read(29)
    if len(raw) != 29 or raw[0] != Opcode.FOOTER:
        return None
    rec = _parse(Opcode.FOOTER, raw[9:])
    return rec if isinstance(rec, Footer) else None


def scan(path: Path) -> ScanResult:
    """Scan an MCAP file: schemas, channels, per-channel counts, metadata, attachments.

    A finished file is described from its summary section; an unfinished or damaged one
    is read record by record up to the first incomplete record.
    """
    fast = summary_scan(path)
    if fast is not None:
        return fast
    return full_scan(path)


def full_scan(path: Path) -> ScanResult:
    """Scan every record of the data section (see :func:`scan`)."""
    res = ScanResult()
    start, end = 2**63 - 1, 0
    counts = res.counts
    for rec in iter_records(path, res):
        if isinstance(rec, Message):
            counts[rec.channel_id] = counts.get(rec.channel_id, 0) + 1
            if rec.log_time < start:
                start = rec.log_time
            if rec.log_time > end:
                end = rec.log_time
        elif isinstance(rec, Channel):
            res.channels[rec.id] = rec
        elif isinstance(rec, Schema):
            res.schemas[rec.id] = rec
        elif isinstance(rec, Metadata):
            res.metadata.append(rec)
        elif isinstance(rec, Attachment):
            res.attachments.append(rec)
        elif isinstance(rec, Header):
            res.header = rec
    res.start, res.end = (start, end) if counts else (0, 0)
    return res


def parse_qos_text(text: str) -> list[dict[str, Any]]:
    """Parse offered_qos_profiles as stored in channel metadata (YAML list text)."""
    if not text.strip():
        return []
    try:
        value = yaml.safe_load(text)
    except (yaml.YAMLError, RecursionError, ValueError):
        return []
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        return []
    return [dict(v) for v in value]


def _metadata_error(meta_path: Path, what: str) -> BagReadError:
    return BagReadError(f'{str(meta_path)!r} is not rosbag2 metadata: {what}')


def read_metadata(meta_path: Path) -> dict[str, Any]:
    """Read and check a metadata.yaml (untrusted input): the fields the readers use.

    Raises:
        BagReadError: not YAML, not a rosbag2_bagfile_information mapping, or a field of
            the wrong type (one line naming the field).
    """
    try:
        text = meta_path.read_text(encoding='utf8')
    except (OSError, UnicodeDecodeError) as exc:
        msg = f'cannot read {str(meta_path)!r}: {exc}'
        raise BagReadError(msg) from exc
    if len(text) > MAX_METADATA_BYTES:
        raise _metadata_error(meta_path, f'larger than {MAX_METADATA_BYTES} bytes')
    try:
        doc = yaml.safe_load(text)
    except (yaml.YAMLError, RecursionError, ValueError) as exc:
        what = ' '.join(str(exc).split()) or type(exc).__name__
        raise _metadata_error(meta_path, what) from exc
    meta = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
    if not isinstance(meta, dict):
        raise _metadata_error(meta_path, 'no rosbag2_bagfile_information mapping')
    files = meta.get('relative_file_paths')
    if files is not None and not (isinstance(files, list)
                                  and all(isinstance(f, str) for f in files)):
        raise _metadata_error(meta_path, 'relative_file_paths is not a list of strings')
    topics = meta.get('topics_with_message_count')
    if topics is not None and not (
            isinstance(topics, list) and all(
                isinstance(t, dict) and isinstance(t.get('topic_metadata', {}), dict)
                for t in topics)):
        raise _metadata_error(meta_path, 'topics_with_message_count is not a list of '
                                         'topic mappings')
    custom = meta.get('custom_data')
    if custom is not None and not isinstance(custom, dict):
        raise _metadata_error(meta_path, 'custom_data is not a mapping')
    return meta


def bag_file(bag_dir: Path, name: str) -> Path:
    """Return ``bag_dir / name`` for a storage file named in metadata.yaml.

    Raises:
        BagReadError: ``name`` is absolute or leads outside the bag directory (a bag is
            untrusted input: it may only name files inside itself).
    """
    rel = Path(name)
    if not name or rel.is_absolute() or '..' in rel.parts or name != name.strip():
        msg = (f'bag {str(bag_dir)!r}: storage file {name!r} in metadata.yaml is not a '
               f'plain name inside the bag directory; refused')
        raise BagReadError(msg)
    path = bag_dir / rel
    try:
        inside = path.resolve().is_relative_to(bag_dir.resolve())
    except (OSError, RuntimeError):
        inside = False
    if not inside:
        msg = (f'bag {str(bag_dir)!r}: storage file {name!r} resolves outside the bag '
               f'directory (symlink); refused')
        raise BagReadError(msg)
    return path


def find_mcap(path: Path) -> tuple[Path, Path, dict[str, Any] | None]:
    """Return (bag dir, MCAP file, metadata.yaml mapping or None) for a bag dir or file.

    Raises:
        BagReadError: no such bag, no MCAP file, a malformed metadata.yaml or one that
            names a file outside the bag directory.
    """
    if path.is_file():
        return path.parent, path, None
    if not path.is_dir():
        msg = f'bag {str(path)!r} does not exist'
        raise BagReadError(msg)
    meta = None
    meta_path = path / 'metadata.yaml'
    if meta_path.is_file():
        meta = read_metadata(meta_path)
        files = [bag_file(path, f) for f in meta.get('relative_file_paths') or []]
        if files and files[0].is_file():
            return path, files[0], meta
    found = sorted(p for p in path.glob('*.mcap') if p.is_file() and not p.is_symlink())
    if not found:
        msg = f'bag directory {str(path)!r} holds no .mcap file'
        raise BagReadError(msg)
    return path, found[0], meta


class Bag:
    """A bag opened for reading; see :func:`open_bag`."""

    def __init__(self, path: str | os.PathLike[str], strict: bool = False) -> None:
        self.path, self.mcap_path, self.metadata = find_mcap(Path(path))
        self.scan = scan(self.mcap_path)
        self.finished = self.scan.finished
        self.truncated = self.scan.problem is not None
        self.problem = self.scan.problem
        if self.truncated:
            text = f'bag {str(self.path)!r} is unfinished/truncated: {self.problem}; ' \
                   f'reading the first {sum(self.scan.counts.values())} messages ' \
                   f'(run `bag recover {self.path}` to rebuild it)'
            if strict:
                raise TruncatedBagError(text)
            warnings.warn(text, stacklevel=2)
        self.topics: dict[str, TopicInfo] = {}
        for cid, ch in self.scan.channels.items():
            schema = self.scan.schemas.get(ch.schema_id)
            msgtype = schema.name if schema else ''
            definition = schema.data.decode() if schema else ''
            if ch.topic in self.topics:
                self.topics[ch.topic].count += self.scan.counts.get(cid, 0)
                continue
            self.topics[ch.topic] = TopicInfo(
                ch.topic, msgtype, self.scan.counts.get(cid, 0),
                parse_qos_text(ch.metadata.get('offered_qos_profiles', '')), definition,
                ch.metadata.get('topic_type_hash', ''))
        if self.metadata:
            for entry in self.metadata.get('topics_with_message_count') or []:
                meta = entry.get('topic_metadata') or {}
                name = meta.get('name')
                info = self.topics.get(name) if isinstance(name, str) else None
                qos = meta.get('offered_qos_profiles')
                if info is not None and isinstance(qos, list) and qos and all(
                        isinstance(q, dict) for q in qos):
                    info.qos = [dict(q) for q in qos]

    @property
    def message_count(self) -> int:
        """Number of readable messages."""
        return sum(t.count for t in self.topics.values())

    @property
    def start_time(self) -> int:
        """Earliest log time, ns (0 for an empty bag)."""
        return self.scan.start

    @property
    def end_time(self) -> int:
        """Latest log time, ns."""
        return self.scan.end

    @property
    def run_config(self) -> dict[str, str]:
        """The run configuration embedded by the recorder ({} if none)."""
        for rec in self.scan.metadata:
            if rec.name == RUN_CONFIG_RECORD:
                return dict(rec.metadata)
        return {}

    @property
    def custom_data(self) -> dict[str, str]:
        """rosbag2 custom_data of metadata.yaml ({} if none)."""
        if not self.metadata:
            return {}
        return dict(self.metadata.get('custom_data') or {})

    def resolve(self, name: str) -> str | None:
        """Return the bag's topic for ``name`` ('odom' matches '/odom' and '/ns/odom')."""
        if name in self.topics:
            return name
        full = '/' + name.lstrip('/')
        if full in self.topics:
            return full
        ends = [t for t in self.topics if t.endswith(full)]
        return ends[0] if len(ends) == 1 else None

    def require(self, names: Iterable[str]) -> dict[str, str]:
        """Map each needed topic name to the bag's topic; raise MissingTopicsError naming gaps.

        A topic with zero readable messages counts as missing.
        """
        found: dict[str, str] = {}
        missing: list[str] = []
        for name in names:
            topic = self.resolve(name)
            if topic is None or self.topics[topic].count == 0:
                missing.append(name)
            else:
                found[name] = topic
        if missing:
            have = ', '.join(f'{t} ({i.count})' for t, i in sorted(self.topics.items()))
            msg = (f'bag {str(self.path)!r} lacks topic(s) {", ".join(missing)} '
                   f'(has: {have or "no topics"})')
            raise MissingTopicsError(msg, missing)
        return found

    def messages(self, topics: Iterable[str] | None = None) -> Iterator[RawMessage]:
        """Yield the readable messages in file (= recording) order, optionally filtered."""
        wanted = None if topics is None else {self.resolve(t) or t for t in topics}
        channels: dict[int, tuple[str, str]] = {
            cid: (ch.topic, self.scan.schemas[ch.schema_id].name
                  if ch.schema_id in self.scan.schemas else '')
            for cid, ch in self.scan.channels.items()}
        result = ScanResult(offsets=list(self.scan.offsets))
        for rec in iter_records(self.mcap_path, result):
            if isinstance(rec, Channel):
                schema = self.scan.schemas.get(rec.schema_id)
                channels[rec.id] = (rec.topic, schema.name if schema else '')
            elif isinstance(rec, Message):
                topic, msgtype = channels.get(rec.channel_id, ('', ''))
                if wanted is None or topic in wanted:
                    yield RawMessage(topic, msgtype, rec.log_time, rec.publish_time,
                                     rec.data, rec.sequence)
        if result.problem and not self.truncated:  # damage the summary did not show
            self.truncated = True
            self.problem = result.problem
            warnings.warn(f'bag {str(self.path)!r} is damaged: {result.problem}; '
                          f'stopped reading there', stacklevel=2)

    def decoded(self, topics: Iterable[str] | None = None) -> Iterator[tuple[RawMessage, Any]]:
        """Yield (raw, decoded message) pairs; types come from the bag's own schemas."""
        store = typestore()
        for info in self.topics.values():
            if info.msgtype and info.msgtype not in store.fielddefs and info.definition:
                register_schema(info.msgtype, info.definition)
        for raw in self.messages(topics):
            yield raw, deserialize(raw.data, raw.msgtype)


def open_bag(path: str | os.PathLike[str], strict: bool = False) -> Bag:
    """Open a bag directory (or its .mcap file) for reading.

    Args:
        path: bag directory (with or without metadata.yaml) or an .mcap file.
        strict: raise TruncatedBagError for an unfinished bag instead of warning and
            reading its readable prefix.

    Raises:
        BagReadError: the path is no bag, or nothing in it is readable.
    """
    return Bag(path, strict=strict)
