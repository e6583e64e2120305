"""The paper's 3-state diving model (2.2)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_dive_sim.diving3 import Diving3Params, derivatives, pitch_terms
from auv_dive_sim.remus100 import load_params


def test_coefficients_from_remus() -> None:
    p = Diving3Params.from_vehicle(load_params())
    np.testing.assert_allclose(p.b, 1.0 / (3.45 + 4.88), rtol=1e-12)   # 1/(Iyy - Mq_dot)
    np.testing.assert_allclose(p.zg_w, 0.0196 * 299.0, rtol=1e-12)
    assert (p.m_qq, p.m_uq, p.u0, p.dfz_gain) == (-188.0, -2.0, 1.54, 0.01)


def test_derivative_by_hand_and_gain_split() -> None:
    p = Diving3Params.from_vehicle(load_params())
    x = np.array([12.0, 0.2, -0.05])
    d = derivatives(0.0, x, 1.5, p)
    m = -188.0 * -0.05 * 0.05 + -2.0 * 1.54 * -0.05 - 0.0196 * 299.0 * math.sin(0.2)
    np.testing.assert_allclose(d, [-1.54 * 0.2 + 0.01 * 12.0, -0.05, p.b * (m + 1.5)],
                               rtol=1e-13)
    f_q, b, bif = pitch_terms(x, p)
    np.testing.assert_allclose(d[2], f_q + b * 1.5, rtol=1e-13)
    np.testing.assert_allclose(bif, f_q / b, rtol=1e-13)
    assert x.tolist() == [12.0, 0.2, -0.05]        # input untouched


def test_linearisation_and_batch() -> None:
    p = Diving3Params(u0=1.5, b=0.1, m_qq=-100.0, m_uq=-2.0, zg_w=6.0, dfz_gain=0.02)
    # Jacobian at the origin: [[c, -u0, 0], [0, 0, 1], [0, -b zgW, b Muq u0]]
    jac = np.zeros((3, 3))
    h = 1e-8                     # the q|q| term contributes b Mqq h to the difference
    for i in range(3):
        e = np.zeros(3)
        e[i] = h
        jac[:, i] = (derivatives(0, e, 0.0, p) - derivatives(0, -e, 0.0, p)) / (2 * h)
    np.testing.assert_allclose(jac, [[0.02, -1.5, 0], [0, 0, 1], [0, -0.6, -0.3]],
                               atol=1e-6)
    xs = np.array([[1.0, 2.0], [0.1, -0.1], [0.0, 0.02]])
    batch = derivatives(0.0, xs, np.array([0.5, -0.5]), p)
    for j in range(2):
        np.testing.assert_allclose(batch[:, j], derivatives(0.0, xs[:, j], [0.5, -0.5][j], p),
                                   rtol=1e-14)


def test_invalid_params() -> None:
    with pytest.raises(ValueError, match='b and u0 must be > 0'):
        Diving3Params(u0=1.5, b=-0.1, m_qq=0.0, m_uq=0.0, zg_w=0.0)
    with pytest.raises(ValueError, match='zg_w must be a finite number'):
        Diving3Params(u0=1.5, b=0.1, m_qq=0.0, m_uq=0.0, zg_w=float('nan'))
