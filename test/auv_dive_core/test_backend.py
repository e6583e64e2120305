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
