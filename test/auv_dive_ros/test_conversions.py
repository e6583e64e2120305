"""conversions.py: message <-> core values, exact stamps, frames, bad input."""
from __future__ import annotations

import math

import numpy as np
import pytest
from geometry_msgs.msg import WrenchStamped
from sensor_msgs.msg import JointState

from auv_dive_ros import conversions as cv
from auv_dive_ros import contract
from auv_dive_sim import frames

RNG = np.random.default_rng(3)


def test_stamp_round_trip_is_exact_for_nanosecond_times() -> None:
    # Any time that is a whole number of nanoseconds (as the simulator keeps its clock,
    # t = k * period_ns / 1e9) survives float -> stamp -> float bit for bit.
    for k in range(0, 30001, 7):
        t = (k * 20_000_000) / 1e9
        stamp = cv.seconds_to_stamp(t)
        assert cv.stamp_to_seconds(stamp) == t
        assert cv.stamp_to_nanoseconds(stamp) == k * 20_000_000
    for ns in RNG.integers(0, 10**15, 1000):
        t = int(ns) / 1e9
        assert cv.stamp_to_nanoseconds(cv.seconds_to_stamp(t)) == int(ns)
        assert cv.stamp_to_seconds(cv.seconds_to_stamp(t)) == t
    # Other floats are rounded to the nearest nanosecond (0.7000000000000001 -> 0.7).
    t = 35 * 0.02
    assert abs(cv.stamp_to_seconds(cv.seconds_to_stamp(t)) - t) <= 0.5e-9
    assert cv.stamp_to_nanoseconds(cv.seconds_to_stamp(12.5)) == 12_500_000_000
    with pytest.raises(cv.ConversionError, match='finite and >= 0'):
        cv.seconds_to_stamp(math.nan)


def _state() -> tuple[np.ndarray, np.ndarray]:
    eta = np.concatenate([RNG.normal(size=3) * 10, RNG.uniform(-1, 1, 3) * [0.5, 0.6, 3.0]])
    nu = RNG.normal(size=6) * [1.5, 0.1, 0.1, 0.05, 0.1, 0.1]
    return eta, nu


@pytest.mark.parametrize('ned', [False, True])
def test_odometry_round_trip(ned: bool) -> None:
    for _ in range(50):
        eta, nu = _state()
        z_dot = float(frames.euler_to_rotation(*eta[3:]) @ nu[:3] @ [0, 0, 1])
        msg = cv.state_to_odometry(4.0, eta, nu, z_dot, ned=ned)
        assert msg.header.frame_id == (contract.FRAME_ODOM_NED if ned else contract.FRAME_ODOM)
        f = cv.odometry_to_state_fields(msg)
        assert f.t == 4.0
        np.testing.assert_allclose(f.eta[:5], eta[:5], rtol=0, atol=2e-15 * 10)
        assert abs(frames.wrap_angle(f.eta[5] - eta[5])) < 1e-14
        np.testing.assert_allclose(f.nu, nu, rtol=0, atol=1e-15 * 2)
        assert f.z_dot == pytest.approx(z_dot, abs=1e-15)


def test_odometry_enu_known_values() -> None:
    # 5 m deep heading east, nose up 0.1 rad, surging at 1.5 m/s, pitching up at 0.02 rad/s.
    eta = np.array([1.0, 2.0, 5.0, 0.0, 0.1, math.pi / 2])
    nu = np.array([1.5, 0.0, 0.0, 0.0, 0.02, 0.0])
    z_dot = -1.5 * math.sin(0.1)
    msg = cv.state_to_odometry(0.0, eta, nu, z_dot)
    p = msg.pose.pose.position
    assert (p.x, p.y, p.z) == (2.0, 1.0, -5.0)
    # Heading east = yaw 0 in ENU, nose up = pitch -0.1 about y-left.
    q = msg.pose.pose.orientation
    np.testing.assert_allclose(frames.quaternion_to_euler([q.x, q.y, q.z, q.w]),
                               [0.0, -0.1, 0.0], atol=1e-15)
    assert msg.twist.twist.angular.y == pytest.approx(-0.02)
    assert msg.child_frame_id == 'base_link'


def test_exogenous_depth_rate_is_recoverable() -> None:
    # z_dot measured with a disturbance dfz: twist = body velocity over ground.
    eta = np.array([0.0, 0.0, 10.0, 0.05, -0.2, 0.3])
    nu = np.array([1.54, 0.01, 0.02, 0.0, 0.01, 0.0])
    rot = frames.euler_to_rotation(*eta[3:])
    dfz = 0.1
    z_dot = float((rot @ nu[:3])[2]) + dfz
    f = cv.odometry_to_state_fields(cv.state_to_odometry(1.0, eta, nu, z_dot))
    assert f.z_dot == pytest.approx(z_dot, abs=1e-15)
    # The body velocity carries the disturbance: nu_ground = nu + R^T [0, 0, dfz].
    np.testing.assert_allclose(f.nu[:3], nu[:3] + rot.T @ [0.0, 0.0, dfz], atol=1e-15)


def test_odometry_bad_input() -> None:
    eta, nu = _state()
    msg = cv.state_to_odometry(0.0, eta, nu, 0.0)
    msg.pose.pose.position.z = math.nan
    with pytest.raises(cv.ConversionError, match='NaN or Inf'):
        cv.odometry_to_state_fields(msg)
    msg = cv.state_to_odometry(0.0, eta, nu, 0.0)
    msg.header.frame_id = 'map'
    with pytest.raises(cv.ConversionError, match="frame_id must be 'odom'"):
        cv.odometry_to_state_fields(msg)
    msg = cv.state_to_odometry(0.0, eta, nu, 0.0)
    msg.child_frame_id = 'imu'
    with pytest.raises(cv.ConversionError, match='child_frame_id'):
        cv.odometry_to_state_fields(msg)


def test_labelled_array() -> None:
    msg = cv.labelled_array(('t', 'z'), [1.0, 2.5])
    assert cv.labelled_array_names(msg) == ('t', 'z')
    assert cv.labelled_array_to_dict(msg) == {'t': 1.0, 'z': 2.5}
    with pytest.raises(cv.ConversionError, match='2 labels for 3 values'):
        cv.labelled_array(('t', 'z'), [1.0, 2.0, 3.0])


@pytest.mark.parametrize('frame,sign', [('base_link', -1.0), ('base_link_frd', 1.0)])
def test_wrench_pitch_torque(frame: str, sign: float) -> None:
    msg = cv.pitch_torque_to_wrench(1.75, 0.5, frame)
    assert msg.wrench.torque.y == sign * 1.75
    assert cv.wrench_to_pitch_torque(msg) == 1.75
    assert cv.stamp_to_seconds(msg.header.stamp) == 0.5


def test_wrench_bad_input() -> None:
    msg = WrenchStamped()
    msg.header.frame_id = 'odom'
    with pytest.raises(cv.ConversionError, match='frame_id must be'):
        cv.wrench_to_pitch_torque(msg)
    msg.header.frame_id = 'base_link'
    msg.wrench.torque.y = math.inf
    with pytest.raises(cv.ConversionError, match='must be finite'):
        cv.wrench_to_pitch_torque(msg)
    with pytest.raises(cv.ConversionError, match='frame_id must be'):
        cv.pitch_torque_to_wrench(1.0, 0.0, 'world')


def test_fins_joint_state() -> None:
    msg = cv.fins_to_joint_state(2.0, 0.1, -0.05)
    assert cv.joint_state_to_fins(msg) == (0.1, -0.05)
    assert cv.joint_state_to_fins(cv.fins_to_joint_state(0.0, None, 0.2)) == (None, 0.2)
    bad = JointState(name=['stern_plane'], position=[math.nan])
    with pytest.raises(cv.ConversionError, match="'stern_plane' angle must be finite"):
        cv.joint_state_to_fins(bad)
    with pytest.raises(cv.ConversionError, match='1 names but 0 positions'):
        cv.joint_state_to_fins(JointState(name=['rudder']))


def test_diagnostics() -> None:
    st = cv.diagnostic_status('ctrl', 'auv', 2, 'stale state', {'age_s': 1.5})
    arr = cv.diagnostic_array(3.0, [st])
    assert arr.status[0].level == b'\x02'
    assert arr.status[0].values[0].key == 'age_s' and arr.status[0].values[0].value == '1.5'
