"""
Batched closed loop: many drawn plants stepped together with the sim core's batch model.

``run(tasks)`` (``batched = True``; campaign key ``run_function:
auv_dive_campaign.batched:run``) gives the same outcomes as `closed_loop.run` for each
task, but integrates every vehicle of the batch at once: the REMUS 100 model goes through
`auv_dive_sim.remus100.derivatives_batch` (numpy arrays of shape (n,)), and the fins,
speed hold and current follow `auv_dive_sim.plant.Plant.step` element-wise. Controllers,
sensor noise (one generator per vehicle) and the run logs stay per vehicle, exactly as in
`auv_dive_control.scenario.run_scenario`, whose loop this mirrors; a test checks that both
paths agree. The tasks of one call must share the scenario timing (duration, rates) and
actuator mode; other tasks fall back to one run at a time.
"""
from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from . import closed_loop
from .closed_loop import check_controller_file, check_scenario, coefficient_names

__all__ = ['BatchPlant', 'check_controller_file', 'check_scenario', 'coefficient_names',
           'run']


class BatchPlant:
    """``n`` `Plant` objects (each built by the scenario) advanced as one numpy state."""

    def __init__(self, plants: Sequence[Any]) -> None:
        from auv_dive_sim.disturbances import SensorNoise
        from auv_dive_sim.remus100 import Remus100Batch
        cfgs = [p.config for p in plants]
        self.dt = cfgs[0].dt
        self.ideal = cfgs[0].actuator_mode == 'ideal'
        if any(c.dt != self.dt or c.actuator_mode != cfgs[0].actuator_mode for c in cfgs):
            msg = 'a batch needs one physics step and one actuator mode'
            raise ValueError(msg)
        self.n = len(plants)
        self.model = Remus100Batch([p.vehicle for p in plants])
        col = np.array
        self.limit = col([c.fin_limit for c in cfgs])
        self.max_move = col([c.fin_rate_limit for c in cfgs]) * self.dt
        tc = col([c.fin_time_constant for c in cfgs])
        with np.errstate(divide='ignore'):
            self.lag = np.where(tc > 0.0, -np.expm1(-self.dt / np.where(tc > 0, tc, 1.0)), 1.0)
        self.has_lag = tc > 0.0
        self.floor2 = col([c.fin_speed_floor * c.fin_speed_floor for c in cfgs])
        self.kp = col([c.speed_kp for c in cfgs])
        self.ki = col([c.speed_ki for c in cfgs])
        self.thrust_max = col([c.thrust_max for c in cfgs])
        cur = [tuple(c.current_ned) if c.current_enabled else (0.0, 0.0, 0.0) for c in cfgs]
        self.cn, self.ce, self.cd = (col(v) for v in zip(*cur))
        self.heave = col([c.dfz_gain if c.dfz_enabled else 0.0 for c in cfgs])
        self.noise = [SensorNoise(c.noise_seed, c.noise_position_std, c.noise_depth_std,
                                  c.noise_attitude_std, c.noise_velocity_std,
                                  c.noise_rate_std, c.noise_depth_rate_std,
                                  c.noise_acceleration_std) if c.noise_enabled else None
                      for c in cfgs]
        states = [p.get_state() for p in plants]
        self.x = col([s['x'] for s in states]).T.copy()          # (12, n)
        self.u = col([s['u'] for s in states]).T.copy()          # (9, n)
        self.ds = col([s['stern_plane'] for s in states])
        self.dr = col([s['rudder'] for s in states])
        self.integral = col([s['speed_integral'] for s in states])
        self.steps = 0
        v = self.model
        self.xuu, self.muu_ds, self.kprop, self.xprop = v.Xuu, v.Muu_ds, v.Kprop, v.Xprop

    @property
    def t(self) -> float:
        """Simulation time, s (as `Plant.t`)."""
        return 0.0 + self.steps * self.dt

    def _surge_rel(self, x: np.ndarray) -> np.ndarray:
        theta, psi = x[4], x[5]
        cth = np.cos(theta)
        return x[6] - (np.cos(psi) * cth * self.cn + np.sin(psi) * cth * self.ce
                       - np.sin(theta) * self.cd)

    def _fin(self, angle: np.ndarray, command: np.ndarray) -> np.ndarray:
        target = np.minimum(np.maximum(command, -self.limit), self.limit)
        move = np.where(self.has_lag, (target - angle) * self.lag, target - angle)
        move = np.minimum(np.maximum(move, -self.max_move), self.max_move)
        return np.minimum(np.maximum(angle + move, -self.limit), self.limit)

    def _speed_hold(self, u_rel: np.ndarray, u_cmd: np.ndarray,
                    integral: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        err = u_cmd - u_rel
        ff = -self.xuu * u_cmd * np.abs(u_cmd)
        new = integral + err * self.dt
        thrust = ff + self.kp * err + self.ki * new
        sat = (thrust > self.thrust_max) | (thrust < -self.thrust_max)
        held = ff + self.kp * err + self.ki * integral
        held = np.minimum(np.maximum(held, -self.thrust_max), self.thrust_max)
        return np.where(sat, held, thrust), np.where(sat, integral, new)

    def step(self, duration: float, tau: np.ndarray, speed: np.ndarray) -> np.ndarray:
        """Hold pitch torques ``tau`` (n,) N m for ``duration``; return finite flags (n,)."""
        from auv_dive_sim.remus100 import derivatives_batch
        dt, model = self.dt, self.model
        x, ds, dr, integral = self.x, self.ds, self.dr, self.integral
        zero = np.zeros(self.n)
        tau_ideal = tau if self.ideal else zero
        for _ in range(int(round(duration / dt))):
            u_rel = self._surge_rel(x)
            ds_cmd = zero if self.ideal else tau / (
                self.muu_ds * np.maximum(u_rel * u_rel, self.floor2))
            ds = self._fin(ds, ds_cmd)
            dr = self._fin(dr, zero)
            thrust, integral = self._speed_hold(u_rel, speed, integral)
            u = np.stack([ds, dr, thrust, self.kprop * thrust / self.xprop, tau_ideal,
                          self.cn, self.ce, self.cd, self.heave])
            h2 = 0.5 * dt
            k1 = derivatives_batch(0.0, x, u, model)
            k2 = derivatives_batch(0.0, x + h2 * k1, u, model)
            k3 = derivatives_batch(0.0, x + h2 * k2, u, model)
            k4 = derivatives_batch(0.0, x + dt * k3, u, model)
            x = x + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
            self.steps += 1
            self.u = u
        self.x, self.ds, self.dr, self.integral = x, ds, dr, integral
        return np.all(np.isfinite(x), axis=0)

    def measure(self, i: int, xd: np.ndarray) -> tuple[Any, ...]:
        """
        Return (eta, nu, z_dot, nu_dot, ds, dr) of vehicle ``i`` as `Plant.measure` does.

        ``xd`` is the batch derivative at the current state and held input (12, n).
        """
        x = self.x[:, i]
        eta, nu, z_dot, nu_dot = x[:6].copy(), x[6:].copy(), float(xd[2, i]), xd[6:, i].copy()
        if self.noise[i] is not None:
            eta, nu, z_dot, nu_dot = self.noise[i].apply(eta, nu, z_dot, nu_dot)
        return eta, nu, z_dot, nu_dot, float(self.ds[i]), float(self.dr[i])

    def achieved_pitch_torque(self) -> np.ndarray:
        """Ideal torque plus fin moment, N m (n,)."""
        u_rel = self._surge_rel(self.x)
        return self.u[4] + self.muu_ds * u_rel * u_rel * self.ds


def _loop(tasks: Sequence[Any]) -> list[Any]:
    """Run tasks sharing one timing in lockstep; return one `RunOutcome` per task."""
    from auv_dive_control.runlog import RunLogBuilder
    from auv_dive_control.scenario import make_plant
    from auv_dive_control.state import VehicleState
    from auv_dive_sim.remus100 import derivatives_batch

    from .runner import RunOutcome
    prepared = [closed_loop.prepare(t) for t in tasks]
    ctls = [p[0] for p in prepared]
    cfgs = [p[1] for p in prepared]
    plant = BatchPlant([make_plant(c, v) for _, c, v in prepared])
    cfg0 = cfgs[0]
    tc = cfg0.control_period
    ref_fn = cfg0.reference()
    speed = np.array([c.u0 for c in cfgs])
    stop = [10.0 * c.divergence_bound for c in cfgs]
    logs, idxs = [], []
    for ctl, c in zip(ctls, cfgs):
        names = tuple(ctl.internal_names)
        idxs.append({k: names.index(k) for k in ('theta_d', 'q_d', 'e_theta', 'e_q',
                                                 'saturated') if k in names})
        logs.append(RunLogBuilder(names, {
            'law': ctl.params.law, 'model': c.model, 'actuator_mode': c.actuator_mode,
            'control_period': tc, 'transient': c.transient,
            'divergence_bound': c.divergence_bound}))
    active = np.ones(len(tasks), dtype=bool)
    stopped_at: list[float | None] = [None] * len(tasks)
    tau = np.zeros(len(tasks))
    nan = float('nan')
    for _ in range(int(round(cfg0.duration / tc))):
        t = plant.t
        ref = ref_fn(t)
        xd = derivatives_batch(0.0, plant.x, plant.u, plant.model)
        tau_ach = plant.achieved_pitch_torque()
        for i in np.flatnonzero(active):
            eta, nu, z_dot, _, ds, _ = plant.measure(i, xd)
            state = VehicleState(t, eta, nu, z_dot, float(tau_ach[i]))
            tau_i = ctls[i].step(state, ref, tc)
            ints = ctls[i].internals()
            idx = idxs[i]
            e_z = float(eta[2]) - ref.z_d
            logs[i].append(ints, t=t, z=eta[2], z_d=ref.z_d, z_d_dot=ref.z_d_dot,
                           z_dot=z_dot, theta=eta[4], q=nu[4],
                           theta_d=ints[idx['theta_d']] if 'theta_d' in idx else nan,
                           q_d=ints[idx['q_d']] if 'q_d' in idx else nan, e_z=e_z,
                           e_theta=ints[idx['e_theta']] if 'e_theta' in idx else nan,
                           e_q=ints[idx['e_q']] if 'e_q' in idx else nan, tau_cmd=tau_i,
                           tau_achieved=state.tau_achieved, stern_plane=ds,
                           saturated=ints[idx['saturated']] if 'saturated' in idx else nan,
                           b_inv_f_q=nan, x=eta[0], y=eta[1], psi=eta[5])
            if not (math.isfinite(tau_i) and abs(e_z) < stop[i] and np.all(np.isfinite(eta))):
                stopped_at[i] = t
                active[i] = False
                tau_i = 0.0
            tau[i] = tau_i
        if not active.any():
            break
        with np.errstate(all='ignore'):
            finite = plant.step(tc, np.where(active, tau, 0.0), speed)
        for i in np.flatnonzero(active & ~finite):
            stopped_at[i] = plant.t
            active[i] = False
    out = []
    for log, c, s in zip(logs, cfgs, stopped_at):
        run_log = log.finish()
        run_log.meta['stopped_at'] = s
        status, metrics, message = closed_loop.metrics_of(run_log, c)
        out.append(RunOutcome(status, metrics, message))
    return out


def _key(task: Any) -> str:
    cfg = closed_loop.prepare(task)[1]
    return (f'{cfg.model}:{cfg.duration}:{cfg.control_rate_hz}:{cfg.physics_dt}:'
            f'{cfg.actuator_mode}:{cfg.ref_mean}:{cfg.ref_amplitude}:{cfg.ref_omega}')


def run(tasks: Sequence[Any]) -> list[Any]:
    """Run a batch of campaign tasks; the same outcomes as `closed_loop.run` per task."""
    groups: dict[str, list[int]] = {}
    for i, t in enumerate(tasks):
        groups.setdefault(_key(t), []).append(i)
    out: list[Any] = [None] * len(tasks)
    for key, members in groups.items():
        if key.startswith('diving3') or len(members) == 1:
            for i in members:
                out[i] = closed_loop.run(tasks[i])
            continue
        for i, o in zip(members, _loop([tasks[i] for i in members])):
            out[i] = o
    return out


run.batched = True  # type: ignore[attr-defined]
