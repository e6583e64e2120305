"""
Topic names, frame ids and node names of the auv_dive ROS graph (relative names).

One place for every name in doc/design.md's ROS contract, so nodes, the recorder, the
player and tests cannot drift apart.
"""
from __future__ import annotations

__all__ = [
    'CLOCK', 'ODOM', 'ODOM_NED', 'DIVING_STATE', 'FINS', 'SIM_TRUTH', 'CMD_PITCH_TORQUE',
    'CMD_FINS', 'CMD_SPEED', 'REFERENCE_DEPTH', 'CONTROLLER_INTERNALS', 'DIAGNOSTICS',
    'FRAME_ODOM', 'FRAME_ODOM_NED', 'FRAME_BASE_LINK', 'FRAME_BASE_LINK_FRD',
    'JOINT_STERN_PLANE', 'JOINT_RUDDER', 'DIVING_STATE_LABELS', 'SIM_TRUTH_LABELS',
    'SIMULATOR_NODE', 'CONTROLLER_NODE', 'RECORDER_NODE', 'PLAYER_NODE', 'ALL_TOPICS',
]

# Topics (relative: a namespace or remap moves the whole vehicle).
CLOCK = 'clock'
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
DIAGNOSTICS = 'diagnostics'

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
