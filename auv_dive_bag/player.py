"""Player node ``auv_dive_player``: publish a bag's messages with their original timing.

Messages are published raw (the recorded CDR bytes) in recording order; message i goes
out at wall time ``start + (log_time_i - log_time_0) / rate``. ``/clock`` follows the
bag: with ``clock: auto`` a recorded clock topic is replayed as it is (the simulator's sim
time), otherwise the player publishes the bag's log time on ``/clock`` at ``clock_rate``
Hz and before every message, so nodes with ``use_sim_time`` follow the playback.
Publishers use the recorded offered QoS (reliability, durability) of each topic.
"""
from __future__ import annotations

import sys
import time
from typing import Any

import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock

from .errors import BagError
from .msgdefs import message_class
from .reader import Bag, open_bag

CLOCK_MODES = ('auto', 'player', 'bag', 'off')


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


class Player(Node):
    """Publish a bag's topics with the original timing at a rate factor."""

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
        wanted = self._strings('topics')
        exclude = {self.bag.resolve(t) or t for t in self._strings('exclude')}
        remaps = parse_remaps(self._strings('remap'))
        chosen = [self.bag.resolve(t) for t in wanted] if wanted else list(self.bag.topics)
        unknown = [w for w, c in zip(wanted, chosen) if c is None]
        if unknown:
            msg = (f'topics {unknown} are not in bag {str(self.bag.path)!r} '
                   f'(has {sorted(self.bag.topics)})')
            raise BagError(msg)
        recorded_clock = self.bag.resolve('clock')
        if self.clock_mode == 'auto':
            self.publish_clock = recorded_clock is None or recorded_clock not in chosen
        else:
            self.publish_clock = self.clock_mode == 'player'
        if self.clock_mode in ('player', 'off') and recorded_clock in chosen:
            chosen.remove(recorded_clock)
        depth = int(self.get_parameter('queue_depth').value)
        self.pubs: dict[str, Any] = {}
        self.out_names: dict[str, str] = {}
        for topic in chosen:
            if topic is None or topic in exclude:
                continue
            info = self.bag.topics[topic]
            out = remaps.get(topic, topic)
            self.pubs[topic] = self.create_publisher(message_class(info.msgtype), out,
                                                     _qos(info.qos, depth))
            self.out_names[topic] = out
        self.clock_pub = self.create_publisher(Clock, '/clock', 10) \
            if self.publish_clock else None
        self._wait(float(self.get_parameter('wait_for_subscribers').value))
        self.published = 0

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

    def _publish_clock(self, bag_ns: int) -> None:
        # never backwards: log times of messages on different topics may interleave
        bag_ns = max(bag_ns, self._last_clock_ns)
        self._last_clock_ns = bag_ns
        self.clock_pub.publish(Clock(clock=Time(sec=bag_ns // 1_000_000_000,
                                                nanosec=bag_ns % 1_000_000_000)))

    def play_once(self) -> int:
        """Play the bag once; return the number of messages published."""
        t0 = self.bag.start_time + self.offset_ns
        self._last_clock_ns = 0
        start = time.monotonic()
        last_clock = -float('inf')
        count = 0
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
                time.sleep(min(target - now, self.clock_period))
            if self.clock_pub is not None:
                self._publish_clock(raw.log_time)
            self.pubs[raw.topic].publish(raw.data)
            count += 1
        self.published += count
        return count

    def play(self) -> None:
        """Play once (or forever with ``loop``), logging what was published."""
        while True:
            n = self.play_once()
            self.get_logger().info(f'played {n} messages of {self.bag.path} at x{self.rate:g}')
            if not self.loop or n == 0:
                return


def main(args: list[str] | None = None) -> int:
    """Play the bag given by the ``bag`` parameter; return 0, or 2 on a start-up error."""
    rclpy.init(args=args)
    try:
        node = Player()
    except (BagError, rclpy.exceptions.InvalidParameterValueException,
            rclpy.exceptions.InvalidParameterTypeException) as exc:
        print(f'[auv_dive_player] error: {exc}', file=sys.stderr, flush=True)
        rclpy.try_shutdown()
        return 2
    try:
        node.play()
        time.sleep(0.5)  # let reliable writers deliver their last samples
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
