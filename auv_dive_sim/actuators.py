"""
Actuators: stern-plane/rudder fins (limit, rate limit, lag), pitch torque, propeller.

All functions are pure. The ``xp`` forms (:func:`fin_advance`, :func:`speed_hold`) are
written once against an array backend (:mod:`auv_dive_core.backend`): Python floats for
one vehicle, ``(n,)`` arrays for a batch, the same arithmetic in the same order. The
:class:`~auv_dive_sim.plant.Plant` holds the actuator states (achieved fin angles,
speed-hold integral) and updates them once per physics step ``dt`` (the result is held
over the RK4 step).
"""
from __future__ import annotations

import math
from typing import Any

from auv_dive_core.backend import SCALAR, Backend

__all__ = ['fin_step', 'fin_advance', 'fin_lag_factor', 'stern_plane_for_torque',
           'fin_pitch_moment', 'speed_hold', 'propeller_roll_torque']


def fin_lag_factor(dt: float, time_constant: float) -> float:
    """Fraction of the remaining error a first-order lag closes in ``dt`` (1 without lag)."""
    return -math.expm1(-dt / time_constant) if time_constant > 0.0 else 1.0


def fin_advance(angle: Any, command: Any, limit: Any, max_move: Any, lag: Any,
                xp: Backend = SCALAR) -> Any:
    """
    Advance fin angles one step: deflection limit, first-order lag, rate limit.

    The command is clipped to ``+-limit`` (rad), the fin moves toward it by ``lag`` (the
    :func:`fin_lag_factor` of the step) of the remaining error, by at most ``max_move``
    (rate limit x dt, rad), and the result stays within ``+-limit``.
    """
    target = xp.clip(command, -limit, limit)
    move = xp.clip((target - angle) * lag, -max_move, max_move)
    return xp.clip(angle + move, -limit, limit)


def fin_step(angle: float, command: float, dt: float, limit: float, rate_limit: float,
             time_constant: float) -> float:
    """
    Advance one fin by ``dt`` (s): first-order lag, rate limit, deflection limit.

    The command is clipped to ``+-limit`` (rad), the fin moves toward it as an exact
    first-order lag with ``time_constant`` (s; 0 = no lag), by at most ``rate_limit * dt``
    (rad/s * s), and the result stays within ``+-limit`` (see :func:`fin_advance`).
    """
    return float(fin_advance(angle, command, limit, rate_limit * dt,
                             fin_lag_factor(dt, time_constant)))


def stern_plane_for_torque(tau: Any, u_rel: Any, muu_ds: Any, speed_floor: Any,
                           xp: Backend = SCALAR) -> Any:
    """
    Stern-plane angle (rad) that makes pitch moment ``tau`` (N m): tau / (Muu_ds u^2).

    ``u_rel`` is the surge speed through the water (m/s); below ``speed_floor`` (m/s) the
    floor is used so the angle stays bounded near u = 0 (the fin is then simply weak).
    The result is not limited here: :func:`fin_advance` applies the deflection limit.
    """
    return tau / (muu_ds * xp.maximum(u_rel * u_rel, speed_floor * speed_floor))


def fin_pitch_moment(stern_plane: Any, u_rel: Any, muu_ds: Any) -> Any:
    """Pitch moment of the stern planes, Muu_ds u_r^2 ds (N m), Prestero's fin term."""
    return muu_ds * u_rel * u_rel * stern_plane


def speed_hold(u_rel: Any, u_cmd: Any, integral: Any, dt: float, xuu: Any, kp: Any,
               ki: Any, thrust_max: Any, xp: Backend = SCALAR) -> tuple[Any, Any]:
    """
    Propeller thrust (N) holding surge speed: drag feed-forward plus PI.

    ``thrust = -Xuu u_c |u_c| + kp (u_c - u_r) + ki * integral``, clipped to
    ``+-thrust_max``; the integral (m) of the speed error is frozen while the thrust is
    saturated (conditional-integration anti-windup).

    Returns
    -------
    tuple
        ``(thrust, new_integral)``.

    """
    err = u_cmd - u_rel
    ff = -xuu * u_cmd * abs(u_cmd)
    new_integral = integral + err * dt
    thrust = ff + kp * err + ki * new_integral
    saturated = (thrust > thrust_max) | (thrust < -thrust_max)
    if saturated is False:      # one vehicle, not saturated: the common case, fast
        return thrust, new_integral
    if xp.any(saturated):
        held = xp.clip(ff + kp * err + ki * integral, -thrust_max, thrust_max)
        where: Any = xp.where    # floats or arrays alike (the backends' where)
        return where(saturated, held, thrust), where(saturated, integral, new_integral)
    return thrust, new_integral


def propeller_roll_torque(thrust: Any, kprop: Any, xprop: Any) -> Any:
    """
    Propeller roll torque (N m), Kprop at the nominal thrust Xprop, scaled with thrust.

    Thrust and torque of a fixed propeller both go as the square of its rate, so their
    ratio is constant: ``K = Kprop * thrust / Xprop``.
    """
    return kprop * thrust / xprop
