"""frames.py: known rotations and round trips, checked numerically."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_dive_sim import frames

RNG = np.random.default_rng(7)


def _random_attitudes(n: int = 200) -> np.ndarray:
    out = RNG.uniform(-1.0, 1.0, (n, 3)) * [math.pi, 1.5, math.pi]
    return out


def test_positions_known_values() -> None:
    # 1 m north, 2 m east, 3 m down = 2 m east, 1 m north, 3 m below (z_enu = -3).
    np.testing.assert_array_equal(frames.ned_to_enu([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(frames.enu_to_ned([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0])
    # Forward 1, right 2, down 3 in FRD = forward 1, left -2, up -3 in FLU.
    np.testing.assert_array_equal(frames.frd_to_flu([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])
    pts = RNG.normal(size=(50, 3))
    np.testing.assert_array_equal(frames.enu_to_ned(frames.ned_to_enu(pts)), pts)
    np.testing.assert_array_equal(frames.flu_to_frd(frames.frd_to_flu(pts)), pts)


def test_rotation_matrix_elementary_axes() -> None:
    # Independent check: Rz(90 deg) maps body x to world y.
    r = frames.euler_to_rotation(0.0, 0.0, math.pi / 2)
    np.testing.assert_allclose(r @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    # Pitch nose up by 30 deg in NED/FRD: body x points forward and up (world z < 0).
    th = math.radians(30.0)
    r = frames.euler_to_rotation(0.0, th, 0.0)
    np.testing.assert_allclose(r @ [1.0, 0.0, 0.0], [math.cos(th), 0.0, -math.sin(th)],
                               atol=1e-15)
    for att in _random_attitudes(20):
        rr = frames.euler_to_rotation(*att)
        np.testing.assert_allclose(rr @ rr.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(rr) == pytest.approx(1.0, abs=1e-14)


def test_euler_ned_to_enu_matches_rotation_composition() -> None:
    # R_enu_flu = M R_ned_frd F, computed by matrices, against the closed form.
    for att in _random_attitudes():
        r_ned = frames.euler_to_rotation(*att)
        r_enu = frames.M_NED_ENU @ r_ned @ frames.F_FRD_FLU
        rpy = frames.euler_ned_frd_to_enu_flu(*att)
        np.testing.assert_allclose(frames.euler_to_rotation(*rpy), r_enu, atol=1e-14)
        back = frames.euler_enu_flu_to_ned_frd(*rpy)
        np.testing.assert_allclose(back[:2], att[:2], atol=0.0)
        assert abs(frames.wrap_angle(back[2] - att[2])) < 1e-15


def test_heading_known_values() -> None:
    # Heading north (psi = 0) is yaw = +90 deg in ENU; heading east (psi = 90) is yaw = 0.
    assert frames.euler_ned_frd_to_enu_flu(0.0, 0.0, 0.0)[2] == pytest.approx(math.pi / 2)
    assert frames.euler_ned_frd_to_enu_flu(0.0, 0.0, math.pi / 2)[2] == pytest.approx(0.0)
    # Nose up in NED (theta > 0) is nose up in ENU/FLU, i.e. negative pitch about y-left.
    assert frames.euler_ned_frd_to_enu_flu(0.0, 0.2, 0.0)[1] == pytest.approx(-0.2)


def test_quaternion_matches_matrix_and_round_trips() -> None:
    for att in _random_attitudes():
        q = frames.euler_to_quaternion(*att)
        assert np.linalg.norm(q) == pytest.approx(1.0, abs=1e-15)
        np.testing.assert_allclose(frames.quaternion_to_rotation(q),
                                   frames.euler_to_rotation(*att), atol=1e-14)
        np.testing.assert_allclose(frames.quaternion_to_euler(q), att, atol=2e-15)
        q2 = frames.rotation_to_quaternion(frames.euler_to_rotation(*att))
        assert min(np.abs(q2 - q).max(), np.abs(q2 + q).max()) < 1e-14


def test_quaternion_frame_change_matches_matrices() -> None:
    for att in _random_attitudes():
        q_ned = frames.euler_to_quaternion(*att)
        q_enu = frames.quaternion_ned_frd_to_enu_flu(q_ned)
        r_enu = frames.M_NED_ENU @ frames.euler_to_rotation(*att) @ frames.F_FRD_FLU
        np.testing.assert_allclose(frames.quaternion_to_rotation(q_enu), r_enu, atol=1e-14)
        back = frames.quaternion_enu_flu_to_ned_frd(q_enu)
        sign = 1.0 if q_ned[3] >= 0 else -1.0
        np.testing.assert_allclose(back, sign * q_ned, atol=1e-15)


def test_body_vectors_through_rotation_are_frame_independent() -> None:
    # A body velocity mapped to the world must agree in both conventions.
    for att in _random_attitudes(50):
        v_frd = RNG.normal(size=3)
        world_ned = frames.euler_to_rotation(*att) @ v_frd
        rpy = frames.euler_ned_frd_to_enu_flu(*att)
        world_enu = frames.euler_to_rotation(*rpy) @ frames.frd_to_flu(v_frd)
        np.testing.assert_allclose(frames.enu_to_ned(world_enu), world_ned, atol=1e-14)


def test_pitch_torque_sign() -> None:
    # +tau about FRD y (nose up) is -tau about FLU y.
    np.testing.assert_array_equal(frames.frd_to_flu([0.0, 2.5, 0.0]), [0.0, -2.5, -0.0])


def test_bad_quaternion_is_refused() -> None:
    with pytest.raises(ValueError, match='finite and non-zero'):
        frames.quaternion_to_euler([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match='finite'):
        frames.quaternion_to_euler([math.nan, 0.0, 0.0, 1.0])


def test_body_velocity_over_ground_recovers_depth_rate() -> None:
    for att in _random_attitudes(50):
        att[1] *= 0.6
        eta = np.concatenate([[0.0, 0.0, 10.0], att])
        nu = RNG.normal(size=6)
        dfz = 0.13
        rot = frames.euler_to_rotation(*att)
        z_dot = float((rot @ nu[:3])[2]) + dfz
        out = frames.body_velocity_over_ground(eta, nu, z_dot)
        # Independent: the NED velocity over ground is R nu + [0, 0, dfz].
        np.testing.assert_allclose(rot @ out[:3], rot @ nu[:3] + [0.0, 0.0, dfz],
                                   atol=1e-14)
        np.testing.assert_array_equal(out[3:], nu[3:])


def test_body_velocity_over_ground_batch_matches_one_vehicle() -> None:
    rng = np.random.default_rng(8)
    eta, nu, z_dot = rng.normal(0, 0.5, (6, 5)), rng.normal(0, 1, (6, 5)), rng.normal(0, 1, 5)
    nu_copy = nu.copy()
    out = frames.body_velocity_over_ground(eta, nu, z_dot)
    np.testing.assert_array_equal(nu, nu_copy)
    for i in range(5):
        np.testing.assert_allclose(out[:, i], frames.body_velocity_over_ground(
            eta[:, i], nu[:, i], z_dot[i]), rtol=1e-14, atol=1e-15)
        rot = frames.euler_to_rotation(eta[3, i], eta[4, i], eta[5, i])
        np.testing.assert_allclose((rot @ out[:3, i])[2], z_dot[i], atol=1e-14)
