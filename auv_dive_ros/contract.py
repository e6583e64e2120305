"""
The auv_dive ROS contract: every topic, QoS profile, frame id, label and node name, once.

:data:`TOPICS` is the declarative table (name, type, QoS profile, frame / units,
publishers, subscribers, recorded or not). Everything else is derived from it: the
constants (``ODOM``, ``QOS_STATE``, ...) the nodes use, ``ALL_TOPICS`` and
:func:`recorded_topics` (the recorder's list), :func:`qos_for_topic` (player, probes), the
bring-up plan's waits and the doc tables (``auv_dive_ros.contract_doc`` renders them into
doc/design.md; ``test/auv_dive_ros/test_contract_doc.py`` checks every topic table in
doc/ and README.md against this module).

Names: ``/clock`` and ``/diagnostics`` are absolute (one clock and one diagnostics bus for
the whole graph, as ROS tools expect); every other topic is relative, so a namespace
(``__ns:=/auv1``) or a remap moves the whole vehicle.

QoS: all streams are reliable: the lockstep loop and the recorder need every sample, and a
lost sample would make a bag disagree with the run. Keep-last keeps memory bounded. A
reliable keep-last *writer* drops its oldest unacknowledged sample when its history is
full, so the publisher's depth is what a stalled subscriber (the recorder) can fall behind
before samples are lost. A lockstep run goes 10-20x faster than real time: with depth 10
a recorder stall of 15-20 ms wall lost samples (seen: a 0.26 s stall lost 3 s of the
run). The streams of every control period therefore keep ``QOS_STREAM_DEPTH`` (1000
periods, 20 s at 50 Hz, about 1.5 s wall at 12x; about 1 MB per topic).
"""
from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

__all__ = [
    'CLOCK', 'ODOM', 'ODOM_NED', 'DIVING_STATE', 'FINS', 'SIM_TRUTH', 'CMD_PITCH_TORQUE',
    'CMD_FINS', 'CMD_SPEED', 'REFERENCE_DEPTH', 'CONTROLLER_INTERNALS', 'DIAGNOSTICS',
    'FRAME_ODOM', 'FRAME_ODOM_NED', 'FRAME_BASE_LINK', 'FRAME_BASE_LINK_FRD',
    'JOINT_STERN_PLANE', 'JOINT_RUDDER', 'DIVING_STATE_LABELS', 'SIM_TRUTH_LABELS',
    'SIMULATOR_NODE', 'CONTROLLER_NODE', 'RECORDER_NODE', 'PLAYER_NODE', 'ALL_TOPICS',
    'QOS_STREAM_DEPTH', 'QOS_STATE', 'QOS_STATE_BEST_EFFORT', 'QOS_COMMAND', 'QOS_CLOCK',
    'QOS_INTERNALS', 'QOS_DIAGNOSTICS', 'QOS_REFERENCE', 'qos_for_topic',
    'QosSpec', 'TopicSpec', 'NodeSpec', 'FrameSpec', 'QOS', 'TOPICS', 'NODES', 'FRAMES',
    'LABELS', 'topic_spec', 'type_of', 'resolve', 'recorded_topics', 'published_by',
    'subscribed_by', 'node_spec',
]

# --- node names -------------------------------------------------------------------------

SIMULATOR_NODE = 'auv_dive_simulator'
CONTROLLER_NODE = 'auv_dive_controller'
RECORDER_NODE = 'auv_dive_recorder'
PLAYER_NODE = 'auv_dive_player'


@dataclass(frozen=True)
class NodeSpec:
    """A node of the package: its ROS name, console script and ``python -m`` module."""

    name: str
    executable: str     # ros2 run auv_dive <executable> (setup.py console_scripts)
    module: str         # python -m <module> (the venv way; same main)
    role: str
    function: str = 'main'      # the entry function in ``module``


NODES: tuple[NodeSpec, ...] = (
    NodeSpec(SIMULATOR_NODE, 'simulator', 'auv_dive_sim.node',
             'REMUS 100 plant: state, fins, /clock; takes commands'),
    NodeSpec(CONTROLLER_NODE, 'controller', 'auv_dive_control.node',
             'diving law: odom in, pitch torque out'),
    NodeSpec(CONTROLLER_NODE, 'controller_lifecycle', 'auv_dive_control.node',
             'the same controller as a managed (lifecycle) node', 'main_lifecycle'),
    NodeSpec(RECORDER_NODE, 'recorder', 'auv_dive_bag.recorder',
             'records the recorded topics to a rosbag2 MCAP bag'),
    NodeSpec(PLAYER_NODE, 'player', 'auv_dive_bag.player',
             'plays a bag back with its timing and /clock'),
)

# --- frame ids and labels ---------------------------------------------------------------

# Frame ids: REP 105 names for ENU/FLU, `_ned`/`_frd` suffixes for the marine frames.
FRAME_ODOM = 'odom'
FRAME_ODOM_NED = 'odom_ned'
FRAME_BASE_LINK = 'base_link'
FRAME_BASE_LINK_FRD = 'base_link_frd'


@dataclass(frozen=True)
class FrameSpec:
    """A frame id of the contract and what it is."""

    name: str
    meaning: str


FRAMES: tuple[FrameSpec, ...] = (
    FrameSpec(FRAME_ODOM, 'world frame, ENU (REP 103/105): x east, y north, z up'),
    FrameSpec(FRAME_ODOM_NED, 'world frame, NED (marine): x north, y east, z down (depth)'),
    FrameSpec(FRAME_BASE_LINK, 'body frame, FLU (REP 103): x forward, y left, z up'),
    FrameSpec(FRAME_BASE_LINK_FRD, 'body frame, FRD (SNAME): x forward, y right, z down'),
)

# sensor_msgs/JointState names of the fins (angles in rad, FRD sign: +ds pitches nose down).
JOINT_STERN_PLANE = 'stern_plane'
JOINT_RUDDER = 'rudder'

# Labels of the Float64MultiArray topics (layout.dim[0].label holds them comma-separated).
DIVING_STATE_LABELS = ('t', 'z', 'z_dot', 'theta', 'q', 'phi', 'u', 'w')
SIM_TRUTH_LABELS = ('t', 'f_q', 'b', 'b_inv_f_q', 'dfz', 'tau')   # tau: achieved, N m

# --- QoS profiles -----------------------------------------------------------------------

# Publisher history of the per-period streams (see the module docstring), samples.
QOS_STREAM_DEPTH = 1000


@dataclass(frozen=True)
class QosSpec:
    """A QoS profile of the contract, with the one-line reason for it."""

    key: str
    reliability: str        # 'reliable' | 'best_effort'
    depth: int              # keep last
    why: str
    durability: str = 'volatile'

    def profile(self) -> QoSProfile:
        """Build the rclpy QoS object (keep last ``depth``)."""
        return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=self.depth,
                          reliability=ReliabilityPolicy[self.reliability.upper()],
                          durability=DurabilityPolicy[self.durability.upper()])

    @property
    def text(self) -> str:
        """Short form used in the doc tables: ``'reliable, keep last 1000'``."""
        return f"{self.reliability.replace('_', ' ')}, keep last {self.depth}"


QOS: Mapping[str, QosSpec] = MappingProxyType({q.key: q for q in (
    QosSpec('state', 'reliable', QOS_STREAM_DEPTH,
            'the lockstep loop steps on every state and the bag must hold every sample'),
    QosSpec('state_best_effort', 'best_effort', 10,
            "a nav filter's sensor-data QoS (matches reliable and best-effort publishers); "
            'may drop samples, never for lockstep'),
    QosSpec('command', 'reliable', QOS_STREAM_DEPTH,
            'a lost command is a missed control period; lockstep waits for it'),
    QosSpec('clock', 'reliable', QOS_STREAM_DEPTH,
            "reliable like rclpy's own /clock subscription, so sim time never skips"),
    QosSpec('internals', 'reliable', QOS_STREAM_DEPTH,
            'one per law step, bursty faster than real time; deep so the recorder keeps up'),
    QosSpec('diagnostics', 'reliable', 10,
            'what the diagnostic_aggregator expects; low rate'),
    QosSpec('reference', 'reliable', 10,
            'a set-point published once must not be lost'),
)})

QOS_STATE = QOS['state'].profile()
QOS_STATE_BEST_EFFORT = QOS['state_best_effort'].profile()
QOS_COMMAND = QOS['command'].profile()
QOS_CLOCK = QOS['clock'].profile()
QOS_INTERNALS = QOS['internals'].profile()
QOS_DIAGNOSTICS = QOS['diagnostics'].profile()
QOS_REFERENCE = QOS['reference'].profile()

# --- topics -----------------------------------------------------------------------------

# Publishers / subscribers outside this package, named in the tables.
NAV_FILTER = "(a vehicle's nav filter)"
AUTONOMY = '(autonomy stack)'
ANY = '(any)'
DIAGNOSTIC_TOOLS = '(diagnostic aggregator, rqt)'


@dataclass(frozen=True)
class TopicSpec:
    """One topic of the ROS graph: the contract row every user of the topic derives from."""

    name: str                       # absolute ('/clock') or relative to the vehicle
    type: str                       # ROS type name, 'pkg/msg/Type'
    qos: str                        # key in QOS
    frame: str                      # frame ids / units / layout, for people
    publishers: tuple[str, ...]     # node names; '(...)' = outside this package
    subscribers: tuple[str, ...]
    recorded: bool = True

    @property
    def absolute(self) -> bool:
        """True for a graph-wide topic (``/clock``, ``/diagnostics``)."""
        return self.name.startswith('/')

    @property
    def qos_spec(self) -> QosSpec:
        """The QoS profile spec of the topic."""
        return QOS[self.qos]

    def resolve(self, namespace: str = '') -> str:
        """Fully qualified name under ``namespace`` ('' or '/auv1'); absolute names stay."""
        return resolve(self.name, namespace)


TOPICS: tuple[TopicSpec, ...] = (
    TopicSpec('/clock', 'rosgraph_msgs/msg/Clock', 'clock',
              'sim time, once per control period', (SIMULATOR_NODE,),
              (CONTROLLER_NODE, ANY)),
    TopicSpec('odom', 'nav_msgs/msg/Odometry', 'state',
              'pose in `odom` (ENU), twist in `base_link` (FLU), body velocity over ground',
              (SIMULATOR_NODE, NAV_FILTER), (CONTROLLER_NODE,)),
    TopicSpec('odom_ned', 'nav_msgs/msg/Odometry', 'state',
              'pose in `odom_ned` (NED), twist in `base_link_frd` (FRD)',
              (SIMULATOR_NODE,), ()),
    TopicSpec('diving_state', 'std_msgs/msg/Float64MultiArray', 'state',
              'labelled `t, z, z_dot, theta, q, phi, u, w` (s, m, m/s, rad, rad/s, rad, '
              'm/s, m/s), NED/FRD', (SIMULATOR_NODE,), ()),
    TopicSpec('fins', 'sensor_msgs/msg/JointState', 'state',
              'achieved `stern_plane`, `rudder` (rad); `effort[0]` = achieved pitch moment '
              '(N m, FRD)', (SIMULATOR_NODE,), ()),
    TopicSpec('sim/truth', 'std_msgs/msg/Float64MultiArray', 'state',
              'labelled `t, f_q, b, b_inv_f_q, dfz, tau` (s, rad/s^2, 1/(kg m^2), N m, m/s, '
              'N m)', (SIMULATOR_NODE,), (CONTROLLER_NODE,)),
    TopicSpec('cmd/pitch_torque', 'geometry_msgs/msg/WrenchStamped', 'command',
              '`base_link` (FLU: torque.y = -tau) or `base_link_frd` (torque.y = tau), N m',
              (CONTROLLER_NODE,), (SIMULATOR_NODE,)),
    TopicSpec('cmd/fins', 'sensor_msgs/msg/JointState', 'command',
              'direct `stern_plane` / `rudder` angle (rad)', (ANY,), (SIMULATOR_NODE,)),
    TopicSpec('cmd/speed', 'std_msgs/msg/Float64', 'command',
              'surge speed set-point, m/s', (ANY,), (SIMULATOR_NODE,)),
    TopicSpec('reference/depth', 'std_msgs/msg/Float64', 'reference',
              'depth set-point, m, positive down', (AUTONOMY,), (CONTROLLER_NODE,)),
    TopicSpec('controller/internals', 'std_msgs/msg/Float64MultiArray', 'internals',
              'labelled `t, z_d, z_d_dot, z_d_ddot, tau_cmd, safe`, then the law\'s '
              '`internal_names`', (CONTROLLER_NODE,), ()),
    TopicSpec('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray', 'diagnostics',
              'health of each node (REP 107 status per node)',
              (SIMULATOR_NODE, CONTROLLER_NODE), (DIAGNOSTIC_TOOLS,)),
)

_BY_NAME: Mapping[str, TopicSpec] = MappingProxyType({t.name: t for t in TOPICS})

CLOCK = _BY_NAME['/clock'].name
ODOM = _BY_NAME['odom'].name
ODOM_NED = _BY_NAME['odom_ned'].name
DIVING_STATE = _BY_NAME['diving_state'].name
FINS = _BY_NAME['fins'].name
SIM_TRUTH = _BY_NAME['sim/truth'].name
CMD_PITCH_TORQUE = _BY_NAME['cmd/pitch_torque'].name
CMD_FINS = _BY_NAME['cmd/fins'].name
CMD_SPEED = _BY_NAME['cmd/speed'].name
REFERENCE_DEPTH = _BY_NAME['reference/depth'].name
CONTROLLER_INTERNALS = _BY_NAME['controller/internals'].name
DIAGNOSTICS = _BY_NAME['/diagnostics'].name

# Labelled-array topics -> their fixed labels (controller/internals: the law's names).
LABELS: Mapping[str, tuple[str, ...]] = MappingProxyType(
    {DIVING_STATE: DIVING_STATE_LABELS, SIM_TRUTH: SIM_TRUTH_LABELS})

# Topic -> ROS type name of every contract topic (names as in TOPICS: '/clock', 'odom').
ALL_TOPICS: dict[str, str] = {t.name: t.type for t in TOPICS}


# --- look-ups ---------------------------------------------------------------------------

def resolve(name: str, namespace: str = '') -> str:
    """
    Fully qualified name of ``name`` under ``namespace`` (``''``, ``'/'`` or ``'/auv1'``).

    Absolute names stay as they are (``/clock``); a relative one gets the namespace
    (``odom`` -> ``/auv1/odom``), as rcl expands it for a node in that namespace.
    """
    if name.startswith('/'):
        return name
    ns = '/' + namespace.strip('/') if namespace.strip('/') else ''
    return f'{ns}/{name}'


def topic_spec(name: str) -> TopicSpec | None:
    """
    Return the contract row of a topic named as in TOPICS, with a slash, or namespaced.

    ``'odom'``, ``'/odom'`` and ``'/auv1/odom'`` give the ``odom`` row; ``'clock'`` and
    ``'/clock'`` the ``/clock`` row (an absolute topic is never namespaced, so
    ``'/auv1/clock'`` is not it). None when the name is not in the contract.
    """
    bare = name.strip('/')
    for spec in TOPICS:
        if spec.absolute and spec.name.lstrip('/') == bare:
            return spec
    best: TopicSpec | None = None
    for spec in TOPICS:
        if spec.absolute:
            continue
        if bare == spec.name or bare.endswith('/' + spec.name):
            if best is None or len(spec.name) > len(best.name):
                best = spec
    return best


def node_spec(name: str) -> NodeSpec:
    """Return the (first, plain) NodeSpec of a node name (KeyError naming the known ones)."""
    for spec in NODES:
        if spec.name == name:
            return spec
    msg = f'no node {name!r} in the contract; known: {[n.name for n in NODES]}'
    raise KeyError(msg)


def type_of(name: str) -> str | None:
    """ROS type of a contract topic (any form :func:`topic_spec` accepts), else None."""
    spec = topic_spec(name)
    return spec.type if spec is not None else None


def qos_for_topic(topic: str) -> QoSProfile:
    """Return the profile of a contract topic (any form :func:`topic_spec` accepts).

    A name outside the contract gets ``QOS_STATE`` (reliable, deep).
    """
    spec = topic_spec(topic)
    return spec.qos_spec.profile() if spec is not None else QOS_STATE


def recorded_topics(namespaces: tuple[str, ...] | list[str] = ('',)) -> dict[str, str]:
    """
    Fully qualified name -> type of every recorded topic for vehicles in ``namespaces``.

    Relative topics appear once per namespace, absolute ones (``/clock``,
    ``/diagnostics``) once. This is the recorder's topic list (``'name=type'`` entries).
    """
    out: dict[str, str] = {}
    for ns in namespaces or ('',):
        for spec in TOPICS:
            if spec.recorded:
                out.setdefault(spec.resolve(ns), spec.type)
    return out


def published_by(node: str) -> tuple[TopicSpec, ...]:
    """Return the topics a node of this package publishes."""
    return tuple(t for t in TOPICS if node in t.publishers)


def subscribed_by(node: str) -> tuple[TopicSpec, ...]:
    """Return the topics a node of this package subscribes (recorder: every recorded one)."""
    if node == RECORDER_NODE:
        return tuple(t for t in TOPICS if t.recorded)
    return tuple(t for t in TOPICS if node in t.subscribers)
