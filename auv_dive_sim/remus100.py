"""
REMUS 100 six-degree-of-freedom model (Prestero 2001) as a pure function of (t, x, u, p).

State ``x`` (12,): ``eta = [x, y, z, phi, theta, psi]`` (NED position in m, ZYX Euler angles
in rad) and ``nu = [u, v, w, p, q, r]`` (FRD body velocity over ground in m/s, body rates
in rad/s). Body origin at the centre of buoyancy.

Input ``u`` (9,), see :data:`INPUT_NAMES`: stern-plane and rudder angles (rad), propeller
thrust (N) and roll torque (N m), an ideal pitch moment (N m, the paper's tau), the water
current in NED (m/s) and the gain c (1/s) of the paper's exogenous heave term
``dfz = c z`` added to ``z'``.

Equations: Prestero's combined rigid-body + hydrodynamic equations (thesis ch. 4), written
for a general centre of gravity (xg, yg, zg) and in the velocity relative to the water
``nu_r = nu - [R^T v_c; 0]``; for a constant, irrotational current
``M_RB nu' + C_RB(nu) nu = M_RB nu_r' + C_RB(nu_r) nu_r`` (Fossen 2011, Property 8.1), so
``M nu_r' = F(eta, nu_r, u)`` with the constant mass matrix ``M = M_RB + M_A`` and
``nu' = nu_r' - [omega x R^T v_c; 0]``.

One implementation, :func:`_rhs`, serves both the single-vehicle hot path (Python floats
and :mod:`math`, about 4 us a call) and the batch variant (numpy arrays of shape (n,) per
entry, plain broadcasting): it uses only arithmetic, ``abs`` and the passed-in sin/cos.
:data:`REMUS100` is the model behind the plant's vehicle-model seam
(:class:`auv_dive_sim.vehicle_model.VehicleModel`).
"""
from __future__ import annotations

import dataclasses
import functools
import math
from collections.abc import Sequence
from functools import cached_property
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from auv_dive_core.backend import SCALAR, Backend
from auv_dive_core.specialise import specialise
from auv_dive_core.errors import ConfigError
from auv_dive_core.paths import config_path
from auv_dive_core.yaml_file import read_yaml
from auv_dive_sim.vehicle_model import ActuatorCoefficients, PitchTerms, Rhs, SensorOutputs

__all__ = [
    'INPUT_NAMES', 'STATE_NAMES', 'HYDRO_COEFFICIENTS', 'REMUS100', 'Remus100Model',
    'Remus100Params', 'Remus100Batch', 'load_params', 'params_from_dict', 'derivatives',
    'derivatives_batch', 'rhs_list', 'rhs_constants', 'pitch_terms', 'rotation_ned_from_body',
    'mass_matrix', 'zero_input',
]

STATE_NAMES = ('x', 'y', 'z', 'phi', 'theta', 'psi', 'u', 'v', 'w', 'p', 'q', 'r')
INPUT_NAMES = ('stern_plane', 'rudder', 'thrust', 'prop_torque', 'pitch_torque',
               'current_n', 'current_e', 'current_d', 'heave_gain')
N_INPUT = len(INPUT_NAMES)

HYDRO_COEFFICIENTS: tuple[str, ...] = (
    'Xu_dot', 'Yv_dot', 'Yr_dot', 'Zw_dot', 'Zq_dot', 'Kp_dot', 'Mw_dot', 'Mq_dot',
    'Nv_dot', 'Nr_dot', 'Xuu', 'Xwq', 'Xqq', 'Xvr', 'Xrr', 'Yvv', 'Yrr', 'Yuv', 'Ywp',
    'Yur', 'Ypq', 'Zww', 'Zqq', 'Zuw', 'Zuq', 'Zvp', 'Zrp', 'Kpp', 'Mww', 'Mqq', 'Muw',
    'Muq', 'Mvp', 'Mrp', 'Nvv', 'Nrr', 'Nuv', 'Nur', 'Nwp', 'Npq')
"""The perturbable coefficients (added mass and damping/lift; the fin terms ``*uu_d*``
belong to the actuator, whose torque -> angle map the simulator inverts exactly, and the
propeller terms are left nominal)."""


@dataclasses.dataclass(frozen=True)
class Remus100Params:
    """
    Prestero's REMUS 100 parameters (SI; see ``config/remus100.yaml`` for units/source).

    ``B`` is the buoyancy actually used (the loader sets ``B = W`` when the file says
    ``buoyancy_equals_weight: true``). Values are validated on construction, so
    ``dataclasses.replace`` (e.g. in Monte Carlo campaigns) is checked too.
    """

    g: float
    W: float
    B: float
    Ixx: float
    Iyy: float
    Izz: float
    xg: float
    yg: float
    zg: float
    Xu_dot: float
    Yv_dot: float
    Yr_dot: float
    Zw_dot: float
    Zq_dot: float
    Kp_dot: float
    Mw_dot: float
    Mq_dot: float
    Nv_dot: float
    Nr_dot: float
    Xuu: float
    Xwq: float
    Xqq: float
    Xvr: float
    Xrr: float
    Xprop: float
    Yvv: float
    Yrr: float
    Yuv: float
    Ywp: float
    Yur: float
    Ypq: float
    Yuu_dr: float
    Zww: float
    Zqq: float
    Zuw: float
    Zuq: float
    Zvp: float
    Zrp: float
    Zuu_ds: float
    Kpp: float
    Kprop: float
    Mww: float
    Mqq: float
    Muw: float
    Muq: float
    Mvp: float
    Mrp: float
    Muu_ds: float
    Nvv: float
    Nrr: float
    Nuv: float
    Nur: float
    Nwp: float
    Npq: float
    Nuu_dr: float

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                msg = f'{f.name} must be a number, got {value!r}'
                raise ConfigError(msg)
            if not math.isfinite(value):
                msg = f'{f.name} must be finite, got {value!r}'
                raise ConfigError(msg)
            object.__setattr__(self, f.name, float(value))
        for name in ('g', 'W', 'B', 'Ixx', 'Iyy', 'Izz'):
            if getattr(self, name) <= 0.0:
                msg = f'{name} must be > 0, got {getattr(self, name)}'
                raise ConfigError(msg)
        if np.linalg.eigvalsh(0.5 * (self.mass_matrix + self.mass_matrix.T)).min() <= 0.0:
            msg = 'mass matrix M_RB + M_A is not positive definite (check added-mass terms)'
            raise ConfigError(msg)

    @property
    def m(self) -> float:
        """Mass m = W / g, kg."""
        return self.W / self.g

    @cached_property
    def mass_matrix(self) -> np.ndarray:
        """Constant mass matrix M = M_RB + M_A (6, 6), rows X..N, columns u'..r'."""
        m, xg, yg, zg = self.m, self.xg, self.yg, self.zg
        m_rb = np.array([
            [m, 0.0, 0.0, 0.0, m * zg, -m * yg],
            [0.0, m, 0.0, -m * zg, 0.0, m * xg],
            [0.0, 0.0, m, m * yg, -m * xg, 0.0],
            [0.0, -m * zg, m * yg, self.Ixx, 0.0, 0.0],
            [m * zg, 0.0, -m * xg, 0.0, self.Iyy, 0.0],
            [-m * yg, m * xg, 0.0, 0.0, 0.0, self.Izz]])
        m_a = np.zeros((6, 6))
        m_a[0, 0] = -self.Xu_dot
        m_a[1, 1], m_a[1, 5] = -self.Yv_dot, -self.Yr_dot
        m_a[2, 2], m_a[2, 4] = -self.Zw_dot, -self.Zq_dot
        m_a[3, 3] = -self.Kp_dot
        m_a[4, 2], m_a[4, 4] = -self.Mw_dot, -self.Mq_dot
        m_a[5, 1], m_a[5, 5] = -self.Nv_dot, -self.Nr_dot
        return m_rb + m_a

    @cached_property
    def mass_matrix_inv(self) -> np.ndarray:
        """Inverse of :attr:`mass_matrix` (6, 6), computed once."""
        return np.linalg.inv(self.mass_matrix)

    @cached_property
    def constants(self) -> tuple[Any, ...]:
        """Precombined coefficients and the M^-1 entries (row-major) for :func:`_rhs`."""
        return _constants(self)

    @property
    def pitch_gain(self) -> float:
        """The paper's b in ``q' = f_q + b tau``: the exact ``M^-1[q, M]`` entry, 1/(kg m^2)."""
        return float(self.mass_matrix_inv[4, 4])


def _constants(p: Any) -> tuple[Any, ...]:
    """Build the constants tuple of :func:`_rhs` from params (floats or per-vehicle arrays)."""
    m = p.W / p.g
    mxg, myg, mzg = m * p.xg, m * p.yg, m * p.zg
    coeffs: tuple[Any, ...] = (
        p.W - p.B, p.xg * p.W, p.yg * p.W, p.zg * p.W, mxg, myg, mzg,
        # X
        p.Xuu, p.Xwq - m, p.Xqq + mxg, p.Xvr + m, p.Xrr + mxg,
        # Y
        p.Yvv, p.Yrr, p.Yuv, p.Ywp + m, p.Yur - m, p.Ypq - mxg, p.Yuu_dr,
        # Z
        p.Zww, p.Zqq, p.Zuw, p.Zuq + m, p.Zvp - m, p.Zrp - mxg, p.Zuu_ds,
        # K
        p.Kpp, p.Izz - p.Iyy,
        # M
        p.Mww, p.Mqq, p.Muw, p.Muq, p.Mvp, p.Mrp - (p.Ixx - p.Izz), p.Muu_ds,
        # N
        p.Nvv, p.Nrr, p.Nuv, p.Nur, p.Nwp, p.Npq - (p.Iyy - p.Ixx), p.Nuu_dr,
    )
    minv = p.mass_matrix_inv  # (6, 6), or (6, 6, n) for a batch
    entries: tuple[Any, ...] = tuple(minv[i, j] for i in range(6) for j in range(6))
    if minv.ndim == 2:
        coeffs = tuple(float(c) for c in coeffs)
        entries = tuple(float(v) for v in entries)
    return coeffs + (entries,)


def _rhs(x: Sequence[Any], u: Sequence[Any], c: tuple[Any, ...],
         sin: Callable[[Any], Any] = math.sin,
         cos: Callable[[Any], Any] = math.cos) -> list[Any]:
    """State derivative as a list of 12 entries (floats, or arrays for a batch)."""
    (dwb, xgw, ygw, zgw, mxg, myg, mzg,
     Xuu, Xwq, Xqq, Xvr, Xrr,
     Yvv, Yrr, Yuv, Ywp, Yur, Ypq, Yuu_dr,
     Zww, Zqq, Zuw, Zuq, Zvp, Zrp, Zuu_ds,
     Kpp, Izz_Iyy,
     Mww, Mqq, Muw, Muq, Mvp, Mrp, Muu_ds,
     Nvv, Nrr, Nuv, Nur, Nwp, Npq, Nuu_dr, minv) = c
    _, _, zd, phi, theta, psi, ug, vg, wg, p, q, r = x
    ds, dr, thrust, k_prop, tau, cn, ce, cd, c_z = u

    sph, cph = sin(phi), cos(phi)
    sth, cth = sin(theta), cos(theta)
    sps, cps = sin(psi), cos(psi)
    # rotation body -> NED, ZYX Euler angles (Fossen 2011, eq. 2.18)
    r00 = cps * cth
    r01 = cps * sth * sph - sps * cph
    r02 = sps * sph + cps * cph * sth
    r10 = sps * cth
    r11 = cps * cph + sph * sth * sps
    r12 = sps * sth * cph - cps * sph
    r20 = -sth
    r21 = cth * sph
    r22 = cth * cph
    # current in the body frame and velocity relative to the water
    cu = r00 * cn + r10 * ce + r20 * cd
    cv = r01 * cn + r11 * ce + r21 * cd
    cw = r02 * cn + r12 * ce + r22 * cd
    ua = ug - cu
    va = vg - cv
    wa = wg - cw

    uu = ua * ua
    # each |.| once (abs is exact: the same values as inline)
    a_ua, a_va, a_wa, a_p, a_q, a_r = abs(ua), abs(va), abs(wa), abs(p), abs(q), abs(r)
    pp, qq, rr = p * p, q * q, r * r
    pq, qr, rp = p * q, q * r, r * p
    uq, ur = ua * q, ua * r
    vp, vr_, wp, wq = va * p, va * r, wa * p, wa * q
    # forces and moments F (Prestero ch. 4, rigid-body Coriolis folded into coefficients)
    fx = (Xuu * ua * a_ua + Xwq * wq + Xqq * qq + Xvr * vr_ + Xrr * rr
          - myg * pq - mzg * rp - dwb * sth + thrust)
    fy = (Yvv * va * a_va + Yrr * r * a_r + Yuv * ua * va + Ywp * wp + Yur * ur
          + Ypq * pq + myg * (rr + pp) - mzg * qr + Yuu_dr * uu * dr + dwb * cth * sph)
    fz = (Zww * wa * a_wa + Zqq * q * a_q + Zuw * ua * wa + Zuq * uq + Zvp * vp
          + Zrp * rp - myg * qr + mzg * (pp + qq) + Zuu_ds * uu * ds + dwb * cth * cph)
    fk = (Kpp * p * a_p - Izz_Iyy * qr - myg * (vp - uq) + mzg * (ur - wp)
          + ygw * cth * cph - zgw * cth * sph + k_prop)
    fm = (Mww * wa * a_wa + Mqq * q * a_q + Muw * ua * wa + Muq * uq + Mvp * vp
          + Mrp * rp - mzg * (wq - vr_) + mxg * (vp - uq) + Muu_ds * uu * ds
          - zgw * sth - xgw * cth * cph + tau)
    fn = (Nvv * va * a_va + Nrr * r * a_r + Nuv * ua * va + Nur * ur + Nwp * wp
          + Npq * pq - mxg * (ur - wp) + myg * (wq - vr_) + Nuu_dr * uu * dr
          + xgw * cth * sph + ygw * sth)
    (i00, i01, i02, i03, i04, i05, i10, i11, i12, i13, i14, i15,
     i20, i21, i22, i23, i24, i25, i30, i31, i32, i33, i34, i35,
     i40, i41, i42, i43, i44, i45, i50, i51, i52, i53, i54, i55) = minv
    # nu' = M^-1 F - [omega x v_c(body); 0]
    du = (i00 * fx + i01 * fy + i02 * fz + i03 * fk + i04 * fm + i05 * fn
          - (q * cw - r * cv))
    dv = (i10 * fx + i11 * fy + i12 * fz + i13 * fk + i14 * fm + i15 * fn
          - (r * cu - p * cw))
    dw = (i20 * fx + i21 * fy + i22 * fz + i23 * fk + i24 * fm + i25 * fn
          - (p * cv - q * cu))
    dp = i30 * fx + i31 * fy + i32 * fz + i33 * fk + i34 * fm + i35 * fn
    dq = i40 * fx + i41 * fy + i42 * fz + i43 * fk + i44 * fm + i45 * fn
    dr_ = i50 * fx + i51 * fy + i52 * fz + i53 * fk + i54 * fm + i55 * fn
    # kinematics (over ground); the paper's dfz = c z enters z'
    qs_rc = q * sph + r * cph
    return [
        r00 * ug + r01 * vg + r02 * wg,
        r10 * ug + r11 * vg + r12 * wg,
        r20 * ug + r21 * vg + r22 * wg + c_z * zd,
        p + qs_rc * sth / cth,
        q * cph - r * sph,
        qs_rc / cth,
        du, dv, dw, dp, dq, dr_,
    ]


def rhs_list(x: Sequence[float], u: Sequence[float], p: Remus100Params) -> list[float]:
    """Single-vehicle derivative on Python float lists (12 and 9 entries)."""
    return _rhs(x, u, p.constants)


rhs_constants = _rhs
"""``rhs_constants(x, u, p.constants)``: :func:`rhs_list` without the wrapper call (hot path)."""


def derivatives(t: float, x: np.ndarray, u: np.ndarray | Sequence[float],
                p: Remus100Params) -> np.ndarray:
    """
    Return ``x' = f(t, x, u, p)`` for one vehicle as a new (12,) array.

    Parameters
    ----------
    t : float
        Time, s (the model is time invariant).
    x : array (12,)
        State, see the module docstring.
    u : array (9,)
        Input, see :data:`INPUT_NAMES`.
    p : Remus100Params
        Vehicle parameters.

    """
    return np.array(_rhs(np.asarray(x, dtype=float).tolist(),
                         np.asarray(u, dtype=float).tolist(), p.constants,
                         math.sin, math.cos))


class Remus100Batch:
    """Per-vehicle parameter arrays for :func:`derivatives_batch` (n vehicles)."""

    def __init__(self, params: Sequence[Remus100Params]) -> None:
        if not params:
            msg = 'Remus100Batch needs at least one vehicle'
            raise ConfigError(msg)
        self.params = tuple(params)
        self.n = len(self.params)
        names = [f.name for f in dataclasses.fields(Remus100Params)]
        for name in names:
            setattr(self, name, np.array([getattr(q, name) for q in self.params]))
        # (6, 6, n): vehicle index last so each entry broadcasts against x rows of shape (n,)
        self.mass_matrix_inv = np.stack([q.mass_matrix_inv for q in self.params], axis=-1)
        self.constants = _constants(self)


def derivatives_batch(t: float, x: np.ndarray, u: np.ndarray,
                      batch: Remus100Batch) -> np.ndarray:
    """
    Return ``x'`` for n vehicles at once.

    Parameters
    ----------
    t : float
        Time, s.
    x : array (12, n)
        States of the n vehicles.
    u : array (9, n), (9,) or (9, 1)
        Inputs, per vehicle or shared.
    batch : Remus100Batch
        Per-vehicle parameters.

    Returns
    -------
    array (12, n)
        New array of derivatives.

    """
    x = np.asarray(x, dtype=float)
    u = np.asarray(u, dtype=float)
    if u.ndim == 1:
        u = u[:, None]
    cols = _rhs(tuple(x), tuple(u), batch.constants, np.sin, np.cos)
    return np.stack(np.broadcast_arrays(*cols))


def zero_input(**kwargs: float) -> np.ndarray:
    """Return an input vector (9,) of zeros with the named entries set (see INPUT_NAMES)."""
    u = np.zeros(N_INPUT)
    for name, value in kwargs.items():
        if name not in INPUT_NAMES:
            msg = f'unknown input {name!r}; expected one of {INPUT_NAMES}'
            raise ValueError(msg)
        u[INPUT_NAMES.index(name)] = value
    return u


def rotation_ned_from_body(phi: float, theta: float, psi: float) -> np.ndarray:
    """Rotation matrix R (3, 3) from FRD body to NED, ZYX Euler angles (rad)."""
    sph, cph = math.sin(phi), math.cos(phi)
    sth, cth = math.sin(theta), math.cos(theta)
    sps, cps = math.sin(psi), math.cos(psi)
    return np.array([
        [cps * cth, cps * sth * sph - sps * cph, sps * sph + cps * cph * sth],
        [sps * cth, cps * cph + sph * sth * sps, sps * sth * cph - cps * sph],
        [-sth, cth * sph, cth * cph]])


def mass_matrix(p: Remus100Params) -> np.ndarray:
    """Return a copy of the constant mass matrix M_RB + M_A (6, 6)."""
    return p.mass_matrix.copy()


def pitch_terms(t: float, x: np.ndarray, u: np.ndarray | Sequence[float],
                p: Remus100Params) -> tuple[float, float, float]:
    """
    Split the pitch acceleration as the paper's ``q' = f_q + b tau`` (2.2).

    ``tau`` is the pitch moment the controller makes: the ideal torque ``u[4]`` plus the
    stern-plane moment ``Muu_ds u_r^2 ds``. ``b`` is the exact ``M^-1`` entry (not only
    ``1/(Iyy - Mq_dot)``: the zg and Zq_dot couplings enter), and ``f_q = q' - b tau``
    holds everything else (including the stern plane's heave force through M^-1).
    Array front end of :meth:`Remus100Model.pitch_terms`.

    Returns
    -------
    tuple of float
        ``(f_q, b, tau)`` in rad/s^2, 1/(kg m^2), N m.

    """
    terms = REMUS100.pitch_terms(np.asarray(x, dtype=float).tolist(),
                                 np.asarray(u, dtype=float).tolist(), p)
    return float(terms.f_q), float(terms.b), float(terms.tau)


def load_params(path: str | Path | None = None) -> Remus100Params:
    """
    Load and validate the vehicle file (default: ``config/remus100.yaml``).

    Raises
    ------
    ConfigError
        Invalid YAML, unknown or missing key, non-number or non-finite value; the
        message names the key and the file.

    """
    file = config_path('remus100.yaml') if path is None else Path(path)
    data = read_yaml(file, 'vehicle file', ConfigError)
    return params_from_dict(data, source=str(file))


def params_from_dict(data: Any, source: str = '<dict>') -> Remus100Params:
    """Build :class:`Remus100Params` from a mapping with the vehicle file's keys."""
    if not isinstance(data, dict):
        msg = f'vehicle file {source} must hold a mapping, got {type(data).__name__}'
        raise ConfigError(msg)
    names = [f.name for f in dataclasses.fields(Remus100Params)]
    allowed = set(names) | {'buoyancy_equals_weight'}
    for key in data:
        if key not in allowed:
            msg = f'unknown key {key!r} in vehicle file {source}'
            raise ConfigError(msg)
    for key in [*names, 'buoyancy_equals_weight']:
        if key not in data:
            msg = f'missing key {key!r} in vehicle file {source}'
            raise ConfigError(msg)
    flag = data['buoyancy_equals_weight']
    if not isinstance(flag, bool):
        msg = (f'buoyancy_equals_weight must be true or false, got {flag!r} '
               f'in vehicle file {source}')
        raise ConfigError(msg)
    values = {k: data[k] for k in names}
    try:
        params = Remus100Params(**values)
    except ConfigError as exc:
        msg = f'{exc} (vehicle file {source})'
        raise ConfigError(msg) from exc
    if flag:
        params = dataclasses.replace(params, B=params.W)
    return params


_rhs_numpy: Rhs = functools.partial(_rhs, sin=np.sin, cos=np.cos)


class Remus100Model:
    """
    The REMUS 100 behind the seam (:class:`~auv_dive_sim.vehicle_model.VehicleModel`).

    Parameters: :class:`Remus100Params` for one vehicle, :class:`Remus100Batch` for a
    batch (both carry the :func:`_rhs` constants and per-field values).
    """

    name = 'remus100'
    state_names = STATE_NAMES
    input_names = INPUT_NAMES
    coefficient_names = HYDRO_COEFFICIENTS
    nu_lacks_exogenous_heave = True

    def derivative(self, t: float, x: Sequence[Any], u: Sequence[Any], params: Any,
                   xp: Backend = SCALAR) -> list[Any]:
        """Return ``x'`` (12 entries) for state ``x`` (12) and input ``u`` (9, INPUT_NAMES)."""
        return _rhs(x, u, params.constants, xp.sin, xp.cos)

    def rhs(self, params: Any, xp: Backend) -> tuple[Rhs, Any]:
        """
        Return ``(f, c)`` with ``f(x, u, c)`` = :meth:`derivative` (no wrapper call).

        One vehicle: ``f`` is :func:`_rhs` specialised for these coefficients, the terms
        of the vehicle's zero coefficients (neutral buoyancy, ``xg = yg = 0``, the zero
        entries of M^-1) left out: the same values up to the sign of a zero.
        """
        c = params.constants
        if xp is not SCALAR:
            return _rhs_numpy, c
        return specialise(_rhs, {2: c}, zero_products=True), c

    def surge_through_water(self, x: Sequence[Any], current: Sequence[Any] | None,
                            xp: Backend = SCALAR) -> Any:
        """Surge speed through the water ``u - (R^T v_c)_x`` (m/s); None: still water."""
        if current is None:
            return x[6]
        cn, ce, cd = current
        theta, psi = x[4], x[5]
        cth = xp.cos(theta)
        return x[6] - (xp.cos(psi) * cth * cn + xp.sin(psi) * cth * ce - xp.sin(theta) * cd)

    def achieved_pitch_torque(self, x: Sequence[Any], u: Sequence[Any], params: Any,
                              xp: Backend = SCALAR) -> Any:
        """Ideal torque plus the stern-plane moment ``Muu_ds u_r^2 ds`` (N m)."""
        still = xp is SCALAR and u[5] == 0.0 and u[6] == 0.0 and u[7] == 0.0
        u_rel = x[6] if still else self.surge_through_water(x, u[5:8], xp)
        return u[4] + params.Muu_ds * u_rel * u_rel * u[0]

    def pitch_terms(self, x: Sequence[Any], u: Sequence[Any], params: Any,
                    xp: Backend = SCALAR) -> PitchTerms:
        """``q' = f_q + b tau`` with ``b`` the exact ``M^-1[q, M]`` entry (see pitch_terms)."""
        q_dot = _rhs(x, u, params.constants, xp.sin, xp.cos)[10]
        return self.split_pitch(q_dot, x, u, params, xp)

    def split_pitch(self, q_dot: Any, x: Sequence[Any], u: Sequence[Any], params: Any,
                    xp: Backend = SCALAR) -> PitchTerms:
        """:meth:`pitch_terms` from a known ``q'`` (saves a derivative evaluation)."""
        tau = self.achieved_pitch_torque(x, u, params, xp)
        b = params.constants[-1][28]          # M^-1[4, 4], row-major
        f_q = q_dot - b * tau
        return PitchTerms(f_q, b, f_q / b, tau)

    def outputs(self, x: Sequence[Any], xd: Sequence[Any], params: Any,
                xp: Backend = SCALAR) -> SensorOutputs:
        """Return eta = x[0:6], nu = x[6:12] (without dfz), z' = xd[2], nu' = xd[6:12]."""
        return SensorOutputs(x[0:6], x[6:12], xd[2], xd[6:12])

    def state_from(self, eta: Sequence[float], nu: Sequence[float]) -> list[float]:
        """Return ``[eta, nu]``: the state itself."""
        return [float(v) for v in eta] + [float(v) for v in nu]

    def actuator_coefficients(self, params: Any) -> ActuatorCoefficients:
        """``Muu_ds``, ``Xuu``, ``Kprop``, ``Xprop`` (floats or per-vehicle arrays)."""
        return ActuatorCoefficients(params.Muu_ds, params.Xuu, params.Kprop, params.Xprop)

    def load_params(self, path: str | Path | None = None) -> Remus100Params:
        """Load the vehicle file (default ``config/remus100.yaml``)."""
        return load_params(path)

    def perturb(self, params: Remus100Params, scales: Mapping[str, float]) -> Remus100Params:
        """Scale the named coefficients (any field of :class:`Remus100Params`), validated."""
        fields = {f.name for f in dataclasses.fields(Remus100Params)}
        unknown = sorted(set(scales) - fields)
        if unknown:
            msg = f'unknown REMUS 100 coefficients {unknown}'
            raise ConfigError(msg)
        return dataclasses.replace(params, **{k: getattr(params, k) * float(v)
                                              for k, v in scales.items()})

    def stack(self, params: Sequence[Remus100Params]) -> Remus100Batch:
        """Per-vehicle arrays for a batch."""
        return Remus100Batch(params)


#: the REMUS 100 model instance
REMUS100 = Remus100Model()
