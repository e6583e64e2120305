"""Controller factory and live parameter updates."""
from __future__ import annotations

from typing import Any, Mapping, Protocol

import numpy as np

from auv_dive_control.backstepping import AdaptiveBackstepping
from auv_dive_control.nominal import NominalBackstepping
from auv_dive_control.params import ControllerParams, ParameterError, schema, validate
from auv_dive_control.pid import PidAutopilot
from auv_dive_control.reference import Reference
from auv_dive_control.state import VehicleState

__all__ = ['Controller', 'make_controller', 'update_params']


class Controller(Protocol):
    """What every diving law offers (see doc/design.md)."""

    params: ControllerParams
    internal_names: tuple[str, ...]

    def step(self, state: VehicleState, ref: Reference, dt: float) -> float: ...

    def reset(self) -> None: ...

    def freeze(self, frozen: bool) -> None: ...

    def get_state(self) -> dict: ...

    def set_state(self, state: dict) -> None: ...

    def internals(self) -> np.ndarray: ...

    def set_params(self, params: ControllerParams) -> None: ...


def make_controller(params: ControllerParams | Mapping[str, Any]) -> Controller:
    """Build the law named by ``params['law']`` (a dict is validated first)."""
    if not isinstance(params, ControllerParams):
        params = validate(params)
    if params.law in ('paper', 'robust'):
        return AdaptiveBackstepping(params)
    if params.law == 'backstepping':
        return NominalBackstepping(params)
    return PidAutopilot(params)


def update_params(controller: Controller, changes: Mapping[str, Any],
                  strict_types: bool = False) -> ControllerParams:
    """
    Apply a live parameter update (e.g. gains) keeping every estimate and filter.

    ``changes`` holds only the parameters to change (dotted names). The merged set is
    validated first, so a rejected update leaves the controller untouched.

    Raises
    ------
    ParameterError
        invalid value, or a read-only parameter (``law``) changed.

    """
    law = controller.params.law
    read_only = {s.name for s in schema(law) if s.read_only}
    for name in changes:
        if name in read_only and changes[name] != law:
            msg = f'{name} is read-only on a running controller (is {law!r})'
            raise ParameterError(msg)
    merged = controller.params.as_dict()
    merged.update(changes)
    new = validate(merged, strict_types=strict_types)
    controller.set_params(new)
    return new
