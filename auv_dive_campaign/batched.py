"""
Batched closed loop: many drawn plants and their control laws stepped together.

``run(tasks)`` (``batched = True``; the default campaign run function, key
``run_function: auv_dive_campaign.batched:run``) gives the same outcomes as
`closed_loop.run` for each task (to rounding), but integrates every vehicle of the batch
at once: the REMUS 100 model goes through `auv_dive_sim.remus100.derivatives_batch`
(numpy arrays of shape (n,)), the fins, speed hold and current follow
`auv_dive_sim.plant.Plant.step` element-wise, and the laws are the batch laws of
`auv_dive_control.laws.make_batch_controller` (one per controller file of the batch, all its
vehicles at once). Sensor noise keeps one generator per vehicle (drawn in blocks of
`NOISE_BLOCK` control steps: the same stream as `SensorNoise.apply`); the run logs are
preallocated (steps, n) columns, turned into one `RunLog` per vehicle for the metrics at
the end. The loop mirrors `auv_dive_sim.scenario.run_scenario` (state as
`measurement_to_state`: velocity over ground, achieved torque); a test checks both paths
agree. The tasks of one call must share the scenario timing (duration, rates), reference
and actuator mode; other tasks, the 3-state model and groups of fewer than `MIN_BATCH`
tasks (where the vectorised loop's fixed cost per step does not pay) run one at a time.
A run's metrics do not depend on the other vehicles of its vectorised batch (bit for
bit, tested); between the vectorised and the one-at-a-time path they agree to rounding
(about 1e-13 relative over 600 s).

A vehicle whose law input turns non-finite makes `run` raise (the single-run path raises
there too), so the runner retries the batch run by run and stores the same rows.
``auv_dive_campaign.closed_loop:run`` stays selectable as the run function (one run at a
time, the reference implementation).
"""
from __future__ import annotations

from typing import Any, Sequence

import numpy as np

from . import closed_loop
from .closed_loop import check_controller_file, check_scenario, coefficient_names

__all__ = ['BatchPlant', 'MIN_BATCH', 'NOISE_BLOCK', 'body_velocity_over_ground_batch',
           'check_controller_file', 'check_scenario', 'coefficient_names', 'run']

#: fewest tasks of one timing that `run` steps together (fewer run one at a time)
MIN_BATCH = 24
#: control steps of sensor noise drawn per vehicle at once
NOISE_BLOCK = 256
#: noise draws per measurement (eta 6, nu 6, z_dot 1, nu_dot 6), `SensorNoise.apply` order
_DRAWS = 19
#: internals the run-log metrics read (`auv_dive_control.metrics.compute_metrics`)
_METRIC_INTERNALS = ('W_norm', 'L1', 'L2', 'L3', 'L4', 'L5')
#: run-log columns taken from the law's internals
_FROM_INTERNALS = ('theta_d', 'q_d', 'e_theta', 'e_q', 'saturated')
#: run-log columns recorded per vehicle ((steps, n) arrays)
_PER_VEHICLE = ('z', 'z_dot', 'theta', 'theta_d', 'q', 'q_d', 'e_z', 'e_theta', 'e_q',
                'tau_cmd', 'tau_achieved', 'stern_plane', 'saturated', 'x', 'y', 'psi')


def body_velocity_over_ground_batch(eta: np.ndarray, nu: np.ndarray,
                                    z_dot: np.ndarray) -> np.ndarray:
    """
    Return `auv_dive_sim.frames.body_velocity_over_ground` for (6, n) columns.

    A new (6, n) array: ``nu`` with its linear part (m/s) moved along the body image of
    the NED down axis so that ``(R nu)_z = z_dot``.
    """
    phi, theta = eta[3], eta[4]
    ct = np.cos(theta)
    r0, r1, r2 = -np.sin(theta), ct * np.sin(phi), ct * np.cos(phi)
    out = np.array(nu, dtype=float)
    corr = z_dot - (r0 * out[0] + r1 * out[1] + r2 * out[2])
    out[0] += r0 * corr
    out[1] += r1 * corr
    out[2] += r2 * corr
    return out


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
        # noise: the per-vehicle generator of each SensorNoise, standard deviations as
        # (6, n) / (n,) columns (zero for noiseless vehicles), NOISE_BLOCK steps a draw
        self._noisy = [i for i, nz in enumerate(self.noise) if nz is not None]
        self.eta_std = np.zeros((6, self.n))
        self.nu_std = np.zeros((6, self.n))
        self.depth_rate_std = np.zeros(self.n)
        for i in self._noisy:
            nz = self.noise[i]
            self.eta_std[:, i] = nz._eta_std
            self.nu_std[:, i] = nz._nu_std
            self.depth_rate_std[i] = nz._depth_rate_std
        self._block = np.zeros((NOISE_BLOCK, _DRAWS, self.n))
        self._block_pos = NOISE_BLOCK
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

    def measure_all(self, xd: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """
        Return (eta (6, n), nu (6, n), z_dot (n,)) of every vehicle as `Plant.measure`.

        ``xd`` is the batch derivative at the current state and held input (12, n).
        Noise consumes each vehicle's generator exactly as ``SensorNoise.apply`` (19
        standard normals per measurement, in order; ``nu_dot``'s are drawn, not used).
        """
        eta, nu, z_dot = self.x[:6], self.x[6:], xd[2]
        if not self._noisy:
            return eta.copy(), nu.copy(), z_dot.copy()
        if self._block_pos == NOISE_BLOCK:
            for i in self._noisy:
                rng = self.noise[i]._rng
                self._block[:, :, i] = rng.standard_normal((NOISE_BLOCK, _DRAWS))
            self._block_pos = 0
        d = self._block[self._block_pos]
        self._block_pos += 1
        return (eta + self.eta_std * d[0:6], nu + self.nu_std * d[6:12],
                z_dot + self.depth_rate_std * d[12])

    def achieved_pitch_torque(self) -> np.ndarray:
        """Ideal torque plus fin moment, N m (n,)."""
        u_rel = self._surge_rel(self.x)
        return self.u[4] + self.muu_ds * u_rel * u_rel * self.ds


def _group_order(tasks: Sequence[Any]) -> tuple[list[int], list[tuple[int, int]]]:
    """Order tasks so each controller file's vehicles are contiguous: (order, [(a, b)])."""
    files: dict[str, list[int]] = {}
    for i, t in enumerate(tasks):
        files.setdefault(str(t.controller_file), []).append(i)
    order: list[int] = []
    groups = []
    for members in files.values():
        groups.append((len(order), len(order) + len(members)))
        order.extend(members)
    return order, groups


def _loop(tasks: Sequence[Any]) -> list[Any]:
    """Run tasks sharing one timing in lockstep; return one `RunOutcome` per task."""
    from auv_dive_control.laws import make_batch_controller
    from auv_dive_control.runlog import RunLog
    from auv_dive_sim.scenario import make_plant
    from auv_dive_sim.remus100 import derivatives_batch

    from .runner import RunOutcome
    order, groups = _group_order(tasks)
    tasks = [tasks[i] for i in order]
    prepared = [closed_loop.prepare(t) for t in tasks]
    cfgs = [p[1] for p in prepared]
    n = len(tasks)
    plant = BatchPlant([make_plant(c, v) for _, c, v in prepared])
    cfg0 = cfgs[0]
    tc = cfg0.control_period
    ref_fn = cfg0.reference()
    steps = int(round(cfg0.duration / tc))
    speed = np.array([c.u0 for c in cfgs])
    stop = np.array([10.0 * c.divergence_bound for c in cfgs])
    nan = float('nan')
    laws, group_of = [], [0] * n
    for g, (a, b) in enumerate(groups):
        law = make_batch_controller(prepared[a][0].params, b - a)
        names = law.internal_names
        # (steps, n_g) logs of the internals the metrics read, for this group only
        ints = {c: (names.index(c), np.full((steps, b - a), nan)) for c in _METRIC_INTERNALS
                if c in names}
        laws.append((slice(a, b), law,
                     [(c, names.index(c)) for c in _FROM_INTERNALS if c in names], ints))
        group_of[a:b] = [g] * (b - a)
    cols = {c: np.full((steps, n), nan) for c in _PER_VEHICLE}
    shared = {c: np.zeros(steps) for c in ('t', 'z_d', 'z_d_dot')}
    active = np.ones(n, dtype=bool)
    rows = np.zeros(n, dtype=int)          # logged rows per vehicle
    stopped_at: list[float | None] = [None] * n
    tau = np.zeros(n)
    with np.errstate(all='ignore'):
        for k in range(steps):
            t = plant.t
            ref = ref_fn(t)
            xd = derivatives_batch(0.0, plant.x, plant.u, plant.model)
            tau_ach = plant.achieved_pitch_torque()
            eta, nu, z_dot = plant.measure_all(xd)
            nu_g = body_velocity_over_ground_batch(eta, nu, z_dot)
            if active.all():
                eta_in, nu_in, z_dot_in, ach_in = eta, nu_g, z_dot, tau_ach
            else:                          # stopped vehicles: finite stand-in inputs
                eta_in, nu_in = np.where(active, eta, 0.0), np.where(active, nu_g, 0.0)
                z_dot_in = np.where(active, z_dot, 0.0)
                ach_in = np.where(active, tau_ach, 0.0)
            for sl, law, from_ints, metric_ints in laws:
                tau[sl] = law.step(eta_in[:, sl], nu_in[:, sl], z_dot_in[sl], ref, tc,
                                   ach_in[sl])
                last = law.internals()
                for c, j in from_ints:
                    cols[c][k, sl] = last[j]
                for j, log in metric_ints.values():
                    log[k] = last[j]
            e_z = eta[2] - ref.z_d
            shared['t'][k], shared['z_d'][k], shared['z_d_dot'][k] = t, ref.z_d, ref.z_d_dot
            for c, v in (('z', eta[2]), ('z_dot', z_dot), ('theta', eta[4]), ('q', nu_g[4]),
                         ('e_z', e_z), ('tau_cmd', tau), ('tau_achieved', tau_ach),
                         ('stern_plane', plant.ds), ('x', eta[0]), ('y', eta[1]),
                         ('psi', eta[5])):
                cols[c][k] = v
            rows[active] = k + 1
            ok = np.isfinite(tau) & (np.abs(e_z) < stop) & np.all(np.isfinite(eta), axis=0)
            for i in np.flatnonzero(active & ~ok):
                stopped_at[i] = t
            active &= ok
            if not active.any():
                break
            plant.step(tc, np.where(active, tau, 0.0), speed)
    out: list[Any] = [None] * n
    for i, c in enumerate(cfgs):
        m = int(rows[i])
        sl, law, _, ints = laws[group_of[i]]
        j = i - sl.start
        columns = {'b_inv_f_q': np.full(m, nan)}
        columns.update({name: v[:m].copy() for name, v in shared.items()})
        columns.update({name: v[:m, i].copy() for name, v in cols.items()})
        names = tuple(ints)
        internals = (np.column_stack([ints[x][1][:m, j] for x in names]) if names
                     else np.zeros((m, 0)))
        log = RunLog(columns, internals, names, {
            'law': law.params.law, 'model': c.model, 'actuator_mode': c.actuator_mode,
            'control_period': tc, 'transient': c.transient,
            'divergence_bound': c.divergence_bound, 'stopped_at': stopped_at[i]})
        status, metrics, message = closed_loop.metrics_of(log, c)
        out[order[i]] = RunOutcome(status, metrics, message)
    return out


def _key(task: Any) -> str:
    cfg = closed_loop.prepare(task)[1]
    return (f'{cfg.model}:{cfg.duration}:{cfg.control_rate_hz}:{cfg.physics_dt}:'
            f'{cfg.actuator_mode}:{cfg.ref_mean}:{cfg.ref_amplitude}:{cfg.ref_omega}')


def run(tasks: Sequence[Any], min_batch: int | None = None) -> list[Any]:
    """
    Run a batch of campaign tasks; the same outcomes as `closed_loop.run` per task.

    Tasks sharing a timing go through one vectorised loop when there are at least
    ``min_batch`` of them (default `MIN_BATCH`); fewer, and the 3-state model, run one at
    a time (the vectorised loop's fixed cost per control step only pays from about 20
    vehicles on).
    """
    least = MIN_BATCH if min_batch is None else max(2, int(min_batch))
    groups: dict[str, list[int]] = {}
    for i, t in enumerate(tasks):
        groups.setdefault(_key(t), []).append(i)
    out: list[Any] = [None] * len(tasks)
    for key, members in groups.items():
        if key.startswith('diving3') or len(members) < least:
            for i in members:
                out[i] = closed_loop.run(tasks[i])
            continue
        for i, o in zip(members, _loop([tasks[i] for i in members])):
            out[i] = o
    return out


run.batched = True  # type: ignore[attr-defined]
