"""
Messages <-> core values at the ROS edge (ENU/FLU on the wire, NED/FRD in the core).

* ``nav_msgs/Odometry``: pose in ``odom`` (ENU) or ``odom_ned`` (NED); twist in
  ``base_link`` (FLU) or ``base_link_frd`` (FRD), body velocity over ground, so the depth
  rate (with the exogenous disturbance) is the third NED component of ``R twist.linear``.
* ``std_msgs/Float64MultiArray`` with labels: ``layout.dim[0].label`` holds the
  comma-separated names, ``size`` their number.
* ``geometry_msgs/WrenchStamped`` pitch torque: ``base_link`` (FLU, torque.y = -tau) or
  ``base_link_frd`` (FRD, torque.y = tau); tau in N m, positive nose up.
* ``sensor_msgs/JointState`` fins: ``stern_plane`` / ``rudder`` positions in rad.
* Stamps: ``builtin_interfaces/Time`` <-> float seconds through an integer nanosecond
  count, so a time that is a whole number of nanoseconds survives the round trip exactly.

The core types (``Measurement``, ``VehicleState``) are read by attribute, so this module
does not import the cores; ``odometry_to_state_fields`` returns the fields and the caller
builds its own value type.
"""
from __future__ import annotations

import math
from typing import Iterable, Mapping, NamedTuple, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import WrenchStamped
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from auv_dive_sim import frames
from auv_dive_ros import contract

__all__ = [
    'ConversionError', 'StateFields', 'seconds_to_stamp', 'stamp_to_seconds',
    'stamp_to_nanoseconds', 'state_to_odometry', 'odometry_to_state_fields',
    'odometry_values_to_state_fields', 'wrench_values_to_pitch_torque',
    'labelled_array', 'labelled_array_to_dict', 'labelled_array_names',
    'pitch_torque_to_wrench', 'wrench_to_pitch_torque', 'fins_to_joint_state',
    'joint_state_to_fins', 'diagnostic_array', 'diagnostic_status',
]

_NS = 1_000_000_000


class ConversionError(ValueError):
    """A message that cannot be turned into core values (bad frame, NaN, missing label)."""


class StateFields(NamedTuple):
    """
    Vehicle state read from an Odometry message, in the core's NED/FRD convention.

    ``t`` s; ``eta`` (6,) [x, y, z, phi, theta, psi] m and rad (NED, ZYX Euler); ``nu``
    (6,) [u, v, w, p, q, r] m/s and rad/s (FRD, over ground); ``z_dot`` depth rate, m/s.
    """

    t: float
    eta: np.ndarray
    nu: np.ndarray
    z_dot: float


# --- time -------------------------------------------------------------------------------

def seconds_to_stamp(t: float) -> Time:
    """Float seconds -> builtin_interfaces/Time, rounded to the nearest nanosecond."""
    if not math.isfinite(t) or t < 0.0:
        msg = f'stamp time must be finite and >= 0 s, got {t}'
        raise ConversionError(msg)
    ns = round(t * 1e9)
    return Time(sec=ns // _NS, nanosec=ns % _NS)


def stamp_to_nanoseconds(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return int(stamp.sec) * _NS + int(stamp.nanosec)


def stamp_to_seconds(stamp: Time) -> float:
    """builtin_interfaces/Time -> float seconds (one correctly rounded division)."""
    return stamp_to_nanoseconds(stamp) / 1e9


# --- odometry ---------------------------------------------------------------------------

def state_to_odometry(t: float, eta: Sequence[float], nu: Sequence[float], z_dot: float,
                      ned: bool = False, out: Odometry | None = None) -> Odometry:
    """
    Core state -> nav_msgs/Odometry (ENU/FLU by default, NED/FRD with ``ned=True``).

    The twist is the body velocity over ground: the horizontal NED rates come from
    ``R nu``, the vertical one is the measured ``z_dot`` (m/s, with the exogenous
    disturbance), rotated back into the body frame. Scalar math (no numpy) for speed;
    ``out`` reuses a message (building an Odometry costs tens of microseconds).
    """
    x, y, z, phi, theta, psi = (float(c) for c in eta[:6])
    u, v, w, p, q, r = (float(c) for c in nu[:6])
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    # Third row of R = Rz(psi) Ry(theta) Rx(phi): the NED depth rate of the body velocity.
    r20, r21, r22 = -st, ct * sf, ct * cf
    dz = float(z_dot) - (r20 * u + r21 * v + r22 * w)
    if dz != 0.0:
        # Add the exogenous vertical rate: v_body += R^T [0, 0, dz].
        u, v, w = u + r20 * dz, v + r21 * dz, w + r22 * dz
    msg = Odometry() if out is None else out
    msg.header.stamp = seconds_to_stamp(t)
    if ned:
        msg.header.frame_id = contract.FRAME_ODOM_NED
        msg.child_frame_id = contract.FRAME_BASE_LINK_FRD
        quat = frames.euler_to_quaternion(phi, theta, psi)
    else:
        msg.header.frame_id = contract.FRAME_ODOM
        msg.child_frame_id = contract.FRAME_BASE_LINK
        x, y, z = y, x, -z
        quat = frames.euler_to_quaternion(*frames.euler_ned_frd_to_enu_flu(phi, theta, psi))
        v, w, q, r = -v, -w, -q, -r
    pose = msg.pose.pose
    pose.position.x, pose.position.y, pose.position.z = x, y, z
    o = pose.orientation
    o.x, o.y, o.z, o.w = float(quat[0]), float(quat[1]), float(quat[2]), float(quat[3])
    tw = msg.twist.twist
    tw.linear.x, tw.linear.y, tw.linear.z = u, v, w
    tw.angular.x, tw.angular.y, tw.angular.z = p, q, r
    return msg


def odometry_to_state_fields(msg: Odometry) -> StateFields:
    """
    nav_msgs/Odometry (ENU/FLU or NED/FRD by its frame ids) -> core state fields.

    Raises ConversionError on an unknown frame id or a non-finite value (the controller
    turns that into its safe state).
    """
    pose, tw = msg.pose.pose, msg.twist.twist
    p, o = pose.position, pose.orientation
    lin, ang = tw.linear, tw.angular
    return odometry_values_to_state_fields(
        stamp_to_nanoseconds(msg.header.stamp), msg.header.frame_id, msg.child_frame_id,
        (p.x, p.y, p.z, o.x, o.y, o.z, o.w, lin.x, lin.y, lin.z, ang.x, ang.y, ang.z))


def odometry_values_to_state_fields(stamp_ns: int, frame_id: str, child_frame_id: str,
                                    values: Sequence[float]) -> StateFields:
    """
    Convert an Odometry message's fields to core state fields (as odometry_to_state_fields).

    ``values`` = pose position x, y, z, orientation x, y, z, w, twist linear x, y, z,
    angular x, y, z (13 floats, as on the wire); ``stamp_ns`` the header stamp, ns. For
    readers that decode only these fields (bag replay); raises ConversionError likewise.
    """
    x, y, z, qx, qy, qz, qw, u, v, w, pr, qr, rr = values
    quat = (qx, qy, qz, qw)
    if not math.isfinite(sum(values)) and not all(math.isfinite(c) for c in values):
        text = (f'odometry contains NaN or Inf: position {(x, y, z)}, orientation {quat}, '
                f'twist {(u, v, w, pr, qr, rr)}')
        raise ConversionError(text)
    frame = frame_id
    try:
        if frame in (contract.FRAME_ODOM, ''):
            x, y, z = y, x, -z
            phi, theta, psi = frames.euler_enu_flu_to_ned_frd(*frames.quaternion_to_euler(quat))
        elif frame == contract.FRAME_ODOM_NED:
            phi, theta, psi = frames.quaternion_to_euler(quat)
        else:
            text = (f'odometry header.frame_id must be {contract.FRAME_ODOM!r} or '
                    f'{contract.FRAME_ODOM_NED!r}, got {frame!r}')
            raise ConversionError(text)
    except ConversionError:
        raise
    except ValueError as exc:
        raise ConversionError(str(exc)) from exc
    child = child_frame_id
    if child in (contract.FRAME_BASE_LINK, ''):
        v, w, qr, rr = -v, -w, -qr, -rr
    elif child != contract.FRAME_BASE_LINK_FRD:
        text = (f'odometry child_frame_id must be {contract.FRAME_BASE_LINK!r} or '
                f'{contract.FRAME_BASE_LINK_FRD!r}, got {child!r}')
        raise ConversionError(text)
    ct = math.cos(theta)
    z_dot = -math.sin(theta) * u + ct * math.sin(phi) * v + ct * math.cos(phi) * w
    return StateFields(stamp_ns / 1e9, np.array([x, y, z, phi, theta, psi]),
                       np.array([u, v, w, pr, qr, rr]), z_dot)


# --- labelled arrays --------------------------------------------------------------------

def labelled_array(names: Sequence[str], values: Iterable[float]) -> Float64MultiArray:
    """Names and values -> Float64MultiArray; ``layout.dim[0].label`` = 'a,b,c'."""
    data = [float(v) for v in values]
    if len(data) != len(names):
        msg = f'{len(names)} labels for {len(data)} values: {list(names)}'
        raise ConversionError(msg)
    out = Float64MultiArray()
    out.layout.dim = [MultiArrayDimension(label=','.join(names), size=len(data),
                                          stride=len(data))]
    out.data = data
    return out


def labelled_array_names(msg: Float64MultiArray) -> tuple[str, ...]:
    """Return the labels of a labelled Float64MultiArray (empty if it has none)."""
    if not msg.layout.dim or not msg.layout.dim[0].label:
        return ()
    return tuple(msg.layout.dim[0].label.split(','))


def labelled_array_to_dict(msg: Float64MultiArray) -> dict[str, float]:
    """Labelled Float64MultiArray -> {name: value}; ConversionError if sizes disagree."""
    names = labelled_array_names(msg)
    if len(names) != len(msg.data):
        text = f'array has {len(msg.data)} values but {len(names)} labels {names}'
        raise ConversionError(text)
    return {n: float(v) for n, v in zip(names, msg.data)}


# --- pitch torque -----------------------------------------------------------------------

def pitch_torque_to_wrench(tau: float, t: float,
                           frame_id: str = contract.FRAME_BASE_LINK) -> WrenchStamped:
    """Pitch torque tau (N m, FRD, + nose up) -> WrenchStamped in FLU or FRD body frame."""
    msg = WrenchStamped()
    msg.header.stamp = seconds_to_stamp(t)
    msg.header.frame_id = frame_id
    if frame_id == contract.FRAME_BASE_LINK:
        msg.wrench.torque.y = -float(tau)
    elif frame_id == contract.FRAME_BASE_LINK_FRD:
        msg.wrench.torque.y = float(tau)
    else:
        text = (f'pitch torque frame_id must be {contract.FRAME_BASE_LINK!r} or '
                f'{contract.FRAME_BASE_LINK_FRD!r}, got {frame_id!r}')
        raise ConversionError(text)
    return msg


def wrench_to_pitch_torque(msg: WrenchStamped) -> float:
    """
    Read tau (N m, FRD, + nose up) from a WrenchStamped in base_link (FLU) or base_link_frd.

    An empty frame id is read as base_link (REP 103). ConversionError on any other frame
    or a non-finite torque.
    """
    return wrench_values_to_pitch_torque(msg.header.frame_id, msg.wrench.torque.y)


def wrench_values_to_pitch_torque(frame_id: str, torque_y: float) -> float:
    """Tau (N m, FRD) from a WrenchStamped's frame id and ``wrench.torque.y`` (as above)."""
    ty = float(torque_y)
    if not math.isfinite(ty):
        text = f'pitch torque must be finite, got torque.y = {ty}'
        raise ConversionError(text)
    if frame_id in (contract.FRAME_BASE_LINK, ''):
        return -ty
    if frame_id == contract.FRAME_BASE_LINK_FRD:
        return ty
    text = (f'pitch torque frame_id must be {contract.FRAME_BASE_LINK!r} or '
            f'{contract.FRAME_BASE_LINK_FRD!r}, got {frame_id!r}')
    raise ConversionError(text)


# --- fins -------------------------------------------------------------------------------

def fins_to_joint_state(t: float, stern_plane: float | None,
                        rudder: float | None = None) -> JointState:
    """Fin angles (rad) -> JointState with the joints given (None = not commanded)."""
    msg = JointState()
    msg.header.stamp = seconds_to_stamp(t)
    msg.header.frame_id = contract.FRAME_BASE_LINK_FRD
    for name, val in ((contract.JOINT_STERN_PLANE, stern_plane), (contract.JOINT_RUDDER, rudder)):
        if val is not None:
            msg.name.append(name)
            msg.position.append(float(val))
    return msg


def joint_state_to_fins(msg: JointState) -> tuple[float | None, float | None]:
    """
    Read (stern_plane, rudder) in rad from a JointState; None for a joint not in the message.

    ConversionError if positions and names disagree in length or a value is not finite.
    """
    if len(msg.position) != len(msg.name):
        text = f'JointState has {len(msg.name)} names but {len(msg.position)} positions'
        raise ConversionError(text)
    found: dict[str, float] = {}
    for name, val in zip(msg.name, msg.position):
        if not math.isfinite(val):
            text = f'fin {name!r} angle must be finite, got {val}'
            raise ConversionError(text)
        found[name] = float(val)
    return found.get(contract.JOINT_STERN_PLANE), found.get(contract.JOINT_RUDDER)


# --- diagnostics ------------------------------------------------------------------------

def diagnostic_status(name: str, hardware_id: str, level: int | bytes, message: str,
                      values: Mapping[str, object] | None = None) -> DiagnosticStatus:
    """One DiagnosticStatus; level 0 OK, 1 WARN, 2 ERROR, 3 STALE (int or the msg constant)."""
    st = DiagnosticStatus(name=name, hardware_id=hardware_id, message=message)
    st.level = level if isinstance(level, bytes) else bytes([level])
    st.values = [KeyValue(key=k, value=str(v)) for k, v in (values or {}).items()]
    return st


def diagnostic_array(t: float, statuses: Sequence[DiagnosticStatus]) -> DiagnosticArray:
    """Build a DiagnosticArray stamped t (s)."""
    msg = DiagnosticArray()
    msg.header.stamp = seconds_to_stamp(t)
    msg.status = list(statuses)
    return msg
