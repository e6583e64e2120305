"""
The headless scenario: a control law around the REMUS 100 or the 3-state model.

:class:`ScenarioConfig` (``config/scenario_paper.yaml``) names the model, timing,
reference, actuator and initial state; :func:`make_plant` / :func:`make_batch_plant`
build the :class:`~auv_dive_sim.plant.Plant` it describes (one vehicle or a batch, any
model of :data:`auv_dive_sim.models.MODELS`), and :func:`run_scenario` closes the loop
with the one closed loop of :mod:`auv_dive_sim.closed_loop` (lockstep: measure at t_k,
the controller steps once, the torque is held over the ``T_c / dt`` physics steps).
"""
from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from auv_dive_control.errors import ParameterError
from auv_dive_control.reference import Reference, SinusoidReference
from auv_dive_control.runlog import RunLog
from auv_dive_control.runtime import ControllerRuntime
from auv_dive_core.yaml_file import read_yaml
from auv_dive_sim.closed_loop import (Observer, measured_state, measurement_to_state,
                                      run_closed_loop)
from auv_dive_sim.diving3 import Diving3Params
from auv_dive_sim.models import MODELS
from auv_dive_sim.plant import Measurement, Plant, SimConfig
from auv_dive_sim.remus100 import HYDRO_COEFFICIENTS, REMUS100, Remus100Params

__all__ = ['ScenarioConfig', 'load_scenario', 'run_scenario', 'make_plant',
           'make_batch_plant', 'sim_config', 'perturbed_vehicle', 'measurement_to_state',
           'HYDRO_COEFFICIENTS']


@dataclass(frozen=True)
class ScenarioConfig:
    """
    The closed-loop scenario (keys of ``config/scenario_paper.yaml``, plain YAML).

    Attributes
    ----------
    model
        ``'remus100'`` (6-DOF REMUS 100) or ``'diving3'`` (the paper's 3-state model),
        a name of :data:`auv_dive_sim.models.MODELS`.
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
        ``'ideal'`` pitch torque or ``'fins'`` (stern planes); the 3-state model always
        takes the torque directly (``'ideal'``).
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
        further :class:`auv_dive_sim.plant.SimConfig` overrides (noise, current, fins...).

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
            msg = f'model must be one of {tuple(MODELS)}, got {self.model!r}'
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


def scenario_from_mapping(data: Mapping[str, Any], where: str) -> ScenarioConfig:
    """Build a scenario from its YAML mapping (``where`` names it in errors).

    A ``reference`` mapping gives ``ref_mean``, ``ref_amplitude``, ``ref_omega``; any
    other key must be a :class:`ScenarioConfig` field (else an error naming the key).
    """
    names = {f.name for f in dataclasses.fields(ScenarioConfig)}
    values = dict(data)
    ref = values.pop('reference', None)
    if isinstance(ref, dict):
        for k in ('mean', 'amplitude', 'omega'):
            if k in ref:
                values[f'ref_{k}'] = ref[k]
    for key in values:
        if key not in names:
            msg = f'unknown key {key!r} in {where} (known: {sorted(names)})'
            raise ParameterError(msg)
    return ScenarioConfig(**values)


def load_scenario(path: str | Path) -> ScenarioConfig:
    """Read a plain-YAML scenario file; unknown keys are errors naming the key."""
    path = Path(path)
    data = read_yaml(path, 'scenario', ParameterError) or {}
    if not isinstance(data, dict):
        msg = f'scenario {path} must be a mapping'
        raise ParameterError(msg)
    return scenario_from_mapping(data, f'scenario {path}')


# -- plants ---------------------------------------------------------------------------
def sim_config(cfg: ScenarioConfig) -> SimConfig:
    """Return the simulator settings the scenario implies (``cfg.sim`` overrides them)."""
    sim: dict[str, Any] = {
        'dt': cfg.physics_dt, 'actuator_mode': cfg.actuator_mode,
        'fin_limit': math.radians(cfg.fin_limit_deg), 'speed': cfg.u0,
        'dfz_enabled': True, 'dfz_gain': cfg.dfz_gain,
        'initial_eta': list(cfg.initial_eta), 'initial_nu': list(cfg.initial_nu)}
    sim.update(cfg.sim)
    if cfg.model == 'diving3':
        sim['actuator_mode'] = 'ideal'   # the 3-state model takes the torque directly
    return SimConfig.from_dict(sim)


def _model_params(cfg: ScenarioConfig, config: SimConfig, vehicle: Any) -> Any:
    """Return the model's parameters: REMUS 100 as given (or loaded), or its 3-state form."""
    remus = vehicle if vehicle is not None else config.load_vehicle()
    if cfg.model == 'diving3':
        if isinstance(remus, Diving3Params):
            return remus
        return Diving3Params.from_vehicle(remus, cfg.u0, cfg.dfz_gain)
    return remus


def make_plant(cfg: ScenarioConfig, vehicle: Any = None) -> Plant:
    """
    Build the one-vehicle plant the scenario names.

    ``vehicle``: REMUS 100 parameters (e.g. perturbed; default from the config dir); the
    3-state model is reduced from them (or takes :class:`Diving3Params` directly).
    """
    config = sim_config(cfg)
    return Plant(_model_params(cfg, config, vehicle), config, model=MODELS[cfg.model])


def make_batch_plant(cfgs: Sequence[ScenarioConfig],
                     vehicles: Sequence[Any] | None = None) -> Plant:
    """Build a batch plant: vehicle i from scenario ``cfgs[i]`` and ``vehicles[i]``."""
    models = {c.model for c in cfgs}
    if len(models) != 1:
        msg = f'a batch plant needs one vehicle model, got {sorted(models)}'
        raise ParameterError(msg)
    configs = [sim_config(c) for c in cfgs]
    given = list(vehicles) if vehicles is not None else [None] * len(cfgs)
    params = [_model_params(c, s, v) for c, s, v in zip(cfgs, configs, given)]
    return Plant.batch(params, configs, model=MODELS[cfgs[0].model])


def perturbed_vehicle(vehicle: Remus100Params, rng: np.random.Generator, rel: float = 0.3,
                      names: tuple[str, ...] = HYDRO_COEFFICIENTS) -> Remus100Params:
    """Return a copy of ``vehicle`` with each named coefficient scaled by U(1-rel, 1+rel)."""
    scale = rng.uniform(1.0 - rel, 1.0 + rel, size=len(names))
    return REMUS100.perturb(vehicle, dict(zip(names, scale.tolist())))


# -- runner ---------------------------------------------------------------------------
def _law_name(controller: Any) -> str:
    params = getattr(controller, 'params', None)
    return str(getattr(params, 'law', 'unknown'))


def run_scenario(controller: Any, cfg: ScenarioConfig, vehicle: Any = None,
                 plant: Plant | None = None,
                 reference: Callable[[float], Reference] | None = None, *,
                 truth: bool = True, observer: Observer | None = None,
                 to_state: Callable[[Measurement], Any] | None = None) -> RunLog:
    """
    Close the loop for ``cfg.duration`` and return the run log.

    Parameters
    ----------
    controller
        a law from :func:`auv_dive_control.laws.make_controller` (run through
        ``ControllerRuntime.headless(law, rate, reference=...)``), or a controller runtime
        (``control(state) -> output``, ``internal_names``; it owns its reference, so
        ``reference`` must then be None).
    cfg
        the scenario.
    vehicle
        REMUS parameters (e.g. perturbed); default from the config dir.
    plant
        a prebuilt plant (overrides ``cfg.model``/``vehicle``).
    reference
        ``t -> Reference``; default the scenario's sinusoid.
    truth
        log the plant truth ``b_inv_f_q`` (False: NaN, cheaper).
    observer
        per-period hook of :func:`auv_dive_sim.closed_loop.run_closed_loop`.
    to_state
        measurement -> controller state (default :func:`measurement_to_state`, or the
        measured state as it is for a model whose ``nu`` needs no dfz correction).

    The run stops early when the plant diverges, the state turns non-finite or
    ``|e_z| > 10 * divergence_bound``; ``meta['stopped_at']`` is then the time.

    """
    plant = plant if plant is not None else make_plant(cfg, vehicle)
    tc = cfg.control_period
    if hasattr(controller, 'control'):
        if reference is not None:
            msg = 'a controller runtime owns its reference: pass reference=None'
            raise ParameterError(msg)
        runtime = controller
    else:
        runtime = ControllerRuntime.headless(controller, cfg.control_rate_hz,
                                             reference=reference or cfg.reference())
    if to_state is None:
        # looked up here (module global) so that a test may substitute the conversion
        to_state = (measurement_to_state if plant.model.nu_lacks_exogenous_heave
                    else measured_state)
    meta = {'law': _law_name(runtime), 'model': cfg.model,
            'actuator_mode': cfg.actuator_mode, 'control_period': tc,
            'transient': cfg.transient, 'divergence_bound': cfg.divergence_bound}
    return run_closed_loop(plant, runtime, int(round(cfg.duration / tc)), tc, cfg.u0,
                           10.0 * cfg.divergence_bound, meta, to_state=to_state,
                           truth=truth, observer=observer)
