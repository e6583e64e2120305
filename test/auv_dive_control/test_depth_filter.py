"""Complementary depth filter shared by the robust and pid laws."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from auv_dive_control.depth_filter import complementary_step, DepthFilter
from auv_dive_control.laws import make_controller
from auv_dive_control.params import load_params_file, validate
from auv_dive_control.reference import Reference
from auv_dive_control.state import VehicleState

CONFIG = Path(__file__).resolve().parents[2] / 'config'
DT = 0.02


def test_white_noise_attenuation_matches_analytic_variance() -> None:
    """Constant depth, exact z' = 0: z_f is an AR(1) of the noise, std s sqrt(a/(2-a))."""
    rng = np.random.default_rng(1)
    omega, s, n, steps = 0.5, 0.01, 400, 3000
    z_f = 10.0 + np.zeros(n)
    zeros = np.zeros(n)
    out = np.empty((steps, n))
    for k in range(steps):
        z_f = complementary_step(z_f, zeros, 10.0 + s * rng.standard_normal(n), zeros,
                                 omega, DT)
        out[k] = z_f
    a = omega * DT / (1.0 + omega * DT)
    err = out[1000:] - 10.0                  # after 10 time constants
    np.testing.assert_allclose(np.std(err), s * np.sqrt(a / (2.0 - a)), rtol=0.05)
    assert abs(np.mean(err)) < 3e-4


def test_no_lag_on_ramp_and_parabola_with_exact_rate() -> None:
    """Trapezoidal prediction is exact for z' linear in t: z_f = z on every step."""
    for z_of, zd_of in ((lambda t: 10.0 + 0.3 * t, lambda t: 0.3),
                        (lambda t: 5.0 - 0.2 * t + 0.01 * t * t, lambda t: -0.2 + 0.02 * t)):
        f = DepthFilter(0.5)
        zf = [f.step(z_of(k * DT), zd_of(k * DT), DT) for k in range(3000)]
        np.testing.assert_allclose(zf, [z_of(k * DT) for k in range(3000)], rtol=0,
                                   atol=1e-9)


def test_ramp_with_noise_is_unbiased_and_attenuated() -> None:
    """Ramp z = 10 + 0.3 t, exact z', 0.01 m noise: error std as the analytic value."""
    rng = np.random.default_rng(0)
    f = DepthFilter(0.5)
    errs = []
    for k in range(6000):
        z = 10.0 + 0.3 * k * DT
        errs.append(f.step(z + 0.01 * rng.standard_normal(), 0.3, DT) - z)
    e = np.array(errs[500:])
    a = 0.5 * DT / (1.0 + 0.5 * DT)
    np.testing.assert_allclose(np.std(e), 0.01 * np.sqrt(a / (2.0 - a)), rtol=0.2)
    assert abs(np.mean(e)) < 2e-3


def test_first_step_disabled_and_state_round_trip() -> None:
    f = DepthFilter(2.0)
    assert f.step(7.0, 0.4, DT) == 7.0           # first step: z_f = z
    z2 = f.step(7.1, 0.6, DT)
    zp = 7.0 + 0.5 * DT * (0.4 + 0.6)
    a = 2.0 * DT / (1.0 + 2.0 * DT)
    np.testing.assert_allclose(z2, zp + a * (7.1 - zp), rtol=1e-15)
    saved = f.get_state()
    z3 = f.step(7.3, 0.5, DT)
    f.set_state(saved)
    assert f.step(7.3, 0.5, DT) == z3
    f.reset()
    assert f.get_state() == {'z_f': 0.0, 'zdot_prev': 0.0, 'z_f_initialised': False}
    off = DepthFilter(2.0, enabled=False)
    assert off.step(3.0, 0.2, DT) == 3.0 and not off.initialised
    # disabled after running: z' is still recorded, so re-enabling continues exactly
    f = DepthFilter(2.0)
    f.step(7.0, 0.4, DT)
    f.enabled = False
    assert f.step(7.2, 0.9, DT) == 7.2 and f.zdot_prev == 0.9 and f.z_f == 7.0
    f.enabled = True
    zp = 7.0 + 0.5 * DT * (0.9 + 0.5)
    np.testing.assert_allclose(f.step(7.3, 0.5, DT), zp + a * (7.3 - zp), rtol=1e-15)


def test_the_laws_filter_their_depth_by_hand() -> None:
    """robust ('e_z_f') and pid ('e_z') use z_f: z_f0 = z0, then the trapezoidal
    prediction zp = z_f + dt (zdot_prev + zdot) / 2 and z_f = zp + a (z - zp),
    a = 1 - exp(-omega dt) for robust (discretisation exact: the exact gain of the
    first-order correction), a = omega dt / (1 + omega dt) for pid, at the configured
    crossover."""
    omega = 0.8
    rng = np.random.default_rng(4)
    for law, name, a in (('robust', 'e_z_f', 1.0 - math.exp(-omega * DT)),
                         ('pid', 'e_z', omega * DT / (1.0 + omega * DT))):
        c = make_controller({'law': law, 'z_filter.enabled': True, 'z_filter.omega': omega})
        z_f = zdot_prev = 0.0
        for k in range(50):
            t = k * DT
            z = 10.0 + 0.3 * t + 0.01 * rng.standard_normal()
            z_dot = 0.3 + 0.005 * rng.standard_normal()
            ref = Reference(10.0 + 0.25 * t, 0.25, 0.0)
            c.step(VehicleState(t, np.array([0.0, 0.0, z, 0.0, -0.2, 0.0]),
                                np.array([1.54, 0, 0, 0, 0.01, 0.0]), z_dot), ref, DT)
            if k == 0:
                z_f = z
            else:
                zp = z_f + 0.5 * DT * (zdot_prev + z_dot)
                z_f = zp + a * (z - zp)
            zdot_prev = z_dot
            got = c.internals()[c.internal_names.index(name)]
            np.testing.assert_allclose(got, z_f - ref.z_d, rtol=0, atol=1e-12)
        assert abs(z_f - z) > 1e-4                  # the filter acted


def test_disabled_filter_passes_the_depth_and_shipped_files_enable_it() -> None:
    for cfg in ('controller_robust.yaml', 'controller_pid.yaml'):
        assert validate(load_params_file(CONFIG / cfg))['z_filter.enabled'] is True
    c = make_controller({'law': 'pid', 'z_filter.enabled': False})
    c.step(VehicleState(0.0, np.array([0.0, 0.0, 10.3, 0.0, 0.0, 0.0]),
                        np.array([1.54, 0, 0, 0, 0, 0.0]), 0.2), Reference(10.0, 0.0, 0.0), DT)
    assert c.internals()[c.internal_names.index('e_z')] == 10.3 - 10.0
