"""Recover (reindex) an unfinished bag: rebuild a finished MCAP and metadata.yaml.

A recorder killed with SIGKILL leaves ``<bag>/<bag>_0.mcap`` without summary and footer
and no metadata.yaml. Every complete record up to the cut is kept: schemas, channels
(with their offered QoS), the run-config metadata, attachments and every message of
every complete chunk. The recorder flushes a chunk at least every ``max_chunk_interval``
seconds, so the loss is bounded by that interval (plus DDS queues not yet taken).
"""
from __future__ import annotations

import os
import shutil
from dataclasses import dataclass
from pathlib import Path

from mcap.records import Attachment, Channel, Message, Metadata, Schema

from .errors import BagError
from .reader import ScanResult, find_mcap, iter_records, parse_qos_text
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

    def summary(self) -> str:
        """One line saying what was recovered."""
        lost = self.bytes_total - self.bytes_kept
        why = f'; stopped: {self.problem}' if self.problem else ''
        return (f'recovered {self.messages} messages on {len(self.topics)} topic(s) into '
                f'{self.path} ({self.bytes_kept}/{self.bytes_total} bytes readable, '
                f'{lost} dropped{why})')


def recover(path: str | os.PathLike[str], output: str | os.PathLike[str] | None = None,
            compression: str = 'zstd') -> RecoverResult:
    """Rebuild a finished rosbag2 MCAP bag from an unfinished/truncated one.

    Args:
        path: bag directory (or its .mcap file).
        output: new bag directory; default: in place (the original MCAP is kept as
            ``<name>.mcap.unfinished`` next to the new one).
        compression: chunk compression of the rebuilt file.

    Raises:
        BagReadError: nothing is readable (not MCAP, cut inside the header).
        BagExistsError: ``output`` exists.
    """
    bag_dir, mcap_path, _ = find_mcap(Path(path))
    total = mcap_path.stat().st_size
    in_place = output is None
    target = Path(output) if output is not None else \
        bag_dir.with_name(bag_dir.name + '.recovering')
    if in_place and target.exists():
        shutil.rmtree(target)
    scan = ScanResult()
    records = iter_records(mcap_path, scan)
    # metadata + attachments must be known before the writer opens: collect first
    config: dict[str, str] = {}
    attachments: dict[str, tuple[str, bytes]] = {}
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    pending: list[object] = []
    for rec in records:
        if isinstance(rec, Metadata) and rec.name == RUN_CONFIG_RECORD:
            config = dict(rec.metadata)
        elif isinstance(rec, Attachment):
            attachments[rec.name] = (rec.media_type, rec.data)
        elif isinstance(rec, (Schema, Channel, Message)):
            pending.append(rec)
    writer = BagWriter(target, compression=compression, run_config=config,
                       attachments=attachments, chunk_interval=3600.0)
    ids: dict[int, int] = {}
    for rec in pending:
        if isinstance(rec, Schema):
            schemas[rec.id] = rec
        elif isinstance(rec, Channel):
            channels[rec.id] = rec
            schema = schemas.get(rec.schema_id)
            if schema is None or rec.topic in writer.topics:
                continue
            ids[rec.id] = writer.add_topic(
                rec.topic, schema.name, parse_qos_text(rec.metadata.get(
                    'offered_qos_profiles', '')),
                definition=schema.data.decode(), rihs01=rec.metadata.get('topic_type_hash', ''),
                serialization_format=rec.message_encoding)
        elif isinstance(rec, Message):
            cid = ids.get(rec.channel_id)
            if cid is None and rec.channel_id in channels:
                cid = ids.get(next((k for k, c in channels.items()
                                    if c.topic == channels[rec.channel_id].topic), -1))
            if cid is not None:
                writer.write(cid, rec.log_time, rec.data, rec.publish_time, rec.sequence)
    writer.close()
    topics = {t.name: t.count for t in writer.topics.values()}
    backup = None
    if in_place:
        backup = mcap_path.with_name(mcap_path.name + '.unfinished')
        if backup.exists():
            msg = f'{str(backup)!r} exists: an earlier recovery kept the original there'
            raise BagError(msg)
        os.replace(mcap_path, backup)
        new_name = f'{bag_dir.name}_0.mcap'
        os.replace(target / writer.filename, bag_dir / new_name)
        meta = (target / 'metadata.yaml').read_text(encoding='utf8')
        (bag_dir / 'metadata.yaml').write_text(meta.replace(writer.filename, new_name),
                                               encoding='utf8')
        shutil.rmtree(target)
        target = bag_dir
    return RecoverResult(target, sum(topics.values()), topics, scan.good_offset, total,
                         scan.problem, backup)
