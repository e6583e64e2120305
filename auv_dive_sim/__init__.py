"""auv_dive_sim: REMUS 100 6-DOF simulator core (pure numpy; only node.py imports rclpy)."""
from auv_dive_core.errors import ConfigError
from auv_dive_core.paths import config_path
from auv_dive_sim.plant import ActuatorCommand, Measurement, Plant, SimConfig
from auv_dive_sim.remus100 import Remus100Params, derivatives, load_params

__all__ = ['ActuatorCommand', 'ConfigError', 'Measurement', 'Plant', 'Remus100Params',
           'SimConfig', 'config_path', 'derivatives', 'load_params']
