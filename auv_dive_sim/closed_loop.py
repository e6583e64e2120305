"""
The one headless closed loop: a controller around a :class:`~auv_dive_sim.plant.Plant`.

Lockstep structure (what a DDS lockstep run reproduces): at each control instant
``t_k = k T_c`` the loop takes ``plant.measure()``, converts it to the controller's state
(:func:`measurement_to_state`: velocity over ground, achieved torque), asks the
controller for a command, hands the period to an optional observer, then holds the
torque over ``plant.step(T_c, ActuatorCommand(pitch_torque=tau, speed=u0))``.

One loop serves one vehicle and a batch (:func:`run_closed_loop`,
:func:`run_closed_loop_batch`): the plant's backend decides whether every per-vehicle
value is a float or an (n,) array; stopping is per vehicle (a stopped vehicle of a batch
gets finite stand-in inputs and zero torque, and the others run on untouched). Users:
the scenario runner (:func:`auv_dive_sim.scenario.run_scenario`), the campaign run
functions (``auv_dive_campaign.closed_loop`` / ``batched``) and the headless bag writer
(through the ``observer`` hook).

Controllers
-----------
One vehicle: the controller runtime, ``auv_dive_control.runtime.ControllerRuntime``
(``ControllerRuntime.headless(law, rate_hz, reference=...)``), or any object with
``internal_names`` and ``control(state: VehicleState) -> output`` where ``output`` has
``tau`` (N m), ``ref`` (:class:`Reference`), ``internals`` (array aligned with
``internal_names``) and ``safe``; :class:`LawController` is a bare law behind that
interface (no supervisor: the campaigns' one-at-a-time runs). A batch: :class:`LawBatch`
(batch laws of ``make_batch_controller(params, n)``, one per group of vehicles sharing a
controller file, plus the shared reference; no supervisor).

Observer hook
-------------
``observer(period: Period)`` is called once per control period, after the controller
and before the plant step, with the period index ``k``, the measurement at ``t_k``, the
state the controller saw, its output (command, reference, internals, safe), the plant
truth (``plant.truth()`` at ``t_k``; None when ``truth=False``) and the plant. The
headless bag writer writes its messages there; its own ``to_state`` (e.g. through the
odometry message) replaces :func:`measurement_to_state`.

Stopping
--------
A vehicle stops at ``t_k`` when its command is non-finite, its ``|e_z|`` exceeds
``stop_error`` or its measured pose is non-finite (the row of ``t_k`` is logged), or at
``plant.t`` after a step when its state turned non-finite; ``meta['stopped_at']`` is that
time (None when it ran to the end).
"""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from typing import Any, NamedTuple, Protocol

import numpy as np

from auv_dive_control.reference import Reference
from auv_dive_control.runlog import COLUMNS, RunLog
from auv_dive_control.runtime import RUNTIME_INTERNALS, ControlOutput
from auv_dive_control.state import VehicleState
from auv_dive_sim.frames import body_velocity_over_ground
from auv_dive_sim.plant import ActuatorCommand, Measurement, Plant

__all__ = ['BatchOutput', 'BatchState', 'LawBatch', 'LawController', 'Period', 'RUNTIME_PREFIX',
           'measurement_to_state', 'measured_state', 'run_closed_loop',
           'run_closed_loop_batch', 'state_function']

#: the controller runtime's internals start with these (then the law's own)
RUNTIME_PREFIX: tuple[str, ...] = RUNTIME_INTERNALS
#: run-log columns taken from the controller's internals
_FROM_INTERNALS = ('theta_d', 'q_d', 'e_theta', 'e_q', 'saturated')
#: run-log columns that are the same for every vehicle of a batch
_SHARED = ('t', 'z_d', 'z_d_dot')


class BatchOutput(NamedTuple):
    """
    What :class:`LawBatch` returns for one batch state (the runtime's output fields).

    ``tau`` pitch torque commands (n,) N m, ``ref`` the shared reference, ``internals`` the
    :class:`LawBatch` itself (read by name with :meth:`LawBatch.internal_into`), ``safe``
    (n,) bools (always False: the batch laws have no supervisor).
    """

    tau: Any
    ref: Reference
    internals: Any
    safe: Any


class Controller(Protocol):
    """One-vehicle controller: ``auv_dive_control.runtime.ControllerRuntime``'s interface."""

    @property
    def internal_names(self) -> tuple[str, ...]:
        """Names of ``control(...).internals``."""

    def control(self, state: VehicleState) -> Any:
        """Step once on a new state; return an output with tau, ref, internals, safe."""


class BatchState(NamedTuple):
    """The controller state of a batch: ``t`` s, eta/nu (6, n), z_dot and tau (n,)."""

    t: float
    eta: np.ndarray
    nu: np.ndarray
    z_dot: np.ndarray
    tau_achieved: np.ndarray


class Period(NamedTuple):
    """What the observer gets each control period (see the module docstring)."""

    k: int
    measurement: Measurement
    state: Any
    output: Any
    truth: dict[str, Any] | None
    plant: Plant


Observer = Callable[[Period], None]


def measurement_to_state(meas: Measurement) -> VehicleState | BatchState:
    """
    Convert a :class:`~auv_dive_sim.plant.Measurement` to the controller's VehicleState.

    The body velocity is the velocity over ground, as a navigation filter (and the
    simulator's ``odom`` twist) reports it: it carries the exogenous depth rate dfz,
    so ``(R nu)_z = z_dot``. The headless loop and the DDS loop thus feed the law the
    same state. A batch measurement gives a :class:`BatchState`.
    """
    eta = np.asarray(meas.eta, dtype=float)
    nu = body_velocity_over_ground(eta, meas.nu, meas.z_dot)
    if type(meas.z_dot) is float or np.ndim(meas.z_dot) == 0:     # (one vehicle: a float)
        return VehicleState(float(meas.t), eta, nu, float(meas.z_dot),
                            float(meas.pitch_torque))
    return BatchState(float(meas.t), eta, nu, np.asarray(meas.z_dot, dtype=float),
                      np.asarray(meas.pitch_torque, dtype=float))


def measured_state(meas: Measurement) -> VehicleState | BatchState:
    """Return the state with the measured ``nu`` as it is (a ``nu`` that needs no dfz)."""
    eta = np.asarray(meas.eta, dtype=float)
    nu = np.array(meas.nu, dtype=float)
    if type(meas.z_dot) is float or np.ndim(meas.z_dot) == 0:
        return VehicleState(float(meas.t), eta, nu, float(meas.z_dot),
                            float(meas.pitch_torque))
    return BatchState(float(meas.t), eta, nu, np.asarray(meas.z_dot, dtype=float),
                      np.asarray(meas.pitch_torque, dtype=float))


def state_function(plant: Plant) -> Callable[[Measurement], Any]:
    """Return the model's measurement -> state conversion (``nu_lacks_exogenous_heave``)."""
    return measurement_to_state if plant.model.nu_lacks_exogenous_heave else measured_state


class LawController:
    """
    A bare law behind ``control(state)``: no supervisor, no safe state (as :class:`LawBatch`).

    A law of ``auv_dive_control.laws.make_controller`` plus a reference ``t -> Reference``:
    the law steps exactly once per call with the control period; internals are
    :data:`RUNTIME_PREFIX` then the law's (the runtime's layout). The campaigns use it for
    their one-at-a-time runs so that those equal the batch path, which has no supervisor
    (the runtime's safe state would change a diverging run); everything else runs the
    controller runtime.
    """

    def __init__(self, law: Any, reference: Callable[[float], Reference],
                 period: float) -> None:
        self.law = law
        self.reference = reference
        self.period = float(period)
        self.params = law.params
        self.internal_names: tuple[str, ...] = RUNTIME_PREFIX + tuple(law.internal_names)

    def control(self, state: VehicleState) -> ControlOutput:
        """Step the law on ``state`` against the reference at ``state.t``."""
        ref = self.reference(state.t)
        tau = self.law.step(state, ref, self.period)
        head = (state.t, ref.z_d, ref.z_d_dot, ref.z_d_ddot, tau, 0.0)
        return ControlOutput(tau, ref, np.concatenate((head, self.law.internals())), False)


class LawBatch:
    """
    The batch controller: batch laws over groups of vehicles plus the shared reference.

    ``groups``: ``(slice, law)`` pairs covering ``0..n`` (each law from
    ``make_batch_controller(params, len(slice))``; only its ``step``, ``internal(name)``
    and ``internal_names`` are used). ``control(state)`` returns a :class:`BatchOutput`
    whose ``internals`` is this object (read with :meth:`internal_into`).
    """

    def __init__(self, groups: Sequence[tuple[slice, Any]],
                 reference: Callable[[float], Reference], period: float) -> None:
        self.n = max(sl.stop for sl, _ in groups)
        covered = sorted(i for sl, _ in groups for i in range(sl.start, sl.stop))
        if covered != list(range(self.n)):
            msg = f'law groups must cover vehicles 0..{self.n - 1} once each'
            raise ValueError(msg)
        self.groups = [(sl, law, frozenset(law.internal_names)) for sl, law in groups]
        self.reference = reference
        self.period = float(period)
        names: list[str] = []
        for _, law in groups:
            names.extend(k for k in law.internal_names if k not in names)
        self.internal_names = tuple(names)
        self._safe = np.zeros(self.n, dtype=bool)

    def law_of(self, i: int) -> Any:
        """Return the batch law stepping vehicle ``i``."""
        return next(law for sl, law, _ in self.groups if sl.start <= i < sl.stop)

    def internal_into(self, name: str, out: np.ndarray) -> None:
        """Write internal ``name`` of every vehicle whose law has it into ``out`` (n,)."""
        for sl, law, names in self.groups:
            if name in names:
                out[sl] = law.internal(name)

    def control(self, state: BatchState) -> BatchOutput:
        """Step every law once on its vehicles' columns of ``state``."""
        ref = self.reference(state.t)
        tau = np.empty(self.n)
        eta, nu, z_dot, ach = state.eta, state.nu, state.z_dot, state.tau_achieved
        for sl, law, _ in self.groups:
            tau[sl] = law.step(eta[:, sl], nu[:, sl], z_dot[sl], ref, self.period, ach[sl])
        return BatchOutput(tau, ref, self, self._safe)


def _masked(state: Any, active: np.ndarray) -> BatchState:
    """Finite stand-in inputs (zeros) for the stopped vehicles of a batch."""
    return BatchState(state.t, np.where(active, state.eta, 0.0),
                      np.where(active, state.nu, 0.0), np.where(active, state.z_dot, 0.0),
                      np.where(active, state.tau_achieved, 0.0))


def _loop(plant: Plant, controller: Any, read: Callable[[Any, int], None],
          periods: int, period: float, speed: Any,
          stop_error: Any, to_state: Callable[[Measurement], Any], truth: bool,
          observer: Observer | None, cols: Mapping[str, np.ndarray]) -> tuple[Any, Any]:
    """
    Run the closed loop (both backends); fill ``cols`` row by row (``read``: internals).

    Returns ``(rows, stopped)``: logged rows and stop times (NaN: ran to the end), floats
    or (n,) arrays.
    """
    xp: Any = plant.xp          # floats or (n,) arrays: the backend's where/any/all
    batched = plant.batched
    nan = math.nan
    c_t, c_zd, c_zdd = cols['t'], cols['z_d'], cols['z_d_dot']
    c_z, c_zdot, c_th, c_q = cols['z'], cols['z_dot'], cols['theta'], cols['q']
    c_ez = cols['e_z']
    c_tau, c_ach, c_ds = cols['tau_cmd'], cols['tau_achieved'], cols['stern_plane']
    c_bif, c_x, c_y, c_psi = cols['b_inv_f_q'], cols['x'], cols['y'], cols['psi']
    active: Any = xp.full(1.0) > 0.0
    rows: Any = xp.full(0.0)
    stopped: Any = xp.full(nan)
    zero = xp.full(0.0)
    for k in range(periods):
        meas = plant.measure()
        state = to_state(meas)
        out = controller.control(state if xp.all(active) else _masked(state, active))
        tr = plant.truth() if truth else None
        tau, ref = out.tau, out.ref
        # rows of a batch; one vehicle: Python floats (numpy scalars cost several times more)
        eta = meas.eta if batched else meas.eta.tolist()
        e_z = eta[2] - ref.z_d
        c_t[k], c_zd[k], c_zdd[k] = meas.t, ref.z_d, ref.z_d_dot
        c_z[k], c_zdot[k], c_th[k], c_q[k] = eta[2], meas.z_dot, eta[4], state.nu[4]
        c_ez[k], c_tau[k], c_ach[k], c_ds[k] = e_z, tau, meas.pitch_torque, meas.stern_plane
        c_x[k], c_y[k], c_psi[k] = eta[0], eta[1], eta[5]
        if tr is not None:
            c_bif[k] = tr['b_inv_f_q']
        read(out, k)
        if observer is not None:
            observer(Period(k, meas, state, out, tr, plant))
        rows = xp.where(active, k + 1.0, rows)
        ok = xp.isfinite(tau) & (abs(e_z) < stop_error) & (
            np.isfinite(eta).all(axis=0) if batched else all(map(math.isfinite, eta)))
        stopped = xp.where(xp.where(ok, False, active), meas.t, stopped)
        active = xp.where(ok, active, False)
        if not xp.any(active):
            break
        cmd = ActuatorCommand(pitch_torque=xp.where(active, tau, zero), speed=speed)
        try:
            finite = plant.step(period, cmd).finite
        except FloatingPointError:
            finite = False
        stopped = xp.where(xp.where(finite, False, active), plant.t, stopped)
        active = xp.where(finite, active, False)
        if not xp.any(active):
            break
    return rows, stopped


def _columns(shape: tuple[int, ...], periods: int) -> dict[str, np.ndarray]:
    nan = math.nan
    return {c: np.full((periods,) if c in _SHARED else shape, nan) for c in COLUMNS}


def _law_names(names: Sequence[str]) -> tuple[str, ...]:
    """Return the law's own internals: ``names`` without a leading :data:`RUNTIME_PREFIX`."""
    names = tuple(names)
    k = len(RUNTIME_PREFIX)
    return names[k:] if names[:k] == RUNTIME_PREFIX else names


def run_closed_loop(plant: Plant, controller: Any, periods: int, period: float,
                    speed: float, stop_error: float, meta: Mapping[str, Any] | None = None,
                    to_state: Callable[[Measurement], Any] | None = None,
                    truth: bool = True, observer: Observer | None = None) -> RunLog:
    """
    Close the loop around one vehicle for ``periods`` control periods; return the run log.

    Parameters
    ----------
    plant
        a one-vehicle :class:`~auv_dive_sim.plant.Plant` (any vehicle model).
    controller
        ``control(state) -> output`` with ``internal_names`` (see the module docstring).
    periods, period
        number of control periods and their length T_c, s.
    speed
        surge speed set-point held every period, m/s.
    stop_error
        |e_z| (m) at which the run stops.
    meta
        run-log metadata (``stopped_at`` is added).
    to_state
        measurement -> controller state (default :func:`state_function` of the plant).
    truth
        log ``b_inv_f_q`` from ``plant.truth()`` (False: NaN, two model evaluations saved).
    observer
        called once per period with a :class:`Period` (e.g. to write a bag).

    The log's internals are the controller's ``internal_names`` without
    :data:`RUNTIME_PREFIX` (those are run-log columns already).

    """
    if plant.batched:
        msg = 'run_closed_loop takes a one-vehicle plant; use run_closed_loop_batch'
        raise ValueError(msg)
    all_names = tuple(controller.internal_names)
    names = _law_names(all_names)
    first = len(all_names) - len(names)
    cols = _columns((periods,), periods)
    ints = np.full((periods, len(names)), math.nan)
    pick = [(cols[c], all_names.index(c)) for c in _FROM_INTERNALS if c in all_names]

    def read(out: Any, k: int) -> None:
        values = out.internals
        for col, j in pick:
            col[k] = values[j]
        ints[k] = values[first:]

    rows, stopped = _loop(plant, controller, read, int(periods), float(period),
                          float(speed), float(stop_error), to_state or state_function(plant),
                          truth, observer, cols)
    m = int(rows)
    columns = {c: v[:m].copy() for c, v in cols.items()}
    info = dict(meta or {})
    info['stopped_at'] = None if math.isnan(stopped) else float(stopped)
    return RunLog(columns, ints[:m].copy(), names, info)


def run_closed_loop_batch(plant: Plant, controller: LawBatch, periods: int, period: float,
                          speed: Any, stop_error: Any,
                          metas: Sequence[Mapping[str, Any]] | None = None,
                          record: Sequence[str] | None = None,
                          to_state: Callable[[Measurement], Any] | None = None,
                          truth: bool = False,
                          observer: Observer | None = None) -> list[RunLog]:
    """
    Close the loop around a batch plant; return one run log per vehicle.

    As :func:`run_closed_loop` with per-vehicle ``speed`` and ``stop_error`` (floats or
    (n,) arrays), ``metas`` one mapping per vehicle, and ``record`` the law internals to
    keep in the logs (default all; each vehicle's log holds those its law has).
    """
    if not plant.batched or plant.n != controller.n:
        msg = (f'run_closed_loop_batch needs a batch plant of the controller\'s '
               f'{controller.n} vehicles, got n = {plant.n}')
        raise ValueError(msg)
    n = controller.n
    cols = _columns((periods, n), periods)
    wanted = controller.internal_names if record is None else tuple(record)
    names = [c for c in wanted if c in controller.internal_names]
    ints = {c: np.full((periods, n), math.nan) for c in names}
    pick = [(cols[c], c) for c in _FROM_INTERNALS if c in controller.internal_names]
    store = [(ints[c], c) for c in names]

    def read(out: Any, k: int) -> None:
        src = out.internals
        for col, c in pick:
            src.internal_into(c, col[k])
        for col, c in store:
            src.internal_into(c, col[k])

    with np.errstate(all='ignore'):
        rows, stopped = _loop(plant, controller, read, int(periods), float(period),
                              np.broadcast_to(np.asarray(speed, dtype=float), (n,)).copy(),
                              np.broadcast_to(np.asarray(stop_error, dtype=float),
                                              (n,)).copy(),
                              to_state or state_function(plant), truth, observer, cols)
    logs = []
    for i in range(n):
        m = int(rows[i])
        has = set(controller.law_of(i).internal_names)
        mine = tuple(c for c in names if c in has)
        columns = {c: (v[:m] if c in _SHARED else v[:m, i]).copy() for c, v in cols.items()}
        block = (np.column_stack([ints[c][:m, i] for c in mine]) if mine
                 else np.zeros((m, 0)))
        info = dict(metas[i]) if metas is not None else {}
        info['stopped_at'] = None if math.isnan(stopped[i]) else float(stopped[i])
        logs.append(RunLog(columns, block, mine, info))
    return logs
