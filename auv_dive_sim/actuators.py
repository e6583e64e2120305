"""
Actuators: stern-plane/rudder fins (limit, rate limit, lag), pitch torque, propeller.

All functions are pure and act on floats; the :class:`~auv_dive_sim.plant.Plant` holds the
actuator states (achieved fin angles, speed-hold integral) and updates them once per
physics step ``dt`` (the result is held over the RK4 step).
"""
from __future__ import annotations

import math

__all__ = ['fin_step', 'stern_plane_for_torque', 'fin_pitch_moment', 'speed_hold',
           'propeller_roll_torque']


def fin_step(angle: float, command: float, dt: float, limit: float, rate_limit: float,
             time_constant: float) -> float:
    """
    Advance one fin by ``dt`` (s): first-order lag, rate limit, deflection limit.

    The command is clipped to ``+-limit`` (rad), the fin moves toward it as an exact
    first-order lag with ``time_constant`` (s; 0 = no lag), by at most ``rate_limit * dt``
    (rad/s * s), and the result stays within ``+-limit``.
    """
    target = min(max(command, -limit), limit)
    if time_constant > 0.0:
        move = (target - angle) * -math.expm1(-dt / time_constant)
    else:
        move = target - angle
    max_move = rate_limit * dt
    move = min(max(move, -max_move), max_move)
    return min(max(angle + move, -limit), limit)


def stern_plane_for_torque(tau: float, u_rel: float, muu_ds: float,
                           speed_floor: float) -> float:
    """
    Stern-plane angle (rad) that makes pitch moment ``tau`` (N m): tau / (Muu_ds u^2).

    ``u_rel`` is the surge speed through the water (m/s); below ``speed_floor`` (m/s) the
    floor is used so the angle stays bounded near u = 0 (the fin is then simply weak).
    The result is not limited here: :func:`fin_step` applies the deflection limit.
    """
    u2 = max(u_rel * u_rel, speed_floor * speed_floor)
    return tau / (muu_ds * u2)


def fin_pitch_moment(stern_plane: float, u_rel: float, muu_ds: float) -> float:
    """Pitch moment of the stern planes, Muu_ds u_r^2 ds (N m), Prestero's fin term."""
    return muu_ds * u_rel * u_rel * stern_plane


def speed_hold(u_rel: float, u_cmd: float, integral: float, dt: float, xuu: float,
               kp: float, ki: float, thrust_max: float) -> tuple[float, float]:
    """
    Propeller thrust (N) holding surge speed: drag feed-forward plus PI.

    ``thrust = -Xuu u_c |u_c| + kp (u_c - u_r) + ki * integral``, clipped to
    ``+-thrust_max``; the integral (m) of the speed error is frozen while the thrust is
    saturated (conditional-integration anti-windup).

    Returns
    -------
    tuple of float
        ``(thrust, new_integral)``.

    """
    err = u_cmd - u_rel
    ff = -xuu * u_cmd * abs(u_cmd)
    new_integral = integral + err * dt
    thrust = ff + kp * err + ki * new_integral
    if thrust > thrust_max or thrust < -thrust_max:
        new_integral = integral
        thrust = ff + kp * err + ki * new_integral
        thrust = min(max(thrust, -thrust_max), thrust_max)
    return thrust, new_integral


def propeller_roll_torque(thrust: float, kprop: float, xprop: float) -> float:
    """
    Propeller roll torque (N m), Kprop at the nominal thrust Xprop, scaled with thrust.

    Thrust and torque of a fixed propeller both go as the square of its rate, so their
    ratio is constant: ``K = Kprop * thrust / Xprop``.
    """
    return kprop * thrust / xprop
