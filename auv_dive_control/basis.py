"""
The NN basis (4.1): ``phi = [eta''; eta'; eta' x eta'; G; G x G]`` (68 entries).

As in the paper, ``eta'`` stands for the body velocity ``nu = [u, v, w, p, q, r]`` and
``eta''`` for its rate ``nu'``; ``x`` is the Kronecker product and
``G = [sin(phi), sin(theta), cos(phi), cos(theta)]``.

The vector is built into a preallocated buffer: the two outer products are broadcast
multiplications of precomputed column/row views into reshaped views of the buffer
(``np.multiply(col, row, out=)``; no ``np.kron``, no allocation per call).

In planar diving (``v = p = r = 0``, ``phi = 0``) only the entries touching
``u, w, q, u', w', q'``, ``sin(theta)``, ``cos(phi)``, ``cos(theta)`` can be nonzero:
19 with ``w = 0`` and constant ``u`` (the paper's 3-state model: 2 + 2 + 4 + 3 + 9
minus ``u'``), up to 3 + 3 + 9 + 3 + 9 = 27 with heave and surge acceleration (the
REMUS also rolls and turns, so all 68 are excited there).
"""
from __future__ import annotations

import math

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
    Evaluate (4.1) into one reused buffer.

    ``evaluate`` returns the internal buffer itself: copy it if you keep it past the
    next call.
    """

    def __init__(self) -> None:
        self.phi = np.zeros(BASIS_SIZE)
        self._acc = self.phi[0:6]
        self._vel = self.phi[6:12]
        self._vv = self.phi[12:48].reshape(6, 6)
        self._g = self.phi[48:52]
        self._gg = self.phi[52:68].reshape(4, 4)
        # column/row views: np.multiply(col, row, out=) is the outer product without
        # np.kron and about twice as fast as np.multiply.outer(..., out=)
        self._vel_c, self._vel_r = self._vel[:, None], self._vel[None, :]
        self._g_c, self._g_r = self._g[:, None], self._g[None, :]

    def evaluate(self, roll: float, pitch: float, nu: np.ndarray,
                 nu_dot: np.ndarray) -> np.ndarray:
        """
        Fill and return phi (shape (68,)).

        Parameters
        ----------
        roll
            phi, rad.
        pitch
            theta, rad.
        nu
            shape (6,) body velocity (m/s, rad/s).
        nu_dot
            shape (6,) body acceleration estimate (m/s^2, rad/s^2).

        """
        self._acc[:] = nu_dot
        self._vel[:] = nu
        np.multiply(self._vel_c, self._vel_r, out=self._vv)
        g = self._g
        g[0] = math.sin(roll)
        g[1] = math.sin(pitch)
        g[2] = math.cos(roll)
        g[3] = math.cos(pitch)
        np.multiply(self._g_c, self._g_r, out=self._gg)
        return self.phi


def phi_reference(roll: float, pitch: float, nu: np.ndarray,
                  nu_dot: np.ndarray) -> np.ndarray:
    """Return (4.1) built literally with ``np.kron`` (slow; for tests)."""
    nu = np.asarray(nu, dtype=float)
    g = np.array([math.sin(roll), math.sin(pitch), math.cos(roll), math.cos(pitch)])
    return np.concatenate([np.asarray(nu_dot, dtype=float), nu, np.kron(nu, nu),
                           g, np.kron(g, g)])
