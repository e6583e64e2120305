"""Recorder node ``auv_dive_recorder``: every message of the run into a rosbag2 MCAP bag.

Subscriptions are raw (serialized CDR, never deserialized) with the publishers' offered
reliability/durability (best effort if any publisher is best effort, transient local if
all are) and a deep reader queue; the offered QoS profiles at a topic's first message go
into its channel metadata and metadata.yaml (one list, fixed for the bag).

Log time (``log_time`` parameter): ``sim`` = the ``/clock`` time of the message's period
(see `auv_dive_bag.simtime`; a lockstep bag then plays 600 s for a 600 s run), ``receive``
= the DDS reception timestamp (system clock), as rosbag2 records; ``auto`` (default) =
``sim`` for a lockstep run (the embedded simulator parameters say ``lockstep: true``) or
with ``use_sim_time``, else ``receive``. Publish time = the DDS source timestamp.

Health (REP 107): every ``status_period`` s one DiagnosticStatus on ``/diagnostics``, name
``auv_dive_recorder: bag``, ``hardware_id`` = host/node/pid, values bag, log_time,
messages, topics, bytes, write errors, held; level and message text change only when the
state changes: OK ``recording``, WARN ``waiting for /clock (log_time: sim)``, WARN ``no
message for <stall_timeout> s``, ERROR on a write failure. The recorder never records its
own statuses (they are recognised by their hardware_id).

Chunks are written at least every ``max_chunk_interval`` s, which bounds the loss after a
SIGKILL (``bag recover PATH`` rebuilds the bag). SIGINT/SIGTERM close the bag cleanly. On
a full disk or a file-size limit the bag is cut back to its last complete chunk and
finished, metadata.yaml written, ERROR published on ``/diagnostics`` and the recorder
exits 1 with a one-line message. A start that fails leaves no bag directory behind.
"""
from __future__ import annotations

import ctypes
import os
import socket
import sys
import tempfile
import time
from datetime import datetime
from pathlib import Path
from typing import Any, Callable, cast

import signal

import rclpy
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from rcl_interfaces.msg import (IntegerRange, FloatingPointRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.clock import Clock
from rclpy.clock_type import ClockType
from rclpy.duration import Duration
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)
from rclpy.utilities import try_shutdown

from auv_dive_ros import conversions as cv
from auv_dive_ros.contract import ALL_TOPICS as RUN_TOPICS

from .errors import BagError, BagWriteError
from .fastdds import use_fast_heartbeat
from .msgdefs import message_class, msgdef, typestore
from .simtime import STAMPED_FIRST_FIELDS, SimTimeline, cdr_stamp
from .writer import BagWriter, qos_dict, run_config

COMPRESSIONS = ('zstd', 'lz4', 'none')
LOG_TIMES = ('auto', 'sim', 'receive')
CLOCK_TOPIC = '/clock'
DIAGNOSTICS_TOPIC = '/diagnostics'


def lockstep_from_config(config: dict[str, str]) -> bool:
    """Tell whether embedded simulator parameters (a ROS params file) say lockstep: true."""
    try:
        doc = yaml.safe_load(config.get('simulator_params', '') or '')
    except (yaml.YAMLError, RecursionError):
        return False
    if not isinstance(doc, dict):
        return False
    for section in doc.values():
        params = section.get('ros__parameters') if isinstance(section, dict) else None
        if isinstance(params, dict) and params.get('lockstep') is True:
            return True
    return False


def stamped_type(msgtype: str) -> bool:
    """Tell whether a type's first field is a Header or a Time (its CDR starts with a stamp)."""
    try:
        fields = typestore().fielddefs[msgtype][1]
    except (KeyError, IndexError):
        return False
    return bool(fields) and fields[0][1][1] in STAMPED_FIRST_FIELDS


def qos_to_dict(qos: QoSProfile) -> dict[str, Any]:
    """Convert an rclpy QoS profile (e.g. a publisher's offered QoS) to rosbag2 v9 form."""
    def name(policy: Any) -> str:
        return policy.name.lower() if hasattr(policy, 'name') else str(policy)

    return qos_dict(history=name(qos.history), depth=qos.depth,
                    reliability=name(qos.reliability), durability=name(qos.durability),
                    deadline_ns=qos.deadline.nanoseconds, lifespan_ns=qos.lifespan.nanoseconds,
                    liveliness=name(qos.liveliness),
                    liveliness_lease_ns=qos.liveliness_lease_duration.nanoseconds,
                    avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)


def with_info(callback: Callable[[bytes, Any], None]) -> Callable[[bytes], None]:
    """Type a (message, MessageInfo) callback for create_subscription.

    rclpy passes the MessageInfo to a callback that takes two arguments; its type hints
    only know the one-argument form.
    """
    return cast('Callable[[bytes], None]', callback)


def _desc(text: str, **kw: Any) -> ParameterDescriptor:
    return ParameterDescriptor(description=text, **kw)


class Recorder(Node):
    """Record configured (or all discovered) topics to a rosbag2 MCAP bag."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('auv_dive_recorder', **kwargs)
        self.add_on_set_parameters_callback(self._validate)
        d = self.declare_parameter
        d('output', '', _desc('bag directory to create (must not exist); empty: '
                              'auv_dive_<YYYYmmdd_HHMMSS> in the working directory'))
        d('topics', list(RUN_TOPICS), _desc(
            "topics to record, relative or absolute; 'name' or 'name=pkg/msg/Type' "
            '(type known up front: subscribed before any publisher exists)'))
        d('all_topics', False, _desc('record every topic discovered on the graph'))
        d('exclude', Parameter.Type.STRING_ARRAY, _desc(
            'fully qualified topics never recorded (default: none)'))
        d('compression', 'zstd', _desc("MCAP chunk compression: 'zstd', 'lz4' or 'none'"))
        d('chunk_size', 1048576, _desc('chunk size limit before compression, bytes',
                                       integer_range=[IntegerRange(from_value=1024,
                                                                   to_value=2**31 - 1)]))
        d('max_chunk_interval', 0.5, _desc(
            'longest time a received message stays in memory before it is written and '
            'flushed, s (bounds the loss on SIGKILL)',
            floating_point_range=[FloatingPointRange(from_value=0.01, to_value=60.0)]))
        d('fsync', False, _desc('fsync at every flush (power-loss safe, slower)'))
        d('queue_depth', 10000, _desc(
            'subscription history depth (keep last), messages: 1 s of stall at 10 kHz',
            integer_range=[IntegerRange(from_value=1, to_value=1000000)]))
        d('drain_limit', 200, _desc(
            'messages taken from one reader per callback before serving the others',
            integer_range=[IntegerRange(from_value=0, to_value=100000)]))
        d('nice', 0, _desc(
            'raise the niceness of every recorder thread to at least this (Linux), so the '
            'simulator and controller win the cores in a lockstep run; the deep queues '
            'absorb the lag',
            integer_range=[IntegerRange(from_value=0, to_value=19)]))
        d('log_time', 'auto', _desc(
            "'sim': the /clock time of each message's period (lockstep runs); 'receive': "
            "the DDS reception time (free-running runs, as rosbag2); 'auto': sim for a "
            'lockstep run or with use_sim_time, else receive'))
        d('discovery_period', 0.5, _desc(
            'graph polling period for untyped/all topics and QoS changes, s',
            floating_point_range=[FloatingPointRange(from_value=0.05, to_value=60.0)]))
        d('status_period', 1.0, _desc(
            'period of the health status on /diagnostics, s',
            floating_point_range=[FloatingPointRange(from_value=0.05, to_value=3600.0)]))
        d('stall_timeout', 5.0, _desc(
            'WARN when no message was received for this long (after the first), s',
            floating_point_range=[FloatingPointRange(from_value=0.1, to_value=86400.0)]))
        d('controller_params_file', '', _desc('controller parameter YAML to embed'))
        d('vehicle_params_file', '', _desc('vehicle parameter YAML to embed'))
        d('scenario_file', '', _desc('scenario file to embed'))
        d('scenario', '', _desc('scenario name/description to embed'))
        d('extra_files', Parameter.Type.STRING_ARRAY, _desc(
            "more files to embed, 'key=path' (default: none)"))
        self.exclude = set(self._strings('exclude'))
        self.all_topics = bool(self.get_parameter('all_topics').value)
        self.queue_depth = int(self.get_parameter('queue_depth').value)
        self.drain_limit = int(self.get_parameter('drain_limit').value)
        self._sim_time = bool(self.get_parameter('use_sim_time').value)

        files = {'controller_params': self.get_parameter('controller_params_file').value,
                 'vehicle_params': self.get_parameter('vehicle_params_file').value,
                 'scenario_file': self.get_parameter('scenario_file').value}
        for entry in self._strings('extra_files'):
            key, sep, path = entry.partition('=')
            if not sep or not key or not path:
                msg = f"extra_files entries must be 'key=path', got {entry!r}"
                raise BagError(msg)
            files[key] = path
        values = {'scenario': self.get_parameter('scenario').value,
                  'recorder_node': self.get_fully_qualified_name()}
        config = run_config(files, values)
        attachments = {Path(p).name: ('application/yaml', config[k].encode())
                       for k, p in files.items() if p}
        mode = self.get_parameter('log_time').value
        if mode not in LOG_TIMES:
            msg = f'log_time must be one of {LOG_TIMES}, got {mode!r}'
            raise BagError(msg)
        if mode == 'auto':
            mode = 'sim' if self._sim_time or lockstep_from_config(config) else 'receive'
        self.log_time = mode
        self._subs: dict[str, tuple[Any, str, ReliabilityPolicy, DurabilityPolicy]] = {}
        self._channels: dict[str, int] = {}
        self._wanted: dict[str, str | None] = {}
        for entry in self.get_parameter('topics').value:
            name, _, msgtype = entry.partition('=')
            name = name.strip()
            if not name:
                continue
            topic = self.resolve_topic_name(name)
            self._wanted[topic] = msgtype.strip() or RUN_TOPICS.get(name.lstrip('/'))
        for topic, msgtype in self._wanted.items():
            if msgtype and topic not in self.exclude:
                msgdef(msgtype)  # unknown type: fail now, before the bag directory exists
                message_class(msgtype)
        output = self.get_parameter('output').value or \
            f'auv_dive_{datetime.now().strftime("%Y%m%d_%H%M%S")}'
        self.writer = BagWriter(output, compression=self.get_parameter('compression').value,
                                chunk_size=int(self.get_parameter('chunk_size').value),
                                chunk_interval=float(
                                    self.get_parameter('max_chunk_interval').value),
                                run_config=config, attachments=attachments,
                                fsync=bool(self.get_parameter('fsync').value))
        try:
            self._start()
        except BaseException:
            self.writer.discard()      # a failed start leaves nothing behind
            raise

    def _start(self) -> None:
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.failure: str | None = None
        self._diag = self.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
        self.hardware_id = (f'{socket.gethostname()}{self.get_fully_qualified_name()}'
                            f'/{os.getpid()}')
        self._own_status = self.hardware_id.encode()
        self.status_name = f'{self.get_name()}: bag'
        self.state: tuple[int, str] | None = None
        self._stall_timeout = float(self.get_parameter('stall_timeout').value)
        self._last_count = -1
        self._last_change = time.monotonic()
        self.clock_topic = CLOCK_TOPIC
        self.timeline: SimTimeline | None = None
        if self.log_time == 'sim':
            self.timeline = SimTimeline(self._write_placed, hold=self.writer.chunk_interval)
            if self.clock_topic not in self._wanted or self.clock_topic in self.exclude:
                # the periods' clock is needed even when /clock itself is not recorded
                self._clock_only = self.create_subscription(
                    message_class('rosgraph_msgs/msg/Clock'), self.clock_topic,
                    with_info(self._on_clock_only),
                    QoSProfile(depth=self.queue_depth, reliability=ReliabilityPolicy.RELIABLE),
                    raw=True)
        for topic, msgtype in self._wanted.items():
            if msgtype and topic not in self.exclude:
                self._subscribe(topic, msgtype)
        self._discover()
        self.create_timer(float(self.get_parameter('discovery_period').value),
                          self._discover, clock=steady)
        self.create_timer(min(0.1, self.writer.chunk_interval / 2), self._on_flush_timer,
                          clock=steady)
        self.create_timer(float(self.get_parameter('status_period').value),
                          self._on_status_timer, clock=steady)
        self.get_logger().info(
            f'recording {len(self._subs)} topic(s){" + all discovered" if self.all_topics else ""}'
            f' to {self.writer.path} ({self.writer.compression}, flush <= '
            f'{self.writer.chunk_interval:g} s, log time: {self.log_time})')

    # -- health ---------------------------------------------------------------------------
    def health(self) -> tuple[int, str]:
        """Return the recorder's state: (level 0 OK / 1 WARN / 2 ERROR, message text).

        The text names the state only (numbers are in the values), so it changes only
        when the state does.
        """
        if self.failure is not None:
            return 2, self.failure
        count = self.writer.message_count + (self.timeline.held if self.timeline else 0)
        now = time.monotonic()
        if count != self._last_count:
            self._last_count, self._last_change = count, now
        if self.timeline is not None and not self.timeline.started:
            return 1, 'waiting for /clock (log_time: sim)'
        if count and now - self._last_change >= self._stall_timeout:
            return 1, f'no message for {self._stall_timeout:g} s'
        return 0, 'recording'

    def status_values(self) -> dict[str, object]:
        """Key/values of the status: what the bag holds so far."""
        return {'bag': str(self.writer.path), 'log_time': self.log_time,
                'messages': self.writer.message_count, 'topics': len(self._channels),
                'bytes': self.writer.bytes_written,
                'write errors': 0 if self.failure is None else 1,
                'held': self.timeline.held if self.timeline else 0}

    def _on_status_timer(self) -> None:
        level, message = self.health()
        if (level, message) != self.state:
            # one call site per severity (rclpy refuses to change it at a call site)
            if level == 0:
                self.get_logger().info(f'status OK: {message}')
            elif level == 1:
                self.get_logger().warning(f'status WARN: {message}')
            else:
                self.get_logger().error(f'status ERROR: {message}')
        self.publish_status(level, message, sync=False)

    def publish_status(self, level: int, message: str, sync: bool = True) -> None:
        """Publish the recorder's state on /diagnostics (0 OK, 1 WARN, 2 ERROR).

        ``sync``: wait (up to 1 s) until reliable subscribers have it (before exiting).
        """
        self.state = (level, message)
        t = self.get_clock().now().nanoseconds * 1e-9
        st = cv.diagnostic_status(self.status_name, self.hardware_id, level, message,
                                  self.status_values())
        try:
            self._diag.publish(cv.diagnostic_array(t, [st]))
            if sync:
                self._diag.wait_for_all_acked(Duration(seconds=1.0))
        except Exception:  # noqa: BLE001 - diagnostics must never stop the recorder
            pass

    def _fail(self, exc: BagWriteError) -> None:
        """Report a write failure (the writer kept what it could) and stop spinning."""
        if self.failure is None:
            self.failure = str(exc)
            self.publish_status(2, self.failure)
        raise exc

    def _on_flush_timer(self) -> None:
        try:
            if self.timeline is not None:
                self.timeline.release()
            self.writer.flush_if_due()
        except BagWriteError as exc:
            self._fail(exc)

    def _write_placed(self, cid: int, log_ns: int, data: bytes, source_ns: int) -> None:
        self.writer.write(cid, log_ns, data, source_ns)

    def _on_clock_only(self, data: bytes, info: Any) -> None:
        assert self.timeline is not None
        stamp = cdr_stamp(data)
        if stamp is not None:
            self.timeline.add_clock(info['source_timestamp'], stamp)

    def _strings(self, name: str) -> list[str]:
        try:
            return [s for s in self.get_parameter(name).value if s]
        except ParameterUninitializedException:
            return []

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == 'compression' and p.value not in COMPRESSIONS:
                return SetParametersResult(
                    successful=False,
                    reason=f'compression must be one of {COMPRESSIONS}, got {p.value!r}')
            if p.name in ('topics', 'exclude', 'extra_files') and p.value is not None:
                bad = [v for v in p.value if not isinstance(v, str)]
                if bad:
                    return SetParametersResult(successful=False,
                                               reason=f'{p.name} must be strings')
        return SetParametersResult(successful=True)

    # -- subscriptions ------------------------------------------------------------------
    def _qos_for(self, topic: str) -> tuple[QoSProfile, list[dict[str, Any]]]:
        me = (self.get_name(), self.get_namespace())
        infos = [i for i in self.get_publishers_info_by_topic(topic)
                 if (i.node_name, i.node_namespace) != me]    # not our own /diagnostics
        offered = [qos_to_dict(i.qos_profile) for i in infos]
        reliability = ReliabilityPolicy.RELIABLE
        if any(i.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for i in infos):
            reliability = ReliabilityPolicy.BEST_EFFORT
        durability = DurabilityPolicy.VOLATILE
        if infos and all(i.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL
                         for i in infos):
            durability = DurabilityPolicy.TRANSIENT_LOCAL
        qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.queue_depth,
                         reliability=reliability, durability=durability)
        return qos, offered

    def _subscribe(self, topic: str, msgtype: str) -> None:
        qos, _ = self._qos_for(topic)
        old = self._subs.pop(topic, None)
        if old is not None:
            self.destroy_subscription(old[0])
        holder: list[Any] = []
        sub = self.create_subscription(message_class(msgtype), topic,
                                       with_info(self._callback(topic, msgtype, holder)), qos,
                                       raw=True)
        holder.append(sub)
        self._subs[topic] = (sub, msgtype, qos.reliability, qos.durability)

    def _callback(self, topic: str, msgtype: str, holder: list[Any]
                  ) -> Callable[[bytes, Any], None]:
        writer = self.writer
        channels = self._channels
        wall = time.time_ns
        msg_class = message_class(msgtype)
        drain = self.drain_limit
        timeline = self.timeline
        is_clock = topic == self.clock_topic
        stamped = stamped_type(msgtype)
        own = self._own_status if topic == DIAGNOSTICS_TOPIC else None

        def take(data: bytes, info: Any) -> None:
            if own is not None and own in data:
                return          # the recorder's own health status
            cid = channels.get(topic)
            if cid is None:
                _, offered = self._qos_for(topic)
                cid = channels[topic] = writer.add_topic(topic, msgtype, offered)
            source = info['source_timestamp']
            if timeline is None:
                # receive time: the DDS reception stamp (no executor latency)
                writer.write(cid, info['received_timestamp'] or wall(), data, source)
                return
            stamp = cdr_stamp(data) if stamped else None
            if is_clock and stamp is not None:
                timeline.add_clock(source, stamp)
            timeline.add(cid, source, data, stamp)

        def on_message(data: bytes, info: Any) -> None:
            try:
                take(data, info)
                # Drain what else is queued on this reader now: one executor cycle per
                # burst instead of per message (the executor's per-message cost limits
                # throughput).
                handle = holder[0].handle
                for _ in range(drain):
                    with handle:
                        got = handle.take_message(msg_class, True)
                    if got is None:
                        break
                    take(got[0], got[1])
                if timeline is not None:
                    timeline.release()
            except BagWriteError as exc:
                self._fail(exc)
        return on_message

    def _discover(self) -> None:
        graph = dict(self.get_topic_names_and_types())
        for topic, types in graph.items():
            if topic in self.exclude or not types:
                continue
            if topic not in self._subs:
                if self.all_topics or (topic in self._wanted and not self._wanted[topic]):
                    self._subscribe(topic, types[0])
                continue
            _, msgtype, reliability, durability = self._subs[topic]
            qos, offered = self._qos_for(topic)
            if qos.reliability != reliability or (
                    qos.durability != durability and offered):
                self.get_logger().info(f'{topic}: publishers offer {qos.reliability.name}/'
                                       f'{qos.durability.name}, resubscribing')
                self._subscribe(topic, msgtype)

    def close(self) -> None:
        """Close the bag (summary, footer, metadata.yaml) and log what it holds.

        Raises:
            BagWriteError: writing failed (the bag keeps its complete chunks).
        """
        note = ''
        try:
            if self.timeline is not None:
                self.timeline.release(force=True)
                if self.timeline.held:
                    note = (f'; {self.timeline.held} message(s) not recorded: no /clock '
                            f'was published (log_time: sim)')
                if self.timeline.before_first_clock:
                    note += (f'; {self.timeline.before_first_clock} message(s) published '
                             'before the first /clock logged at its time')
            self.writer.close()
        except BagWriteError as exc:
            if self.failure is None:
                self.failure = str(exc)
                self.publish_status(2, self.failure)
            raise
        counts = ', '.join(f'{t.name}: {t.count}' for t in self.writer.topics.values())
        print(f'[auv_dive_recorder] bag {self.writer.path} closed: '
              f'{self.writer.message_count} messages ({counts}){note}', file=sys.stderr,
              flush=True)


def fixed_mmap_threshold(size: int = 256 * 1024) -> bool:
    """Serve allocations of ``size`` bytes and more by mmap (glibc), returned at free.

    glibc raises its mmap threshold each time a large mmapped block is freed, after
    which the recorder's ~1 MB chunk buffers come from the heap and fragment it: the
    process grows slowly over hours. A fixed threshold (``mallopt(M_MMAP_THRESHOLD)``
    turns the adjustment off) keeps every chunk buffer in its own mapping. Returns
    whether it was set (False off glibc).
    """
    try:
        libc = ctypes.CDLL('libc.so.6')
        return bool(libc.mallopt(-3, size))     # M_MMAP_THRESHOLD
    except (OSError, AttributeError):
        return False


def lower_priority(nice: int) -> int:
    """
    Raise the niceness of every thread of this process to at least ``nice`` (0..19).

    Linux niceness is per thread, so each task in /proc/self/task is set (threads started
    later inherit it). Returns how many threads were changed; 0 where unsupported.
    """
    if nice <= 0 or not hasattr(os, 'setpriority'):
        return 0
    try:
        tids = [int(t) for t in os.listdir('/proc/self/task')]
    except OSError:
        tids = [0]
    changed = 0
    for tid in tids:
        try:
            if os.getpriority(os.PRIO_PROCESS, tid) < nice:
                os.setpriority(os.PRIO_PROCESS, tid, nice)
                changed += 1
        except OSError:
            continue    # thread gone meanwhile, or not permitted: keep its priority
    return changed


def main(args: list[str] | None = None) -> int:
    """Run the recorder until SIGINT/SIGTERM; return the exit status.

    0, 2 on a start-up error, 1 on a write error (disk full, file-size limit: the bag
    keeps what was complete).
    """
    with tempfile.TemporaryDirectory(prefix='auv_dive_recorder_') as tmpdir:
        use_fast_heartbeat(tmpdir)      # the ERROR status is acknowledged before exit
        return _run(args)


def _run(args: list[str] | None) -> int:
    fixed_mmap_threshold()
    if hasattr(signal, 'SIGXFSZ'):
        # past RLIMIT_FSIZE a write fails with EFBIG instead of killing the process
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
    rclpy.init(args=args)
    try:
        node = Recorder()
    except (BagError, rclpy.exceptions.InvalidParameterValueException,
            rclpy.exceptions.InvalidParameterTypeException) as exc:
        print(f'[auv_dive_recorder] error: {exc}', file=sys.stderr, flush=True)
        try_shutdown()
        return 2
    # SingleThreadedExecutor: this Jazzy wheel's EventsExecutor cannot pass MessageInfo
    # (SystemError) and spins at 100 % CPU without delivering once a timer exists.
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    lower_priority(int(node.get_parameter('nice').value))
    code = 0
    try:
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except BagWriteError:
        code = 1
    finally:
        try:
            node.close()
        except BagWriteError:
            code = 1
        node.destroy_node()
        try_shutdown()
    if code:
        print(f'[auv_dive_recorder] error: {node.failure}', file=sys.stderr, flush=True)
    return code


if __name__ == '__main__':
    sys.exit(main())
