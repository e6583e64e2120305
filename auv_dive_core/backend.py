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

Typing: :class:`ArrayNamespace` ``[V]`` is the protocol both backends satisfy, with ``V``
the per-vehicle value type (``float`` for :data:`SCALAR`, ``np.ndarray`` for a batch); a
function written as ``def f(x: V, xp: ArrayNamespace[V]) -> V`` is type-checked by mypy
once for each backend. A per-vehicle condition (mask) is a ``V`` too (``bool`` is a
``float`` to the type checker), or a plain ``bool`` shared by every vehicle.

Values passed into the scalar backend must be Python floats (``float(x)``): a numpy
scalar would silently make every following operation about three times slower.
"""
from __future__ import annotations

import builtins
import math
import operator
from operator import mul
from typing import TYPE_CHECKING, Any, Protocol, Sequence, TypeVar, Union

import numpy as np

__all__ = ['Backend', 'ScalarBackend', 'ArrayBackend', 'ArrayNamespace', 'SCALAR', 'batch',
           'Num', 'V']

#: a per-vehicle quantity: a float (scalar backend) or an (n,) array (batch backend)
Num = Union[float, np.ndarray]

#: the per-vehicle value type of one backend (float for SCALAR, np.ndarray for a batch)
V = TypeVar('V', float, np.ndarray)


class ArrayNamespace(Protocol[V]):
    """The operations a law may use; ``V`` is the backend's per-vehicle value type."""

    @property
    def n(self) -> int | None:
        """Vehicles in the batch (None: the scalar backend)."""

    @property
    def name(self) -> str:
        """``'scalar'`` or ``'batch'``."""

    def tanh(self, x: V, /) -> V:
        """Element-wise tanh."""

    def sqrt(self, x: V, /) -> V:
        """Element-wise square root."""

    def exp(self, x: V, /) -> V:
        """Element-wise exponential."""

    def sin(self, x: V, /) -> V:
        """Element-wise sine."""

    def cos(self, x: V, /) -> V:
        """Element-wise cosine."""

    def abs(self, x: V, /) -> V:
        """Element-wise absolute value."""

    def where(self, cond: V | bool, a: V | float, b: V | float, /) -> V:
        """Return ``a`` where ``cond`` else ``b`` (a float is shared by every vehicle)."""

    def clip(self, x: V, lo: V | float, hi: V | float, /) -> V:
        """Clip to ``[lo, hi]`` (``lo <= hi``, floats or per-vehicle); NaN passes through."""

    def minimum(self, a: V, b: V | float, /) -> V:
        """Element-wise minimum."""

    def maximum(self, a: V, b: V | float, /) -> V:
        """Element-wise maximum."""

    def logical_and(self, a: V | bool, b: V | bool, /) -> V | bool:
        """Per-vehicle ``a and b``."""

    def logical_or(self, a: V | bool, b: V | bool, c: V | bool = False, /) -> V | bool:
        """Per-vehicle ``a or b or c`` (two or three conditions: one call)."""

    def logical_not(self, a: V | bool, /) -> V | bool:
        """Per-vehicle ``not a``."""

    def any(self, mask: V | bool, /) -> bool:
        """Whether the condition holds for any vehicle."""

    def all(self, mask: V | bool, /) -> bool:
        """Whether the condition holds for every vehicle."""

    def dot(self, w: np.ndarray, v: np.ndarray, /) -> V:
        """``w^T v`` over the leading axis of two per-vehicle vectors."""

    def coeffs(self, w: np.ndarray, /) -> Any:
        """Weights (k,) / (k, n) prepared for :meth:`lincomb` (a list of floats / the array)."""

    def lincomb(self, w: Any, values: Sequence[V], /) -> V:
        """``sum_i w[i] values[i]``: weights from :meth:`coeffs`, k per-vehicle scalars."""

    def full(self, value: float, /) -> V:
        """Return a per-vehicle scalar filled with ``value``."""

    def full_vector(self, value: float, k: int, /) -> np.ndarray:
        """Return a per-vehicle (k,) / (k, n) vector filled with ``value``."""

    def outer(self, a: np.ndarray, b: np.ndarray, /) -> np.ndarray:
        """Per-vehicle ``a b^T``."""

    def matvec(self, m: np.ndarray, v: np.ndarray, /) -> np.ndarray:
        """Per-vehicle ``m v``."""

    def kron(self, a: np.ndarray, b: np.ndarray, /) -> np.ndarray:
        """Per-vehicle Kronecker product of two vectors (``np.kron`` order)."""

    def stack(self, values: Sequence[V], /) -> np.ndarray:
        """Return a per-vehicle vector of per-vehicle scalars."""

    def prepend(self, head: Sequence[V | float], v: np.ndarray, /) -> np.ndarray:
        """Return the per-vehicle vector ``[head; v]``: per-vehicle scalars before a vector."""

    def entries(self, v: np.ndarray, idx: Sequence[int], /) -> list[V]:
        """Entries ``idx`` of a per-vehicle vector, as per-vehicle scalars."""

    def scalar(self, x: Any, /) -> V:
        """Coerce an input to the per-vehicle scalar type."""

    def vector(self, x: Any, k: int, /) -> np.ndarray:
        """Coerce an input to a fresh per-vehicle (k,) / (k, n) vector."""


class ScalarBackend:
    """One vehicle: per-vehicle values are Python floats, vectors 1-D arrays."""

    n: int | None = None
    name = 'scalar'
    #: the one-line methods as expressions, for :func:`auv_dive_core.specialise.specialise`
    #: (each the method's own return expression; test_specialise checks they agree)
    inline_templates: dict[str, str] = {
        'where': 'lambda cond, a, b: a if cond else b',
        'clip': 'lambda x, lo, hi: lo if x < lo else (hi if x > hi else x)',
        'minimum': 'lambda a, b: a if a < b else b',
        'maximum': 'lambda a, b: a if a > b else b',
        'logical_and': 'lambda a, b: True if a and b else False',
        'logical_or': 'lambda a, b, c=False: True if a or b or c else False',
        'logical_not': 'lambda a: not a',
        'any': 'lambda a: True if a else False',
        'all': 'lambda a: True if a else False',
    }
    tanh = staticmethod(math.tanh)
    sqrt = staticmethod(math.sqrt)
    exp = staticmethod(math.exp)
    sin = staticmethod(math.sin)
    cos = staticmethod(math.cos)
    abs = staticmethod(builtins.abs)
    isfinite = staticmethod(math.isfinite)

    @staticmethod
    def where(cond: Any, a: Any, b: Any) -> Any:
        """Return ``a`` where ``cond`` else ``b`` (both are evaluated)."""
        return a if cond else b

    @staticmethod
    def clip(x: float, lo: float, hi: float) -> float:
        """Clip ``x`` to ``[lo, hi]`` (``lo <= hi``); NaN passes through."""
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
    def logical_and(a: Any, b: Any) -> bool:
        """Return ``a and b`` of two conditions (a bool; no call to ``bool``)."""
        return True if a and b else False

    @staticmethod
    def logical_or(a: Any, b: Any, c: Any = False) -> bool:
        """Return ``a or b or c`` of two or three conditions (a bool; no call to ``bool``)."""
        return True if a or b or c else False

    # ``not a`` and ``bool(mask)`` (one vehicle: any = all = the condition), as builtins:
    # a C call costs about half of a Python one on the hot path
    logical_not = staticmethod(operator.not_)
    any = staticmethod(bool)
    all = staticmethod(bool)

    @staticmethod
    def dot(w: np.ndarray, v: np.ndarray) -> float:
        """``w^T v`` over the leading axis: (k,), (k,) -> float."""
        return float(w.dot(v))          # the method: the BLAS sum of np.dot and @, faster

    @staticmethod
    def coeffs(w: np.ndarray) -> list[float]:
        """(k,) weights as a list of Python floats (for :meth:`lincomb`)."""
        out: list[float] = w.tolist()
        return out

    @staticmethod
    def lincomb(w: list[float], values: Sequence[float]) -> float:
        """``sum_i w[i] values[i]`` of k weights (:meth:`coeffs`) and k floats, in order."""
        return float(sum(map(mul, w, values)))

    @staticmethod
    def full(value: float, k: int | None = None) -> Any:
        """Return a per-vehicle scalar (``k`` None: a float) or (k,) vector of ``value``."""
        return float(value) if k is None else np.full(k, float(value))

    @staticmethod
    def full_vector(value: float, k: int) -> np.ndarray:
        """Return a (k,) vector filled with ``value``."""
        return np.full(k, float(value))

    @staticmethod
    def outer(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Return ``a b^T``: (k,), (m,) -> (k, m)."""
        out: np.ndarray = a[:, None] * b          # faster than np.multiply.outer, same values
        return out

    @staticmethod
    def matvec(m: np.ndarray, v: np.ndarray) -> np.ndarray:
        """``m v``: (k, m), (m,) -> (k,)."""
        out: np.ndarray = m.dot(v)
        return out

    @staticmethod
    def kron(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Kronecker product of two vectors: (k,), (m,) -> (k m,) (``np.kron`` order)."""
        out: np.ndarray = np.multiply.outer(a, b).reshape(-1)
        return out

    @staticmethod
    def stack(values: Sequence[float]) -> np.ndarray:
        """Return a vector of per-vehicle scalars: k floats -> (k,)."""
        return np.array(values, dtype=float)

    @staticmethod
    def prepend(head: Sequence[float], v: np.ndarray) -> np.ndarray:
        """Return ``[head; v]``: m floats before a (k,) vector -> a new (m + k,) vector."""
        m = len(head)
        out = np.empty(m + v.shape[0])      # assignments: half a concatenate's cost
        for i, x in enumerate(head):
            out[i] = x
        out[m:] = v
        return out

    @staticmethod
    def entries(v: np.ndarray, idx: Sequence[int]) -> list[float]:
        """Entries ``idx`` of a vector as Python floats."""
        out: list[float] = v.take(idx).tolist()
        return out

    @staticmethod
    def scalar(x: Any) -> float:
        """Coerce an input to the per-vehicle scalar type (a Python float)."""
        return float(x)

    @staticmethod
    def vector(x: Any, k: int) -> np.ndarray:
        """Return the input as a fresh (k,) float array (a copy)."""
        out = np.array(x, dtype=float)
        if out.shape != (k,):
            msg = f'expected a vector of shape ({k},), got {out.shape}'
            raise ValueError(msg)
        return out


class ArrayBackend:
    """``n`` vehicles: per-vehicle values (n,) arrays, vectors (k, n) arrays."""

    name = 'batch'
    isfinite = staticmethod(np.isfinite)

    def __init__(self, n: int) -> None:
        if int(n) < 1:
            msg = f'a batch needs n >= 1 vehicles, got {n}'
            raise ValueError(msg)
        self.n = int(n)

    # Typed wrappers (a ufunc does not satisfy the protocol for mypy); the call costs
    # about 0.1 us, nothing against the array work of a batch.
    @staticmethod
    def tanh(x: np.ndarray) -> np.ndarray:
        """Element-wise tanh."""
        return np.asarray(np.tanh(x))

    @staticmethod
    def sqrt(x: np.ndarray) -> np.ndarray:
        """Element-wise square root."""
        return np.asarray(np.sqrt(x))

    @staticmethod
    def exp(x: np.ndarray) -> np.ndarray:
        """Element-wise exponential."""
        return np.asarray(np.exp(x))

    @staticmethod
    def sin(x: np.ndarray) -> np.ndarray:
        """Element-wise sine."""
        return np.asarray(np.sin(x))

    @staticmethod
    def cos(x: np.ndarray) -> np.ndarray:
        """Element-wise cosine."""
        return np.asarray(np.cos(x))

    @staticmethod
    def abs(x: np.ndarray) -> np.ndarray:
        """Element-wise absolute value."""
        return np.asarray(np.abs(x))

    @staticmethod
    def where(cond: Any, a: Any, b: Any) -> Any:
        """Return ``a`` where ``cond`` else ``b``, element-wise (``np.where``)."""
        return np.where(cond, a, b)

    @staticmethod
    def minimum(a: Any, b: Any) -> Any:
        """Element-wise minimum."""
        return np.minimum(a, b)

    @staticmethod
    def maximum(a: Any, b: Any) -> Any:
        """Element-wise maximum."""
        return np.maximum(a, b)

    @staticmethod
    def logical_and(a: Any, b: Any) -> Any:
        """Element-wise ``a and b``."""
        return np.logical_and(a, b)

    @staticmethod
    def logical_or(a: Any, b: Any, c: Any = False) -> Any:
        """Element-wise ``a or b or c`` (two or three conditions)."""
        out = np.logical_or(a, b)
        return out if c is False else np.logical_or(out, c)

    @staticmethod
    def logical_not(a: Any) -> Any:
        """Element-wise ``not a``."""
        return np.logical_not(a)

    @staticmethod
    def clip(x: Any, lo: Any, hi: Any) -> Any:
        """Clip element-wise to ``[lo, hi]`` (``lo <= hi``, floats or (n,)); NaN passes through."""
        return np.minimum(np.maximum(x, lo), hi)

    @staticmethod
    def any(mask: Any) -> bool:
        """Whether the condition holds for any vehicle."""
        return bool(mask.any()) if type(mask) is np.ndarray else bool(np.any(mask))

    @staticmethod
    def all(mask: Any) -> bool:
        """Whether the condition holds for every vehicle."""
        return bool(mask.all()) if type(mask) is np.ndarray else bool(np.all(mask))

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

    @staticmethod
    def coeffs(w: np.ndarray) -> np.ndarray:
        """(k, n) weights for :meth:`lincomb` (the array itself)."""
        return w

    def lincomb(self, w: np.ndarray, values: Sequence[Any]) -> np.ndarray:
        """``sum_i w[i] values[i]``: (k, n) weights, k (n,) arrays (fixed pairwise order)."""
        return self.dot(w, self.stack(values))

    def full(self, value: float, k: int | None = None) -> np.ndarray:
        """Return a per-vehicle (n,) or (k, n) array filled with ``value``."""
        shape = (self.n,) if k is None else (k, self.n)
        return np.full(shape, float(value))

    def full_vector(self, value: float, k: int) -> np.ndarray:
        """Return a per-vehicle (k, n) array filled with ``value``."""
        return np.full((k, self.n), float(value))

    @staticmethod
    def outer(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Per-vehicle ``a b^T``: (k, n), (m, n) -> (k, m, n)."""
        out: np.ndarray = a[:, None, :] * b[None, :, :]
        return out

    @staticmethod
    def matvec(m: np.ndarray, v: np.ndarray) -> np.ndarray:
        """Per-vehicle ``m v``: (k, m, n), (m, n) -> (k, n), in a fixed pairwise order.

        ``einsum`` picks its summation order from the shape, so a vehicle's result would
        depend on the size of its batch; this tree of element-wise adds does not.
        """
        a = m * v[None, :, :]
        while a.shape[1] > 1:
            h = a.shape[1] // 2
            s = a[:, :h] + a[:, h:2 * h]
            if a.shape[1] % 2:
                s[:, 0] += a[:, 2 * h]
            a = s
        out: np.ndarray = a[:, 0]
        return out

    @staticmethod
    def kron(a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Per-vehicle Kronecker product: (k, n), (m, n) -> (k m, n) (``np.kron`` order)."""
        out: np.ndarray = (a[:, None, :] * b[None, :, :]).reshape(-1, a.shape[-1])
        return out

    def stack(self, values: Sequence[Any]) -> np.ndarray:
        """Return a vector of per-vehicle scalars: k (n,) arrays (or floats) -> (k, n)."""
        return np.stack([np.broadcast_to(np.asarray(v, dtype=float), (self.n,))
                         for v in values])

    def prepend(self, head: Sequence[Any], v: np.ndarray) -> np.ndarray:
        """Return ``[head; v]``: m (n,) arrays (or floats) before a (k, n) vector -> (m + k, n)."""
        m = len(head)
        out = np.empty((m + v.shape[0], self.n))
        for i, x in enumerate(head):
            out[i] = x
        out[m:] = v
        return out

    @staticmethod
    def entries(v: np.ndarray, idx: Sequence[int]) -> list[np.ndarray]:
        """Entries ``idx`` of a per-vehicle (k, n) vector as (n,) rows."""
        return list(v[list(idx)])

    def scalar(self, x: Any) -> np.ndarray:
        """Coerce an input to a fresh per-vehicle (n,) float array (broadcasting a float)."""
        if isinstance(x, (float, int)):
            return np.full(self.n, float(x))
        out = np.array(x, dtype=float)
        if out.shape != (self.n,):
            out = np.broadcast_to(out, (self.n,)).copy()
        return out

    def vector(self, x: Any, k: int) -> np.ndarray:
        """Coerce an input to a fresh per-vehicle (k, n) float array (a copy)."""
        out = np.array(x, dtype=float)
        if out.shape != (k, self.n):
            msg = f'expected an array of shape ({k}, {self.n}), got {out.shape}'
            raise ValueError(msg)
        return out


Backend = Union[ScalarBackend, ArrayBackend]

#: the one-vehicle backend
SCALAR = ScalarBackend()


def batch(n: int) -> ArrayBackend:
    """Return the backend for ``n`` vehicles stepped together."""
    return ArrayBackend(n)


def _conforms(scalar: ArrayNamespace[float], vector: ArrayNamespace[np.ndarray]) -> None:
    """Never called: lets mypy check that both backends satisfy :class:`ArrayNamespace`."""


if TYPE_CHECKING:  # a static check only
    _conforms(SCALAR, batch(1))
