"""
Marine (NED/FRD) <-> ROS (ENU/FLU, REP 103) frame conversions, pure numpy.

The core works in a North-East-Down world frame and a Forward-Right-Down body frame
(Fossen/SNAME); ROS topics use East-North-Up (REP 103/105) and Forward-Left-Up.

* World: ``p_enu = M p_ned`` with ``M = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]`` (swap x/y,
  negate z). ``M`` is its own inverse.
* Body: ``v_flu = F v_frd`` with ``F = diag(1, -1, -1)`` (a rotation of pi about x).
  ``F`` is its own inverse. It applies to every body-frame vector: linear and angular
  velocity, force, torque.
* Orientation: ``R_enu_flu = M R_ned_frd F``. With ZYX Euler angles this is
  ``roll_flu = phi``, ``pitch_flu = -theta``, ``yaw_enu = pi/2 - psi`` (wrapped).

Quaternions are ``(x, y, z, w)`` like ``geometry_msgs/Quaternion``. Angles in radians,
positions in m, velocities in m/s and rad/s, torques in N m. Nothing here imports rclpy,
so nodes, bag replay and tests share it.
"""
from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

__all__ = [
    'M_NED_ENU', 'F_FRD_FLU', 'ned_to_enu', 'enu_to_ned', 'frd_to_flu', 'flu_to_frd',
    'euler_to_rotation', 'rotation_to_euler', 'euler_to_quaternion',
    'quaternion_to_euler', 'quaternion_to_rotation', 'rotation_to_quaternion',
    'euler_ned_frd_to_enu_flu', 'euler_enu_flu_to_ned_frd',
    'quaternion_ned_frd_to_enu_flu', 'quaternion_enu_flu_to_ned_frd', 'wrap_angle',
    'body_velocity_over_ground',
]

# World axes permutation NED <-> ENU (involution).
M_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
# Body axes FRD <-> FLU (rotation of pi about x, involution).
F_FRD_FLU = np.diag([1.0, -1.0, -1.0])


def wrap_angle(a: float) -> float:
    """Wrap an angle to [-pi, pi) (rad)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


def ned_to_enu(p: np.ndarray) -> np.ndarray:
    """World vector(s) NED -> ENU; shape (..., 3), returns a new array."""
    p = np.asarray(p, dtype=float)
    return np.stack([p[..., 1], p[..., 0], -p[..., 2]], axis=-1)


def enu_to_ned(p: np.ndarray) -> np.ndarray:
    """World vector(s) ENU -> NED; shape (..., 3) (the same permutation as ned_to_enu)."""
    return ned_to_enu(p)


def frd_to_flu(v: np.ndarray) -> np.ndarray:
    """Body vector(s) FRD -> FLU (velocity, rate, force, torque); shape (..., 3)."""
    v = np.asarray(v, dtype=float)
    return np.stack([v[..., 0], -v[..., 1], -v[..., 2]], axis=-1)


def flu_to_frd(v: np.ndarray) -> np.ndarray:
    """Body vector(s) FLU -> FRD; shape (..., 3) (the same map as frd_to_flu)."""
    return frd_to_flu(v)


def euler_to_rotation(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """ZYX Euler angles (rad) -> rotation matrix R = Rz(yaw) Ry(pitch) Rx(roll), body->world."""
    cr, sr = math.cos(roll), math.sin(roll)
    cp, sp = math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def rotation_to_euler(rot: np.ndarray) -> tuple[float, float, float]:
    """Rotation matrix (body->world) -> ZYX Euler angles (roll, pitch, yaw), rad."""
    r = np.asarray(rot, dtype=float)
    pitch = math.asin(max(-1.0, min(1.0, -r[2, 0])))
    roll = math.atan2(r[2, 1], r[2, 2])
    yaw = math.atan2(r[1, 0], r[0, 0])
    return roll, pitch, yaw


def euler_to_quaternion(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """ZYX Euler angles (rad) -> unit quaternion (x, y, z, w)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return np.array([
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
        cr * cp * cy + sr * sp * sy,
    ])


def quaternion_to_euler(q: np.ndarray | tuple[float, float, float, float]
                        ) -> tuple[float, float, float]:
    """Quaternion (x, y, z, w), normalised here -> ZYX Euler angles (roll, pitch, yaw), rad."""
    x, y, z, w = (float(c) for c in q)
    n = math.sqrt(x * x + y * y + z * z + w * w)
    if not n > 0.0 or not math.isfinite(n):
        msg = f'quaternion must be finite and non-zero, got {(x, y, z, w)}'
        raise ValueError(msg)
    x, y, z, w = x / n, y / n, z / n, w / n
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x))))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def quaternion_to_rotation(q: np.ndarray) -> np.ndarray:
    """Quaternion (x, y, z, w), normalised here -> rotation matrix (3, 3)."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def rotation_to_quaternion(rot: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) -> unit quaternion (x, y, z, w) with w >= 0 (Shepperd)."""
    r = np.asarray(rot, dtype=float)
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    if tr > 0.0:
        s = 2.0 * math.sqrt(1.0 + tr)
        q = [(r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s, 0.25 * s]
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2])
        q = [0.25 * s, (r[0, 1] + r[1, 0]) / s, (r[0, 2] + r[2, 0]) / s, (r[2, 1] - r[1, 2]) / s]
    elif r[1, 1] > r[2, 2]:
        s = 2.0 * math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2])
        q = [(r[0, 1] + r[1, 0]) / s, 0.25 * s, (r[1, 2] + r[2, 1]) / s, (r[0, 2] - r[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1])
        q = [(r[0, 2] + r[2, 0]) / s, (r[1, 2] + r[2, 1]) / s, 0.25 * s, (r[1, 0] - r[0, 1]) / s]
    out = np.array(q)
    return -out if out[3] < 0.0 else out


def euler_ned_frd_to_enu_flu(phi: float, theta: float, psi: float) -> tuple[float, float, float]:
    """
    Attitude of FRD in NED (phi, theta, psi) -> attitude of FLU in ENU (roll, pitch, yaw).

    Closed form of ``R_enu_flu = M R_ned_frd F``: roll = phi, pitch = -theta,
    yaw = pi/2 - psi wrapped to [-pi, pi). Radians.
    """
    return phi, -theta, wrap_angle(0.5 * math.pi - psi)


def euler_enu_flu_to_ned_frd(roll: float, pitch: float, yaw: float) -> tuple[float, float, float]:
    """Attitude of FLU in ENU (roll, pitch, yaw) -> attitude of FRD in NED (phi, theta, psi)."""
    return roll, -pitch, wrap_angle(0.5 * math.pi - yaw)


# q_enu_flu = q(M) * q_ned_frd * q(F): M is a rotation of pi about (1, 1, 0)/sqrt(2), so
# q(M) = (s, s, 0, 0) with s = 1/sqrt(2); F a rotation of pi about x, q(F) = (1, 0, 0, 0).
# Written out, the product is a fixed linear map on (x, y, z, w) that is its own inverse
# (up to the sign of the quaternion, which we fix to w >= 0).
_S = math.sqrt(0.5)


def _swap_marine_ros(q: np.ndarray) -> np.ndarray:
    """Apply the fixed map q -> q(M) * q * q(F) (its own inverse), w >= 0 on return."""
    x, y, z, w = (float(c) for c in q)
    out = np.array([-_S * (x + y), _S * (y - x), _S * (z - w), -_S * (z + w)])
    return -out if out[3] < 0.0 else out


def quaternion_ned_frd_to_enu_flu(q: np.ndarray) -> np.ndarray:
    """Orientation quaternion of FRD in NED -> of FLU in ENU, (x, y, z, w), w >= 0."""
    return _swap_marine_ros(q)


def quaternion_enu_flu_to_ned_frd(q: np.ndarray) -> np.ndarray:
    """Orientation quaternion of FLU in ENU -> of FRD in NED, (x, y, z, w), w >= 0."""
    return _swap_marine_ros(q)


def body_velocity_over_ground(eta: np.ndarray, nu: np.ndarray, z_dot: Any) -> np.ndarray:
    """
    Return nu with the linear part replaced by the FRD velocity over ground (a new array).

    The core's ``nu`` excludes the exogenous depth rate (``z' = (R nu)_z + dfz``); the
    Odometry twist carries it: ``v_ground = v + R^T [0, 0, z_dot - (R v)_z]``, so that
    ``(R v_ground)_z = z_dot``. This is the state a controller sees through ``odom``.
    One vehicle: ``eta``, ``nu`` (6,), ``z_dot`` a float; a batch: (6, n), (6, n), (n,)
    (the same arithmetic, ``math`` against ``numpy`` elementary functions).
    """
    sin: Callable[[Any], Any]
    cos: Callable[[Any], Any]
    if isinstance(z_dot, float) or np.ndim(z_dot) == 0:
        # Python floats (faster than numpy scalars; the same IEEE arithmetic)
        e: Any = np.asarray(eta, dtype=float).tolist()
        v: Any = np.asarray(nu, dtype=float).tolist()
        zd, sin, cos = float(z_dot), math.sin, math.cos
    else:
        e, v, zd, sin, cos = eta, np.asarray(nu, dtype=float), z_dot, np.sin, np.cos
    phi, theta = e[3], e[4]
    ct = cos(theta)
    r0, r1, r2 = -sin(theta), ct * sin(phi), ct * cos(phi)
    corr = zd - (r0 * v[0] + r1 * v[1] + r2 * v[2])
    return np.array([v[0] + r0 * corr, v[1] + r1 * corr, v[2] + r2 * corr, v[3], v[4],
                     v[5]], dtype=float)
