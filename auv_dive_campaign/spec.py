"""
Campaign file schema (YAML) and its validation.

A campaign file names the controllers to compare (by params file), the scenario, the
number of drawn plants and the seed, and the distribution of every uncertain quantity.
Every controller runs on the same drawn plants (paired comparison). Everything is
checked here, before any run starts; an error names the offending key.
"""
from __future__ import annotations

import hashlib
import importlib
import math
import re
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import yaml

from .errors import CampaignConfigError

#: Scalar uncertain quantities a campaign may draw: name -> (unit, meaning).
QUANTITIES: dict[str, tuple[str, str]] = {
    'weight_minus_buoyancy': ('N', 'W - B, positive = heavy'),
    'dfz_coefficient': ('1/s', 'exogenous heave disturbance dfz = c z'),
    'current_speed': ('m/s', 'horizontal water current speed'),
    'current_direction_deg': ('deg', 'direction the current flows to, from north'),
    'sensor_noise_scale': ('-', 'factor on every sensor noise standard deviation'),
    'initial_depth': ('m', 'initial depth z0, positive down'),
    'initial_pitch_deg': ('deg', 'initial pitch theta0, positive nose up'),
    'fin_limit_deg': ('deg', 'stern-plane deflection limit'),
    'speed': ('m/s', 'commanded surge speed'),
}

TOP_KEYS = ('name', 'seed', 'draws', 'controllers', 'scenario', 'uncertainty',
            'divergence', 'run_function', 'batch_size')
COEFFICIENT_KEYS = ('spread', 'distribution', 'only', 'exclude', 'per_coefficient')
DISTRIBUTIONS = ('uniform', 'normal')
DEFAULT_RUN_FUNCTION = 'auv_dive_campaign.batched:run'  # closed_loop:run = one at a time
#: Run functions a campaign may name without ``allow_modules`` (this package's own).
REGISTERED_RUN_FUNCTIONS = (
    'auv_dive_campaign.batched:run',
    'auv_dive_campaign.closed_loop:run',
    'auv_dive_campaign.synthetic:run',
    'auv_dive_campaign.synthetic:run_batched',
)
#: Upper bounds that keep a typo from starting a campaign that cannot finish.
MAX_DRAWS = 1_000_000
MAX_CONTROLLERS = 64
MAX_RUNS = 10_000_000
MAX_DURATION_S = 86_400.0          # simulated time of one run, s (one day)
MAX_FILE_BYTES = 1024 * 1024       # a campaign file is a few kB
MAX_NESTING = 32                   # mapping/list depth of a campaign file
_NAME = re.compile(r'^[A-Za-z][A-Za-z0-9_\-]*$')


@dataclass(frozen=True)
class Distribution:
    """A scalar distribution: ``fixed`` (a), ``uniform`` [a, b] or ``normal`` (mean a, std b)."""

    kind: str
    a: float
    b: float = 0.0

    def sample(self, rng: Any) -> float:
        """Draw one value with a ``numpy.random.Generator``."""
        if self.kind == 'fixed':
            return float(self.a)
        if self.kind == 'uniform':
            return float(rng.uniform(self.a, self.b))
        return float(rng.normal(self.a, self.b))

    def to_dict(self) -> dict[str, Any]:
        """Return the YAML form (a number or a one-key mapping)."""
        if self.kind == 'fixed':
            return {'fixed': self.a}
        return {self.kind: [self.a, self.b]}


@dataclass(frozen=True)
class CoefficientSpread:
    """
    Relative spread on hydrodynamic coefficients.

    ``spreads`` maps coefficient name -> relative spread s (>= 0). With ``uniform`` the
    factor on the nominal value is drawn in [1 - s, 1 + s]; with ``normal`` it is
    N(1, s) clipped to [1 - 2 s, 1 + 2 s].
    """

    spreads: tuple[tuple[str, float], ...] = ()
    distribution: str = 'uniform'


@dataclass(frozen=True)
class CampaignSpec:
    """A validated campaign. Paths are absolute."""

    name: str
    seed: int
    draws: int
    controllers: tuple[tuple[str, str], ...]
    scenario_file: str | None
    scenario_overrides: dict[str, Any]
    quantities: tuple[tuple[str, Distribution], ...]
    coefficients: CoefficientSpread
    max_depth_error: float | None
    run_function: str = DEFAULT_RUN_FUNCTION
    batch_size: int | None = None
    allow_modules: tuple[str, ...] = ()
    source_text: str = ''
    source_path: str = ''
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def controller_names(self) -> tuple[str, ...]:
        """Controller names in file order."""
        return tuple(name for name, _ in self.controllers)

    @property
    def n_runs(self) -> int:
        """Total number of runs: draws x controllers."""
        return self.draws * len(self.controllers)

    def digest(self) -> str:
        """SHA-256 of the campaign text: identifies the campaign in an output directory."""
        return hashlib.sha256(self.source_text.encode()).hexdigest()

    def draw_names(self) -> tuple[str, ...]:
        """Names of the drawn values, in draw order (coefficients as ``coef.<name>``)."""
        return (tuple(name for name, _ in self.quantities)
                + tuple(f'coef.{name}' for name, _ in self.coefficients.spreads))


def _fail(key: str, what: str) -> CampaignConfigError:
    msg = f'campaign key {key!r}: {what}'
    return CampaignConfigError(msg)


def _number(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise _fail(key, f'expected a number, got {value!r}')
    out = float(value)
    if not math.isfinite(out):
        raise _fail(key, f'must be finite, got {value!r}')
    return out


def parse_distribution(value: Any, key: str) -> Distribution:
    """Parse ``3.0`` | ``{fixed: 3.0}`` | ``{uniform: [lo, hi]}`` | ``{normal: [mean, std]}``."""
    if not isinstance(value, Mapping):
        return Distribution('fixed', _number(value, key))
    if len(value) != 1:
        raise _fail(key, f'expected one of fixed/uniform/normal, got keys {sorted(value)}')
    kind, args = next(iter(value.items()))
    if kind == 'fixed':
        return Distribution('fixed', _number(args, f'{key}.fixed'))
    if kind not in DISTRIBUTIONS:
        raise _fail(key, f'unknown distribution {kind!r} (use fixed, uniform or normal)')
    if not isinstance(args, (list, tuple)) or len(args) != 2:
        raise _fail(f'{key}.{kind}', f'expected a list [a, b], got {args!r}')
    a = _number(args[0], f'{key}.{kind}[0]')
    b = _number(args[1], f'{key}.{kind}[1]')
    if kind == 'uniform' and b < a:
        raise _fail(f'{key}.uniform', f'high must be >= low, got [{a}, {b}]')
    if kind == 'normal' and b < 0.0:
        raise _fail(f'{key}.normal', f'std must be >= 0, got {b}')
    return Distribution(kind, a, b)


def _spread(value: Any, key: str, distribution: str) -> float:
    s = _number(value, key)
    if s < 0.0:
        raise _fail(key, f'relative spread must be >= 0, got {s}')
    limit = 1.0 if distribution == 'uniform' else 0.5
    if s >= limit:
        raise _fail(key, f'relative spread must be < {limit} with {distribution} '
                         f'(the coefficient would change sign), got {s}')
    return s


def coefficient_names(run_function: str = DEFAULT_RUN_FUNCTION) -> tuple[str, ...]:
    """Names of the coefficients a campaign may perturb (the run function's plant)."""
    hook = _hook(run_function, 'coefficient_names')
    if hook is None:
        msg = (f'run function {run_function!r} names no perturbable coefficients '
               f'(its module has no coefficient_names())')
        raise _fail('uncertainty.coefficients', msg)
    return tuple(hook())


def _parse_coefficients(value: Any, known: tuple[str, ...]) -> CoefficientSpread:
    key = 'uncertainty.coefficients'
    if value is None:
        return CoefficientSpread()
    if not isinstance(value, Mapping):
        value = {'spread': value}
    for k in value:
        if k not in COEFFICIENT_KEYS:
            raise _fail(f'{key}.{k}', f'unknown key (expected one of {list(COEFFICIENT_KEYS)})')
    distribution = value.get('distribution', 'uniform')
    if distribution not in DISTRIBUTIONS:
        raise _fail(f'{key}.distribution', f'must be uniform or normal, got {distribution!r}')

    def names(sub: str) -> list[str]:
        items = value.get(sub) or []
        if not isinstance(items, (list, tuple)):
            raise _fail(f'{key}.{sub}', f'expected a list of coefficient names, got {items!r}')
        for n in items:
            if n not in known:
                raise _fail(f'{key}.{sub}', f'unknown coefficient {n!r}')
        return list(items)

    only, exclude = names('only'), names('exclude')
    default = _spread(value.get('spread', 0.0), f'{key}.spread', distribution)
    per = value.get('per_coefficient') or {}
    if not isinstance(per, Mapping):
        raise _fail(f'{key}.per_coefficient', f'expected a mapping name: spread, got {per!r}')
    spreads = {n: default for n in (only or known) if n not in exclude}
    for n, s in per.items():
        if n not in known:
            raise _fail(f'{key}.per_coefficient.{n}',
                        f'unknown coefficient {n!r} (known: {", ".join(known)})')
        spreads[n] = _spread(s, f'{key}.per_coefficient.{n}', distribution)
    ordered = tuple((n, spreads[n]) for n in known if spreads.get(n, 0.0) > 0.0)
    return CoefficientSpread(ordered, distribution)


def config_dirs() -> list[Path]:
    """Directories searched for relative params/scenario files after the campaign's own."""
    repo = Path(__file__).resolve().parents[1] / 'config'
    share = Path(sys.prefix) / 'share' / 'auv_dive' / 'config'
    return [d for d in (repo, share) if d.is_dir()]


def resolve_file(name: Any, key: str, base: Path | None) -> Path:
    """Find a params/scenario file: absolute, next to the campaign file, CWD, config dirs."""
    if not isinstance(name, str) or not name:
        raise _fail(key, f'expected a file name, got {name!r}')
    path = Path(name).expanduser()
    candidates = [path] if path.is_absolute() else (
        ([base / path] if base else []) + [Path.cwd() / path]
        + [d / path for d in config_dirs()])
    for c in candidates:
        if c.is_file():
            return c.resolve()
    looked = ', '.join(str(c.parent) for c in candidates)
    raise _fail(key, f'file {name!r} not found (looked in {looked})')


def _split_ref(ref: Any, key: str) -> tuple[str, str]:
    if not isinstance(ref, str) or ref.count(':') != 1 or not all(
            part and all(p.isidentifier() for p in part.split('.'))
            for part in ref.split(':')):
        raise _fail(key, f'expected "module:function", got {ref!r}')
    module_name, func_name = ref.split(':')
    return module_name, func_name


def is_allowed_run_function(ref: str, allow_modules: tuple[str, ...] = ()) -> bool:
    """Tell whether ``ref`` is registered or its module was explicitly allowed."""
    return ref in REGISTERED_RUN_FUNCTIONS or ref.split(':')[0] in allow_modules


def check_run_function(ref: Any, allow_modules: tuple[str, ...] = (),
                       key: str = 'run_function') -> str:
    """Check a run-function reference without importing anything; return it.

    A campaign file is untrusted input: it may name one of `REGISTERED_RUN_FUNCTIONS`,
    or a function of a module the user allowed explicitly (``--allow-module``).
    """
    module_name, _ = _split_ref(ref, key)
    if not is_allowed_run_function(ref, allow_modules):
        known = ', '.join(REGISTERED_RUN_FUNCTIONS)
        raise _fail(key, f'{ref!r} is not a registered run function ({known}); to run '
                         f'code from module {module_name!r} pass --allow-module '
                         f'{module_name} (allow_modules)')
    return str(ref)


def load_run_function(ref: str, key: str = 'run_function',
                      allow_modules: tuple[str, ...] | None = None) -> Any:
    """Import ``module:function`` and return the function.

    With ``allow_modules`` given, ``ref`` must pass `check_run_function` first.
    """
    module_name, func_name = _split_ref(ref, key)
    if allow_modules is not None:
        check_run_function(ref, allow_modules, key)
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise _fail(key, f'cannot import {module_name!r}: {exc}') from exc
    fn = getattr(module, func_name, None)
    if not callable(fn):
        raise _fail(key, f'{module_name!r} has no function {func_name!r}')
    return fn


def _hook(run_function: str, name: str) -> Any:
    """Return the validation hook ``name`` of the run function's module, or None."""
    module_name = run_function.split(':')[0]
    try:
        module = importlib.import_module(module_name)
    except ImportError as exc:
        raise _fail('run_function', f'cannot import {module_name!r}: {exc}') from exc
    return getattr(module, name, None)


def _check_controller_file(run_function: str, path: Path, key: str) -> None:
    """Check a params file with the run function's ``check_controller_file`` hook (or YAML)."""
    hook = _hook(run_function, 'check_controller_file')
    try:
        if hook is None:
            yaml.safe_load(path.read_text())
        else:
            hook(path)
    except Exception as exc:  # noqa: BLE001 - re-raised naming the campaign key
        raise _fail(key, f'invalid controller params file {str(path)!r}: {exc}') from exc


def _check_scenario(run_function: str, path: Path | None, overrides: dict[str, Any]) -> None:
    """Check the scenario with the run function's ``check_scenario`` hook, if it has one."""
    hook = _hook(run_function, 'check_scenario')
    if hook is None:
        return
    try:
        hook(path, overrides)
    except CampaignConfigError:
        raise
    except Exception as exc:  # noqa: BLE001 - re-raised naming the campaign key
        raise _fail('scenario', str(exc)) from exc


def _check_nesting(data: Any, limit: int = MAX_NESTING) -> None:
    """Refuse a document nested deeper than ``limit`` (iteratively: no recursion)."""
    stack = [(data, 1)]
    seen: set[int] = set()      # YAML aliases share nodes: visit each container once
    while stack:
        node, depth = stack.pop()
        if depth > limit:
            msg = f'campaign file nests deeper than {limit} levels'
            raise CampaignConfigError(msg)
        if isinstance(node, (Mapping, list, tuple)):
            if id(node) in seen:
                continue
            seen.add(id(node))
        if isinstance(node, Mapping):
            stack.extend((v, depth + 1) for v in node.values())
        elif isinstance(node, (list, tuple)):
            stack.extend((v, depth + 1) for v in node)


def _check_duration(overrides: Mapping[str, Any], scenario_file: str | None) -> None:
    """Bound the simulated time of a run (override, else the scenario file's value)."""
    key, value = 'scenario.overrides.duration', overrides.get('duration')
    if value is None and scenario_file:
        try:
            scen = yaml.safe_load(Path(scenario_file).read_text(encoding='utf8'))
        except (OSError, UnicodeDecodeError, yaml.YAMLError, RecursionError):
            return      # the run function's check_scenario reports an unreadable file
        value = scen.get('duration') if isinstance(scen, Mapping) else None
        key = 'scenario.file (duration)'
    if value is None:
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return      # the run function's check_scenario names a non-number
    if not value <= MAX_DURATION_S:     # also NaN; <= 0 is the run function's to refuse
        raise _fail(key, f'duration must be <= {MAX_DURATION_S:g} s (one run), '
                         f'got {value!r}')


def parse_campaign(data: Any, *, source_text: str = '', source_path: str = '',
                   base_dir: Path | None = None, check_files: bool = True,
                   allow_modules: tuple[str, ...] = (),
                   import_code: bool = True) -> CampaignSpec:
    """Validate a campaign mapping (already parsed YAML) and return a `CampaignSpec`.

    ``allow_modules``: modules whose functions may be named as ``run_function`` besides
    the registered ones. ``import_code=False`` (``campaign validate``) never imports a
    module that is not this package's: the checks of such a run function's hooks
    (coefficient names, controller files, scenario) are skipped.
    """
    _check_nesting(data)
    if not isinstance(data, Mapping):
        msg = f'campaign file must hold a mapping at the top level, got {type(data).__name__}'
        raise CampaignConfigError(msg)
    for k in data:
        if k not in TOP_KEYS:
            raise _fail(str(k), f'unknown key (expected one of {list(TOP_KEYS)})')
    name = data.get('name', Path(source_path).stem if source_path else 'campaign')
    if not isinstance(name, str) or not _NAME.match(name):
        raise _fail('name', f'must be a word (letters, digits, _ or -), got {name!r}')
    seed = data.get('seed', 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise _fail('seed', f'must be an integer >= 0, got {seed!r}')
    draws = data.get('draws')
    if isinstance(draws, bool) or not isinstance(draws, int) or draws <= 0:
        raise _fail('draws', f'must be an integer > 0, got {draws!r}')
    if draws > MAX_DRAWS:
        raise _fail('draws', f'must be <= {MAX_DRAWS} (split a larger study into '
                             f'campaigns with different seeds), got {draws}')

    allow_modules = tuple(allow_modules)
    run_function = check_run_function(data.get('run_function', DEFAULT_RUN_FUNCTION),
                                      allow_modules)
    registered = run_function in REGISTERED_RUN_FUNCTIONS
    hooks = check_files and (registered or import_code)
    if hooks:
        load_run_function(run_function)

    ctrl = data.get('controllers')
    if not isinstance(ctrl, Mapping) or not ctrl:
        raise _fail('controllers', f'expected a non-empty mapping name: params_file, got {ctrl!r}')
    if len(ctrl) > MAX_CONTROLLERS or draws * len(ctrl) > MAX_RUNS:
        raise _fail('controllers', f'{draws} draws x {len(ctrl)} controllers is more than '
                                   f'{MAX_RUNS} runs (at most {MAX_CONTROLLERS} controllers)')
    controllers = []
    for cname, cfile in ctrl.items():
        key = f'controllers.{cname}'
        if not isinstance(cname, str) or not _NAME.match(cname):
            raise _fail(key, 'controller name must be a word (letters, digits, _ or -)')
        if check_files:
            path = resolve_file(cfile, key, base_dir)
            if hooks:
                _check_controller_file(run_function, path, key)
            controllers.append((cname, str(path)))
        else:
            controllers.append((cname, str(cfile)))

    scen = data.get('scenario') or {}
    if isinstance(scen, str):
        scen = {'file': scen}
    if not isinstance(scen, Mapping):
        raise _fail('scenario', f'expected a file name or a mapping, got {scen!r}')
    for k in scen:
        if k not in ('file', 'overrides'):
            raise _fail(f'scenario.{k}', 'unknown key (expected file, overrides)')
    scenario_file = None
    if scen.get('file') is not None:
        scenario_file = (str(resolve_file(scen['file'], 'scenario.file', base_dir))
                         if check_files else str(scen['file']))
    overrides = scen.get('overrides') or {}
    if not isinstance(overrides, Mapping):
        raise _fail('scenario.overrides', f'expected a mapping, got {overrides!r}')
    overrides = dict(overrides)
    _check_duration(overrides, scenario_file if check_files else None)

    unc = data.get('uncertainty') or {}
    if not isinstance(unc, Mapping):
        raise _fail('uncertainty', f'expected a mapping, got {unc!r}')
    quantities = []
    for qname, qval in unc.items():
        if qname == 'coefficients':
            continue
        if qname not in QUANTITIES:
            raise _fail(f'uncertainty.{qname}',
                        f'unknown quantity (known: coefficients, {", ".join(QUANTITIES)})')
        dist = parse_distribution(qval, f'uncertainty.{qname}')
        if qname in ('sensor_noise_scale', 'fin_limit_deg', 'current_speed', 'speed'):
            lo = dist.a if dist.kind != 'normal' else dist.a - 3.0 * dist.b
            if lo < 0.0:
                raise _fail(f'uncertainty.{qname}', f'must stay >= 0, got {dist.to_dict()}')
        quantities.append((qname, dist))
    coefs = CoefficientSpread()
    if unc.get('coefficients') is not None and hooks:
        coefs = _parse_coefficients(unc['coefficients'], coefficient_names(run_function))

    div = data.get('divergence') or {}
    if not isinstance(div, Mapping):
        raise _fail('divergence', f'expected a mapping, got {div!r}')
    for k in div:
        if k != 'max_depth_error':
            raise _fail(f'divergence.{k}', 'unknown key (expected max_depth_error)')
    max_err = None  # None: the run function's own bound (the scenario's divergence_bound)
    if div.get('max_depth_error') is not None:
        max_err = _number(div['max_depth_error'], 'divergence.max_depth_error')
        if max_err <= 0.0:
            raise _fail('divergence.max_depth_error', f'must be > 0, got {max_err}')

    batch = data.get('batch_size')
    if batch is not None and (isinstance(batch, bool) or not isinstance(batch, int)
                              or batch <= 0):
        raise _fail('batch_size', f'must be an integer > 0, got {batch!r}')

    spec = CampaignSpec(
        name=name, seed=seed, draws=draws, controllers=tuple(controllers),
        scenario_file=scenario_file, scenario_overrides=overrides,
        quantities=tuple(quantities), coefficients=coefs, max_depth_error=max_err,
        run_function=run_function, batch_size=batch, source_text=source_text,
        source_path=source_path, allow_modules=allow_modules)
    if hooks:
        _check_scenario(run_function, Path(scenario_file) if scenario_file else None,
                        overrides)
    return spec


def loads_campaign(text: str, *, source_path: str = '', base_dir: Path | None = None,
                   check_files: bool = True, allow_modules: tuple[str, ...] = (),
                   import_code: bool = True) -> CampaignSpec:
    """Parse and validate campaign YAML text (see `parse_campaign`)."""
    where = source_path or '<text>'
    if len(text) > MAX_FILE_BYTES:
        msg = f'campaign file {where} is larger than {MAX_FILE_BYTES} bytes'
        raise CampaignConfigError(msg)
    try:
        data = yaml.safe_load(text)
    except (yaml.YAMLError, RecursionError, ValueError) as exc:
        what = ' '.join(str(exc).split()) or type(exc).__name__
        msg = f'invalid campaign YAML {where}: {what}'
        raise CampaignConfigError(msg) from exc
    return parse_campaign(data, source_text=text, source_path=source_path,
                          base_dir=base_dir, check_files=check_files,
                          allow_modules=allow_modules, import_code=import_code)


def load_campaign(path: str | Path, *, check_files: bool = True,
                  allow_modules: tuple[str, ...] = (),
                  import_code: bool = True) -> CampaignSpec:
    """Read and validate a campaign file (UTF-8, at most `MAX_FILE_BYTES`)."""
    path = Path(path)
    try:
        if path.stat().st_size > MAX_FILE_BYTES:
            msg = f'campaign file {str(path)!r} is larger than {MAX_FILE_BYTES} bytes'
            raise CampaignConfigError(msg)
        text = path.read_bytes().decode('utf8')
    except OSError as exc:
        msg = f'cannot read campaign file {str(path)!r}: {exc.strerror or exc}'
        raise CampaignConfigError(msg) from exc
    except UnicodeDecodeError as exc:
        msg = f'campaign file {str(path)!r} is not UTF-8 text (byte {exc.start})'
        raise CampaignConfigError(msg) from exc
    return loads_campaign(text, source_path=str(path.resolve()),
                          base_dir=path.resolve().parent, check_files=check_files,
                          allow_modules=allow_modules, import_code=import_code)
