"""specialise: the same results as the function it was made from, with the settings folded."""
from __future__ import annotations

import dataclasses
import importlib
import math
import random
import sys
import traceback
from typing import Any

import numpy as np
import pytest

from auv_dive_core import specialise as sp
from auv_dive_core.backend import SCALAR, ScalarBackend
from auv_dive_core.specialise import specialise


@dataclasses.dataclass(frozen=True)
class Inner:
    gain: float
    on: bool


@dataclasses.dataclass(frozen=True)
class Settings:
    mode: str
    k: float
    pair: tuple[float, float]
    inner: Inner
    table: Any


def helper(cfg: Inner, x: float) -> float:
    """A callee that takes a part of the settings: specialised at its call site."""
    if cfg.on:
        return cfg.gain * x
    return -x


def toy(s: Settings, x: float, xp: Any) -> tuple[float, float]:
    """Branches on settings, aliases, a callee, backend calls and an object attribute."""
    mode = s.mode
    a, b = s.pair
    inner = s.inner
    if mode == 'double':
        y = 2.0 * x
    elif mode in ('neg', 'minus'):
        y = -x
    else:
        y = x
    y = xp.clip(y + a, -b, b) if inner.on and s.k > 0.0 else y
    z = helper(inner, y) + s.table[0]
    w = xp.where(x > 0.0, xp.maximum(y, z), xp.minimum(y, z))
    return w, xp.logical_or(y > 1.0, not inner.on)


def nested(s: Settings, xs: list[float]) -> list[float]:
    """A lambda reading a name assigned from the settings (left as written)."""
    k = s.k
    mode = s.mode
    scale = (lambda v: k * v) if mode == 'double' else (lambda v: -v)
    return sorted(map(scale, xs), key=lambda v: abs(v - k))


def divide(s: Settings, x: float) -> float:
    """A division by a gain on one branch only."""
    if x > 0.0:
        return x / s.k * (1.0 / s.k)
    return 0.0


def raising(s: Settings, x: float) -> float:
    """Raises on a known line when x < 0."""
    if s.mode == 'double':
        x = 2.0 * x
    if x < 0.0:
        raise ValueError('negative')          # RAISE_LINE
    return x


def _settings(mode: str = 'double', k: float = 1.0, on: bool = True,
              pair: tuple[float, float] = (0.5, 3.0), gain: float = 1.5) -> Settings:
    return Settings(mode, k, pair, Inner(gain, on), np.array([0.25, 1.0]))


@pytest.fixture
def callee_packages(monkeypatch: pytest.MonkeyPatch) -> None:
    """Let the toy's callee (a test module function) be specialised too."""
    monkeypatch.setattr(sp, 'SPECIALISE_PACKAGES', sp.SPECIALISE_PACKAGES + (__name__,))


@pytest.mark.parametrize('mode', ['double', 'neg', 'plain'])
@pytest.mark.parametrize('on', [True, False])
@pytest.mark.parametrize('k', [1.0, -1.0])
def test_same_results_as_the_function(mode: str, on: bool, k: float,
                                      callee_packages: None) -> None:
    s = _settings(mode, k, on)
    fast = specialise(toy, {'s': s, 'xp': SCALAR})
    assert fast is not toy and fast.__wrapped__ is toy
    rng = random.Random(3)
    for x in [0.0, -0.0, math.inf, -math.inf, math.nan] + [rng.uniform(-5, 5)
                                                           for _ in range(300)]:
        want, got = toy(s, x, SCALAR), fast(s, x, SCALAR)
        assert [repr(v) for v in got] == [repr(v) for v in want], x


def test_branches_on_settings_are_gone(callee_packages: None) -> None:
    fast = specialise(toy, {0: _settings('double'), 2: SCALAR})
    names = fast.__code__.co_names
    assert 'mode' not in fast.__code__.co_varnames        # folded to a literal
    assert 'clip' not in names and 'where' not in names    # inlined templates
    assert 'neg' not in fast.__code__.co_consts            # the dead branch's literal
    assert 'double' not in fast.__code__.co_consts


def _compiled(fn: Any) -> int:
    """How many specialisations of ``fn`` were compiled so far."""
    return len(sp._CACHE.get((fn, False), []))


def test_a_gain_change_reuses_the_compiled_code(callee_packages: None) -> None:
    sp._CACHE.pop((toy, False), None)          # (earlier tests compiled other settings)
    a = specialise(toy, {'s': _settings(), 'xp': SCALAR})
    n = _compiled(toy)
    b = specialise(toy, {'s': _settings(), 'xp': SCALAR})
    # other gains deciding every test the same way: the same code, their own values
    c = specialise(toy, {'s': _settings(k=2.0, gain=-3.0, pair=(-0.0, 4.0)), 'xp': SCALAR})
    assert _compiled(toy) == n
    assert a.__code__.co_code == b.__code__.co_code == c.__code__.co_code
    for x in (-2.0, -0.0, 0.0, 0.7, 3.0):
        s = _settings(k=2.0, gain=-3.0, pair=(-0.0, 4.0))
        assert [repr(v) for v in c(s, x, SCALAR)] == [repr(v) for v in toy(s, x, SCALAR)]
    # a gain that decides a test the other way (s.k > 0.0) is a new specialisation
    d = specialise(toy, {'s': _settings(k=-1.0), 'xp': SCALAR})
    assert _compiled(toy) == n + 1 and d.__code__.co_code != a.__code__.co_code
    # a structural setting (a str, a bool) is always its own specialisation
    specialise(toy, {'s': _settings(mode='neg'), 'xp': SCALAR})
    assert _compiled(toy) == n + 2


def test_an_object_attribute_stays_live_and_is_rebound() -> None:
    s1, s2 = _settings(), _settings()
    s2.table[0] = 10.0                # a different array: same code, its own closure
    f1 = specialise(toy, {'s': s1, 'xp': SCALAR})
    f2 = specialise(toy, {'s': s2, 'xp': SCALAR})
    assert f1.__code__.co_code == f2.__code__.co_code
    assert f1(s1, 1.0, SCALAR) == toy(s1, 1.0, SCALAR)
    assert f2(s2, 1.0, SCALAR) == toy(s2, 1.0, SCALAR) != f1(s1, 1.0, SCALAR)


def test_a_gain_python_would_fold_keeps_its_value() -> None:
    """``1.0 / s.k`` with k = 0: not folded at specialisation, raises where it runs."""
    fast = specialise(divide, {'s': _settings(k=4.0)})
    assert fast(_settings(k=4.0), 2.0) == divide(_settings(k=4.0), 2.0) == 0.125
    zero = specialise(divide, {'s': _settings(k=0.0)})
    assert zero(_settings(k=0.0), -1.0) == 0.0           # the branch without the division
    with pytest.raises(ZeroDivisionError):
        zero(_settings(k=0.0), 1.0)


def test_a_rebound_global_callee_is_seen(monkeypatch: pytest.MonkeyPatch,
                                         callee_packages: None) -> None:
    s = _settings()
    before = specialise(toy, {'s': s, 'xp': SCALAR})(s, 1.0, SCALAR)
    monkeypatch.setattr(sys.modules[__name__], 'helper', lambda cfg, x: 100.0)
    after = specialise(toy, {'s': s, 'xp': SCALAR})(s, 1.0, SCALAR)
    assert after == toy(s, 1.0, SCALAR) != before


def test_a_nested_scope_keeps_the_names_it_reads() -> None:
    for mode in ('double', 'plain'):
        s = _settings(mode, k=1.5)
        fast = specialise(nested, {'s': s})
        assert fast is not nested
        assert fast(s, [3.0, -1.0, 0.5]) == nested(s, [3.0, -1.0, 0.5])


def test_tracebacks_point_at_the_source_line() -> None:
    fast = specialise(raising, {'s': _settings('plain')})
    assert fast is not raising
    with pytest.raises(ValueError, match='negative') as info:
        fast(_settings('plain'), -1.0)
    frame = traceback.extract_tb(info.tb)[-1]
    assert frame.filename == __file__
    assert frame.line is not None and frame.line.endswith('# RAISE_LINE')


def test_what_cannot_be_specialised_is_returned_as_is(tmp_path: Any,
                                                      monkeypatch: pytest.MonkeyPatch) -> None:
    def closure(s: Settings) -> float:
        return s.k + len(tmp_path.parts)

    assert specialise(closure, {'s': _settings()}) is closure
    monkeypatch.setenv(sp.ENV_SWITCH, '0')               # switched off: as written
    assert specialise(toy, {'s': _settings(), 'xp': SCALAR}) is toy
    monkeypatch.delenv(sp.ENV_SWITCH)
    assert specialise(toy, {'s': _settings(), 'xp': SCALAR}) is not toy
    assert specialise(len, {0: 'x'}) is len
    assert specialise(toy, {}) is toy
    with pytest.raises(ValueError, match='no positional parameter 5'):
        specialise(toy, {5: 1.0})
    # a module whose file changed after import: its source no longer tells its code
    path = tmp_path / 'spec_changed.py'
    path.write_text('def f(s):\n    return s.k + 1.0\n')
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module('spec_changed')
    path.write_text('def f(s):\n    return s.k - 1.0\n')
    importlib.invalidate_caches()
    import linecache
    linecache.checkcache(str(path))
    assert specialise(mod.f, {'s': _settings()}) is mod.f


@pytest.mark.parametrize('name', sorted(ScalarBackend.inline_templates))
def test_inline_templates_are_the_methods(name: str) -> None:
    template = eval(ScalarBackend.inline_templates[name])  # noqa: S307 (our own literal)
    method = getattr(SCALAR, name)
    values = [0.0, -0.0, 1.0, -2.5, 3.0, math.inf, -math.inf, math.nan, True, False]
    n = template.__code__.co_argcount
    rng = random.Random(7)
    for _ in range(400):
        args = [rng.choice(values) for _ in range(n)]
        if name == 'clip' and not args[1] <= args[2]:
            continue                              # the method's contract: lo <= hi
        assert repr(template(*args)) == repr(method(*args)), args


def test_zero_products_drop_only_zero_terms() -> None:
    from auv_dive_sim.remus100 import _rhs, load_params
    c = load_params().constants
    fast = specialise(_rhs, {2: c}, zero_products=True)
    assert fast is not _rhs and len(fast.__code__.co_code) < len(_rhs.__code__.co_code)
    plain = specialise(_rhs, {2: c})
    rng = random.Random(5)
    for i in range(3000):
        x = [rng.gauss(0.0, 1.0) for _ in range(12)]
        u = [rng.gauss(0.0, 0.3) for _ in range(9)]
        if i % 2:
            x[1::2] = [0.0] * 6               # every other state exactly zero
        want = _rhs(x, u, c)
        assert fast(x, u, c) == want          # the same values (== ignores a zero's sign)
        assert [repr(v) for v in plain(x, u, c)] == [repr(v) for v in want]
