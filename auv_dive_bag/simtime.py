"""Log times on sim time: each message gets the ``/clock`` time of the period it belongs to.

In a lockstep run the simulator publishes one ``/clock`` message per control period, and
every message of that period is published between that clock and the next. The recorder
takes messages from its readers late and in no particular order across topics (it runs
niced, behind the loop), so "the clock the recorder last received" (what rosbag2 uses
with ``--use-sim-time``) is off by seconds. Instead the mapping is made on the
*publishers'* clock: every DDS sample carries its source timestamp (the writer's wall
clock at publication), so

    log time = sim time of the last /clock published at or before the message,

which is what a recorder with no lag would have seen, independent of the recorder's
load. A message stamped with the *next* period's time (the simulator publishes the state
of t_k just before the clock of t_k, so the controller can start at once) gets that
stamp: a header stamp (or Clock time) between the previous and the next clock time wins.

Messages are held until the clock published after them is known (or ``hold`` seconds of
wall time have passed; then the last clock known is used), so nothing is written before
the first /clock, as rosbag2 waits for /clock before recording on sim time; what was
published before the first clock gets the first clock's time.
"""
from __future__ import annotations

import struct
import time
from bisect import bisect_right
from collections import deque
from typing import Callable, NamedTuple

_STAMP = {1: struct.Struct('<iI'), 0: struct.Struct('>iI')}  # CDR_LE=0x0001, CDR_BE=0x0000
#: first fields whose value is the message's time (header stamp, or Clock's clock)
STAMPED_FIRST_FIELDS = ('std_msgs/msg/Header', 'builtin_interfaces/msg/Time')


def cdr_stamp(data: bytes | memoryview) -> int | None:
    """Return the leading builtin_interfaces/Time of a CDR message, ns (None if absent).

    The first field of a stamped type (Header, Clock) is sec (int32), nanosec (uint32)
    right after the 4-byte encapsulation header, which says the byte order.
    """
    if len(data) < 12 or data[0] != 0:
        return None
    fmt = _STAMP.get(data[1])
    if fmt is None:
        return None
    sec, nsec = fmt.unpack_from(data, 4)
    if nsec >= 1_000_000_000:
        return None
    return int(sec) * 1_000_000_000 + int(nsec)


class Held(NamedTuple):
    """A message waiting for its period's clock."""

    channel: int
    source_ns: int
    received: float         # time.monotonic() when taken
    data: bytes
    stamp: int | None


class SimTimeline:
    """Clock messages by source timestamp, and the messages waiting to be placed on it.

    Args:
        write: called ``write(channel, log_ns, data, source_ns)`` for each placed message.
        hold: s of wall time a message waits for the next clock before it is placed on
            the last clock known.
        max_held: messages kept waiting at most (the oldest is placed first beyond).
    """

    def __init__(self, write: Callable[[int, int, bytes, int], None], hold: float = 0.5,
                 max_held: int = 200_000) -> None:
        self._write = write
        self.hold = hold
        self.max_held = max_held
        self._src: list[int] = []
        self._sim: list[int] = []
        self._held: deque[Held] = deque()
        self.placed = 0
        self.before_first_clock = 0

    @property
    def started(self) -> bool:
        """A /clock message has been seen."""
        return bool(self._src)

    @property
    def held(self) -> int:
        """Messages waiting."""
        return len(self._held)

    def add_clock(self, source_ns: int, sim_ns: int) -> None:
        """Record one /clock message (its source timestamp and its sim time)."""
        if self._src and source_ns < self._src[-1]:
            source_ns = self._src[-1]     # one publisher: never backwards
        self._src.append(source_ns)
        self._sim.append(sim_ns)

    def add(self, channel: int, source_ns: int, data: bytes, stamp: int | None) -> None:
        """Hold a message until its period is known."""
        self._held.append(Held(channel, source_ns, time.monotonic(), data, stamp))
        if len(self._held) > self.max_held:
            self._place(self._held.popleft(), force=True)

    def release(self, force: bool = False) -> int:
        """Write every held message whose period is known (all with ``force``); count them."""
        n = 0
        now = time.monotonic()
        while self._held:
            h = self._held[0]
            if not self._place(h, force=force or now - h.received >= self.hold):
                break
            self._held.popleft()
            n += 1
        self._trim()
        return n

    def log_time(self, source_ns: int, stamp: int | None, force: bool) -> int | None:
        """Sim time of the period of a message published at ``source_ns`` (None: wait)."""
        if not self._src:
            return None
        i = bisect_right(self._src, source_ns)      # clocks published at or before
        if i == len(self._src) and not force:
            return None                              # the next clock is not known yet
        prev = self._sim[i - 1] if i else None
        nxt = self._sim[i] if i < len(self._sim) else None
        if stamp is not None and (prev is None or prev <= stamp) and (
                nxt is None or stamp <= nxt):
            if nxt is not None or prev is None or stamp == prev:
                return stamp
        if prev is None:
            return nxt
        return prev

    def _place(self, h: Held, force: bool) -> bool:
        t = self.log_time(h.source_ns, h.stamp, force)
        if t is None:
            return False
        if self._src and h.source_ns < self._src[0]:
            self.before_first_clock += 1
        self._write(h.channel, t, h.data, h.source_ns)
        self.placed += 1
        return True

    def _trim(self) -> None:
        """Forget clocks no held message can need (keeps memory flat)."""
        if len(self._src) < 4096:
            return
        oldest = self._held[0].source_ns if self._held else self._src[-1]
        keep = max(0, min(bisect_right(self._src, oldest) - 2, len(self._src) - 2))
        if keep > 2048:
            del self._src[:keep]
            del self._sim[:keep]
