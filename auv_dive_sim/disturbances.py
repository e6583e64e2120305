"""Disturbances: the paper's exogenous heave term, a constant water current, sensor noise."""
from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ['heave_disturbance', 'SensorNoise']


def heave_disturbance(z: float, gain: float) -> float:
    """Return the paper's exogenous heave term dfz = c z (m/s) added to z' (Sec. 4, c = 0.01)."""
    return gain * z


class SensorNoise:
    """
    Zero-mean Gaussian noise on the measurement, from a seeded numpy Generator.

    Standard deviations: position (x, y) m, depth m, attitude rad, linear velocity m/s,
    angular rate rad/s, depth rate m/s, body acceleration (m/s^2 and rad/s^2).
    """

    def __init__(self, seed: int, position_std: float, depth_std: float,
                 attitude_std: float, velocity_std: float, rate_std: float,
                 depth_rate_std: float, acceleration_std: float) -> None:
        self._rng = np.random.default_rng(seed)
        self._eta_std = np.array([position_std, position_std, depth_std,
                                  attitude_std, attitude_std, attitude_std])
        self._nu_std = np.array([velocity_std] * 3 + [rate_std] * 3)
        self._depth_rate_std = depth_rate_std
        self._acc_std = acceleration_std

    def apply(self, eta: np.ndarray, nu: np.ndarray, z_dot: float,
              nu_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """Return noisy copies of ``(eta, nu, z_dot, nu_dot)``."""
        rng = self._rng
        return (eta + self._eta_std * rng.standard_normal(6),
                nu + self._nu_std * rng.standard_normal(6),
                float(z_dot + self._depth_rate_std * rng.standard_normal()),
                nu_dot + self._acc_std * rng.standard_normal(6))

    def get_state(self) -> dict[str, Any]:
        """Return the generator state (for save/restore)."""
        return self._rng.bit_generator.state

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`."""
        self._rng.bit_generator.state = state
