"""Test helpers for single-step oracles of the laws: read internals, set state fields."""
from __future__ import annotations

from typing import Any


def ints(c: Any) -> dict[str, float]:
    """The controller's internals by name."""
    return dict(zip(c.internal_names, c.internals().tolist()))


def set_fields(c: Any, **fields: Any) -> None:
    """Replace fields of the law's state (a value) through the public snapshot."""
    snap = c.get_state()
    c.set_state(snap._replace(state=snap.state._replace(**fields)))


def set_kin(c: Any, **fields: Any) -> None:
    """Replace fields of the law's kinematic (first two steps) state."""
    set_fields(c, kin=c.state.kin._replace(**fields))


def clip(x: float, lo: float, hi: float) -> float:
    """x clipped to [lo, hi]."""
    return max(lo, min(hi, x))
