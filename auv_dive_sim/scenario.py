"""
Headless closed-loop runner: a control law around the REMUS 100 Plant or the 3-state model.

Lockstep structure (what a DDS lockstep run reproduces): at each control instant
``t_k = k T_c`` the runner takes ``plant.measure()``, converts it to a
:class:`VehicleState`, calls ``controller.step(state, reference(t_k), T_c)`` and then
``plant.step(T_c, ActuatorCommand(pitch_torque=tau))``: the torque is held (zero-order
hold) over the ``T_c / dt`` physics steps of the period.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np
import yaml

from auv_dive_control.errors import ParameterError
from auv_dive_control.reference import Reference, SinusoidReference
from auv_dive_control.runlog import RunLog, RunLogBuilder
from auv_dive_control.state import VehicleState
from auv_dive_sim.frames import body_velocity_over_ground

__all__ = ['ScenarioConfig', 'load_scenario', 'run_scenario', 'Diving3Plant',
           'make_plant', 'perturbed_vehicle', 'measurement_to_state',
           'HYDRO_COEFFICIENTS']

MODELS = ('remus100', 'diving3')


@dataclass(frozen=True)
class ScenarioConfig:
    """
    The closed-loop scenario (keys of ``config/scenario_paper.yaml``, plain YAML).

    Attributes
    ----------
    model
        ``'remus100'`` (6-DOF Plant) or ``'diving3'`` (the paper's 3-state model).
    duration
        simulated time, s.
    physics_dt
        plant integration step, s (must divide the control period).
    control_rate_hz
        controller rate, Hz.
    ref_mean, ref_amplitude, ref_omega
        z_d = mean + amplitude sin(omega t); m, m, rad/s.
    dfz_gain
        c of dfz = c z, 1/s.
    actuator_mode
        ``'ideal'`` pitch torque or ``'fins'`` (stern planes).
    fin_limit_deg
        stern-plane limit, deg (converted to rad for the Plant).
    u0
        surge speed set-point, m/s.
    initial_eta
        [x, y, z, phi, theta, psi], m and rad.
    initial_nu
        [u, v, w, p, q, r], m/s and rad/s.
    transient
        metrics ignore t < transient, s.
    divergence_bound
        |e_z| above this (m) counts as divergence; the run stops at
        10x this bound.
    sim
        further :class:`auv_dive_sim.plant.SimConfig` overrides (remus100 only).

    """

    model: str = 'remus100'
    duration: float = 600.0
    physics_dt: float = 0.01
    control_rate_hz: float = 50.0
    ref_mean: float = 10.0
    ref_amplitude: float = 3.0
    ref_omega: float = 0.2
    dfz_gain: float = 0.01
    actuator_mode: str = 'fins'
    fin_limit_deg: float = 15.0
    u0: float = 1.54
    initial_eta: tuple[float, ...] = (0.0, 0.0, 10.0, 0.0, 0.0, 0.0)
    initial_nu: tuple[float, ...] = (1.54, 0.0, 0.0, 0.0, 0.0, 0.0)
    transient: float = 100.0
    divergence_bound: float = 5.0
    sim: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.model not in MODELS:
            msg = f'model must be one of {MODELS}, got {self.model!r}'
            raise ParameterError(msg)
        if self.actuator_mode not in ('ideal', 'fins'):
            msg = f"actuator_mode must be 'ideal' or 'fins', got {self.actuator_mode!r}"
            raise ParameterError(msg)
        for name in ('duration', 'physics_dt', 'control_rate_hz', 'fin_limit_deg', 'u0',
                     'divergence_bound'):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (
                    math.isfinite(v) and v > 0):
                msg = f'{name} must be a finite number > 0, got {v!r}'
                raise ParameterError(msg)
        for name, n in (('initial_eta', 6), ('initial_nu', 6)):
            v = getattr(self, name)
            if len(v) != n or not all(math.isfinite(float(x)) for x in v):
                msg = f'{name} must be {n} finite numbers, got {v!r}'
                raise ParameterError(msg)
            object.__setattr__(self, name, tuple(float(x) for x in v))
        ratio = 1.0 / (self.control_rate_hz * self.physics_dt)
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            msg = (f'physics_dt ({self.physics_dt} s) must divide the control period '
                   f'(1/{self.control_rate_hz} s)')
            raise ParameterError(msg)

    @property
    def control_period(self) -> float:
        """T_c = 1 / control_rate_hz, s."""
        return 1.0 / self.control_rate_hz

    def reference(self) -> SinusoidReference:
        """Return the reference generator (4.2)."""
        return SinusoidReference(self.ref_mean, self.ref_amplitude, self.ref_omega)

    def replace(self, **changes: Any) -> ScenarioConfig:
        """Return a copy with some fields changed."""
        return dataclasses.replace(self, **changes)


def load_scenario(path: str | Path) -> ScenarioConfig:
    """Read a plain-YAML scenario file; unknown keys are errors naming the key."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text()) or {}
    except (OSError, yaml.YAMLError) as exc:
        msg = f'cannot load scenario {path}: {exc}'
        raise ParameterError(msg) from exc
    if not isinstance(data, dict):
        msg = f'scenario {path} must be a mapping'
        raise ParameterError(msg)
    names = {f.name for f in dataclasses.fields(ScenarioConfig)}
    data = dict(data)
    ref = data.pop('reference', None)
    if isinstance(ref, dict):
        for k in ('mean', 'amplitude', 'omega'):
            if k in ref:
                data[f'ref_{k}'] = ref[k]
    for key in data:
        if key not in names:
            msg = f'unknown key {key!r} in scenario {path} (known: {sorted(names)})'
            raise ParameterError(msg)
    return ScenarioConfig(**data)


# -- plants ---------------------------------------------------------------------------
class Diving3Plant:
    """
    The 3-state model (auv_dive_sim.diving3) behind the Plant-like interface.

    RK4 at ``dt`` with the torque held; ``measure()`` returns the VehicleState directly
    (``eta = [x, 0, z, 0, theta, 0]``, ``nu = [u0, 0, 0, 0, q, 0]``, ``x`` integrates
    ``u0 cos(theta)`` as a trajectory for plots).
    """

    def __init__(self, params: Any, x0: np.ndarray, dt: float) -> None:
        from auv_dive_sim import diving3
        self._model = diving3
        self.params = params
        self.dt = float(dt)
        self._x = np.array(x0, dtype=float).reshape(3)
        self._pos = 0.0
        self._steps = 0
        self._tau = 0.0

    @property
    def t(self) -> float:
        """Simulation time, s."""
        return self._steps * self.dt

    @property
    def x(self) -> np.ndarray:
        """Copy of ``[z, theta, q]``."""
        return self._x.copy()

    def step(self, duration: float, tau: float) -> None:
        """Hold ``tau`` (N m) for ``round(duration / dt)`` RK4 steps."""
        from auv_dive_sim.integrators import rk4_step
        f, p, dt = self._model.derivatives, self.params, self.dt
        for _ in range(int(round(duration / dt))):
            self._pos += dt * p.u0 * math.cos(self._x[1])
            self._x = rk4_step(f, self.t, self._x, tau, p, dt)
            self._steps += 1
        self._tau = tau
        if not np.all(np.isfinite(self._x)):
            msg = f'3-state model diverged at t = {self.t:.3f} s'
            raise FloatingPointError(msg)

    def measure(self) -> VehicleState:
        """Return the controller's view (noise-free) at the current time."""
        z, theta, q = self._x
        p = self.params
        z_dot = -p.u0 * theta + p.dfz_gain * z
        return VehicleState(self.t, np.array([self._pos, 0.0, z, 0.0, theta, 0.0]),
                            np.array([p.u0, 0.0, 0.0, 0.0, q, 0.0]), float(z_dot),
                            self._tau)

    def truth(self) -> dict[str, float]:
        """``f_q``, ``b``, ``b_inv_f_q`` at the current state."""
        f_q, b, bif = self._model.pitch_terms(self._x, self.params)
        return {'f_q': f_q, 'b': b, 'b_inv_f_q': bif}


HYDRO_COEFFICIENTS: tuple[str, ...] = (
    'Xu_dot', 'Yv_dot', 'Yr_dot', 'Zw_dot', 'Zq_dot', 'Kp_dot', 'Mw_dot', 'Mq_dot',
    'Nv_dot', 'Nr_dot', 'Xuu', 'Xwq', 'Xqq', 'Xvr', 'Xrr', 'Yvv', 'Yrr', 'Yuv', 'Ywp',
    'Yur', 'Ypq', 'Zww', 'Zqq', 'Zuw', 'Zuq', 'Zvp', 'Zrp', 'Kpp', 'Mww', 'Mqq', 'Muw',
    'Muq', 'Mvp', 'Mrp', 'Nvv', 'Nrr', 'Nuv', 'Nur', 'Nwp', 'Npq')
"""Hydrodynamic coefficients perturbed by :func:`perturbed_vehicle` (added mass and
damping/lift; the fin terms ``*uu_d*`` belong to the actuator, whose torque -> angle map
the simulator inverts exactly, and the propeller terms are left nominal)."""


def perturbed_vehicle(vehicle: Any, rng: np.random.Generator, rel: float = 0.3,
                      names: tuple[str, ...] = HYDRO_COEFFICIENTS) -> Any:
    """Return a copy of ``vehicle`` with each named coefficient scaled by U(1-rel, 1+rel)."""
    scale = rng.uniform(1.0 - rel, 1.0 + rel, size=len(names))
    return dataclasses.replace(vehicle, **{n: getattr(vehicle, n) * s
                                           for n, s in zip(names, scale)})


def make_plant(cfg: ScenarioConfig, vehicle: Any = None) -> Any:
    """Build the plant the scenario names (REMUS Plant or :class:`Diving3Plant`)."""
    if cfg.model == 'diving3':
        from auv_dive_sim.diving3 import Diving3Params
        from auv_dive_sim.remus100 import load_params
        params = Diving3Params.from_vehicle(vehicle or load_params(), cfg.u0, cfg.dfz_gain)
        x0 = np.array([cfg.initial_eta[2], cfg.initial_eta[4], cfg.initial_nu[4]])
        return Diving3Plant(params, x0, cfg.physics_dt)
    from auv_dive_sim.plant import Plant, SimConfig
    sim = {'dt': cfg.physics_dt, 'actuator_mode': cfg.actuator_mode,
           'fin_limit': math.radians(cfg.fin_limit_deg), 'speed': cfg.u0,
           'dfz_enabled': True, 'dfz_gain': cfg.dfz_gain,
           'initial_eta': list(cfg.initial_eta), 'initial_nu': list(cfg.initial_nu)}
    sim.update(cfg.sim)
    config = SimConfig.from_dict(sim)
    return Plant(vehicle if vehicle is not None else config.load_vehicle(), config)


def measurement_to_state(meas: Any) -> VehicleState:
    """
    Convert a :class:`auv_dive_sim.plant.Measurement` to the controller's VehicleState.

    The body velocity is the velocity over ground, as a navigation filter (and the
    simulator's ``odom`` twist) reports it: it carries the exogenous depth rate dfz,
    so ``(R nu)_z = z_dot``. The headless loop and the DDS loop thus feed the law the
    same state.
    """
    eta = np.asarray(meas.eta, dtype=float)
    return VehicleState(float(meas.t), eta,
                        body_velocity_over_ground(eta, meas.nu, float(meas.z_dot)),
                        float(meas.z_dot), float(meas.pitch_torque))


# -- runner ---------------------------------------------------------------------------
def run_scenario(controller: Any, cfg: ScenarioConfig, vehicle: Any = None,
                 plant: Any = None,
                 reference: Callable[[float], Reference] | None = None) -> RunLog:
    """
    Close the loop for ``cfg.duration`` and return the run log.

    Parameters
    ----------
    controller
        any law from :func:`auv_dive_control.laws.make_controller`.
    cfg
        the scenario.
    vehicle
        REMUS parameters (e.g. perturbed); default from the config dir.
    plant
        a prebuilt plant (overrides ``cfg.model``/``vehicle``).
    reference
        ``t -> Reference``; default the scenario's sinusoid.

    The run stops early when the plant diverges, the state turns non-finite or
    ``|e_z| > 10 * divergence_bound``; ``meta['stopped_at']`` is then the time.

    """
    plant = plant if plant is not None else make_plant(cfg, vehicle)
    ref_fn = reference or cfg.reference()
    tc = cfg.control_period
    n = int(round(cfg.duration / tc))
    is_remus = not isinstance(plant, Diving3Plant)
    if is_remus:
        from auv_dive_sim.plant import ActuatorCommand
    names = tuple(controller.internal_names)
    idx = {k: names.index(k) for k in ('theta_d', 'q_d', 'e_theta', 'e_q', 'saturated')
           if k in names}
    log = RunLogBuilder(names, {'law': controller.params.law, 'model': cfg.model,
                                'actuator_mode': cfg.actuator_mode,
                                'control_period': tc, 'transient': cfg.transient,
                                'divergence_bound': cfg.divergence_bound})
    stop = 10.0 * cfg.divergence_bound
    stopped_at = None
    nan = float('nan')
    for _ in range(n):
        if is_remus:
            meas = plant.measure()
            state = measurement_to_state(meas)
            ds = float(meas.stern_plane)
        else:
            state = plant.measure()
            ds = 0.0
        ref = ref_fn(state.t)
        tau = controller.step(state, ref, tc)
        ints = controller.internals()
        truth = plant.truth()
        eta, nu = state.eta, state.nu
        e_z = float(eta[2]) - ref.z_d
        log.append(ints, t=state.t, z=eta[2], z_d=ref.z_d, z_d_dot=ref.z_d_dot,
                   z_dot=state.z_dot, theta=eta[4], q=nu[4],
                   theta_d=ints[idx['theta_d']] if 'theta_d' in idx else nan,
                   q_d=ints[idx['q_d']] if 'q_d' in idx else nan, e_z=e_z,
                   e_theta=ints[idx['e_theta']] if 'e_theta' in idx else nan,
                   e_q=ints[idx['e_q']] if 'e_q' in idx else nan, tau_cmd=tau,
                   tau_achieved=state.tau_achieved, stern_plane=ds,
                   saturated=ints[idx['saturated']] if 'saturated' in idx else nan,
                   b_inv_f_q=truth['b_inv_f_q'], x=eta[0], y=eta[1], psi=eta[5])
        if not (math.isfinite(tau) and abs(e_z) < stop and np.all(np.isfinite(eta))):
            stopped_at = state.t
            break
        try:
            if is_remus:
                plant.step(tc, ActuatorCommand(pitch_torque=tau, speed=cfg.u0))
            else:
                plant.step(tc, tau)
        except FloatingPointError:
            stopped_at = plant.t
            break
    out = log.finish()
    out.meta['stopped_at'] = stopped_at
    return out
