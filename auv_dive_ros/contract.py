"""
The auv_dive ROS contract: topic names, types, QoS, frame ids, labels and node names.

One place for every name of the ROS graph (doc/design.md), so nodes, the recorder, the
player, the bring-up and tests cannot drift apart. Topic names are relative: a namespace
or remap moves the whole vehicle.

QoS: all streams are reliable: the lockstep loop and the recorder need every sample, and a
lost sample would make a bag disagree with the run. Keep-last keeps memory bounded.
A reliable keep-last *writer* drops its oldest unacknowledged sample when its history is
full, so the publisher's depth is what a stalled subscriber (the recorder) can fall behind
before samples are lost. A lockstep run goes 10-20x faster than real time: with depth 10
a recorder stall of 15-20 ms wall lost samples (seen: a 0.26 s stall lost 3 s of the
run). The streams of every control period therefore keep ``QOS_STREAM_DEPTH`` (1000
periods, 20 s at 50 Hz, about 1.5 s wall at 12x; about 1 MB per topic).
"""
from __future__ import annotations

from rclpy.qos import (DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy)

__all__ = [
    'CLOCK', 'ODOM', 'ODOM_NED', 'DIVING_STATE', 'FINS', 'SIM_TRUTH', 'CMD_PITCH_TORQUE',
    'CMD_FINS', 'CMD_SPEED', 'REFERENCE_DEPTH', 'CONTROLLER_INTERNALS', 'DIAGNOSTICS',
    'FRAME_ODOM', 'FRAME_ODOM_NED', 'FRAME_BASE_LINK', 'FRAME_BASE_LINK_FRD',
    'JOINT_STERN_PLANE', 'JOINT_RUDDER', 'DIVING_STATE_LABELS', 'SIM_TRUTH_LABELS',
    'SIMULATOR_NODE', 'CONTROLLER_NODE', 'RECORDER_NODE', 'PLAYER_NODE', 'ALL_TOPICS',
    'QOS_STREAM_DEPTH', 'QOS_STATE', 'QOS_STATE_BEST_EFFORT', 'QOS_COMMAND', 'QOS_CLOCK',
    'QOS_INTERNALS', 'QOS_DIAGNOSTICS', 'QOS_REFERENCE', 'qos_for_topic',
]

# Topics (relative: a namespace or remap moves the whole vehicle).
CLOCK = '/clock'              # absolute: one clock for the whole graph
ODOM = 'odom'
ODOM_NED = 'odom_ned'
DIVING_STATE = 'diving_state'
FINS = 'fins'
SIM_TRUTH = 'sim/truth'
CMD_PITCH_TORQUE = 'cmd/pitch_torque'
CMD_FINS = 'cmd/fins'
CMD_SPEED = 'cmd/speed'
REFERENCE_DEPTH = 'reference/depth'
CONTROLLER_INTERNALS = 'controller/internals'
DIAGNOSTICS = '/diagnostics'  # absolute: one diagnostics bus (ROS tools expect it)

# Frame ids: REP 105 names for ENU/FLU, `_ned`/`_frd` suffixes for the marine frames.
FRAME_ODOM = 'odom'
FRAME_ODOM_NED = 'odom_ned'
FRAME_BASE_LINK = 'base_link'
FRAME_BASE_LINK_FRD = 'base_link_frd'

# sensor_msgs/JointState names of the fins (angles in rad, FRD sign: +ds pitches nose down).
JOINT_STERN_PLANE = 'stern_plane'
JOINT_RUDDER = 'rudder'

# Labels of the Float64MultiArray topics (layout.dim[0].label holds them comma-separated).
DIVING_STATE_LABELS = ('t', 'z', 'z_dot', 'theta', 'q', 'phi', 'u', 'w')
SIM_TRUTH_LABELS = ('t', 'f_q', 'b', 'b_inv_f_q', 'dfz', 'tau')   # tau: achieved, N m

SIMULATOR_NODE = 'auv_dive_simulator'
CONTROLLER_NODE = 'auv_dive_controller'
RECORDER_NODE = 'auv_dive_recorder'
PLAYER_NODE = 'auv_dive_player'

# Topic -> ROS type name, for the recorder and the player.
ALL_TOPICS = {
    CLOCK: 'rosgraph_msgs/msg/Clock',
    ODOM: 'nav_msgs/msg/Odometry',
    ODOM_NED: 'nav_msgs/msg/Odometry',
    DIVING_STATE: 'std_msgs/msg/Float64MultiArray',
    FINS: 'sensor_msgs/msg/JointState',
    SIM_TRUTH: 'std_msgs/msg/Float64MultiArray',
    CMD_PITCH_TORQUE: 'geometry_msgs/msg/WrenchStamped',
    CMD_FINS: 'sensor_msgs/msg/JointState',
    CMD_SPEED: 'std_msgs/msg/Float64',
    REFERENCE_DEPTH: 'std_msgs/msg/Float64',
    CONTROLLER_INTERNALS: 'std_msgs/msg/Float64MultiArray',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
}

# Publisher history of the per-period streams (see above), samples.
QOS_STREAM_DEPTH = 1000

# Vehicle state (odom, odom_ned, diving_state, fins, sim/truth): the loop steps on every one.
QOS_STATE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QOS_STREAM_DEPTH,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
# Vehicle state from a navigation filter publishing sensor-data QoS (best effort matches
# both reliable and best-effort publishers; may drop samples, so never for lockstep).
QOS_STATE_BEST_EFFORT = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                   reliability=ReliabilityPolicy.BEST_EFFORT,
                                   durability=DurabilityPolicy.VOLATILE)
# Commands (cmd/*): a lost command is a missed control period; lockstep waits for it.
QOS_COMMAND = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QOS_STREAM_DEPTH,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.VOLATILE)
# /clock: reliable like rclpy's own clock subscription, so sim time never skips.
QOS_CLOCK = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QOS_STREAM_DEPTH,
                       reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
# Internals: one per step, bursty when faster than real time; deeper so the recorder keeps up.
QOS_INTERNALS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=QOS_STREAM_DEPTH,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
# Diagnostics: reliable like the diagnostic_aggregator expects; low rate.
QOS_DIAGNOSTICS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                             reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.VOLATILE)
# Depth set-point: reliable so a single set-point published once is not lost.
QOS_REFERENCE = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)


def qos_for_topic(topic: str) -> QoSProfile:
    """Return the profile of a relative topic name of the contract (STATE if unknown)."""
    return {
        CLOCK: QOS_CLOCK, CMD_PITCH_TORQUE: QOS_COMMAND, CMD_FINS: QOS_COMMAND,
        CMD_SPEED: QOS_COMMAND, REFERENCE_DEPTH: QOS_REFERENCE,
        CONTROLLER_INTERNALS: QOS_INTERNALS, DIAGNOSTICS: QOS_DIAGNOSTICS,
    }.get(topic.lstrip('/'), QOS_STATE)
