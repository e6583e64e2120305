"""
Specialise a function for arguments that stay fixed for its lifetime (settings, backend).

A law's step is written once over a backend ``xp`` and a settings value ``s``; most of its
branches test settings (``if s.planar:``) and most of its scalar backend calls are one-line
functions. ``specialise(step, {'s': settings, 'xp': SCALAR})`` returns a function with
the same signature and the same results, bit for bit, generated from the same source, in
which

* an attribute of a bound value that is a plain constant (``bool``, ``int``, ``str``,
  ``None`` or a tuple of those) is a literal, and so is a local name assigned once, at
  the top of the body, from such an attribute (``exact = ks.exact``);
* a ``float`` attribute (a gain) decides the tests it appears in (``if s.d_gamma > 0.0``),
  arithmetic of gains and literals (``-k1``, ``0.5 * g``) is computed once, and what is
  left is a literal whose value each instance puts into its own copy of the code: the
  compiled code holds for every value that decides those tests the same way, so a new
  gain reuses it (no compile; a live parameter update takes under a millisecond);
* an expression over literals is evaluated (``not``, ``and``/``or``, comparisons,
  arithmetic) and an ``if`` with a literal test keeps only the branch it takes;
* any other attribute of a bound value (an array, a dict, a method) is a closure variable;
* a call of a module-level function of the allowed packages that passes a bound value, a
  part of one or a literal is a call of that function specialised for those arguments;
* a call of a bound object's method that has an inline template (its class's
  ``inline_templates``, e.g. :class:`~auv_dive_core.backend.ScalarBackend`), with names
  or literals as arguments, is the template's expression.

Contract: a bound value and everything reachable from it through attributes must not
change while the specialised function is in use (frozen dataclasses, NamedTuples, the
backends); build a new one after a change. The generated code keeps the source's file
name and line numbers, so tracebacks and coverage point at the original lines. Compiled
code is cached per function and reused whenever what it relied on (the literals it
folded, the outcome of the tests it decided) holds for the new values.
"""
from __future__ import annotations

import __future__
import ast
import copy
import inspect
import operator
import os
import struct
import textwrap
import types
from collections.abc import Callable, Mapping, Sequence
from typing import Any

__all__ = ['specialise', 'SPECIALISE_PACKAGES', 'ENV_SWITCH']

#: ``AUV_DIVE_SPECIALISE=0`` turns specialisation off (every function runs as written)
ENV_SWITCH = 'AUV_DIVE_SPECIALISE'

#: functions of modules under these package prefixes are specialised at their call sites
SPECIALISE_PACKAGES: tuple[str, ...] = ('auv_dive_',)

_SIMPLE = (bool, int, float, str, type(None))
_FUTURE_FLAGS = __future__.annotations.compiler_flag
_MAX_DEPTH = 4

_BINOPS: dict[type, Callable[[Any, Any], Any]] = {
    ast.Add: operator.add, ast.Sub: operator.sub, ast.Mult: operator.mul,
    ast.Div: operator.truediv, ast.FloorDiv: operator.floordiv, ast.Mod: operator.mod,
    ast.Pow: operator.pow}
_CMPOPS: dict[type, Callable[[Any, Any], Any]] = {
    ast.Eq: operator.eq, ast.NotEq: operator.ne, ast.Lt: operator.lt, ast.LtE: operator.le,
    ast.Gt: operator.gt, ast.GtE: operator.ge, ast.Is: operator.is_,
    ast.IsNot: operator.is_not, ast.In: lambda a, b: a in b,
    ast.NotIn: lambda a, b: a not in b}

Path = tuple[str | int, ...]     # a bound parameter, then attribute names or tuple indices


def _simple(v: Any) -> bool:
    """Whether ``v`` is folded into a literal (exact types: a numpy scalar is not)."""
    if type(v) in _SIMPLE:
        return True
    return type(v) is tuple and all(_simple(x) for x in v)


def _same(a: Any, b: Any) -> bool:
    """Equality of two simple values that tells 0.0 from -0.0 and NaN from everything."""
    if type(a) is not type(b):
        return False
    if type(a) is tuple:
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if type(a) is float:
        return float.hex(a) == float.hex(b)
    return bool(a == b)


def _literal(value: Any, where: ast.AST) -> ast.expr:
    node = ast.Constant(value)
    return ast.copy_location(node, where)


class _Unresolved(Exception):
    """A path does not resolve on the bound values."""


def _resolve(roots: Mapping[str, Any], path: Path) -> Any:
    try:
        v = roots[path[0]]                      # type: ignore[index]
        for step in path[1:]:
            v = v[step] if isinstance(step, int) else getattr(v, step)
    except (KeyError, AttributeError, IndexError, TypeError) as exc:
        raise _Unresolved(path) from exc
    return v


def _has_float(v: Any) -> bool:
    return type(v) is float or (type(v) is tuple and any(_has_float(x) for x in v))


#: a value computed from the bound values: ('p', path) one of them, ('v', x) a literal,
#: ('b', op, a, b) and ('u', op, a) binary and unary -/+ arithmetic of such
Expr = tuple[Any, ...]

#: what generated code relies on: ('value', e, v) the exact value of Expr e, ('type', e, t)
#: its type, ('test', operands, ops, outcome) the outcome of a comparison (ops) or of a
#: truth test (ops None) over Exprs
Dep = tuple[Any, ...]


def _eval(e: Expr, roots: Mapping[str, Any]) -> Any:
    """Return the value of an Expr for the bound values ``roots``."""
    kind = e[0]
    if kind == 'p':
        return _resolve(roots, e[1])
    if kind == 'v':
        return e[1]
    if kind == 'b':
        return _BINOPS[e[1]](_eval(e[2], roots), _eval(e[3], roots))
    return -_eval(e[2], roots) if e[1] is ast.USub else +_eval(e[2], roots)


def _holds(dep: Dep, roots: Mapping[str, Any]) -> bool:
    """Tell whether ``dep`` holds for the bound values ``roots``."""
    try:
        if dep[0] == 'value':
            return _same(_eval(dep[1], roots), dep[2])
        if dep[0] == 'type':
            return type(_eval(dep[1], roots)) is dep[2]
        _, operands, ops, outcome = dep
        values = [_eval(x, roots) for x in operands]
        if ops is None:
            return bool(values[0]) is outcome
        return all(_CMPOPS[op](a, b) for op, a, b in zip(ops, values, values[1:])) is outcome
    except (_Unresolved, TypeError, ValueError, ArithmeticError):
        return False


class _Compiled:
    """Compiled maker of one specialisation and what it depends on."""

    def __init__(self, maker: Callable[..., Any], deps: list[Dep],
                 callees: list[tuple[str, Any]], closure: list[tuple[str, Any]],
                 markers: list[Expr], scope: Mapping[str, Any]) -> None:
        self.maker = maker
        self.deps = deps          # what the generated code relies on (see Dep)
        self.callees = callees    # (global name, function) specialised at a call site
        self.closure = closure    # ('path', Path) | ('call', (fn, bindings)) | ('value', v)
        self.markers = markers    # the Expr of each marker literal, by index
        self.scope = scope        # the function's module globals

    def matches(self, roots: Mapping[str, Any]) -> bool:
        for name, target in self.callees:
            if self.scope.get(name) is not target:
                return False
        return all(_holds(dep, roots) for dep in self.deps)


_CACHE: dict[Any, list[_Compiled]] = {}


def specialise(fn: Callable[..., Any], bound: Mapping[str | int, Any],
               zero_products: bool = False, _depth: int = 0) -> Callable[..., Any]:
    """
    Return ``fn`` specialised for the parameters in ``bound`` (see the module doc).

    ``bound`` maps a parameter (its name, or its position among the positional ones) to
    the value it will always be passed. The result takes the same arguments as ``fn``.
    ``fn`` itself is returned when it cannot be specialised (no source, a closure, a
    generator, a bound parameter it reassigns, ``global``/``nonlocal``), and always with
    the environment variable ``AUV_DIVE_SPECIALISE=0`` (run the code as written).

    ``zero_products``: also drop the terms of a sum that are products with a literal
    ``0.0`` factor (e.g. a vehicle's zero coefficients in its dynamics). Exact for finite
    operands except for the sign of a zero result (``-0.0 + 0.0 * x`` is ``+0.0``, the
    specialised ``-0.0``); a non-finite operand no longer turns the dropped term NaN. Not
    passed on to the functions it calls.
    """
    if (not isinstance(fn, types.FunctionType) or fn.__closure__ or not bound
            or os.environ.get(ENV_SWITCH, '1') == '0'):
        return fn
    code = fn.__code__
    if code.co_flags & (inspect.CO_GENERATOR | inspect.CO_COROUTINE
                        | inspect.CO_ASYNC_GENERATOR):
        return fn
    positional = code.co_varnames[:code.co_argcount]
    roots: dict[str, Any] = {}
    for key, value in bound.items():
        if isinstance(key, int):
            if not 0 <= key < len(positional):
                msg = f'{fn.__qualname__} has no positional parameter {key}'
                raise ValueError(msg)
            key = positional[key]
        roots[key] = value
    entries = _CACHE.setdefault((fn, zero_products), [])
    for entry in entries:
        if entry.matches(roots):
            return _instantiate(entry, roots, _depth)
    try:
        entry = _compile(fn, roots, _depth, zero_products)
    except _CannotSpecialise:
        return fn
    entries.append(entry)
    return _instantiate(entry, roots, _depth)


def _instantiate(entry: _Compiled, roots: Mapping[str, Any], depth: int) -> Callable[..., Any]:
    values = []
    for kind, what in entry.closure:
        if kind == 'path':
            values.append(_resolve(roots, what))
        elif kind == 'value':
            values.append(what)
        elif kind == 'expr':
            values.append(_eval(what, roots))
        else:
            callee, binding = what
            values.append(specialise(callee, {p: _binding_value(roots, b)
                                              for p, b in binding.items()}, False, depth + 1))
    out: Callable[..., Any] = entry.maker(*values)
    if entry.markers:
        out.__code__ = _with_values(out.__code__, [_eval(e, roots) for e in entry.markers])
    return out


def _binding_value(roots: Mapping[str, Any], b: tuple[str, Any]) -> Any:
    if b[0] == 'path':
        return _resolve(roots, b[1])
    return _eval(b[1], roots) if b[0] == 'expr' else b[1]


class _CannotSpecialise(Exception):
    pass


def _stores(fdef: ast.FunctionDef) -> dict[str, int]:
    """How often each name is bound in ``fdef`` (parameters count once)."""
    counts: dict[str, int] = {}
    a = fdef.args
    for arg in [*a.posonlyargs, *a.args, *a.kwonlyargs, a.vararg, a.kwarg]:
        if arg is not None:
            counts[arg.arg] = counts.get(arg.arg, 0) + 1
    for node in ast.walk(fdef):
        if isinstance(node, (ast.Global, ast.Nonlocal)):
            raise _CannotSpecialise
        if isinstance(node, ast.Name) and isinstance(node.ctx, (ast.Store, ast.Del)):
            counts[node.id] = counts.get(node.id, 0) + 1
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)) \
                and node is not fdef:
            counts[node.name] = counts.get(node.name, 0) + 2
        elif isinstance(node, (ast.Import, ast.ImportFrom)):
            for alias in node.names:
                name = (alias.asname or alias.name).split('.')[0]
                counts[name] = counts.get(name, 0) + 2
        elif isinstance(node, ast.ExceptHandler) and node.name:
            counts[node.name] = counts.get(node.name, 0) + 2
    return counts


def _compile(fn: types.FunctionType, roots: Mapping[str, Any], depth: int,
             zero_products: bool) -> _Compiled:
    try:
        source = textwrap.dedent(inspect.getsource(fn))
    except (OSError, TypeError) as exc:
        raise _CannotSpecialise from exc
    tree = ast.parse(source)
    if len(tree.body) != 1 or not isinstance(tree.body[0], ast.FunctionDef):
        raise _CannotSpecialise
    fdef = tree.body[0]
    if fdef.name != fn.__name__:
        raise _CannotSpecialise
    ast.increment_lineno(tree, fn.__code__.co_firstlineno - 1)
    if not _same_code(tree, fn):
        raise _CannotSpecialise        # the file changed since the module was loaded
    counts = _stores(fdef)
    params = {a.arg for a in [*fdef.args.posonlyargs, *fdef.args.args, *fdef.args.kwonlyargs]}
    for name in roots:
        if name not in params or counts.get(name, 0) != 1:
            raise _CannotSpecialise
    folder = _Folder(fn, roots, counts, depth, zero_products)
    folder.scan_aliases(fdef)
    fdef.decorator_list = []
    fdef.returns = None
    for arg in [*fdef.args.posonlyargs, *fdef.args.args, *fdef.args.kwonlyargs,
                fdef.args.vararg, fdef.args.kwarg]:
        if arg is not None:
            arg.annotation = None
    fdef.body = [_Untag(folder).visit(x) for x in folder.statements(fdef.body)]
    # defaults are evaluated once, by the original def: keep its values
    fdef.args.defaults = [folder.closure_value(v, fdef) for v in (fn.__defaults__ or ())]
    kw = fn.__kwdefaults__ or {}
    fdef.args.kw_defaults = [None if a.arg not in kw else folder.closure_value(kw[a.arg], fdef)
                             for a in fdef.args.kwonlyargs]
    names = [name for name, _ in folder.closure]
    # def _specialised_maker(<closure names>): <fdef>; return <fdef.name>
    maker = ast.parse(f'def _specialised_maker({", ".join(names)}):\n    pass\n').body[0]
    assert isinstance(maker, ast.FunctionDef)
    maker.body = [fdef, ast.Return(ast.Name(fdef.name, ast.Load()))]
    for node in ast.walk(maker):
        if node is not fdef and not hasattr(node, 'lineno') or node is maker:
            ast.copy_location(node, fdef)
    module = ast.Module(body=_module_imports(fn) + [maker], type_ignores=[])
    ast.fix_missing_locations(module)
    code = compile(module, fn.__code__.co_filename, 'exec', dont_inherit=True,
                   flags=fn.__code__.co_flags & _FUTURE_FLAGS)
    namespace: dict[str, Any] = {}
    exec(code, fn.__globals__, namespace)  # noqa: S102  (our own source, transformed)
    raw = namespace['_specialised_maker']

    def maker_fn(*values: Any) -> Callable[..., Any]:
        out = raw(*values)
        out.__doc__ = fn.__doc__
        out.__module__ = fn.__module__
        out.__qualname__ = fn.__qualname__
        out.__wrapped__ = fn
        return out  # type: ignore[no-any-return]

    markers = sorted(folder.markers, key=lambda e: _marker_index(folder.markers[e]) or 0)
    return _Compiled(maker_fn, folder.deps, folder.callees,
                     [kind for _, kind in folder.closure], markers, fn.__globals__)


def _module_imports(fn: types.FunctionType) -> list[ast.stmt]:
    """
    Return the import statements of ``fn``'s module, under ``if False:`` (never run).

    The compiler treats a name a module imports as a module (an attribute load, not a
    method call); with these in front, ``fn`` alone compiles as it did in its module.
    """
    key = fn.__code__.co_filename
    cached = _IMPORTS.get(key)
    if cached is None:
        try:
            with open(key, encoding='utf-8') as f:
                module = ast.parse(f.read())
        except (OSError, SyntaxError, ValueError):
            module = ast.Module(body=[], type_ignores=[])
        found = [n for n in ast.walk(module) if isinstance(n, (ast.Import, ast.ImportFrom))
                 and not (isinstance(n, ast.ImportFrom) and n.module == '__future__')
                 and _top_level(module, n)]
        body: list[ast.stmt] = list(found)
        cached = [ast.If(test=ast.Constant(False), body=body, orelse=[])] if body else []
        _IMPORTS[key] = cached
    return copy.deepcopy(cached)


def _top_level(module: ast.Module, node: ast.AST) -> bool:
    """Whether ``node`` is outside every function and class of ``module``."""
    for stmt in module.body:
        if isinstance(stmt, (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef)):
            if any(n is node for n in ast.walk(stmt)):
                return False
    return True


_IMPORTS: dict[str, list[ast.stmt]] = {}


def _same_code(tree: ast.Module, fn: types.FunctionType) -> bool:
    """Whether the source compiles to the bytecode ``fn`` runs (the file is unchanged)."""
    probe = ast.Module(body=_module_imports(fn) + tree.body, type_ignores=[])
    ast.fix_missing_locations(probe)
    try:
        code = compile(probe, fn.__code__.co_filename, 'exec', dont_inherit=True,
                       flags=fn.__code__.co_flags & _FUTURE_FLAGS)
    except SyntaxError:
        return False
    inner = [c for c in code.co_consts if isinstance(c, types.CodeType)]
    return len(inner) == 1 and inner[0].co_code == fn.__code__.co_code


class _Folder(ast.NodeTransformer):
    """Substitute the bound values and fold what becomes constant."""

    def __init__(self, fn: types.FunctionType, roots: Mapping[str, Any],
                 counts: Mapping[str, int], depth: int, zero_products: bool) -> None:
        self.fn = fn
        self.zero_products = zero_products
        self.roots = roots
        self.counts = counts
        self.depth = depth
        self.paths: dict[str, Path] = {n: (n,) for n in roots}   # names of bound objects
        self.consts: dict[str, tuple[Any, Path | None]] = {}      # names folded: (value, path)
        self.drop: set[int] = set()                               # statements removed
        self.deps: list[Dep] = []
        self.markers: dict[Expr, float] = {}                      # bound floats left in code
        self.callees: list[tuple[str, Any]] = []
        self.closure: list[tuple[str, tuple[str, Any]]] = []      # (name, kind)
        self._closure_names: dict[Any, str] = {}
        code = fn.__code__
        self._taken = set(code.co_names) | set(code.co_varnames) | set(fn.__globals__)

    # -- bookkeeping --------------------------------------------------------------
    def _dep(self, path: Path, value: Any) -> None:
        """Rely on ``value`` at ``path``: exactly if simple, else on its type."""
        self.deps.append(('value', ('p', path), value) if _simple(value) else
                         ('type', ('p', path), type(value)))

    def _constant(self, value: Any, path: Path | None, where: ast.AST) -> ast.expr:
        """Return the literal of a bound value: a float carries its path (see _Untag)."""
        node = _literal(value, where)
        if path is not None:
            if type(value) is float:
                node.sp_expr = ('p', path)        # type: ignore[attr-defined]
            else:
                self._dep(path, value)
        return node

    def _tests(self, nodes: Sequence[ast.expr], ops: Sequence[type] | None,
               outcome: bool) -> None:
        """Rely on a test over literals (some carrying a path) deciding ``outcome``."""
        if any(_tagged(n) for n in nodes):
            operands = tuple(_expr(n) for n in nodes)
            self.deps.append(('test', operands, None if ops is None else tuple(ops),
                              outcome))

    def _truth_of(self, node: ast.Constant) -> bool:
        """Return a literal's truth value, relied on."""
        outcome = bool(node.value)
        self._tests([node], None, outcome)
        return outcome

    def _closure_var(self, key: Any, kind: tuple[str, Any]) -> str:
        name = self._closure_names.get(key)
        if name is None:
            i = len(self.closure)
            name = f'_sp{i}'
            while name in self._taken:
                i += 1
                name = f'_sp{i}'
            self._taken.add(name)
            self._closure_names[key] = name
            self.closure.append((name, kind))
        return name

    def closure_value(self, value: Any, where: ast.AST) -> ast.expr:
        """Return a default argument value: a literal when simple, else a closure variable."""
        if _simple(value):
            return _literal(value, where)
        return ast.Name(self._closure_var(('value', id(value)), ('value', value)), ast.Load())

    def path_of(self, node: ast.AST) -> Path | None:
        """Return the bound path an expression names (``s.kin.k3``), or None."""
        attrs: list[str] = []
        while isinstance(node, ast.Attribute):
            attrs.append(node.attr)
            node = node.value
        if isinstance(node, ast.Name) and node.id in self.paths:
            return self.paths[node.id] + tuple(reversed(attrs))
        return None

    # -- aliases: names assigned once at the top of the body --------------------------
    def scan_aliases(self, fdef: ast.FunctionDef) -> None:
        fdef.body = [part for stmt in fdef.body for part in _split(stmt)]
        # a name a nested def or lambda reads stays a variable (those are left as written)
        nested = {n.id for scope in ast.walk(fdef) if scope is not fdef and isinstance(
                  scope, (ast.FunctionDef, ast.AsyncFunctionDef, ast.Lambda, ast.ClassDef))
                  for n in ast.walk(scope) if isinstance(n, ast.Name)}
        for stmt in fdef.body:
            target: ast.expr | None = None
            value: ast.expr | None = None
            if isinstance(stmt, ast.Assign) and len(stmt.targets) == 1:
                target, value = stmt.targets[0], stmt.value
            elif isinstance(stmt, ast.AnnAssign) and stmt.value is not None and stmt.simple:
                target, value = stmt.target, stmt.value
            if target is None or value is None:
                continue
            path = self.path_of(value)
            if path is not None:
                try:
                    v = _resolve(self.roots, path)
                except _Unresolved:
                    continue
            elif isinstance(value, ast.Name) and value.id in self.consts:
                v, path = self.consts[value.id]      # unpacking a folded tuple
            else:
                continue
            if isinstance(target, ast.Name):
                if self.counts.get(target.id, 0) != 1 or target.id in nested:
                    continue
                if _simple(v) and (type(v) is float or not _has_float(v)):
                    self.consts[target.id] = (v, path)
                    if path is not None and type(v) is not float:
                        self._dep(path, v)
                    self.drop.add(id(stmt))
                elif path is not None and not _simple(v):
                    self._dep(path, v)
                    self.paths[target.id] = path
            elif (isinstance(target, ast.Tuple) and type(v) is tuple and _simple(v)
                  and len(v) == len(target.elts)
                  and all(isinstance(e, ast.Name) and self.counts.get(e.id, 0) == 1
                          and e.id not in nested for e in target.elts)):
                for i, (e, x) in enumerate(zip(target.elts, v)):
                    sub = None if path is None else path + (i,)
                    self.consts[e.id] = (x, sub)          # type: ignore[attr-defined]
                    if sub is not None and type(x) is not float:
                        self._dep(sub, x)
                self.drop.add(id(stmt))

    # -- statements -----------------------------------------------------------------
    def statements(self, body: list[ast.stmt]) -> list[ast.stmt]:
        out: list[ast.stmt] = []
        for stmt in body:
            if id(stmt) in self.drop:
                continue
            new = self.visit(stmt)
            if new is None:
                continue
            if isinstance(new, list):
                out.extend(new)
            else:
                out.append(new)
        return out

    def _block(self, body: list[ast.stmt], where: ast.AST) -> list[ast.stmt]:
        out = self.statements(body)
        return out or [ast.copy_location(ast.Pass(), where)]

    def visit_If(self, node: ast.If) -> Any:
        test = _truth(self.visit(node.test))
        if isinstance(test, ast.Constant):
            return self.statements(node.body if self._truth_of(test) else node.orelse)
        node.test = test
        node.body = self._block(node.body, node)
        node.orelse = self.statements(node.orelse)
        return node

    def visit_While(self, node: ast.While) -> Any:
        node.test = self.visit(node.test)
        if isinstance(node.test, ast.Constant) and not self._truth_of(node.test):
            return self.statements(node.orelse)
        node.body = self._block(node.body, node)
        node.orelse = self.statements(node.orelse)
        return node

    def visit_For(self, node: ast.For) -> Any:
        node.target = self.visit(node.target)
        node.iter = self.visit(node.iter)
        node.body = self._block(node.body, node)
        node.orelse = self.statements(node.orelse)
        return node

    def visit_With(self, node: ast.With) -> Any:
        node.items = [self.visit(i) for i in node.items]
        node.body = self._block(node.body, node)
        return node

    def visit_Try(self, node: ast.Try) -> Any:
        node.body = self._block(node.body, node)
        for h in node.handlers:
            if h.type is not None:
                h.type = self.visit(h.type)
            h.body = self._block(h.body, h)
        node.orelse = self.statements(node.orelse)
        node.finalbody = self.statements(node.finalbody)
        return node

    def visit_AnnAssign(self, node: ast.AnnAssign) -> Any:
        if node.value is None:
            return None
        new = ast.Assign(targets=[node.target], value=self.visit(node.value))
        return ast.copy_location(new, node)

    def visit_FunctionDef(self, node: ast.FunctionDef) -> Any:
        return node          # a nested def keeps its own scope: left as written

    def visit_Lambda(self, node: ast.Lambda) -> Any:
        return node

    # -- expressions ----------------------------------------------------------------
    def visit_Name(self, node: ast.Name) -> Any:
        if isinstance(node.ctx, ast.Load) and node.id in self.consts:
            value, path = self.consts[node.id]
            out = _literal(value, node)           # (its dependency taken at the alias)
            if path is not None and type(value) is float:
                out.sp_expr = ('p', path)         # type: ignore[attr-defined]
            return out
        return node

    def visit_Attribute(self, node: ast.Attribute) -> Any:
        if isinstance(node.ctx, ast.Load):
            path = self.path_of(node)
            if path is not None:
                try:
                    v = _resolve(self.roots, path)
                except _Unresolved:
                    return self.generic_visit(node)
                if type(v) is float or (_simple(v) and not _has_float(v)):
                    return self._constant(v, path, node)
                self._dep(path, v)
                name = self._closure_var(('path', path), ('path', path))
                return ast.copy_location(ast.Name(name, ast.Load()), node)
        return self.generic_visit(node)

    def visit_Tuple(self, node: ast.Tuple) -> Any:
        node = self.generic_visit(node)   # type: ignore[assignment]
        if isinstance(node.ctx, ast.Load) and all(isinstance(e, ast.Constant) and not
                                                  _tagged(e) for e in node.elts):
            return _literal(tuple(e.value for e in node.elts), node)  # type: ignore[attr-defined]
        return node

    def visit_UnaryOp(self, node: ast.UnaryOp) -> Any:
        node.operand = self.visit(node.operand)
        if isinstance(node.operand, ast.Constant):
            v: Any = node.operand.value
            if isinstance(node.op, ast.Not):
                return _literal(not self._truth_of(node.operand), node)
            if _tagged(node.operand):             # -k of a gain k: computed once
                if isinstance(node.op, (ast.USub, ast.UAdd)):
                    out = _literal(-v if isinstance(node.op, ast.USub) else +v, node)
                    out.sp_expr = ('u', type(node.op), _expr(node.operand))  # type: ignore
                    return out
                node.operand = self._variable(node.operand)
                return node
            try:
                if isinstance(node.op, ast.USub):
                    return _literal(-v, node)
                if isinstance(node.op, ast.UAdd):
                    return _literal(+v, node)
            except TypeError:
                return node
        return node

    def visit_BinOp(self, node: ast.BinOp) -> Any:
        node.left, node.right = self.visit(node.left), self.visit(node.right)
        if self.zero_products:
            left, right = node.left, node.right
            if isinstance(node.op, ast.Mult) and ((_pure(right) and self._zero(left))
                                                  or (_pure(left) and self._zero(right))):
                return _literal(0.0, node)
            if isinstance(node.op, (ast.Add, ast.Sub)) and _pure(right) and self._zero(right):
                return left
            if isinstance(node.op, ast.Add) and self._zero(left):
                return right
            if isinstance(node.op, ast.Sub) and self._zero(left):
                return ast.copy_location(ast.UnaryOp(ast.USub(), right), node)
        if (isinstance(node.left, ast.Constant) and isinstance(node.right, ast.Constant)
                and (_tagged(node.left) or _tagged(node.right))):
            op = _BINOPS.get(type(node.op))
            a, b = node.left.value, node.right.value
            try:
                if op is None or type(a) not in (int, float) or type(b) not in (int, float):
                    raise TypeError
                v = op(a, b)
            except (ArithmeticError, TypeError, ValueError):
                # as written, evaluated when it runs (a literal would be folded by Python)
                node.left, node.right = self._variable(node.left), self._variable(node.right)
                return node
            out = _literal(v, node)               # a gain times a literal: computed once
            out.sp_expr = ('b', type(node.op), _expr(node.left),  # type: ignore[attr-defined]
                           _expr(node.right))
            return out
        op = _BINOPS.get(type(node.op))
        if op is not None and isinstance(node.left, ast.Constant) \
                and isinstance(node.right, ast.Constant):
            try:
                v = op(node.left.value, node.right.value)
            except (ArithmeticError, TypeError, ValueError):
                return node
            if _simple(v):
                return _literal(v, node)
        return node

    def visit_Compare(self, node: ast.Compare) -> Any:
        node.left = self.visit(node.left)
        node.comparators = [self.visit(c) for c in node.comparators]
        operands = [node.left, *node.comparators]
        if all(isinstance(o, ast.Constant) for o in operands):
            values = [o.value for o in operands]   # type: ignore[attr-defined]
            try:
                result = all(_CMPOPS[type(op)](a, b)
                             for op, a, b in zip(node.ops, values, values[1:]))
            except (TypeError, KeyError):
                return node
            self._tests(operands, [type(op) for op in node.ops], result)
            return _literal(result, node)
        return node

    def visit_BoolOp(self, node: ast.BoolOp) -> Any:
        is_and = isinstance(node.op, ast.And)
        kept: list[ast.expr] = []
        values = [self.visit(v) for v in node.values]
        for i, v in enumerate(values):
            last = i == len(values) - 1
            if isinstance(v, ast.Constant):
                truth = self._truth_of(v)
                stops = (not truth) if is_and else truth
                if stops:          # the operator returns this operand: the rest is dead
                    kept.append(v)
                    break
                if last or not kept:
                    if last:
                        kept.append(v)
                    continue       # a leading non-stopping literal is skipped
                continue           # a middle non-stopping literal changes nothing
            kept.append(v)
        if len(kept) == 1:
            return kept[0]
        node.values = kept
        return node

    def visit_IfExp(self, node: ast.IfExp) -> Any:
        test = self.visit(node.test)
        if isinstance(test, ast.Constant):
            return self.visit(node.body if self._truth_of(test) else node.orelse)
        node.test = test
        node.body, node.orelse = self.visit(node.body), self.visit(node.orelse)
        return node

    def _variable(self, node: ast.expr) -> ast.expr:
        """Return a bound float as a closure variable (an expression Python cannot fold)."""
        e = getattr(node, 'sp_expr', None)
        if e is None:
            return node
        self.deps.append(('type', e, type(node.value)))    # type: ignore[attr-defined]
        kind = ('path', e[1]) if e[0] == 'p' else ('expr', e)
        return ast.copy_location(ast.Name(self._closure_var(kind, kind), ast.Load()), node)

    def _zero(self, node: ast.expr) -> bool:
        """Tell a literal float zero (either sign), relied on when it is a bound float."""
        if not (isinstance(node, ast.Constant) and type(node.value) is float):
            return False
        zero = node.value == 0.0
        self._tests([node, ast.Constant(0.0)], [ast.Eq], zero)
        return zero

    def visit_Call(self, node: ast.Call) -> Any:
        func = node.func
        node.args = [self.visit(a) for a in node.args]
        node.keywords = [self.visit(k) for k in node.keywords]
        inline = self._inline(node)
        if inline is not None:
            return inline
        if isinstance(func, ast.Name) and self.counts.get(func.id, 0) == 0:
            new = self._specialised_callee(func, node)
            if new is not None:
                node.func = new
                return node
        node.func = self.visit(func)
        return node

    def _inline(self, node: ast.Call) -> ast.expr | None:
        """Return a backend call with an inline template as the template's expression."""
        func = node.func
        if not isinstance(func, ast.Attribute) or node.keywords:
            return None
        owner_path = self.path_of(func.value)
        if owner_path is None:
            return None
        try:
            owner = _resolve(self.roots, owner_path)
        except _Unresolved:
            return None
        template = getattr(type(owner), 'inline_templates', {}).get(func.attr)
        if template is None:
            return None
        args = node.args
        lam = ast.parse(template, mode='eval').body
        if not isinstance(lam, ast.Lambda):
            return None
        names = [a.arg for a in lam.args.args]
        uses = {n: 0 for n in names}
        for sub in ast.walk(lam.body):
            if isinstance(sub, ast.Name) and sub.id in uses:
                uses[sub.id] += 1
        # an argument the template reads more than once must be a name or a literal; one it
        # reads once may be any expression that cannot raise (evaluated lazily, or never)
        for name, arg in zip(names, args):
            if not (isinstance(arg, (ast.Name, ast.Constant))
                    or (_pure(arg) and (uses[name] <= 1 or _small(arg)))):
                return None
        defaults = lam.args.defaults
        if not len(names) - len(defaults) <= len(args) <= len(names):
            return None
        given = dict(zip(names, args))
        for name, default in zip(names[len(names) - len(defaults):], defaults):
            given.setdefault(name, default)
        self.deps.append(('type', ('p', owner_path), type(owner)))
        expr = _Substitute(given).visit(copy.deepcopy(lam.body))
        for sub in ast.walk(expr):
            ast.copy_location(sub, node)
        return self.visit(expr)  # type: ignore[no-any-return]

    def _specialised_callee(self, func: ast.Name, node: ast.Call) -> ast.expr | None:
        """Return the specialised callee of a call with bound values or literals (or None)."""
        target = self.fn.__globals__.get(func.id)
        if (not isinstance(target, types.FunctionType) or target.__closure__
                or not target.__module__.startswith(SPECIALISE_PACKAGES)
                or self.depth + 1 > _MAX_DEPTH or any(isinstance(a, ast.Starred)
                                                      for a in node.args)):
            return None
        try:
            sig_params = list(inspect.signature(target).parameters.values())
        except (TypeError, ValueError):
            return None
        binding: dict[str, tuple[str, Any]] = {}
        for arg, param in zip(node.args, sig_params):
            if param.kind not in (param.POSITIONAL_ONLY, param.POSITIONAL_OR_KEYWORD):
                break
            if _tagged(arg):
                e = _expr(arg)
                binding[param.name] = ('path', e[1]) if e[0] == 'p' else ('expr', e)
            elif isinstance(arg, ast.Constant) and _simple(arg.value):
                binding[param.name] = ('const', arg.value)
            elif isinstance(arg, ast.Name) and arg.id in self.paths:
                binding[param.name] = ('path', self.paths[arg.id])
            elif isinstance(arg, ast.Name) and arg.id.startswith('_sp'):
                kind = next((k for n, k in self.closure if n == arg.id), None)
                if kind is not None and kind[0] == 'path':
                    binding[param.name] = ('path', kind[1])
        if not binding:
            return None
        key = ('call', func.id, target, tuple(sorted(
            (p, b[0], b[1] if b[0] == 'path' else (type(b[1]), repr(b[1])))
            for p, b in binding.items())))
        for b in binding.values():
            if b[0] in ('path', 'expr'):   # the callee relies on the value itself, if at all
                e = ('p', b[1]) if b[0] == 'path' else b[1]
                self.deps.append(('type', e, type(_eval(e, self.roots))))
        self.callees.append((func.id, target))
        name = self._closure_var(key, ('call', (target, binding)))
        return ast.copy_location(ast.Name(name, ast.Load()), func)


def _truth(test: ast.expr) -> ast.expr:
    """Return a test ``True if x else False`` as ``x`` (the same truth value)."""
    while (isinstance(test, ast.IfExp) and isinstance(test.body, ast.Constant)
           and test.body.value is True and isinstance(test.orelse, ast.Constant)
           and test.orelse.value is False):
        test = test.test
    return test


def _split(stmt: ast.stmt) -> list[ast.stmt]:
    """Split ``a, b = x, y`` into ``a = x; b = y`` when no target appears on the right."""
    if not (isinstance(stmt, ast.Assign) and len(stmt.targets) == 1
            and isinstance(stmt.targets[0], ast.Tuple) and isinstance(stmt.value, ast.Tuple)):
        return [stmt]
    targets, values = stmt.targets[0].elts, stmt.value.elts
    if len(targets) != len(values) or not all(isinstance(t, ast.Name) for t in targets):
        return [stmt]
    names = {t.id for t in targets}  # type: ignore[attr-defined]
    if any(isinstance(n, ast.Name) and n.id in names for v in values for n in ast.walk(v)):
        return [stmt]
    return [ast.copy_location(ast.Assign(targets=[t], value=v), stmt)
            for t, v in zip(targets, values)]


def _pure(node: ast.expr) -> bool:
    """Tell an expression that cannot raise or have effects on floats (loads, + - *, <)."""
    if isinstance(node, (ast.Name, ast.Constant)):
        return True
    if isinstance(node, ast.Attribute):
        return _pure(node.value)
    if isinstance(node, ast.BinOp):
        return isinstance(node.op, (ast.Add, ast.Sub, ast.Mult)) and _pure(node.left) \
            and _pure(node.right)
    if isinstance(node, ast.UnaryOp):
        return _pure(node.operand)
    if isinstance(node, ast.Compare):
        return _pure(node.left) and all(_pure(c) for c in node.comparators) and all(
            isinstance(op, (ast.Lt, ast.LtE, ast.Gt, ast.GtE, ast.Eq, ast.NotEq))
            for op in node.ops)
    if isinstance(node, ast.BoolOp):
        return all(_pure(v) for v in node.values)
    if isinstance(node, ast.IfExp):
        return _pure(node.test) and _pure(node.body) and _pure(node.orelse)
    return False


def _tagged(node: ast.AST) -> bool:
    """Tell a literal that stands for a bound float or + - * of them (it carries its Expr)."""
    return getattr(node, 'sp_expr', None) is not None


def _expr(node: ast.expr) -> Expr:
    """Return the Expr of a literal: its own, or the literal's value."""
    e: Expr | None = getattr(node, 'sp_expr', None)
    return e if e is not None else ('v', node.value)  # type: ignore[attr-defined]


class _Untag(ast.NodeTransformer):
    """
    Make every bound float left in the code a marker literal (any value will do).

    A marker is a NaN with its own payload; each instance of the compiled code gets its
    values in place of the markers (``code.replace(co_consts=...)``): literal loads, no
    compile per value.
    """

    def __init__(self, folder: _Folder) -> None:
        self.folder = folder

    def visit_Constant(self, node: ast.Constant) -> Any:
        e = getattr(node, 'sp_expr', None)
        if e is None:
            return node
        f = self.folder
        f.deps.append(('type', e, type(node.value)))
        marker = f.markers.get(e)
        if marker is None:
            marker = _marker(len(f.markers))
            f.markers[e] = marker
        return ast.copy_location(ast.Constant(marker), node)


_MARKER_BITS = 0x7FF8_A5A5_0000_0000      # quiet NaN, payload tag 0xA5A5 and an index


def _marker(i: int) -> float:
    out: float = struct.unpack('<d', struct.pack('<Q', _MARKER_BITS | i))[0]
    return out


def _marker_index(v: Any) -> int | None:
    if type(v) is not float or v == v:
        return None
    bits: int = struct.unpack('<Q', struct.pack('<d', v))[0]
    return bits & 0xFFFF_FFFF if bits & ~0xFFFF_FFFF == _MARKER_BITS else None


def _with_values(code: types.CodeType, values: Sequence[float]) -> types.CodeType:
    """Return ``code`` (and its nested code) with marker ``i`` replaced by ``values[i]``."""
    def put(c: Any) -> Any:
        i = _marker_index(c)
        if i is not None:
            return values[i]
        if type(c) is tuple:
            return tuple(put(x) for x in c)
        if type(c) is frozenset:
            return frozenset(put(x) for x in c)
        if isinstance(c, types.CodeType):
            return _with_values(c, values)
        return c
    return code.replace(co_consts=tuple(put(c) for c in code.co_consts))


def _small(node: ast.expr) -> bool:
    """Tell a pure expression cheap enough to evaluate twice: ``-x``, ``o.x``."""
    if isinstance(node, ast.UnaryOp):
        return isinstance(node.operand, (ast.Name, ast.Constant))
    return isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)


class _Substitute(ast.NodeTransformer):
    """Replace a template's parameter names by the call's arguments."""

    def __init__(self, given: Mapping[str, ast.expr]) -> None:
        self.given = given

    def visit_Name(self, node: ast.Name) -> Any:
        if isinstance(node.ctx, ast.Load) and node.id in self.given:
            return copy.deepcopy(self.given[node.id])
        return node
