"""auv_dive_sim: vehicle models, plant, the one closed loop (numpy; only node.py uses rclpy)."""
from auv_dive_core.errors import ConfigError
from auv_dive_core.paths import config_path
from auv_dive_sim.plant import (ActuatorCommand, CommandClip, Measurement, Plant, SimConfig,
                                StepResult)
from auv_dive_sim.remus100 import Remus100Params, derivatives, load_params

__all__ = ['ActuatorCommand', 'CommandClip', 'ConfigError', 'Measurement', 'Plant',
           'Remus100Params', 'SimConfig', 'StepResult', 'config_path', 'derivatives',
           'load_params']
