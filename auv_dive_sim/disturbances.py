"""Disturbances: the paper's exogenous heave term, a constant water current, sensor noise."""
from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ['heave_disturbance', 'SensorNoise', 'NoiseBank', 'NOISE_DRAWS', 'NOISE_BLOCK']

#: standard normals per measurement: eta 6, nu 6, z_dot 1, nu_dot 6 (in this order)
NOISE_DRAWS = 19
#: measurements of noise drawn from each generator at once
NOISE_BLOCK = 256


def heave_disturbance(z: Any, gain: Any) -> Any:
    """Return the paper's exogenous heave term dfz = c z (m/s) added to z' (Sec. 4, c = 0.01)."""
    return gain * z


class SensorNoise:
    """
    Zero-mean Gaussian noise on the measurement of one vehicle, from a seeded Generator.

    Standard deviations: position (x, y) m, depth m, attitude rad, linear velocity m/s,
    angular rate rad/s, depth rate m/s, body acceleration (m/s^2 and rad/s^2). Each
    measurement takes :data:`NOISE_DRAWS` standard normals in the order eta, nu, z_dot,
    nu_dot, so the seed alone fixes the noise of every measurement (:meth:`apply` and a
    :class:`NoiseBank` block give the same stream).
    """

    def __init__(self, seed: int, position_std: float, depth_std: float,
                 attitude_std: float, velocity_std: float, rate_std: float,
                 depth_rate_std: float, acceleration_std: float) -> None:
        self.rng = np.random.default_rng(seed)
        self.eta_std = np.array([position_std, position_std, depth_std,
                                 attitude_std, attitude_std, attitude_std])
        self.nu_std = np.array([velocity_std] * 3 + [rate_std] * 3)
        self.depth_rate_std = float(depth_rate_std)
        self.acceleration_std = float(acceleration_std)

    @classmethod
    def from_config(cls, config: Any) -> SensorNoise:
        """Build from a :class:`~auv_dive_sim.plant.SimConfig` (its ``noise_*`` fields)."""
        c = config
        return cls(c.noise_seed, c.noise_position_std, c.noise_depth_std,
                   c.noise_attitude_std, c.noise_velocity_std, c.noise_rate_std,
                   c.noise_depth_rate_std, c.noise_acceleration_std)

    def apply(self, eta: np.ndarray, nu: np.ndarray, z_dot: float,
              nu_dot: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """Return noisy copies of ``(eta, nu, z_dot, nu_dot)`` (one measurement's draws)."""
        d = self.rng.standard_normal(NOISE_DRAWS)
        return (eta + self.eta_std * d[0:6], nu + self.nu_std * d[6:12],
                float(z_dot + self.depth_rate_std * d[12]),
                nu_dot + self.acceleration_std * d[13:19])

    def get_state(self) -> dict[str, Any]:
        """Return the generator state (for save/restore)."""
        return dict(self.rng.bit_generator.state)

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state`."""
        self.rng.bit_generator.state = state


class NoiseBank:
    """
    The measurement noise of one vehicle or a batch: one :class:`SensorNoise` per vehicle.

    Draws :data:`NOISE_BLOCK` measurements per generator at once into a block of shape
    ``(NOISE_BLOCK, NOISE_DRAWS)`` (one vehicle) or ``(NOISE_BLOCK, NOISE_DRAWS, n)``; a
    vehicle's stream depends on its seed only, never on the other vehicles of the batch.
    Vehicles without noise (None) get exactly zero.
    """

    def __init__(self, sources: Sequence[SensorNoise | None], batched: bool) -> None:
        self.sources = list(sources)
        self.batched = batched
        n = len(self.sources)
        if not batched and n != 1:
            msg = f'a one-vehicle noise bank needs one source, got {n}'
            raise ValueError(msg)
        shape: tuple[int, ...] = (n,) if batched else ()
        self.eta_std = np.zeros((6, *shape))
        self.nu_std = np.zeros((6, *shape))
        self.depth_rate_std = np.zeros(shape)
        self.acceleration_std = np.zeros(shape)
        for i, src in enumerate(self.sources):
            if src is None:
                continue
            at = (slice(None), i) if batched else (slice(None),)
            self.eta_std[at] = src.eta_std
            self.nu_std[at] = src.nu_std
            self.depth_rate_std[at[1:]] = src.depth_rate_std
            self.acceleration_std[at[1:]] = src.acceleration_std
        self._block = np.zeros((NOISE_BLOCK, NOISE_DRAWS, *shape))
        self._pos = NOISE_BLOCK
        self._start = self._states()

    def _states(self) -> list[dict[str, Any] | None]:
        return [None if s is None else s.get_state() for s in self.sources]

    def _refill(self) -> None:
        self._start = self._states()
        for i, src in enumerate(self.sources):
            if src is not None:
                at = (Ellipsis, i) if self.batched else (Ellipsis,)
                self._block[at] = src.rng.standard_normal((NOISE_BLOCK, NOISE_DRAWS))
        self._pos = 0

    def next(self) -> np.ndarray:
        """Return the draws of the next measurement, (19,) or (19, n) (a view: use it now)."""
        if self._pos == NOISE_BLOCK:
            self._refill()
        d: np.ndarray = self._block[self._pos]
        self._pos += 1
        return d

    def get_state(self) -> dict[str, Any]:
        """Return the generator states at the current block's start and the position in it."""
        return {'start': self._start, 'pos': self._pos}

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore a state from :meth:`get_state` (redraws the block from its start)."""
        for src, st in zip(self.sources, state['start']):
            if src is not None and st is not None:
                src.set_state(st)
        pos = int(state['pos'])
        if pos < NOISE_BLOCK:
            self._refill()
        else:
            self._start = self._states()
        self._pos = pos
