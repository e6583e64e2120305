"""The scalar and batch backends compute the same thing (to rounding)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from auv_dive_core.backend import SCALAR, batch


def _law(xp, x, w, v):
    """A small branch-free computation written once against the backend."""
    s = xp.tanh(x / 2.0)
    y = xp.where(x > 0.5, xp.clip(3.0 * x, -1.0, 1.0), s * s)
    return y + xp.dot(w, v) + xp.sqrt(xp.maximum(x, 0.0)) - xp.minimum(x, 0.0)


def test_scalar_and_batch_agree_per_vehicle():
    rng = np.random.default_rng(1)
    n, k = 7, 68
    x = rng.normal(size=n)
    w, v = rng.normal(size=(k, n)), rng.normal(size=(k, n))
    out = _law(batch(n), x, w, v)
    for i in range(n):
        one = _law(SCALAR, float(x[i]), w[:, i].copy(), v[:, i].copy())
        assert isinstance(one, float)
        np.testing.assert_allclose(out[i], one, rtol=1e-13, atol=1e-13)


def test_batch_dot_does_not_depend_on_the_batch():
    rng = np.random.default_rng(2)
    w, v = rng.normal(size=(68, 40)), rng.normal(size=(68, 40))
    full = batch(40).dot(w, v)
    for n in (1, 2, 3, 17):
        part = batch(n).dot(w[:, :n].copy(), v[:, :n].copy())
        assert np.array_equal(part, full[:n])


def test_clip_passes_nan_and_where_selects():
    assert math.isnan(SCALAR.clip(float('nan'), -1.0, 1.0))
    assert np.isnan(batch(2).clip(np.array([np.nan, 5.0]), -1.0, 1.0)[0])
    assert SCALAR.clip(5.0, -1.0, 1.0) == 1.0 and SCALAR.clip(-5.0, -1.0, 1.0) == -1.0
    assert SCALAR.where(True, 1.0, 2.0) == 1.0 and SCALAR.where(False, 1.0, 2.0) == 2.0
    np.testing.assert_array_equal(batch(2).where(np.array([True, False]), 1.0, 2.0),
                                  [1.0, 2.0])


def test_outer_and_matvec_agree():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(4, 3)), rng.normal(size=(5, 3))
    m = rng.normal(size=(4, 5, 3))
    xb = batch(3)
    for i in range(3):
        np.testing.assert_allclose(xb.outer(a, b)[:, :, i], SCALAR.outer(a[:, i], b[:, i]))
        np.testing.assert_allclose(xb.matvec(m, b)[:, i], SCALAR.matvec(m[:, :, i], b[:, i]))


def test_full_and_scalar_shapes():
    assert SCALAR.full(2.0) == 2.0 and SCALAR.full(1.0, 3).shape == (3,)
    assert batch(4).full(2.0).shape == (4,) and batch(4).full(1.0, 3).shape == (3, 4)
    assert batch(3).scalar(1.5).tolist() == [1.5, 1.5, 1.5]
    assert isinstance(SCALAR.scalar(np.float64(1.5)), float)
    with pytest.raises(ValueError, match='n >= 1'):
        batch(0)


def test_vector_helpers_agree_per_vehicle() -> None:
    rng = np.random.default_rng(4)
    n = 3
    a, b = rng.normal(size=(6, n)), rng.normal(size=(4, n))
    xb = batch(n)
    kron, pre, pre_f = xb.kron(a, b), xb.prepend((b[0], b[1]), a), xb.prepend((2.0,), a)
    stacked = xb.stack([a[0], 2.0, a[1] > 0.0])          # arrays, floats and masks
    assert kron.shape == (24, n) and pre.shape == (8, n) and stacked.shape == (3, n)
    np.testing.assert_array_equal(pre_f[0], [2.0] * n)
    for i in range(n):
        np.testing.assert_array_equal(kron[:, i], np.kron(a[:, i], b[:, i]))
        np.testing.assert_array_equal(SCALAR.kron(a[:, i], b[:, i]), kron[:, i])
        head = (float(b[0, i]), float(b[1, i]))
        np.testing.assert_array_equal(SCALAR.prepend(head, a[:, i]), pre[:, i])
        np.testing.assert_array_equal(pre[:, i], np.concatenate([head, a[:, i]]))
        np.testing.assert_array_equal(
            SCALAR.stack([float(a[0, i]), 2.0, bool(a[1, i] > 0.0)]), stacked[:, i])
        assert SCALAR.entries(a[:, i], (4, 1)) == [a[4, i], a[1, i]]
        assert all(isinstance(x, float) for x in SCALAR.entries(a[:, i], (4, 1)))
    np.testing.assert_array_equal(np.array(xb.entries(a, (4, 1))), a[[4, 1]])
    assert SCALAR.full_vector(2.0, 3).tolist() == [2.0] * 3
    assert xb.full_vector(2.0, 2).shape == (2, n)


def test_logical_ops_abs_and_vector_coercion() -> None:
    xb = batch(2)
    m1, m2 = np.array([True, False]), np.array([True, True])
    np.testing.assert_array_equal(xb.logical_and(m1, m2), [True, False])
    np.testing.assert_array_equal(xb.logical_or(m1, ~m2), [True, False])
    np.testing.assert_array_equal(xb.logical_not(m1), [False, True])
    assert SCALAR.logical_and(True, False) is False and SCALAR.logical_or(False, True) is True
    assert SCALAR.logical_not(0.0) is True and SCALAR.abs(-2.5) == 2.5
    np.testing.assert_array_equal(xb.abs(np.array([-1.0, 2.0])), [1.0, 2.0])
    assert xb.any(m1) and not xb.all(m1) and xb.any(True) and not xb.any(False)
    src = np.ones(6)
    v = SCALAR.vector(src, 6)
    v[0] = 5.0
    assert src[0] == 1.0                                   # a copy
    with pytest.raises(ValueError, match=r'shape \(6,\)'):
        SCALAR.vector(np.ones(5), 6)
    with pytest.raises(ValueError, match=r'shape \(6, 2\)'):
        xb.vector(np.ones((6, 3)), 6)
    np.testing.assert_array_equal(xb.scalar(np.array([1.0, 2.0])), [1.0, 2.0])
    np.testing.assert_array_equal(xb.scalar(3), [3.0, 3.0])


def test_three_way_or_and_per_vehicle_clip_bounds_agree() -> None:
    """The fused primitives: ``logical_or(a, b, c)`` and ``clip`` with per-vehicle bounds."""
    xb = batch(8)
    bits = np.array([[(i >> j) & 1 for i in range(8)] for j in range(3)], dtype=bool)
    out = xb.logical_or(bits[0], bits[1], bits[2])
    np.testing.assert_array_equal(out, np.logical_or(np.logical_or(bits[0], bits[1]),
                                                     bits[2]))
    np.testing.assert_array_equal(xb.logical_or(bits[0], bits[1]), bits[0] | bits[1])
    for i in range(8):
        a, b, c = (bool(x) for x in bits[:, i])
        assert SCALAR.logical_or(a, b, c) is bool(out[i])
        assert SCALAR.logical_or(a, b) is (a or b)
    x = np.array([-3.0, -1.0, 0.5, 2.0, 7.0, np.nan, -0.25, 1.5])
    lim = np.array([1.0, 2.0, 0.25, 2.0, 5.0, 1.0, 0.5, 1.0])
    got = xb.clip(x, -lim, lim)
    np.testing.assert_array_equal(got, np.minimum(np.maximum(x, -lim), lim))
    for i in range(8):
        one = SCALAR.clip(float(x[i]), float(-lim[i]), float(lim[i]))
        assert one == got[i] or (math.isnan(one) and math.isnan(got[i]))
