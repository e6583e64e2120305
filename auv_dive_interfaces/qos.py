"""
QoS profiles of the auv_dive topics (doc/design.md), one line each saying why.

All streams are reliable: the lockstep loop and the recorder need every sample, and a
lost sample would make a bag disagree with the run. Keep-last keeps memory bounded.

Depth: a reliable keep-last *writer* drops its oldest unacknowledged sample when its
history is full, so the publisher's depth is what a stalled subscriber (the recorder) can
fall behind before samples are lost. A lockstep run goes 10-20x faster than real time:
with depth 10 a recorder stall of 15-20 ms wall lost samples (seen: a 0.26 s stall lost
3 s of the run). The streams of every control period therefore keep ``STREAM_DEPTH``
(1000 periods, 20 s at 50 Hz, about 1.5 s wall at 12x; about 1 MB per topic).
"""
from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

__all__ = ['STREAM_DEPTH', 'STATE', 'STATE_BEST_EFFORT', 'COMMAND', 'CLOCK', 'INTERNALS',
           'DIAGNOSTICS', 'REFERENCE', 'for_topic']

# Publisher history of the per-period streams (see above), samples.
STREAM_DEPTH = 1000

# Vehicle state (odom, odom_ned, diving_state, fins, sim/truth): the loop steps on every one.
STATE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                   reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# Vehicle state from a navigation filter publishing sensor-data QoS (best effort matches
# both reliable and best-effort publishers; may drop samples, so never for lockstep).
STATE_BEST_EFFORT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                               reliability=ReliabilityPolicy.BEST_EFFORT,
                               durability=DurabilityPolicy.VOLATILE)
# Commands (cmd/*): a lost command is a missed control period; lockstep waits for it.
COMMAND = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)
# /clock: reliable like rclpy's own clock subscription, so sim time never skips.
CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                   reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# Internals: one per step, bursty when faster than real time; deeper so the recorder keeps up.
INTERNALS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=STREAM_DEPTH,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
# Diagnostics: reliable like the diagnostic_aggregator expects; low rate.
DIAGNOSTICS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
# Depth set-point: reliable so a single set-point published once is not lost.
REFERENCE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)


def for_topic(topic: str) -> QoSProfile:
    """Return the profile of a relative topic name of the contract (STATE if unknown)."""
    from auv_dive_interfaces import topics as t
    return {
        t.CLOCK: CLOCK, t.CMD_PITCH_TORQUE: COMMAND, t.CMD_FINS: COMMAND,
        t.CMD_SPEED: COMMAND, t.REFERENCE_DEPTH: REFERENCE,
        t.CONTROLLER_INTERNALS: INTERNALS, t.DIAGNOSTICS: DIAGNOSTICS,
    }.get(topic.lstrip('/'), STATE)
