"""
The two faces of every law: one vehicle and a batch.

:class:`ScalarController` and :class:`BatchController` both run the law's one ``step``
function (its :class:`~auv_dive_control.laws.spec.LawSpec`) over their backend and hold
its state value; neither has any arithmetic of its own beyond checking and converting the
inputs.

Scalar: ``step(VehicleState, Reference, dt) -> float`` (pitch torque, N m, FRD, + nose up).
Batch: ``step(eta (6, n), nu (6, n), z_dot (n,), ref, dt, tau_achieved (n,)) -> (n,)``
with one shared reference (floats) or one per vehicle ((n,) arrays).
"""
from __future__ import annotations

import math
from typing import Any, Generic, Mapping, NamedTuple, Protocol, TypeVar

import numpy as np

from auv_dive_control.errors import ParameterError
from auv_dive_control.laws.registry import law_spec, schema, validate
from auv_dive_control.laws.spec import ControllerParams, LawInputs, LawSpec
from auv_dive_control.reference import Reference, ShapedReference
from auv_dive_control.state import VehicleState
from auv_dive_core.backend import SCALAR, ArrayBackend, ArrayNamespace, batch
from auv_dive_core.specialise import specialise

__all__ = ['Controller', 'ControllerSnapshot', 'ScalarController', 'BatchController',
           'make_controller', 'make_batch_controller', 'update_params']

X = TypeVar('X')

#: (z_min, z_max, z_d_shift) of a plain Reference: the LawInputs defaults (no envelope)
_NO_ENVELOPE = (LawInputs._field_defaults['z_min'], LawInputs._field_defaults['z_max'],
                LawInputs._field_defaults['z_d_shift'])


class ControllerSnapshot(NamedTuple, Generic[X]):
    """Everything a controller holds between steps (``get_state``/``set_state``)."""

    law: str
    state: X                     # the law's state value (immutable)
    frozen: bool
    internals: tuple[Any, ...]   # internals of the last step (per-vehicle values)
    n: int | None = None         # vehicles of a batch controller (None: one vehicle)


class Controller(Protocol):
    """What every diving law offers for one vehicle (see doc/controller.md)."""

    params: ControllerParams
    internal_names: tuple[str, ...]

    def step(self, state: VehicleState, ref: Reference | ShapedReference,
             dt: float) -> float: ...

    def reset(self) -> None: ...

    def freeze(self, frozen: bool) -> None: ...

    @property
    def frozen(self) -> bool: ...

    def get_state(self) -> ControllerSnapshot[Any]: ...

    def set_state(self, state: ControllerSnapshot[Any]) -> None: ...

    def internals(self) -> np.ndarray: ...

    def set_params(self, params: ControllerParams) -> None: ...


class _Facade:
    """Lifecycle shared by both faces: params, settings, state, freeze, snapshots."""

    def __init__(self, spec: LawSpec[Any, Any], params: ControllerParams,
                 xp: ArrayNamespace[Any]) -> None:
        self.spec = spec
        self.internal_names = spec.internal_names
        self._index = {name: i for i, name in enumerate(spec.internal_names)}
        self._xp = xp
        self._frozen = False
        self.params = params
        self._bind(spec.settings(params, xp))
        self.reset()

    def _bind(self, settings: Any) -> None:
        """Take new settings, and the law's step specialised for them and the backend.

        ``auv_dive_core.specialise``: the same step, its branches on settings resolved and
        the scalar backend's one-line calls inlined (the same results, bit for bit).
        """
        self._settings = settings
        # LawSpec.step(settings, state, inputs, dt, xp): positions 0 and 4 are fixed
        self._step = specialise(self.spec.step, {0: settings, 4: self._xp})

    @property
    def max_period(self) -> float:
        """Longest control period (s) the law supports with its parameters (inf: any)."""
        fn = self.spec.max_period
        return math.inf if fn is None else float(fn(self._settings))

    def reset(self) -> None:
        """Restart from the law's initial state (estimates, filters); keep ``frozen``."""
        self._state = self.spec.initial(self._settings, self._xp)
        self._last: tuple[Any, ...] = (0.0,) * len(self.internal_names)

    def freeze(self, frozen: bool) -> None:
        """Freeze (True) or resume (False) adaptation and integrators; filters keep running."""
        self._frozen = bool(frozen)

    @property
    def frozen(self) -> bool:
        """Whether adaptation is frozen."""
        return self._frozen

    @property
    def state(self) -> Any:
        """The law's current state value (immutable: read, do not modify its arrays)."""
        return self._state

    def set_params(self, params: ControllerParams) -> None:
        """Apply new gains/options keeping every estimate and filter state."""
        if params.law != self.params.law:
            msg = f'cannot switch law {self.params.law!r} -> {params.law!r} on a live controller'
            raise ValueError(msg)
        settings = self.spec.settings(params, self._xp)
        if self.spec.retune is not None:
            self._state = self.spec.retune(settings, self._state, self._xp)
        self._bind(settings)
        self.params = params

    def get_state(self) -> ControllerSnapshot[Any]:
        """Return everything the controller holds (a value: later steps do not change it)."""
        return ControllerSnapshot(self.params.law, self._state, self._frozen, self._last,
                                  self._xp.n)

    def set_state(self, state: ControllerSnapshot[Any]) -> None:
        """Restore a snapshot from :meth:`get_state` (exact: the same outputs follow)."""
        if not isinstance(state, ControllerSnapshot) or state.law != self.params.law:
            got = state.law if isinstance(state, ControllerSnapshot) else type(state).__name__
            msg = f'set_state needs a snapshot of law {self.params.law!r}, got {got!r}'
            raise ValueError(msg)
        if state.n != self._xp.n:
            msg = (f'set_state: snapshot of {_size(state.n)}, this controller runs '
                   f'{_size(self._xp.n)}')
            raise ValueError(msg)
        if type(state.state) is not type(self._state):
            msg = (f'set_state: state of type {type(state.state).__name__}, law '
                   f'{self.params.law!r} holds {type(self._state).__name__}')
            raise ValueError(msg)
        self._state, self._frozen, self._last = state.state, bool(state.frozen), state.internals


def _size(n: int | None) -> str:
    return 'one vehicle' if n is None else f'a batch of {n}'


class ScalarController(_Facade):
    """One vehicle: the law's step over the scalar backend (Python floats)."""

    def __init__(self, spec: LawSpec[Any, Any], params: ControllerParams) -> None:
        super().__init__(spec, params, SCALAR)

    def step(self, state: VehicleState, ref: Reference | ShapedReference, dt: float) -> float:
        """
        Compute the pitch torque (N m) for ``state`` and advance the law by ``dt`` (s).

        ``ref`` is a :class:`Reference` or the runtime's :class:`ShapedReference` (which
        also carries the depth envelope and the governor's shift to the law).
        """
        nu = np.array(state.nu, dtype=float)              # a copy the law may keep
        eta = state.eta if type(state.eta) is np.ndarray else np.asarray(state.eta, float)
        if nu.shape != (6,) or eta.shape != (6,):
            msg = f'controller input eta and nu must have shape (6,), got {eta.shape}, {nu.shape}'
            raise ValueError(msg)
        el, nl = eta.tolist(), nu.tolist()
        z_dot, dt = float(state.z_dot), float(dt)
        z_d, z_d_dot, z_d_ddot = float(ref.z_d), float(ref.z_d_dot), float(ref.z_d_ddot)
        if not (math.isfinite(sum(el) + sum(nl) + z_dot + z_d + z_d_dot + z_d_ddot + dt)
                and dt > 0.0):
            _reject(state, ref, dt)
        ach = state.tau_achieved
        if type(ref) is ShapedReference:
            shift = float(ref.z_d_shift)
            if not math.isfinite(shift):
                _reject(state, ref, dt)
            z_min, z_max = float(ref.z_min), float(ref.z_max)
        else:
            z_min, z_max, shift = _NO_ENVELOPE
        # tuple.__new__: the NamedTuple without its Python-level __new__ (hot path)
        inputs: LawInputs[float] = tuple.__new__(LawInputs, (
            el[2], el[3], el[4], nl[0], nl[2], nl[4], z_dot, nu, z_d, z_d_dot, z_d_ddot,
            None if ach is None else float(ach), self._frozen, z_min, z_max, shift))
        self._state, tau, self._last = self._step(self._settings, self._state, inputs, dt,
                                                  SCALAR)
        return float(tau)

    def internals(self) -> np.ndarray:
        """Return the internals of the last step, ordered as ``internal_names``."""
        return np.fromiter(self._last, float, len(self._last))   # floats and masks


def _reject(state: VehicleState, ref: Reference | ShapedReference, dt: float) -> None:
    """Raise ValueError naming the first non-finite input (nothing has changed yet)."""
    fields: dict[str, Any] = {'eta': state.eta, 'nu': state.nu, 'z_dot': state.z_dot,
                              'z_d': ref.z_d, 'z_d_dot': ref.z_d_dot,
                              'z_d_ddot': ref.z_d_ddot, 'dt': dt}
    if type(ref) is ShapedReference:
        fields['z_d_shift'] = ref.z_d_shift
    for name, value in fields.items():
        if not np.all(np.isfinite(value)):
            msg = f'controller input {name} is not finite: {value}'
            raise ValueError(msg)
    msg = f'controller dt must be > 0 s, got {dt}'
    raise ValueError(msg)


class BatchController(_Facade):
    """``n`` vehicles sharing one set of params: the law's step over the batch backend."""

    def __init__(self, spec: LawSpec[Any, Any], params: ControllerParams, n: int) -> None:
        xp: ArrayBackend = batch(n)
        self.n: int = xp.n
        super().__init__(spec, params, xp)

    def step(self, eta: np.ndarray, nu: np.ndarray, z_dot: np.ndarray,
             ref: Reference | ShapedReference, dt: float,
             tau_achieved: np.ndarray | None = None) -> np.ndarray:
        """Pitch torques (n,) N m for the n states; advance every vehicle's law by dt."""
        n = self.n
        eta = np.array(eta, dtype=float)
        nu = np.array(nu, dtype=float)
        z_dot = np.array(z_dot, dtype=float)
        if eta.shape != (6, n) or nu.shape != (6, n) or z_dot.shape != (n,):
            msg = (f'batch of {n}: eta and nu must be (6, {n}), z_dot ({n},); got '
                   f'{eta.shape}, {nu.shape}, {z_dot.shape}')
            raise ValueError(msg)
        xp = self._xp
        z_d, z_d_dot, z_d_ddot = (xp.scalar(ref.z_d), xp.scalar(ref.z_d_dot),
                                  xp.scalar(ref.z_d_ddot))
        dt = float(dt)
        _check_finite_batch(eta, nu, z_dot, z_d, z_d_dot, z_d_ddot, dt)
        ach = None if tau_achieved is None else xp.scalar(tau_achieved)
        if type(ref) is ShapedReference:
            shift = xp.scalar(ref.z_d_shift)
            if not math.isfinite(float(shift.sum())):
                bad = int(np.argwhere(~np.isfinite(shift))[0, 0])
                msg = f'controller input z_d_shift is not finite (first at index ({bad},))'
                raise ValueError(msg)
            inputs = LawInputs(eta[2], eta[3], eta[4], nu[0], nu[2], nu[4], z_dot, nu, z_d,
                               z_d_dot, z_d_ddot, ach, self._frozen, _bound(xp, ref.z_min),
                               _bound(xp, ref.z_max), shift)
        else:
            inputs = LawInputs(eta[2], eta[3], eta[4], nu[0], nu[2], nu[4], z_dot, nu, z_d,
                               z_d_dot, z_d_ddot, ach, self._frozen)
        self._state, tau, self._last = self._step(self._settings, self._state, inputs, dt,
                                                  xp)
        return np.array(np.broadcast_to(tau, (n,)), dtype=float)

    def internals(self) -> np.ndarray:
        """Return a copy of the last step's internals, (len(internal_names), n)."""
        out = np.empty((len(self._last), self.n))
        for i, v in enumerate(self._last):
            out[i] = v                                  # broadcasts floats, casts masks
        return out

    def internal(self, name: str) -> np.ndarray:
        """Return a copy of the last step's internal ``name``, (n,)."""
        i = self._index.get(name)
        if i is None:
            msg = f'law {self.params.law!r} has no internal {name!r} (has {self.internal_names})'
            raise KeyError(msg)
        out = np.empty(self.n)
        out[...] = self._last[i]                        # broadcasts floats, casts masks
        return out


def _bound(xp: ArrayNamespace[Any], value: Any) -> float | np.ndarray:
    """Return an envelope bound: a float shared by the batch, or one per vehicle ((n,))."""
    return float(value) if np.ndim(value) == 0 else xp.scalar(value)


def _check_finite_batch(eta: np.ndarray, nu: np.ndarray, z_dot: np.ndarray, z_d: np.ndarray,
                        z_d_dot: np.ndarray, z_d_ddot: np.ndarray, dt: float) -> None:
    """Raise ValueError naming the first non-finite input and vehicle (before any update)."""
    total = (float(eta.sum()) + float(nu.sum()) + float(z_dot.sum()) + float(z_d.sum())
             + float(z_d_dot.sum()) + float(z_d_ddot.sum()) + dt)
    if math.isfinite(total) and dt > 0.0:
        return
    fields = {'eta': eta, 'nu': nu, 'z_dot': z_dot, 'z_d': z_d, 'z_d_dot': z_d_dot,
              'z_d_ddot': z_d_ddot}
    for name, value in fields.items():
        bad = np.argwhere(~np.isfinite(value))
        if bad.size:
            msg = (f'controller input {name} is not finite (first at index '
                   f'{tuple(int(i) for i in bad[0])})')
            raise ValueError(msg)
    msg = f'controller dt must be > 0 s, got {dt}'
    raise ValueError(msg)


def _params(params: ControllerParams | Mapping[str, Any]) -> ControllerParams:
    return params if isinstance(params, ControllerParams) else validate(params)


def make_controller(params: ControllerParams | Mapping[str, Any]) -> ScalarController:
    """Build the law named by ``params['law']`` for one vehicle (a dict is validated first)."""
    p = _params(params)
    return ScalarController(law_spec(p.law), p)


def make_batch_controller(params: ControllerParams | Mapping[str, Any],
                          n: int) -> BatchController:
    """Build the law named by ``params['law']`` for ``n`` vehicles sharing its params."""
    p = _params(params)
    return BatchController(law_spec(p.law), p, n)


def update_params(controller: Controller | BatchController, changes: Mapping[str, Any],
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
