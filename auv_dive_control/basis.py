"""
The NN basis (4.1): ``phi = [eta''; eta'; eta' x eta'; G; G x G]`` (68 entries).

As in the paper, ``eta'`` stands for the body velocity ``nu = [u, v, w, p, q, r]`` and
``eta''`` for its rate ``nu'``; ``x`` is the Kronecker product and
``G = [sin(phi), sin(theta), cos(phi), cos(theta)]``.

The vector is built into a preallocated buffer (one vehicle: (68,); a batch of n: (68, n)):
the two outer products are broadcast multiplications of precomputed column/row views into
reshaped views of the buffer (``np.multiply(col, row, out=)``; no ``np.kron``, no
allocation per call).

In planar diving (``v = p = r = 0``, ``phi = 0``) only the entries touching
``u, w, q, u', w', q'``, ``sin(theta)``, ``cos(phi)``, ``cos(theta)`` can be nonzero:
19 with ``w = 0`` and constant ``u`` (the paper's 3-state model: 2 + 2 + 4 + 3 + 9
minus ``u'``), up to 3 + 3 + 9 + 3 + 9 = 27 with heave and surge acceleration (the
REMUS also rolls and turns, so all 68 are excited there).
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ['BASIS_SIZE', 'BASIS_NAMES', 'Basis', 'phi_reference']

BASIS_SIZE = 68
_NU = ('u', 'v', 'w', 'p', 'q', 'r')
_G = ('sphi', 'stheta', 'cphi', 'ctheta')
BASIS_NAMES: tuple[str, ...] = (
    tuple(f'{n}_dot' for n in _NU) + _NU
    + tuple(f'{a}*{b}' for a in _NU for b in _NU) + _G
    + tuple(f'{a}*{b}' for a in _G for b in _G))


class Basis:
    """
    Evaluate (4.1) into one reused buffer, for one vehicle or a batch.

    ``Basis()`` fills a (68,) vector (scalar backend: ``roll``, ``pitch`` floats, ``nu``,
    ``nu_dot`` (6,)); ``Basis(n)`` fills (68, n) (batch backend: ``roll``, ``pitch`` (n,),
    ``nu``, ``nu_dot`` (6, n)). One code path serves both: the views below only differ by
    the trailing batch axis. ``evaluate`` returns the internal buffer itself: a law uses
    it within one step and never stores it (copy it to keep it past the next call).
    """

    def __init__(self, n: int | None = None) -> None:
        tail: tuple[int, ...] = () if n is None else (int(n),)
        if n is not None and int(n) < 1:
            msg = f'a batch basis needs n >= 1 vehicles, got {n}'
            raise ValueError(msg)
        self.n = n
        self.phi = np.zeros((BASIS_SIZE,) + tail)
        self._acc = self.phi[0:6]
        self._vel = self.phi[6:12]
        self._vv = self.phi[12:48].reshape((6, 6) + tail)
        self._g = self.phi[48:52]
        self._gg = self.phi[52:68].reshape((4, 4) + tail)
        # column/row views: np.multiply(col, row, out=) is the outer product without
        # np.kron and about twice as fast as np.multiply.outer(..., out=)
        self._vel_c, self._vel_r = self._vel[:, None, ...], self._vel[None, ...]
        self._g_c, self._g_r = self._g[:, None, ...], self._g[None, ...]

    def evaluate(self, roll: Any, pitch: Any, nu: np.ndarray,
                 nu_dot: np.ndarray) -> np.ndarray:
        """
        Fill and return phi, shape (68,) or (68, n).

        Parameters
        ----------
        roll
            phi, rad (float, or (n,)).
        pitch
            theta, rad (float, or (n,)).
        nu
            shape (6,) or (6, n) body velocity (m/s, rad/s).
        nu_dot
            shape (6,) or (6, n) body acceleration estimate (m/s^2, rad/s^2).

        """
        self._acc[...] = nu_dot
        self._vel[...] = nu
        np.multiply(self._vel_c, self._vel_r, out=self._vv)
        g = self._g
        if self.n is None:
            g[0] = math.sin(roll)
            g[1] = math.sin(pitch)
            g[2] = math.cos(roll)
            g[3] = math.cos(pitch)
        else:
            np.sin(roll, out=g[0])
            np.sin(pitch, out=g[1])
            np.cos(roll, out=g[2])
            np.cos(pitch, out=g[3])
        np.multiply(self._g_c, self._g_r, out=self._gg)
        return self.phi


def phi_reference(roll: float, pitch: float, nu: np.ndarray,
                  nu_dot: np.ndarray) -> np.ndarray:
    """Return (4.1) built literally with ``np.kron`` (slow; for tests)."""
    nu = np.asarray(nu, dtype=float)
    g = np.array([math.sin(roll), math.sin(pitch), math.cos(roll), math.cos(pitch)])
    return np.concatenate([np.asarray(nu_dot, dtype=float), nu, np.kron(nu, nu),
                           g, np.kron(g, g)])
