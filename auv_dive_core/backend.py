"""
Array backends: the elementary operations the laws and vehicle models are written in.

A law or a model is written once against a backend ``xp`` (in the spirit of the Python
array API standard) and runs on either

* :data:`SCALAR`: one vehicle, every per-vehicle quantity a Python ``float`` (vectors such
  as the NN weights are 1-D numpy arrays). This is the fast path for one vehicle: Python
  float arithmetic costs tens of nanoseconds where a numpy call on a 0-d array costs about
  a microsecond.
* :func:`batch` ``(n)``: ``n`` vehicles at once, every per-vehicle scalar an ``(n,)``
  array and every per-vehicle vector ``(k, n)`` (a trailing batch axis).

The code then stays branch-free: a decision per vehicle is ``xp.where(mask, a, b)``, never
an ``if`` on a value. Results of the two backends agree to rounding (``math`` against
``numpy`` elementary functions, a few ulp); :meth:`ArrayBackend.dot` sums in a fixed
pairwise order, so a vehicle's result does not depend on the size or composition of its
batch.

Values passed into the scalar backend must be Python floats (``float(x)``): a numpy
scalar would silently make every following operation about three times slower.
"""
from __future__ import annotations

import math
from typing import Any, Union

import numpy as np

__all__ = ['Backend', 'ScalarBackend', 'ArrayBackend', 'SCALAR', 'batch', 'Num']

#: a per-vehicle quantity: a float (scalar backend) or an (n,) array (batch backend)
Num = Union[float, np.ndarray]


class ScalarBackend:
    """One vehicle: per-vehicle values are Python floats, vectors 1-D arrays."""

    n: int | None = None
    name = 'scalar'
    tanh = staticmethod(math.tanh)
    sqrt = staticmethod(math.sqrt)
    exp = staticmethod(math.exp)
    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    isfinite = staticmethod(math.isfinite)

    @staticmethod
    def where(cond: Any, a: Any, b: Any) -> Any:
        """``a`` where ``cond`` else ``b`` (both are evaluated)."""
        return a if cond else b

    @staticmethod
    def clip(x: float, lo: float, hi: float) -> float:
        """Clip ``x`` to ``[lo, hi]``; NaN passes through."""
        return lo if x < lo else (hi if x > hi else x)

    @staticmethod
    def minimum(a: float, b: float) -> float:
        """Smaller of ``a`` and ``b``."""
        return a if a < b else b

    @staticmethod
    def maximum(a: float, b: float) -> float:
        """Larger of ``a`` and ``b``."""
        return a if a > b else b

    @staticmethod
    def any(mask: Any) -> bool:
        """Whether the (per-vehicle) condition holds for any vehicle."""
        return bool(mask)

    @staticmethod
    def all(mask: Any) -> bool:
        """Whether the (per-vehicle) condition holds for every vehicle."""
        return bool(mask)

    @staticmethod
    def dot(w: np.ndarray, v: np.ndarray) -> float:
        """``w^T v`` over the leading axis: (k,), (k,) -> float."""
        return float(w @ v)

    @staticmethod
    def full(value: float, k: int | None = None) -> Any:
        """A per-vehicle scalar (``k`` None: a float) or a (k,) vector filled with ``value``."""
        return float(value) if k is None else np.full(k, float(value))

    @staticmethod
    def outer(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """``a b^T``: (k,), (m,) -> (k, m)."""
        out: np.ndarray = np.multiply.outer(a, b)
        return out

    @staticmethod
    def matvec(m: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``m v``: (k, m), (m,) -> (k,)."""
        out: np.ndarray = m @ v
        return out

    @staticmethod
    def scalar(x: Any) -> float:
        """Coerce an input to the per-vehicle scalar type (a Python float)."""
        return float(x)


class ArrayBackend:
    """``n`` vehicles: per-vehicle values (n,) arrays, vectors (k, n) arrays."""

    name = 'batch'
    tanh = staticmethod(np.tanh)
    sqrt = staticmethod(np.sqrt)
    exp = staticmethod(np.exp)
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    isfinite = staticmethod(np.isfinite)
    where = staticmethod(np.where)
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)

    def __init__(self, n: int) -> None:
        if int(n) < 1:
            msg = f'a batch needs n >= 1 vehicles, got {n}'
            raise ValueError(msg)
        self.n = int(n)

    @staticmethod
    def clip(x: Any, lo: Any, hi: Any) -> Any:
        """Clip element-wise to ``[lo, hi]``; NaN passes through."""
        return np.minimum(np.maximum(x, lo), hi)

    @staticmethod
    def any(mask: Any) -> bool:
        """Whether the condition holds for any vehicle."""
        return bool(np.any(mask))

    @staticmethod
    def all(mask: Any) -> bool:
        """Whether the condition holds for every vehicle."""
        return bool(np.all(mask))

    @staticmethod
    def dot(w: np.ndarray, v: np.ndarray) -> np.ndarray:
        """
        Column-wise ``w^T v``: (k, n), (k, n) -> (n,), summed in a fixed pairwise order.

        numpy's own reduction picks its order from the shape (n = 1, 2 or 40 give
        different roundings); this tree of element-wise adds does not.
        """
        a = w * v
        while a.shape[0] > 1:
            h = a.shape[0] // 2
            s = a[:h] + a[h:2 * h]
            if a.shape[0] % 2:
                s[0] += a[2 * h]
            a = s
        out: np.ndarray = a[0]
        return out

    def full(self, value: float, k: int | None = None) -> np.ndarray:
        """A per-vehicle (n,) or (k, n) array filled with ``value``."""
        shape = (self.n,) if k is None else (k, self.n)
        return np.full(shape, float(value))

    @staticmethod
    def outer(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Per-vehicle ``a b^T``: (k, n), (m, n) -> (k, m, n)."""
        out: np.ndarray = a[:, None, :] * b[None, :, :]
        return out

    @staticmethod
    def matvec(m: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Per-vehicle ``m v``: (k, m, n), (m, n) -> (k, n)."""
        out: np.ndarray = np.einsum('ijn,jn->in', m, v)
        return out

    def scalar(self, x: Any) -> np.ndarray:
        """Coerce an input to a per-vehicle (n,) float array (broadcasting a float)."""
        return np.broadcast_to(np.asarray(x, dtype=float), (self.n,)).copy()


Backend = Union[ScalarBackend, ArrayBackend]

#: the one-vehicle backend
SCALAR = ScalarBackend()


def batch(n: int) -> ArrayBackend:
    """Return the backend for ``n`` vehicles stepped together."""
    return ArrayBackend(n)
