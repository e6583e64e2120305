"""
ROS node parameters of a scenario run: what the simulator and the controller nodes get.

A :class:`auv_dive_sim.scenario.ScenarioConfig` maps to simulator parameters exactly as
``auv_dive_sim.scenario.make_plant`` maps it to a Plant, and to the controller's
node-level parameters (rate, the paper's sinusoidal reference). The bring-up plan, the
headless bag writer and the benchmarks all use these, so a DDS run and a headless run
of one scenario are configured alike.
"""
from __future__ import annotations

import math
from typing import Any

from auv_dive_sim.scenario import ScenarioConfig

__all__ = ['sim_parameters', 'controller_node_parameters']


def sim_parameters(cfg: ScenarioConfig, lockstep: bool = True, exit_at_end: bool = True,
                   wait_for: list[str] | None = None) -> dict[str, Any]:
    """Return the simulator parameters for a ScenarioConfig (as scenario.make_plant maps it)."""
    sim: dict[str, Any] = {
        'dt': float(cfg.physics_dt), 'actuator_mode': cfg.actuator_mode,
        'fin_limit': math.radians(cfg.fin_limit_deg), 'speed': float(cfg.u0),
        'dfz_enabled': True, 'dfz_gain': float(cfg.dfz_gain),
        'initial_eta': [float(v) for v in cfg.initial_eta],
        'initial_nu': [float(v) for v in cfg.initial_nu]}
    sim.update(dict(cfg.sim))
    sim.update({'lockstep': lockstep, 'control_period': cfg.control_period,
                'duration': float(cfg.duration), 'exit_at_end': exit_at_end,
                'command_timeout': 1.0, 'wait_for_subscribers': wait_for or ['odom']})
    return sim


def controller_node_parameters(cfg: ScenarioConfig, lockstep: bool = True,
                               wait_for: list[str] | None = None) -> dict[str, Any]:
    """Return the controller node-level parameters for a ScenarioConfig (rate, reference)."""
    return {'lockstep': lockstep, 'rate_hz': float(cfg.control_rate_hz),
            'reference.mode': 'sinusoid', 'reference.mean': float(cfg.ref_mean),
            'reference.amplitude': float(cfg.ref_amplitude),
            'reference.omega': float(cfg.ref_omega), 'use_sim_time': True,
            'state_timeout': 2.0, 'wait_for_subscribers': wait_for or ['']}
