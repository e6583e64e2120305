"""Recover (reindex) an unfinished or damaged bag: rebuild a finished MCAP and metadata.yaml.

A recorder killed with SIGKILL leaves ``<bag>/<bag>_0.mcap`` without summary and footer
and no metadata.yaml; a disk error may damage a chunk in the middle of a finished file.
Everything intact is kept: schemas, channels (with their offered QoS; from the summary
when it is readable, so a channel whose defining chunk is damaged is not lost), the
run-config metadata, attachments and every message of every intact chunk. A damaged
chunk is skipped through the summary's chunk indexes, or, without a summary, by scanning
for the next valid record (see `auv_dive_bag.reader.iter_records`); only its messages
are lost. The recorder flushes a chunk at least every ``max_chunk_interval`` seconds, so
a SIGKILL loses at most that interval (plus DDS queues not yet taken).

A recovery that is refused or fails leaves nothing behind (no ``<bag>.recovering``).
"""
from __future__ import annotations

import os
import shutil
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterator

from mcap.records import Attachment, Channel, Message, Metadata, Schema

from .errors import BagError
from .reader import ScanResult, find_mcap, iter_records, parse_qos_text, summary_scan
from .writer import RUN_CONFIG_RECORD, BagWriter


@dataclass
class RecoverResult:
    """Outcome of :func:`recover`."""

    path: Path               # the recovered bag directory
    messages: int            # messages recovered
    topics: dict[str, int]   # topic -> messages recovered
    bytes_kept: int          # bytes of the original file that were readable
    bytes_total: int         # size of the original file
    problem: str | None      # why the original was unreadable past bytes_kept
    backup: Path | None      # where the original MCAP was kept (in-place recovery)
    damaged: list[tuple[int, int, str]] = field(default_factory=list)  # skipped ranges

    def summary(self) -> str:
        """One line saying what was recovered."""
        lost = sum(b - a for a, b, _ in self.damaged)
        why = f'; {self.problem}' if self.problem else ''
        return (f'recovered {self.messages} messages on {len(self.topics)} topic(s) into '
                f'{self.path} ({self.bytes_total - lost}/{self.bytes_total} bytes intact, '
                f'{lost} skipped{why})')


def recover(path: str | os.PathLike[str], output: str | os.PathLike[str] | None = None,
            compression: str = 'zstd') -> RecoverResult:
    """Rebuild a finished rosbag2 MCAP bag from an unfinished, truncated or damaged one.

    Args:
        path: bag directory (or its .mcap file).
        output: new bag directory; default: in place (the original MCAP is kept as
            ``<name>.mcap.unfinished`` next to the new one).
        compression: chunk compression of the rebuilt file.

    Raises:
        BagReadError: nothing is readable (not MCAP, cut inside the header), or
            metadata.yaml names a file outside the bag.
        BagExistsError: ``output`` exists.
        BagError: an earlier in-place recovery's backup is in the way.
    """
    bag_dir, mcap_path, _ = find_mcap(Path(path))
    total = mcap_path.stat().st_size
    in_place = output is None
    backup = mcap_path.with_name(mcap_path.name + '.unfinished') if in_place else None
    if backup is not None and backup.exists():
        msg = f'{str(backup)!r} exists: an earlier recovery kept the original there'
        raise BagError(msg)
    target = Path(output) if output is not None else \
        bag_dir.with_name(bag_dir.name + '.recovering')
    if in_place and target.exists():
        shutil.rmtree(target)
    summary = summary_scan(mcap_path)
    scan = ScanResult(offsets=list(summary.offsets) if summary else [])
    records = iter_records(mcap_path, scan)   # checks the header before anything is made
    first = next(records, None)
    created = False
    try:
        writer = BagWriter(target, compression=compression, chunk_interval=3600.0)
        created = True
        topics = _copy(writer, records if first is None else _chain(first, records),
                       summary)
        writer.close()
        if in_place:
            assert backup is not None
            new_name = f'{bag_dir.name}_0.mcap'
            os.replace(mcap_path, backup)
            os.replace(target / writer.filename, bag_dir / new_name)
            meta = (target / 'metadata.yaml').read_text(encoding='utf8')
            (bag_dir / 'metadata.yaml').write_text(meta.replace(writer.filename, new_name),
                                                   encoding='utf8')
            shutil.rmtree(target)
            target = bag_dir
    except BaseException:
        if created and (in_place or target.exists()):
            shutil.rmtree(target, ignore_errors=True)
        raise
    return RecoverResult(target, sum(topics.values()), topics, scan.good_offset, total,
                         scan.problem, backup, list(scan.damaged))


def _chain(first: object, rest: Iterator[object]) -> Iterator[object]:
    yield first
    yield from rest


def _copy(writer: BagWriter, records: Iterator[object], summary: ScanResult | None
          ) -> dict[str, int]:
    """Stream the readable records into ``writer``; return topic -> messages kept."""
    schemas: dict[int, Schema] = dict(summary.schemas) if summary else {}
    channels: dict[int, Channel] = dict(summary.channels) if summary else {}
    ids: dict[int, int] = {}
    by_topic: dict[str, int] = {}

    def channel_id(old: int) -> int | None:
        cid = ids.get(old)
        if cid is not None:
            return cid
        ch = channels.get(old)
        schema = schemas.get(ch.schema_id) if ch is not None else None
        if ch is None or schema is None:
            return None
        if ch.topic in by_topic:          # a second channel of one topic: merge
            ids[old] = by_topic[ch.topic]
            return ids[old]
        cid = writer.add_topic(
            ch.topic, schema.name, parse_qos_text(ch.metadata.get('offered_qos_profiles', '')),
            definition=schema.data.decode(), rihs01=ch.metadata.get('topic_type_hash', ''),
            serialization_format=ch.message_encoding)
        ids[old] = by_topic[ch.topic] = cid
        return cid

    config_done = False
    for rec in records:
        if isinstance(rec, Message):
            cid = channel_id(rec.channel_id)
            if cid is not None:
                writer.write(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
        elif isinstance(rec, Schema):
            schemas.setdefault(rec.id, rec)
        elif isinstance(rec, Channel):
            channels.setdefault(rec.id, rec)
        elif isinstance(rec, Metadata) and rec.name == RUN_CONFIG_RECORD and not config_done:
            writer.run_config = dict(rec.metadata)
            writer.add_metadata(rec.name, rec.metadata)
            config_done = True
        elif isinstance(rec, Attachment):
            writer.add_attachment(rec.name, rec.media_type, rec.data, rec.log_time)
    return {t.name: t.count for t in writer.topics.values()}
