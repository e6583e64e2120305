"""rosbag2-compatible MCAP bag writer (no rclpy): metadata.yaml, QoS, compression, run config.

Layout written (as rosbag2 Jazzy's MCAP storage plugin does)::

    <bag>/metadata.yaml        rosbag2_bagfile_information, version 9, storage_identifier mcap
    <bag>/<bag>_0.mcap         profile 'ros2', ros2msg schemas, cdr messages, chunked +
                               compressed (zstd | lz4 | none), channel metadata
                               offered_qos_profiles + topic_type_hash, 'rosbag2' metadata
                               record (serialized_metadata) at close

Chunks are closed when they exceed ``chunk_size`` bytes or when ``chunk_interval`` seconds
have passed since the last flush, whichever is first, and written to the OS: after a crash
(SIGKILL) at most the messages of the last ``chunk_interval`` seconds are lost and
:func:`auv_dive_bag.recover.recover` rebuilds a finished bag from the rest.

When a write fails (disk full, file-size limit) the writer degrades instead of leaving a
broken file: the MCAP is cut back to its last complete chunk and finished (see
`auv_dive_bag.mcapfile.McapFile.close_after_failure`), metadata.yaml is written for the
messages that file holds, and `BagWriteError` says in one line what was kept and lost.
The offered QoS of a topic is fixed when its channel is registered: metadata.yaml, the
channel metadata and the embedded ``rosbag2`` record always carry the same list (readers
such as rosbags match channels to metadata.yaml topics by it).
"""
from __future__ import annotations

import hashlib
import os
import shutil
import subprocess
import time
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, Mapping, Sequence

import yaml

from .errors import BagExistsError, BagWriteError
from .mcapfile import McapFile
from .msgdefs import msgdef

METADATA_VERSION = 9          # rosbag2 Jazzy writes version 9
ROS_DISTRO = 'jazzy'
RUN_CONFIG_RECORD = 'auv_dive.run_config'
COMPRESSIONS = {'zstd': 'zstd', 'lz4': 'lz4', 'none': ''}   # name -> MCAP chunk compression
# rmw "infinite" duration as rosbag2 writes it
INFINITE = {'sec': 9223372036, 'nsec': 854775807}


def qos_dict(history: str = 'keep_last', depth: int = 10, reliability: str = 'reliable',
             durability: str = 'volatile', deadline_ns: int | None = None,
             lifespan_ns: int | None = None, liveliness: str = 'automatic',
             liveliness_lease_ns: int | None = None,
             avoid_ros_namespace_conventions: bool = False) -> dict[str, Any]:
    """Return one offered QoS profile in rosbag2 v9 metadata form (names lower case).

    Durations in ns; ``None`` (or >= 2**63 - 1) means infinite.
    """
    def dur(ns: int | None) -> dict[str, int]:
        if ns is None or ns >= 2**63 - 1 or ns < 0:
            return dict(INFINITE)
        return {'sec': int(ns // 1_000_000_000), 'nsec': int(ns % 1_000_000_000)}

    return {'history': history, 'depth': int(depth), 'reliability': reliability,
            'durability': durability, 'deadline': dur(deadline_ns),
            'lifespan': dur(lifespan_ns), 'liveliness': liveliness,
            'liveliness_lease_duration': dur(liveliness_lease_ns),
            'avoid_ros_namespace_conventions': bool(avoid_ros_namespace_conventions)}


def dump_qos(profiles: Sequence[Mapping[str, Any]]) -> str:
    """Serialize QoS profiles as rosbag2 does in MCAP channel metadata (YAML list text)."""
    if not profiles:
        return ''
    return yaml.safe_dump([dict(p) for p in profiles], sort_keys=False).strip()


def git_describe(path: Path | None = None) -> str:
    """Return ``git describe --always --dirty --tags`` of the package's tree, or 'unknown'."""
    where = path or Path(__file__).resolve().parents[1]
    try:
        res = subprocess.run(['git', '-C', str(where), 'describe', '--always', '--dirty',
                              '--tags'], capture_output=True, text=True, timeout=5.0)
    except (OSError, subprocess.SubprocessError):
        return 'unknown'
    return res.stdout.strip() if res.returncode == 0 and res.stdout.strip() else 'unknown'


def package_version() -> str:
    """Return the installed auv_dive version or 'unknown'."""
    try:
        return version('auv_dive')
    except PackageNotFoundError:
        return 'unknown'


def run_config(files: Mapping[str, str | os.PathLike[str]] | None = None,
               values: Mapping[str, str] | None = None) -> dict[str, str]:
    """Build the run-configuration record embedded in a bag.

    Args:
        files: key -> file path; the file's text is stored under ``key`` and its path
            under ``key + '.path'`` (e.g. ``controller_params``, ``vehicle_params``,
            ``scenario``). Empty paths are skipped.
        values: extra key -> string entries stored as they are.

    Raises:
        BagWriteError: a named file cannot be read (checked before the run starts).
    """
    rec = {'package_version': package_version(), 'git_describe': git_describe(),
           'created_at_ns': str(time.time_ns())}
    for key, path in (files or {}).items():
        if not str(path):
            continue
        try:
            text = Path(path).read_text(encoding='utf8')
        except (OSError, UnicodeDecodeError) as exc:
            msg = f'run config file {key}={str(path)!r} cannot be read: {exc}'
            raise BagWriteError(msg) from exc
        rec[key] = text
        rec[f'{key}.path'] = str(Path(path).resolve())
    rec.update({k: str(v) for k, v in (values or {}).items()})
    return rec


def check_output(path: str | os.PathLike[str]) -> Path:
    """Check that a bag can be created at ``path`` (does not exist, parent writable).

    Raises:
        BagExistsError: ``path`` exists.
        BagWriteError: the parent directory is missing/unwritable or not a directory.
    """
    bag = Path(path)
    if bag.exists() or bag.is_symlink():
        msg = f'bag path {str(bag)!r} exists already; choose a new output path'
        raise BagExistsError(msg)
    parent = bag.resolve().parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        msg = f'cannot create bag directory parent {str(parent)!r}: {exc.strerror or exc}'
        raise BagWriteError(msg) from exc
    if not parent.is_dir():
        msg = f'bag parent {str(parent)!r} is not a directory'
        raise BagWriteError(msg)
    if not os.access(parent, os.W_OK | os.X_OK):
        msg = f'bag directory parent {str(parent)!r} is not writable'
        raise BagWriteError(msg)
    return bag


@dataclass
class TopicRecord:
    """A topic (MCAP channel) of the bag being written."""

    name: str
    msgtype: str
    channel_id: int
    rihs01: str
    serialization_format: str = 'cdr'
    qos: list[dict[str, Any]] = field(default_factory=list)
    count: int = 0


def build_metadata(bag: Path, files: Sequence[tuple[str, int, int, int]],
                   topics: Sequence[TopicRecord], custom_data: Mapping[str, str] | None,
                   compression: str) -> dict[str, Any]:
    """Return the rosbag2_bagfile_information mapping (version 9).

    Args:
        bag: bag directory.
        files: (relative path, start ns, end ns, message count) per storage file.
        topics: the bag's topics with counts and offered QoS.
        custom_data: string key/values (rosbag2 custom_data).
        compression: chunk compression ('zstd', 'lz4', 'none'); storage-internal, so the
            rosbag2 compression_format/mode stay empty as rosbag2 writes them.
    """
    del bag, compression
    starts = [f[1] for f in files if f[3]]
    ends = [f[2] for f in files if f[3]]
    start = min(starts) if starts else 0
    end = max(ends) if ends else 0
    info = {
        'version': METADATA_VERSION,
        'storage_identifier': 'mcap',
        'duration': {'nanoseconds': max(0, end - start)},
        'starting_time': {'nanoseconds_since_epoch': start},
        'message_count': sum(t.count for t in topics),
        'topics_with_message_count': [
            {'topic_metadata': {'name': t.name, 'type': t.msgtype,
                                'serialization_format': t.serialization_format,
                                'offered_qos_profiles': [dict(q) for q in t.qos],
                                'type_description_hash': t.rihs01},
             'message_count': t.count}
            for t in topics],
        'compression_format': '',
        'compression_mode': '',
        'relative_file_paths': [f[0] for f in files],
        'files': [{'path': f[0], 'starting_time': {'nanoseconds_since_epoch': f[1]},
                   'duration': {'nanoseconds': max(0, f[2] - f[1])}, 'message_count': f[3]}
                  for f in files],
        'custom_data': dict(custom_data) if custom_data else None,
        'ros_distro': ROS_DISTRO,
    }
    return {'rosbag2_bagfile_information': info}


def write_metadata_yaml(bag: Path, metadata: Mapping[str, Any]) -> None:
    """Write ``metadata.yaml`` atomically (tmp file + rename; no tmp file left on failure)."""
    tmp = bag / 'metadata.yaml.tmp'
    try:
        tmp.write_text(yaml.safe_dump(dict(metadata), sort_keys=False), encoding='utf8')
        tmp.replace(bag / 'metadata.yaml')
    except OSError:
        tmp.unlink(missing_ok=True)
        raise


class BagWriter:
    """Write a rosbag2 MCAP bag; use as a context manager or call :meth:`close`.

    Args:
        path: bag directory to create (must not exist).
        compression: chunk compression, 'zstd', 'lz4' or 'none'.
        chunk_size: chunk size limit before compression, bytes (> 0).
        chunk_interval: longest time a message waits in memory before its chunk is written
            to the OS, s (> 0). This bounds the loss after a crash.
        run_config: string key/values stored as the MCAP metadata record
            ``auv_dive.run_config`` (see :func:`run_config`), written at open.
        custom_data: rosbag2 custom_data for metadata.yaml (strings).
        attachments: name -> (media type, bytes) written as MCAP attachments at open.
        fsync: also ``os.fsync`` at every flush (survives power loss, slower).

    Raises:
        BagExistsError, BagWriteError: at construction, before anything is recorded (the
            bag directory is removed again if it was created).
    """

    def __init__(self, path: str | os.PathLike[str], *, compression: str = 'zstd',
                 chunk_size: int = 1024 * 1024, chunk_interval: float = 0.5,
                 run_config: Mapping[str, str] | None = None,
                 custom_data: Mapping[str, str] | None = None,
                 attachments: Mapping[str, tuple[str, bytes]] | None = None,
                 fsync: bool = False) -> None:
        if compression not in COMPRESSIONS:
            msg = f'compression must be one of {sorted(COMPRESSIONS)}, got {compression!r}'
            raise BagWriteError(msg)
        if chunk_size <= 0:
            msg = f'chunk_size must be > 0 bytes, got {chunk_size}'
            raise BagWriteError(msg)
        if not chunk_interval > 0.0:
            msg = f'chunk_interval must be > 0 s, got {chunk_interval}'
            raise BagWriteError(msg)
        self.path = check_output(path)
        self.compression = compression
        self.chunk_size = int(chunk_size)
        self.chunk_interval = float(chunk_interval)
        self.fsync = fsync
        self.custom_data: dict[str, str] = dict(custom_data or {})
        self.run_config: dict[str, str] = dict(run_config or {})
        self.topics: dict[str, TopicRecord] = {}
        self._by_id: dict[int, TopicRecord] = {}
        self._schemas: dict[str, int] = {}
        self._closed = False
        self.failure: str | None = None    # one line: why writing stopped early
        self.filename = f'{self.path.name}_0.mcap'
        self._last_flush = time.monotonic()
        try:
            self.path.mkdir()
        except OSError as exc:
            msg = f'cannot create bag {str(self.path)!r}: {exc.strerror or exc}'
            raise BagWriteError(msg) from exc
        try:
            self._file = open(self.path / self.filename, 'wb', buffering=0)  # noqa: SIM115
            self._mcap = McapFile(self._file, COMPRESSIONS[compression], 'ros2',
                                  f'auv_dive_bag/{package_version()}')
            if self.run_config:
                self._mcap.add_metadata(RUN_CONFIG_RECORD, self.run_config)
            for name, (media, data) in (attachments or {}).items():
                now = time.time_ns()
                self._mcap.add_attachment(now, now, name, media, data)
        except OSError as exc:
            self.discard()
            msg = f'cannot create bag {str(self.path)!r}: {exc.strerror or exc}'
            raise BagWriteError(msg) from exc

    def discard(self) -> None:
        """Remove the bag directory this writer created (a start that failed)."""
        self._closed = True
        f = getattr(self, '_file', None)
        if f is not None:
            f.close()
        shutil.rmtree(self.path, ignore_errors=True)

    def _failed(self, exc: OSError) -> BagWriteError:
        """Degrade after a failed write: keep the complete chunks, finish, metadata.yaml."""
        if self.failure is not None:
            return BagWriteError(self.failure)
        lost = self._mcap.uncommitted_messages
        done = self._mcap.close_after_failure()
        committed = self._mcap.committed.channel_counts
        for rec in self.topics.values():
            rec.count = committed.get(rec.channel_id, 0)
        meta_note = ''
        try:
            write_metadata_yaml(self.path, self.metadata())
        except OSError as err:
            meta_note = f'; metadata.yaml not written ({err.strerror or err})'
        self._closed = True
        try:
            self._file.close()
        except OSError:
            pass
        self.failure = (f'writing bag {str(self.path)!r} failed: {exc.strerror or exc}; '
                        f'kept {self.message_count} messages, {done}, lost the {lost} '
                        f'message(s) of the open chunk{meta_note}')
        return BagWriteError(self.failure)

    def _guard(self, fn: Any, *args: Any) -> Any:
        if self.failure is not None:
            raise BagWriteError(self.failure)
        try:
            return fn(*args)
        except OSError as exc:
            raise self._failed(exc) from exc

    def add_topic(self, name: str, msgtype: str, qos: Sequence[Mapping[str, Any]] = (),
                  *, definition: str | None = None, rihs01: str | None = None,
                  serialization_format: str = 'cdr') -> int:
        """Register a topic (schema once per type + channel); return its channel id.

        ``definition``/``rihs01`` default to the type store's (see msgdefs.msgdef).
        ``qos`` is the topic's offered QoS for the whole bag.
        """
        if name in self.topics:
            msg = f'topic {name!r} is registered already'
            raise BagWriteError(msg)
        if definition is None or rihs01 is None:
            definition, rihs01 = msgdef(msgtype)
        if msgtype not in self._schemas:
            sid = len(self._schemas) + 1
            self._guard(self._mcap.add_schema, sid, msgtype, 'ros2msg', definition.encode())
            self._schemas[msgtype] = sid
        qos_list = [dict(q) for q in qos]
        meta = {'offered_qos_profiles': dump_qos(qos_list), 'topic_type_hash': rihs01}
        cid = len(self.topics) + 1
        self._guard(self._mcap.add_channel, cid, self._schemas[msgtype], name,
                    serialization_format, meta)
        rec = TopicRecord(name, msgtype, cid, rihs01, serialization_format, qos_list)
        self.topics[name] = rec
        self._by_id[cid] = rec
        return cid

    def set_qos(self, name: str, qos: Sequence[Mapping[str, Any]]) -> None:
        """Kept for compatibility: a topic's offered QoS is fixed at :meth:`add_topic`.

        (Changing metadata.yaml alone made it disagree with the MCAP channel metadata,
        and rosbags then dropped the topic's messages.)
        """
        del name, qos

    def write(self, channel_id: int, log_time: int, data: bytes,
              publish_time: int | None = None, sequence: int = 0) -> None:
        """Append one serialized message; times in ns (``publish_time`` defaults to log)."""
        if self.failure is not None:
            raise BagWriteError(self.failure)
        rec = self._by_id[channel_id]
        self._mcap.add_message(channel_id, log_time,
                               log_time if publish_time is None else publish_time,
                               sequence, data)
        rec.count += 1
        if (self._mcap.open_chunk_bytes >= self.chunk_size
                or time.monotonic() - self._last_flush >= self.chunk_interval):
            self.flush()

    def add_metadata(self, name: str, data: Mapping[str, str]) -> None:
        """Write an MCAP metadata record now (e.g. a recovered run config)."""
        self._guard(self._mcap.add_metadata, name, dict(data))

    def add_attachment(self, name: str, media_type: str, data: bytes,
                       log_time: int | None = None) -> None:
        """Write an MCAP attachment now."""
        now = time.time_ns()
        self._guard(self._mcap.add_attachment, now if log_time is None else log_time, now,
                    name, media_type, data)

    def flush_if_due(self) -> None:
        """Flush when ``chunk_interval`` has passed since the last flush (call from a timer)."""
        if not self._closed and time.monotonic() - self._last_flush >= self.chunk_interval:
            self.flush()

    def flush(self) -> None:
        """Close the open chunk and write it to the OS (fsync with ``fsync``)."""
        self._guard(self._mcap.flush_chunk)
        if self.fsync:
            self._guard(os.fsync, self._file.fileno())
        self._last_flush = time.monotonic()

    @property
    def bytes_written(self) -> int:
        """Bytes of the MCAP file up to its last complete chunk."""
        return self._mcap.committed.offset

    @property
    def message_count(self) -> int:
        """Messages written so far."""
        return sum(t.count for t in self.topics.values())

    def metadata(self) -> dict[str, Any]:
        """Return the metadata.yaml mapping for what was written so far."""
        custom = dict(self.custom_data)
        for key in ('package_version', 'git_describe'):
            if key in self.run_config:
                custom.setdefault(f'auv_dive.{key}', self.run_config[key])
        for key, value in self.run_config.items():
            if key.endswith('.path'):
                stem = key[:-5]
                custom.setdefault(f'auv_dive.{key}', value)
                digest = hashlib.sha256(self.run_config.get(stem, '').encode()).hexdigest()
                custom.setdefault(f'auv_dive.{stem}.sha256', digest)
        count = self.message_count
        c = self._mcap.committed
        start = min(c.start, self._mcap._chunk_start) if c.message_count else \
            self._mcap._chunk_start
        end = max(c.end, self._mcap._chunk_end)
        if self.failure is not None or self._closed:
            start, end = c.start, c.end
        files = [(self.filename, start if count else 0, end if count else 0, count)]
        return build_metadata(self.path, files, list(self.topics.values()), custom,
                              self.compression)

    def close(self) -> None:
        """Finish the MCAP (summary, footer) and write metadata.yaml; idempotent.

        Raises:
            BagWriteError: the disk is full (or another write error): the bag was cut
                back to its last complete chunk and finished (see the module doc).
        """
        if self._closed:
            if self.failure is not None:
                raise BagWriteError(self.failure)
            return
        self._guard(self._mcap.flush_chunk)
        meta = self.metadata()
        serialized = yaml.safe_dump(meta['rosbag2_bagfile_information'], sort_keys=False)
        self._guard(self._mcap.add_metadata, 'rosbag2',
                    {'serialized_metadata': serialized, 'ROS_DISTRO': ROS_DISTRO})
        self._guard(self._mcap.finish)
        if self.fsync:
            self._guard(os.fsync, self._file.fileno())
        self._closed = True
        self._file.close()
        try:
            write_metadata_yaml(self.path, meta)
        except OSError as exc:
            msg = (f'writing {str(self.path / "metadata.yaml")!r} failed: '
                   f'{exc.strerror or exc}; the MCAP file is complete')
            self.failure = msg
            raise BagWriteError(msg) from exc

    def __enter__(self) -> BagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
