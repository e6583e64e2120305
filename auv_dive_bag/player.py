"""Player node ``auv_dive_player``: publish a bag's messages with their recorded timing.

Messages are published raw (the recorded CDR bytes) in recording order; message i goes
out at wall time ``start + (log_time_i - log_time_0) / rate``. Log time is the recorded
time: sim time for a lockstep bag (see `auv_dive_bag.simtime`), so a 600 s run plays
600 s at rate 1. ``/clock`` follows the bag: with ``clock: auto`` a recorded clock topic
is replayed as it is (the simulator's sim time), otherwise the player publishes the
bag's log time on ``/clock`` at ``clock_rate`` Hz and before every message, so nodes with
``use_sim_time`` follow the playback. Publishers use the recorded offered QoS
(reliability, durability) of each topic.

What was published is reported per topic at the end (log lines, and ``report_file`` as
JSON): counts, the matched subscribers and their QoS, whether every reliable subscriber
acknowledged every message, and a warning where a topic's bursts exceed a subscriber's
history depth (a keep-last reader then drops the oldest samples it has not taken yet;
DDS does not tell the publisher). With ``wait_for_ack`` the player waits for the
acknowledgements of reliable subscribers (before it would sleep, and after
``ack_batch`` messages on a topic) instead of running ahead of them: playback is then
as fast as the subscribers acknowledge, at most ``rate``. An acknowledgement says that
the message reached the subscriber's queue, not that its callback took it: a keep-last
subscriber slower than the acknowledgement round trip can still overwrite its oldest
messages (the report says when bursts exceed a subscriber's depth).
"""
from __future__ import annotations

import json
import sys
import tempfile
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.duration import Duration
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.utilities import try_shutdown
from rosgraph_msgs.msg import Clock

from .errors import BagError
from .fastdds import use_fast_heartbeat
from .msgdefs import message_class
from .reader import Bag, open_bag

CLOCK_MODES = ('auto', 'player', 'bag', 'off')
#: window over which a topic's burst is counted, s (compared with subscriber depths)
BURST_WINDOW = 0.1
#: history depth assumed for a subscriber whose depth is unknown (DDS discovery does not
#: carry it): rclpy's default
DEFAULT_SUBSCRIBER_DEPTH = 10


def _desc(text: str, **kw: Any) -> ParameterDescriptor:
    return ParameterDescriptor(description=text, **kw)


def _qos(profiles: list[dict[str, Any]], depth: int) -> QoSProfile:
    """Return publisher QoS from the recorded offered profiles (best effort if any was)."""
    reliability = ReliabilityPolicy.RELIABLE
    if any(p.get('reliability') == 'best_effort' for p in profiles):
        reliability = ReliabilityPolicy.BEST_EFFORT
    durability = DurabilityPolicy.VOLATILE
    if profiles and all(p.get('durability') == 'transient_local' for p in profiles):
        durability = DurabilityPolicy.TRANSIENT_LOCAL
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability,
                      durability=durability)


def parse_remaps(entries: list[str]) -> dict[str, str]:
    """Parse 'from:=to' entries (fully qualified or relative names) into a mapping."""
    out: dict[str, str] = {}
    for entry in entries:
        src, sep, dst = entry.partition(':=')
        if not sep or not src.strip() or not dst.strip():
            msg = f"remap entries must be 'from:=to', got {entry!r}"
            raise BagError(msg)
        out['/' + src.strip().lstrip('/')] = dst.strip()
    return out


@dataclass
class Subscriber:
    """A subscription matched with one of the player's publishers."""

    node: str
    reliability: str
    depth: int | None       # None: not known (DDS discovery does not carry it)


@dataclass
class TopicStats:
    """What the player did on one topic."""

    out: str
    reliable: bool
    published: int = 0
    #: published messages no reliable subscriber failed to acknowledge within ack_timeout
    unacknowledged: int = 0
    #: every reliable subscriber acknowledged everything at the end (None: no reliable one)
    acknowledged: bool | None = None
    peak_burst: int = 0          # most messages published within BURST_WINDOW s
    subscribers: dict[tuple[str, str, int | None], Subscriber] = field(
        default_factory=dict)
    pending: int = 0             # published since the last complete acknowledgement
    recent: deque[float] = field(default_factory=deque)

    def note_publish(self, now: float) -> None:
        """Count one message published at monotonic time ``now``."""
        self.published += 1
        self.pending += 1
        recent = self.recent
        recent.append(now)
        while recent[0] < now - BURST_WINDOW:
            recent.popleft()
        if len(recent) > self.peak_burst:
            self.peak_burst = len(recent)

    @property
    def min_depth(self) -> int | None:
        """Smallest history depth of a matched subscriber (unknown: the rclpy default).

        None when no subscriber matched.
        """
        depths = [s.depth or DEFAULT_SUBSCRIBER_DEPTH for s in self.subscribers.values()]
        return min(depths) if depths else None

    def as_dict(self) -> dict[str, Any]:
        """JSON form for the report file."""
        return {'topic': self.out, 'published': self.published,
                'reliable': self.reliable, 'unacknowledged': self.unacknowledged,
                'acknowledged': self.acknowledged, 'peak_burst': self.peak_burst,
                'burst_window_s': BURST_WINDOW,
                'subscribers': [vars(s) for s in self.subscribers.values()]}

    def summary(self, wait_for_ack: bool) -> tuple[str, bool]:
        """One report line and whether it is a warning."""
        subs = list(self.subscribers.values())
        who = ', '.join(f'{s.node} ({s.reliability}, depth {s.depth or "unknown"})'
                        for s in subs) or 'no subscriber'
        text = f'{self.out}: {self.published} published; subscribers: {who}'
        warn = False
        if self.unacknowledged:
            text += (f'; {self.unacknowledged} message(s) not acknowledged by a reliable '
                     f'subscriber in time (lost for it, or it left)')
            warn = True
        elif self.acknowledged is False:
            text += '; NOT acknowledged by every reliable subscriber at the end'
            warn = True
        elif self.acknowledged:
            text += '; every reliable subscriber acknowledged every message'
        depth = self.min_depth
        if depth is not None and self.peak_burst > depth and not wait_for_ack:
            known = all(s.depth for s in subs)
            what = f'a subscriber depth of {depth}' if known else \
                f'the depth {depth} of an rclpy default subscription (subscriber depths ' \
                f'are not known to the publisher)'
            text += (f'; up to {self.peak_burst} messages within {BURST_WINDOW:g} s exceed '
                     f'{what}: a keep-last subscriber that falls {depth} behind drops the '
                     f'oldest, unreported by DDS (use wait_for_ack:=true, a lower rate or '
                     f'a deeper subscription)')
            warn = True
        if any(s.reliability == 'best_effort' for s in subs):
            text += '; best-effort subscriber(s): DDS may drop samples unreported'
        return text, warn


class Player(Node):
    """Publish a bag's topics with the recorded timing at a rate factor."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__('auv_dive_player', **kwargs)
        self.add_on_set_parameters_callback(self._validate)
        d = self.declare_parameter
        d('bag', '', _desc('bag directory (or .mcap file) to play'))
        d('rate', 1.0, _desc('playback speed factor (2.0 = twice as fast)',
                             floating_point_range=[FloatingPointRange(from_value=0.001,
                                                                      to_value=1000.0)]))
        d('topics', Parameter.Type.STRING_ARRAY, _desc('topics to play (default: all)'))
        d('exclude', Parameter.Type.STRING_ARRAY, _desc('topics not to play (default: none)'))
        d('remap', Parameter.Type.STRING_ARRAY, _desc(
            "topic remaps 'from:=to' (default: none)"))
        d('clock', 'auto', _desc(
            "'auto': replay a recorded /clock, else publish bag time; 'player': always "
            "publish bag time (recorded /clock dropped); 'bag': only the recorded /clock; "
            "'off': no clock"))
        d('clock_rate', 100.0, _desc('rate of player-published /clock, Hz',
                                     floating_point_range=[FloatingPointRange(
                                         from_value=1.0, to_value=10000.0)]))
        d('start_offset', 0.0, _desc('skip the first seconds of the bag, s',
                                     floating_point_range=[FloatingPointRange(
                                         from_value=0.0, to_value=1e9)]))
        d('wait_for_subscribers', 0.0, _desc(
            'wait up to this long for every played topic to have a subscriber, s',
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=3600.0)]))
        d('queue_depth', 1000, _desc('publisher history depth (keep last), messages',
                                     integer_range=[IntegerRange(from_value=1,
                                                                 to_value=100000)]))
        d('wait_for_ack', False, _desc(
            'wait for the acknowledgements of reliable subscribers instead of running '
            'ahead of them (playback then goes as fast as they take messages, at most '
            'rate)'))
        d('ack_timeout', 5.0, _desc(
            'longest wait for an acknowledgement, s; messages still unacknowledged then '
            'are reported as not acknowledged',
            floating_point_range=[FloatingPointRange(from_value=0.001, to_value=3600.0)]))
        d('ack_batch', 1, _desc(
            'with wait_for_ack: messages published on a topic before the player blocks '
            'until they are acknowledged (1: one at a time; more is faster, but an '
            'acknowledgement only says the message reached the subscriber\'s queue, so a '
            'slow keep-last subscriber may still overwrite what it has not taken)',
            integer_range=[IntegerRange(from_value=1, to_value=100000)]))
        d('report_file', '', _desc('write the playback report (JSON) to this file'))
        d('loop', False, _desc('play the bag again and again'))
        path = self.get_parameter('bag').value
        if not path:
            msg = 'parameter bag (path of the bag to play) is required'
            raise BagError(msg)
        self.bag: Bag = open_bag(path)
        self.rate = float(self.get_parameter('rate').value)
        self.clock_mode = self.get_parameter('clock').value
        self.clock_period = 1.0 / float(self.get_parameter('clock_rate').value)
        self.offset_ns = int(float(self.get_parameter('start_offset').value) * 1e9)
        self.loop = bool(self.get_parameter('loop').value)
        self.wait_for_ack = bool(self.get_parameter('wait_for_ack').value)
        self.ack_timeout = float(self.get_parameter('ack_timeout').value)
        self.ack_batch = int(self.get_parameter('ack_batch').value)
        self.report_file = str(self.get_parameter('report_file').value)
        wanted = self._strings('topics')
        exclude = {self.bag.resolve(t) or t for t in self._strings('exclude')}
        remaps = parse_remaps(self._strings('remap'))
        resolved = [self.bag.resolve(t) for t in wanted]
        unknown = [w for w, c in zip(wanted, resolved) if c is None]
        if unknown:
            msg = (f'topics {unknown} are not in bag {str(self.bag.path)!r} '
                   f'(has {sorted(self.bag.topics)})')
            raise BagError(msg)
        chosen = [c for c in resolved if c is not None] if wanted else list(self.bag.topics)
        recorded_clock = self.bag.resolve('clock')
        if self.clock_mode == 'auto':
            self.publish_clock = recorded_clock is None or recorded_clock not in chosen
        else:
            self.publish_clock = self.clock_mode == 'player'
        if self.clock_mode in ('player', 'off') and recorded_clock in chosen:
            chosen.remove(str(recorded_clock))
        depth = int(self.get_parameter('queue_depth').value)
        self.pubs: dict[str, Publisher] = {}
        self.out_names: dict[str, str] = {}
        self.stats: dict[str, TopicStats] = {}
        for topic in chosen:
            if topic in exclude:
                continue
            info = self.bag.topics[topic]
            out = remaps.get(topic, topic)
            qos = _qos(info.qos, depth)
            self.pubs[topic] = self.create_publisher(message_class(info.msgtype), out, qos)
            self.out_names[topic] = out
            self.stats[topic] = TopicStats(out, qos.reliability == ReliabilityPolicy.RELIABLE)
        self.clock_pub: Publisher | None = self.create_publisher(Clock, '/clock', 10) \
            if self.publish_clock else None
        self._wait(float(self.get_parameter('wait_for_subscribers').value))
        self.published = 0
        self.clock_published = 0   # player-made /clock messages (not from the bag)
        self._last_clock_ns = 0
        self._matched: dict[str, int] = {}
        self.span = 0.0           # wall time from the first to the last message, s
        self.recorded_span = 0.0  # the played messages' log-time span / rate, s
        self.max_late = 0.0       # latest a message went out after its due time, s

    def _strings(self, name: str) -> list[str]:
        try:
            return [s for s in self.get_parameter(name).value if s]
        except ParameterUninitializedException:
            return []

    def _validate(self, params: list[Parameter]) -> SetParametersResult:
        for p in params:
            if p.name == 'clock' and p.value not in CLOCK_MODES:
                return SetParametersResult(successful=False,
                                           reason=f'clock must be one of {CLOCK_MODES}, '
                                                  f'got {p.value!r}')
            if p.name == 'queue_depth' and p.value < 1:
                return SetParametersResult(successful=False,
                                           reason=f'queue_depth must be >= 1, got {p.value}')
        return SetParametersResult(successful=True)

    def _wait(self, timeout: float) -> None:
        if timeout <= 0.0:
            return
        pubs = list(self.pubs.values())
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if all(p.get_subscription_count() > 0 for p in pubs):
                time.sleep(0.5)  # let reliable matching settle on the subscriber side
                return
            time.sleep(0.02)
        idle = [self.out_names[t] for t, p in self.pubs.items()
                if p.get_subscription_count() == 0]
        self.get_logger().warning(f'no subscriber after {timeout:g} s on {idle}; playing')

    # -- subscribers and acknowledgements -------------------------------------------------
    def _refresh_subscribers(self, topic: str) -> None:
        """Note the subscriptions matched on ``topic`` (when their number changed)."""
        count = self.pubs[topic].get_subscription_count()
        if self._matched.get(topic) == count:
            return
        self._matched[topic] = count
        st = self.stats[topic]
        me = (self.get_name(), self.get_namespace())
        for info in self.get_subscriptions_info_by_topic(st.out):
            if (info.node_name, info.node_namespace) == me:
                continue
            q = info.qos_profile
            name = f'{info.node_namespace.rstrip("/")}/{info.node_name}'
            reliability = q.reliability.name.lower()
            depth = q.depth or None
            st.subscribers.setdefault((name, reliability, depth),
                                      Subscriber(name, reliability, depth))

    def _ack_batch(self, topic: str) -> int:
        """Messages on ``topic`` after which ack mode blocks (half a known depth at most)."""
        known = [s.depth for s in self.stats[topic].subscribers.values() if s.depth]
        return max(1, min([self.ack_batch] + [d // 2 for d in known]))

    def _await_acks(self, topics: list[str], timeout: float, final: bool) -> bool:
        """Wait for reliable subscribers to acknowledge ``topics``; True when all did.

        ``final`` (a blocking wait that timed out) counts the pending messages as not
        acknowledged; otherwise a timeout leaves them pending (try again later).
        """
        end = time.monotonic() + timeout
        done = True
        for topic in topics:
            st = self.stats[topic]
            if not st.reliable or not st.pending:
                continue
            left = max(0.0, end - time.monotonic())
            if self.pubs[topic].wait_for_all_acked(Duration(nanoseconds=int(left * 1e9))):
                st.pending = 0
                continue
            done = False
            if final:
                st.unacknowledged += st.pending
                st.pending = 0
        return done

    def _publish_clock(self, bag_ns: int) -> None:
        if self.clock_pub is None:
            return
        # never backwards: log times of messages on different topics may interleave
        bag_ns = max(bag_ns, self._last_clock_ns)
        self._last_clock_ns = bag_ns
        self.clock_pub.publish(Clock(clock=Time(sec=bag_ns // 1_000_000_000,
                                                nanosec=bag_ns % 1_000_000_000)))
        self.clock_published += 1

    # -- playback -------------------------------------------------------------------------
    def play_once(self) -> int:
        """Play the bag once; return the number of messages published."""
        t0 = self.bag.start_time + self.offset_ns
        self._last_clock_ns = 0
        start = time.monotonic()
        last_clock = -float('inf')
        count = 0
        first_wall = last_wall = None
        first_log = last_log = 0
        ack = self.wait_for_ack
        unacked: set[str] = set()
        for topic in self.pubs:
            self._refresh_subscribers(topic)
        for raw in self.bag.messages(list(self.pubs)):
            if raw.log_time < t0:
                continue
            target = start + (raw.log_time - t0) * 1e-9 / self.rate
            while True:
                now = time.monotonic()
                if self.clock_pub is not None and now - last_clock >= self.clock_period:
                    bag_now = t0 + int(min(now - start, target - start) * self.rate * 1e9)
                    self._publish_clock(bag_now)
                    last_clock = now
                if now >= target:
                    break
                nap = min(target - now, self.clock_period)
                if ack and unacked:
                    # idle until the next message: spend it waiting for acknowledgements
                    if self._await_acks(sorted(unacked), nap, final=False):
                        unacked.clear()
                    continue
                time.sleep(nap)
            topic = raw.topic
            st = self.stats[topic]
            if ack and st.pending >= self._ack_batch(topic):
                # one round for every topic in flight: their acknowledgements overlap
                self._await_acks(sorted(unacked | {topic}), self.ack_timeout, final=True)
                unacked.clear()
                now = time.monotonic()
            self._publish_clock(raw.log_time)
            self.pubs[topic].publish(raw.data)
            st.note_publish(now)
            if st.reliable:
                unacked.add(topic)
            if first_wall is None:
                first_wall, first_log = now, raw.log_time
            last_wall, last_log = now, raw.log_time
            self.max_late = max(self.max_late, now - target)
            count += 1
            if count % 256 == 0:
                self._refresh_subscribers(topic)
        if first_wall is not None and last_wall is not None:
            self.span = last_wall - first_wall
            self.recorded_span = (last_log - first_log) * 1e-9 / self.rate
        self.published += count
        return count

    def finish(self) -> list[tuple[str, bool]]:
        """Wait for the last acknowledgements; return the report lines (text, warning)."""
        for topic in self.pubs:
            self._matched.pop(topic, None)
            self._refresh_subscribers(topic)
        for topic, st in self.stats.items():
            if not st.reliable or not st.subscribers:
                continue
            ok = self.pubs[topic].wait_for_all_acked(
                Duration(nanoseconds=int(self.ack_timeout * 1e9)))
            if not ok and self.wait_for_ack:
                st.unacknowledged += st.pending
            st.pending = 0
            st.acknowledged = ok and not st.unacknowledged
        lines = [st.summary(self.wait_for_ack) for st in self.stats.values()]
        if self.report_file:
            report = {'bag': str(self.bag.path), 'rate': self.rate,
                      'wait_for_ack': self.wait_for_ack, 'published': self.published,
                      'clock_published': self.clock_published,
                      'span_s': self.span, 'recorded_span_s': self.recorded_span,
                      'max_late_s': self.max_late,
                      'topics': {t: st.as_dict() for t, st in self.stats.items()}}
            try:
                Path(self.report_file).write_text(json.dumps(report, indent=1),
                                                  encoding='utf8')
            except OSError as exc:
                lines.append((f'report_file {self.report_file!r} not written: '
                              f'{exc.strerror or exc}', True))
        return lines

    def play(self) -> None:
        """Play once (or forever with ``loop``), then log what was published."""
        while True:
            n = self.play_once()
            late = f', up to {self.max_late:.3f} s behind schedule' \
                if self.max_late > 0.05 else ''
            self.get_logger().info(
                f'played {n} messages of {self.bag.path} at x{self.rate:g} in '
                f'{self.span:.3f} s (recorded {self.recorded_span:.3f} s at this rate'
                f'{late})')
            if not self.loop or n == 0:
                break
        for text, warn in self.finish():
            if warn:
                self.get_logger().warning(text)
            else:
                self.get_logger().info(text)


def main(args: list[str] | None = None) -> int:
    """Play the bag given by the ``bag`` parameter; return 0, or 2 on a start-up error."""
    with tempfile.TemporaryDirectory(prefix='auv_dive_player_') as tmpdir:
        use_fast_heartbeat(tmpdir)
        rclpy.init(args=args)
        try:
            node = Player()
        except (BagError, rclpy.exceptions.InvalidParameterValueException,
                rclpy.exceptions.InvalidParameterTypeException) as exc:
            print(f'[auv_dive_player] error: {exc}', file=sys.stderr, flush=True)
            try_shutdown()
            return 2
        try:
            node.play()
        except (KeyboardInterrupt, ExternalShutdownException):
            pass
        finally:
            node.destroy_node()
            try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
