"""The basis (4.1) against a literal np.kron implementation."""
from __future__ import annotations

import numpy as np
import pytest

from auv_dive_control.basis import BASIS_NAMES, BASIS_SIZE, Basis, phi_reference


def test_phi_matches_kron_reference() -> None:
    rng = np.random.default_rng(3)
    basis = Basis()
    for _ in range(20):
        roll, pitch = rng.uniform(-1.0, 1.0, 2)
        nu, nu_dot = rng.normal(size=6), rng.normal(size=6)
        np.testing.assert_allclose(basis.evaluate(roll, pitch, nu, nu_dot),
                                   phi_reference(roll, pitch, nu, nu_dot), rtol=0, atol=1e-15)


def test_phi_reuses_its_buffer_and_names_match() -> None:
    basis = Basis()
    a = basis.evaluate(0.1, 0.2, np.ones(6), np.zeros(6))
    b = basis.evaluate(0.3, 0.4, np.ones(6), np.zeros(6))
    assert a is b and a.shape == (BASIS_SIZE,) and len(BASIS_NAMES) == BASIS_SIZE
    # the name of each entry says what it holds
    nu = np.arange(1.0, 7.0)
    phi = basis.evaluate(0.0, 0.5, nu, 10 * nu)
    assert phi[BASIS_NAMES.index('u*q')] == 1.0 * 5.0
    assert phi[BASIS_NAMES.index('q_dot')] == 50.0
    np.testing.assert_allclose(phi[BASIS_NAMES.index('stheta*ctheta')],
                               np.sin(0.5) * np.cos(0.5), rtol=1e-15)


def test_planar_diving_nonzero_entries() -> None:
    basis = Basis()
    # the paper's 3-state model: v = w = p = r = 0, constant u, phi = 0
    phi = basis.evaluate(0.0, 0.3, np.array([1.54, 0, 0, 0, 0.1, 0]),
                         np.array([0, 0, 0, 0, 0.02, 0]))
    assert np.count_nonzero(phi) == 2 + 2 + 4 + 3 + 9 - 1    # u_dot = 0 -> 19
    # planar with heave and surge acceleration
    phi = basis.evaluate(0.0, 0.3, np.array([1.54, 0, 0.05, 0, 0.1, 0]),
                         np.array([0.01, 0, 0.02, 0, 0.02, 0]))
    assert np.count_nonzero(phi) == 3 + 3 + 9 + 3 + 9        # 27 of 68


def test_batch_basis_equals_kron_basis_per_vehicle() -> None:
    """Basis(n) fills (68, n): column i is (4.1) of vehicle i."""
    n = 6
    rng = np.random.default_rng(2)
    roll, pitch = rng.normal(0, 0.3, n), rng.normal(0, 0.3, n)
    nu, nu_dot = rng.normal(0, 1, (6, n)), rng.normal(0, 1, (6, n))
    phi = Basis(n).evaluate(roll, pitch, nu, nu_dot)
    assert phi.shape == (BASIS_SIZE, n)
    for i in range(n):
        np.testing.assert_allclose(phi[:, i], phi_reference(roll[i], pitch[i], nu[:, i],
                                                            nu_dot[:, i]), rtol=1e-15)
    with pytest.raises(ValueError, match='n >= 1'):
        Basis(0)
