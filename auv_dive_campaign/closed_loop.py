"""
The real run function: one drawn REMUS 100 plant, one controller, the headless scenario.

``run(task)`` applies the draw to the nominal vehicle parameters and to the scenario
(and through it to the simulator's ``SimConfig``), closes the loop with
`auv_dive_sim.scenario.run_scenario` (the one closed loop of `auv_dive_sim.closed_loop`;
the law stepped bare through `auv_dive_sim.closed_loop.LawController`, as the batched
path steps it: campaigns compare laws, and the runtime's supervisor would make a
diverging single run differ from its batched twin) and returns the campaign metrics:

- ``rms_depth_error_m``, ``max_depth_error_m``: RMS and max |z - z_d| after the
  scenario's transient, m;
- ``effort_rms_Nm``: RMS commanded pitch torque after the transient, N m;
- ``saturation_time_s``: time with the stern plane at its limit (``fins``) or, with the
  ideal actuator, with the law's own torque clip active, over the whole run, s;
- the control core's other metrics as ``ctl.<name>`` (see `auv_dive_control.metrics`).

A run is ``diverged`` when the control core's metrics say so (non-finite state, stopped
early, or |e_z| above the divergence bound after the transient); the campaign's
``divergence.max_depth_error`` sets that bound (default: the scenario's own).

How each drawn quantity enters (names of `spec.QUANTITIES`):
``coef.<name>`` scales that coefficient of the REMUS 100 model
(`auv_dive_sim.remus100.REMUS100.perturb`); ``weight_minus_buoyancy`` sets
``B = W - value``; ``dfz_coefficient`` the scenario's ``dfz_gain``; ``fin_limit_deg`` its
``fin_limit_deg``; ``speed`` its ``u0`` and the initial surge; ``initial_depth`` and
``initial_pitch_deg`` the initial ``z`` and ``theta``; ``current_speed`` and
``current_direction_deg`` a horizontal NED current; ``sensor_noise_scale`` enables the
simulator's noise with every standard deviation scaled. The noise seed is always the run
seed, so one draw has one noise realisation for every controller.
"""
from __future__ import annotations

import dataclasses
import functools
import json
import math
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from auv_dive_control.laws import make_controller
from auv_dive_control.metrics import compute_metrics
from auv_dive_control.params import load_params_file, validate
from auv_dive_sim.closed_loop import LawController
from auv_dive_sim.plant import SimConfig
from auv_dive_sim.remus100 import REMUS100
from auv_dive_sim.scenario import ScenarioConfig, load_scenario, make_plant, run_scenario

from .errors import CampaignConfigError
from .runner import RunOutcome

NOISE_FIELDS = ('noise_position_std', 'noise_depth_std', 'noise_attitude_std',
                'noise_velocity_std', 'noise_rate_std', 'noise_depth_rate_std',
                'noise_acceleration_std')


def coefficient_names() -> tuple[str, ...]:
    """Return the coefficients a campaign may perturb (the REMUS 100 model's list)."""
    return tuple(REMUS100.coefficient_names)


def _controller_params(path: str) -> Any:
    return validate(load_params_file(path), strict_types=True)


def check_controller_file(path: str | Path) -> None:
    """Load and validate a controller params file (raises naming the parameter)."""
    _controller_params(str(path))


def scenario_config(path: str | Path | None, overrides: Mapping[str, Any]) -> Any:
    """
    Scenario from a file (default: the built-in paper scenario) with overrides.

    Overrides use the scenario file's keys (``duration``, ``actuator_mode``,
    ``reference: {mean, amplitude, omega}``, ``sim: {...}`` merged into the file's ...).
    """
    base = load_scenario(path) if path else ScenarioConfig()
    names = {f.name for f in dataclasses.fields(ScenarioConfig)}
    changes: dict[str, Any] = {}
    for key, value in overrides.items():
        if key == 'reference' and isinstance(value, Mapping):
            for k, v in value.items():
                if k not in ('mean', 'amplitude', 'omega'):
                    msg = f"campaign key 'scenario.overrides.reference.{k}': unknown key"
                    raise CampaignConfigError(msg)
                changes[f'ref_{k}'] = v
        elif key == 'sim' and isinstance(value, Mapping):
            changes['sim'] = {**dict(base.sim), **dict(value)}
        elif key in names:
            changes[key] = value
        else:
            msg = (f"campaign key 'scenario.overrides.{key}': unknown scenario key "
                   f'(known: {", ".join(sorted(names))})')
            raise CampaignConfigError(msg)
    return base.replace(**changes) if changes else base


def check_scenario(path: Path | None, overrides: Mapping[str, Any]) -> None:
    """Build the scenario and its plant once, so a bad key fails before any run."""
    make_plant(scenario_config(path, overrides))


@functools.lru_cache(maxsize=8)
def _nominal(path: str | None, overrides_json: str) -> tuple[Any, Any, dict[str, float]]:
    """Nominal scenario, vehicle and noise standard deviations (cached per worker)."""
    cfg = scenario_config(path, json.loads(overrides_json))
    sim = SimConfig.from_dict({**{'dt': cfg.physics_dt}, **dict(cfg.sim)})
    return cfg, sim.load_vehicle(), {k: getattr(sim, k) for k in NOISE_FIELDS}


def apply_draw(cfg: Any, vehicle: Any, noise_std: Mapping[str, float],
               draw: Mapping[str, float], seed: int,
               max_depth_error: float | None = None) -> tuple[Any, Any]:
    """Return the (scenario, vehicle) of one draw (see the module doc for the mapping)."""
    scales = {k[5:]: v for k, v in draw.items() if k.startswith('coef.')}
    if scales:
        vehicle = REMUS100.perturb(vehicle, scales)
    if 'weight_minus_buoyancy' in draw:
        vehicle = dataclasses.replace(vehicle, B=vehicle.W - draw['weight_minus_buoyancy'])
    sim = dict(cfg.sim)
    sim['noise_seed'] = int(seed)
    eta, nu = list(cfg.initial_eta), list(cfg.initial_nu)
    changes: dict[str, Any] = {}
    if 'dfz_coefficient' in draw:
        changes['dfz_gain'] = draw['dfz_coefficient']
    if 'fin_limit_deg' in draw:
        changes['fin_limit_deg'] = draw['fin_limit_deg']
    if 'speed' in draw:
        changes['u0'] = draw['speed']
        nu[0] = draw['speed']
    if 'initial_depth' in draw:
        eta[2] = draw['initial_depth']
    if 'initial_pitch_deg' in draw:
        eta[4] = math.radians(draw['initial_pitch_deg'])
    if 'current_speed' in draw or 'current_direction_deg' in draw:
        speed = draw.get('current_speed', 0.0)
        heading = math.radians(draw.get('current_direction_deg', 0.0))
        sim['current_enabled'] = True
        sim['current_ned'] = [speed * math.cos(heading), speed * math.sin(heading), 0.0]
    if 'sensor_noise_scale' in draw:
        sim['noise_enabled'] = True
        for k, v in noise_std.items():
            sim[k] = v * draw['sensor_noise_scale']
    if max_depth_error is not None:
        changes['divergence_bound'] = max_depth_error
    cfg = cfg.replace(initial_eta=tuple(eta), initial_nu=tuple(nu), sim=sim, **changes)
    return cfg, vehicle


def prepare(task: Any) -> tuple[Any, Any, Any]:
    """Return (controller, scenario, vehicle) of a task, ready for ``run_scenario``."""
    cfg, vehicle, noise = _nominal(task.scenario_file,
                                   json.dumps(task.scenario_overrides, sort_keys=True))
    cfg, vehicle = apply_draw(cfg, vehicle, noise, task.draw, task.seed, task.max_depth_error)
    return make_controller(_controller_params(task.controller_file)), cfg, vehicle


def metrics_of(log: Any, cfg: Any) -> tuple[str, dict[str, float], str]:
    """Campaign status, metrics and message from a run log."""
    m = compute_metrics(log)
    tc = cfg.control_period
    if cfg.actuator_mode == 'fins':
        limit = math.radians(cfg.fin_limit_deg)
        at_limit = np.abs(log['stern_plane']) >= limit * (1.0 - 1e-6)
    else:
        at_limit = np.nan_to_num(log['saturated']) > 0.5
    out = {'rms_depth_error_m': m['rms_e_z'], 'max_depth_error_m': m['max_e_z'],
           'effort_rms_Nm': m['rms_tau'],
           'saturation_time_s': float(np.count_nonzero(at_limit)) * tc}
    out.update({f'ctl.{k}': float(v) for k, v in m.items()})
    if not m['diverged']:
        return 'ok', out, ''
    stopped = log.meta.get('stopped_at')
    if stopped is not None:
        msg = f'stopped at t = {float(stopped):.2f} s (non-finite or |e_z| > 10 x bound)'
    else:
        msg = f'|e_z| exceeded {cfg.divergence_bound} m after the transient'
    return 'diverged', out, msg


def run(task: Any, *, skip_truth: bool = True) -> RunOutcome:
    """
    Run one campaign task on the headless scenario; return a `RunOutcome`.

    ``skip_truth``: do not log the plant truth b^-1 f_q (NaN; no campaign metric reads
    it, and it costs a model evaluation per control step).
    """
    controller, cfg, vehicle = prepare(task)
    # the bare law (no supervisor), as the batch path steps it: both paths give one result
    law = LawController(controller, cfg.reference(), cfg.control_period)
    log = run_scenario(law, cfg, plant=make_plant(cfg, vehicle), truth=not skip_truth)
    return RunOutcome(*metrics_of(log, cfg))
