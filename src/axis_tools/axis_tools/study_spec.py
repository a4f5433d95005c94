"""Specification of a robustness study: a YAML file -> the list of runs to execute.

``scripts/study.sh --spec FILE.yaml --out DIR`` reads the file with :func:`load_spec`; the
engine then executes :meth:`StudySpec.runs`. Everything that can be wrong with the file is
reported here, before any run starts, as one :class:`~axis_common.paramspec.ParamError`
line naming the file, the key and the problem. No rclpy.

Format (a YAML mapping; only ``name``, ``controllers`` and ``scenarios`` are required)::

    name: envelope            # [A-Za-z0-9_-]+
    preset: default           # default | paper (default: default)
    duration: 40.0            # simulated time per run [s], > 0 (default 40)
    steady_window: 10.0       # final window of the metrics [s], 0 < w <= duration (default 10)
    seed: 20261215            # int >= 0 (default 0)
    draws: 100                # random draws per scenario (and grid point), int >= 1 (default 1)
    corners: 32               # none | all | N (default none), see below
    nominal: true             # one run with every quantity at its nominal (default true)
    controllers:              # label -> controller_type and ppc_controller parameters
      aappc: {controller_type: aappc}
      aac:   {controller_type: aac, set: {k1: 500}}
    scenarios:                # label -> reference_gen parameters and its own quantities
      step:
        set: {scenario: step}
        uncertain:
          step_height: {params: reference_gen/step.high, value: {uniform: [0.002, 0.02]}}
      sine: {set: {scenario: sine}}
    uncertain:                # quantities of every scenario
      load_mass: {params: hydraulic_plant/load_mass, value: {uniform: [24, 45]}}
      flow_gain: {params: hydraulic_plant/flow_gain, factor: {uniform: [0.9, 1.1]}}
    figures:
      success_grid: [flow_gain, load_mass]   # two quantity labels (the 2-D success figure)
      bins: 6                                # 1 ... 100 (default 6)

Labels (controllers, scenarios, quantities) match ``[A-Za-z0-9_-]+``; a quantity label is a
column of the per-run table, so ``run``, ``controller``, ``scenario``, ``point`` and ``kind``
are refused, and so is a label used both globally and in a scenario.

A quantity has ``params`` (one ``NODE/NAME`` or a list; nodes and names of
``config.NODE_GROUPS``) and exactly one of ``value`` (the distribution of the value itself,
written to every listed parameter) or ``factor`` (a multiplier of each parameter's preset
value). Distributions: ``{uniform: [lo, hi]}``, ``{loguniform: [lo, hi]}`` (lo > 0),
``{normal: [mean, sd]}`` (truncated at mean +- 6 sd), ``{choice: [a, b, ...]}``,
``{grid: [v1, v2, ...]}`` and ``{fixed: v}``. The nominal of a ``value`` quantity is the
preset's value of its first parameter, that of a ``factor`` quantity is 1; a ``fixed``
quantity has its value in every run. Uniform, loguniform and normal need double parameters.

Before any run, every value a run can take is checked against the target parameter's
declaration (range, type, choices): the support of the distribution (mean +- 6 sd for a
normal; times the nominal for a factor). Then every run's full configuration is resolved
(:func:`axis_tools.config.resolve`), which applies the cross-parameter rules; the first
offending run is reported. A parameter may be set by one source only (scenario set,
controller set or one quantity).

Points of a scenario, in this order: the nominal point (``nominal: true``); the corners:
vertices of the ranges of its uniform/loguniform quantities (global and its own), the other
quantities at their nominal (``all`` = the full 2^n factorial, refused if 2^n > 4096; ``N`` =
min(N, 2^n) distinct vertices chosen at random; none if n = 0); then the full factorial of
its grid quantities crossed with the ``draws`` random draws (every grid point gets the same
draws). Each scenario draws from a fresh ``numpy.random.Generator(PCG64(seed))``: first
``draws`` values of every random quantity in spec order (global then scenario ones), then the
random corners; so the global quantities have the same draws in every scenario. Every
controller runs the same points. Runs are ordered by scenario, then point, then controller.
"""
from __future__ import annotations

import difflib
import itertools
import math
import re
import shlex
import stat
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np
import yaml

from axis_common.paramspec import ParamError, ParamSpec
from ppc_controller.registry import LAWS
from . import config

__all__ = ["StudySpec", "RunSpec", "Quantity", "Distribution", "Controller", "Scenario",
           "Figures", "load_spec", "parse_spec", "simulate_command", "quantity_columns",
           "MAX_SPEC_FILE", "MAX_VERTICES", "MAX_RUNS"]

#: largest spec file read [bytes] (1 MiB)
MAX_SPEC_FILE = 1 << 20
#: most corner vertices per scenario (``corners: all`` is refused above this)
MAX_VERTICES = 4096
#: most runs of one study
MAX_RUNS = 100_000
#: a normal distribution is checked over, and truncated at, mean +- this many sd
NORMAL_SDS = 6.0

PLANT, CONTROLLER, REFERENCE = "hydraulic_plant", "ppc_controller", "reference_gen"
LABEL = re.compile(r"[A-Za-z0-9_-]+")
TOP_KEYS = ("name", "preset", "duration", "steady_window", "seed", "draws", "corners", "nominal",
            "controllers", "scenarios", "uncertain", "figures")
CONTROLLER_KEYS = ("controller_type", "set")
SCENARIO_KEYS = ("set", "uncertain")
QUANTITY_KEYS = ("params", "value", "factor")
FIGURE_KEYS = ("success_grid", "bins")
DISTRIBUTIONS = ("uniform", "loguniform", "normal", "choice", "grid", "fixed")
RESERVED_LABELS = ("run", "controller", "scenario", "point", "kind")



@dataclass(frozen=True)
class _At:
    """Where in the spec: file (origin) and dotted key; makes the one-line errors."""

    origin: str
    key: str = ""

    def __truediv__(self, key: object) -> "_At":
        return _At(self.origin, f"{self.key}.{key}" if self.key else str(key))

    def error(self, message: str) -> ParamError:
        return ParamError(f"{self.origin}: {self.key or 'top level'}: {message}")


@dataclass(frozen=True)
class Distribution:
    """One distribution of a quantity: ``kind`` (a name of :data:`DISTRIBUTIONS`), ``args``."""

    kind: str
    args: tuple

    @property
    def random(self) -> bool:
        """Drawn at random (uniform, loguniform, normal, choice)."""
        return self.kind in ("uniform", "loguniform", "normal", "choice")

    @property
    def ranged(self) -> bool:
        """Has a range whose ends are corner values (uniform, loguniform)."""
        return self.kind in ("uniform", "loguniform")

    def support(self) -> tuple:
        """Values bounding every outcome: the range ends, mean +- 6 sd, or the listed values."""
        if self.kind == "normal":
            mean, sd = self.args
            return (mean - NORMAL_SDS * sd, mean + NORMAL_SDS * sd)
        return self.args

    def describe(self) -> str:
        if self.kind == "normal":
            lo, hi = self.support()
            return f"normal mean +- {NORMAL_SDS:g} sd = [{lo!r}, {hi!r}]"
        if self.kind == "fixed":
            return f"fixed {self.args[0]!r}"
        return f"{self.kind} {list(self.args)!r}"

    def sample(self, rng: np.random.Generator, n: int) -> list:
        """``n`` draws of a random distribution (clipped to its support against rounding)."""
        if self.kind == "choice":
            return [self.args[i] for i in rng.integers(0, len(self.args), n)]
        lo, hi = self.support()
        if self.kind == "uniform":
            x = rng.uniform(lo, hi, n)
        elif self.kind == "loguniform":
            x = np.exp(rng.uniform(math.log(lo), math.log(hi), n))
        elif self.kind == "normal":
            x = rng.normal(self.args[0], self.args[1], n)
            out = (x < lo) | (x > hi)
            while out.any():  # truncation: redraw the (rare) values beyond 6 sd
                x[out] = rng.normal(self.args[0], self.args[1], int(out.sum()))
                out = (x < lo) | (x > hi)
        else:
            raise ValueError(f"{self.kind} is not drawn at random")
        return [float(v) for v in np.clip(x, lo, hi)]


@dataclass(frozen=True)
class Quantity:
    """An uncertain quantity: ``label``, target ``params`` ((node, name), ...), ``mode``
    (``value`` or ``factor``), its distribution, its ``nominal`` and the preset values of
    the targets (``bases``, the factor's reference)."""

    label: str
    params: tuple[tuple[str, str], ...]
    mode: str
    dist: Distribution
    nominal: Any
    bases: tuple

    def sets(self, x: object) -> list[str]:
        """``NODE/NAME=VALUE`` of every target for the quantity value (or factor) ``x``."""
        out = []
        for (node, name), base in zip(self.params, self.bases):
            spec = config.NODE_GROUPS[node][name]
            value = spec.validate(x * base if self.mode == "factor" else x)
            out.append(f"{node}/{name}={_text(value, f'{node}/{name}')}")
        return out


@dataclass(frozen=True)
class Controller:
    """A controller label: its ``controller_type`` and ppc_controller overrides (name, value)."""

    label: str
    controller_type: str
    set: tuple[tuple[str, Any], ...] = ()


@dataclass(frozen=True)
class Scenario:
    """A scenario label: reference_gen overrides (name, value) and its own quantities."""

    label: str
    set: tuple[tuple[str, Any], ...] = ()
    uncertain: Mapping[str, Quantity] = field(default_factory=lambda: MappingProxyType({}))


@dataclass(frozen=True)
class Figures:
    """``success_grid``: two quantity labels (or None); ``bins`` per axis."""

    success_grid: tuple[str, str] | None = None
    bins: int = 6


@dataclass(frozen=True)
class RunSpec:
    """One run of the study; ``sets`` are the ``NODE/NAME=VALUE`` overrides of the preset."""

    run: int
    controller: str
    scenario: str
    point: int
    kind: str
    values: dict
    sets: tuple[str, ...]

    def config(self, preset: str = "default") -> config.RunConfig:
        """The run's validated configuration: ``config.resolve(preset, sets=self.sets)``."""
        return config.resolve(preset, sets=self.sets)


@dataclass(frozen=True)
class StudySpec:
    """A parsed, checked study specification (see the module docstring for the fields).

    ``duration`` and ``steady_window`` are in s; ``corners`` is None, ``"all"`` or an int;
    ``controllers``, ``scenarios`` and ``uncertain`` are read-only mappings by label.
    """

    name: str
    preset: str
    duration: float
    steady_window: float
    seed: int
    draws: int
    corners: "str | int | None"
    nominal: bool
    controllers: Mapping[str, Controller]
    scenarios: Mapping[str, Scenario]
    uncertain: Mapping[str, Quantity]
    figures: Figures = Figures()
    origin: str = field(default="<spec>", compare=False)
    _runs: tuple | None = field(default=None, init=False, repr=False, compare=False)

    def quantities(self, scenario: str) -> tuple[Quantity, ...]:
        """The quantities of ``scenario``: the global ones, then its own."""
        return tuple(self.uncertain.values()) + tuple(self.scenarios[scenario].uncertain.values())

    def points(self, scenario: str) -> list[tuple[str, dict]]:
        """``(kind, {label: value})`` of every point of ``scenario``, in run order."""
        quantities = self.quantities(scenario)
        rng = np.random.Generator(np.random.PCG64(self.seed))
        drawn = {q.label: q.dist.sample(rng, self.draws) for q in quantities if q.dist.random}
        nominal = {q.label: q.nominal for q in quantities}
        points = [("nominal", dict(nominal))] if self.nominal else []
        ranged = [q for q in quantities if q.dist.ranged]
        for bits in _vertices(self.corners, len(ranged), rng):
            values = dict(nominal)
            values.update({q.label: q.dist.args[b] for q, b in zip(ranged, bits)})
            points.append(("corner", values))
        grid = [q for q in quantities if q.dist.kind == "grid"]
        for combo in itertools.product(*(q.dist.args for q in grid)):
            for i in range(self.draws):
                values = dict(nominal)
                values.update({q.label: v for q, v in zip(grid, combo)})
                values.update({label: draws[i] for label, draws in drawn.items()})
                points.append(("draw", values))
        return points

    def runs(self) -> list[RunSpec]:
        """Every run, each configuration validated by ``config.resolve`` (computed once).

        Raises :class:`ParamError` naming the first run whose configuration is refused.
        """
        if self._runs is None:
            runs = []
            for scenario in self.scenarios.values():
                head = [f"{REFERENCE}/{n}={_text(v, n)}" for n, v in scenario.set]
                quantities = {q.label: q for q in self.quantities(scenario.label)}
                for point, (kind, values) in enumerate(self.points(scenario.label)):
                    tail = [s for label, x in values.items() for s in quantities[label].sets(x)]
                    for ctl in self.controllers.values():
                        middle = [f"{CONTROLLER}/controller_type={ctl.controller_type}"]
                        middle += [f"{CONTROLLER}/{n}={_text(v, n)}" for n, v in ctl.set]
                        runs.append(RunSpec(len(runs), ctl.label, scenario.label, point, kind,
                                            dict(values), tuple(head + middle + tail)))
            for run in runs:
                _check_run(run, self)
            object.__setattr__(self, "_runs", tuple(runs))
        return list(self._runs)


def _check_run(run: RunSpec, spec: StudySpec) -> None:
    try:
        run.config(spec.preset)
    except ParamError as exc:
        values = ", ".join(f"{k}={v!r}" for k, v in run.values.items())
        raise ParamError(f"{spec.origin}: run {run.run} (scenario '{run.scenario}', controller "
                         f"'{run.controller}', {run.kind} point {run.point}: {values or 'no quantities'}) "
                         f"is not a valid configuration: {exc}") from None


def _vertices(corners: "str | int | None", n: int, rng: np.random.Generator) -> list[tuple]:
    """Corner vertices as 0/1 tuples (0 = lo, 1 = hi), first quantity varying slowest."""
    if corners is None or n == 0:
        return []
    if corners == "all":
        return list(itertools.product((0, 1), repeat=n))
    total = 1 << n
    count = min(int(corners), total)
    if total <= MAX_VERTICES:
        picked = sorted(int(i) for i in rng.choice(total, size=count, replace=False))
        return [tuple((i >> (n - 1 - j)) & 1 for j in range(n)) for i in picked]
    seen: set[tuple] = set()
    while len(seen) < count:
        seen.add(tuple(int(b) for b in rng.integers(0, 2, n)))
    return sorted(seen)


def _text(value: object, where: str) -> str:
    """``value`` as a ``--set`` text that ``config.parse_set`` reads back exactly."""
    candidates = [value, repr(value)] if isinstance(value, str) else [repr(value)]
    for text in candidates:
        back = config.parse_set(f"x={text}")[2]
        if type(back) is type(value) and back == value:
            return str(text)
    raise ParamError(f"{where}: value {value!r} cannot be written as a --set value")


# -- parsing ---------------------------------------------------------------------------------


def _mapping(value: object, at: _At, allowed: tuple[str, ...], required: tuple[str, ...] = ()) -> dict:
    if not isinstance(value, dict):
        raise at.error(f"expected a mapping with keys {', '.join(allowed)}, got {type(value).__name__}")
    for key in value:
        if key not in allowed:
            raise (at / key).error(f"unknown key '{key}' (allowed: {', '.join(allowed)})")
    for key in required:
        if key not in value:
            raise at.error(f"missing key '{key}' (required: {', '.join(required)})")
    return value


def _labels(value: object, at: _At, what: str) -> dict:
    """A mapping label -> entry; every label a text of ``[A-Za-z0-9_-]+``."""
    if not isinstance(value, dict):
        raise at.error(f"expected a mapping of {what} labels, got {type(value).__name__}")
    for key in value:
        if not isinstance(key, str) or LABEL.fullmatch(key) is None:
            raise (at / key).error(f"{what} label {key!r} is not valid: use letters, digits, '_' and '-' "
                                   f"(quote words YAML reads as booleans or numbers)")
    return value


def _number(value: object, at: _At, what: str = "a number") -> float:
    """A finite number; a text YAML 1.1 reads as a string (``1e-12``) is taken as the number."""
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise at.error(f"expected {what}, got {value!r}")
    return float(value)


def _integer(value: object, at: _At, least: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < least:
        raise at.error(f"expected an integer >= {least}, got {value!r}")
    return value


def _scalar(value: object, at: _At) -> object:
    if isinstance(value, str):
        try:
            number = float(value)
            return number if math.isfinite(number) else value
        except ValueError:
            return value
    if isinstance(value, bool) or (isinstance(value, (int, float)) and math.isfinite(value)):
        return value
    raise at.error(f"expected a number, text or bool, got {value!r}")


def _unknown_param(node: str, name: str) -> str:
    close = difflib.get_close_matches(name, config.NODE_GROUPS[node].names(), n=3)
    return (f"unknown parameter '{name}' for node '{node}'"
            + (f" (did you mean {', '.join(close)}?)" if close else ""))


def _param_ref(text: object, at: _At) -> tuple[str, str]:
    if not isinstance(text, str) or "/" not in text:
        raise at.error(f"expected NODE/NAME (nodes: {', '.join(config.NODE_GROUPS)}), got {text!r}")
    node, name = text.split("/", 1)
    if node not in config.NODE_GROUPS:
        raise at.error(f"unknown node '{node}' (nodes: {', '.join(config.NODE_GROUPS)})")
    if name not in config.NODE_GROUPS[node]:
        raise at.error(_unknown_param(node, name))
    return node, name


def _settings(value: object, at: _At, node: str) -> tuple[tuple[str, Any], ...]:
    """``set:`` of a scenario or controller: parameters of ``node``, validated."""
    if value is None:
        return ()
    if not isinstance(value, dict):
        raise at.error(f"expected a mapping of {node} parameters, got {type(value).__name__}")
    group, out = config.NODE_GROUPS[node], []
    for name, raw in config.flatten_params(value).items():
        if name not in group:
            raise (at / name).error(_unknown_param(node, name))
        if name == "controller_type":
            raise (at / name).error("give controller_type beside 'set', not in it")
        spec = group[name]
        if spec.python_type in (float, int) and isinstance(raw, str):
            raw = _scalar(raw, at / name)
        try:
            out.append((name, spec.validate(raw)))
        except ParamError as exc:
            raise (at / name).error(str(exc)) from None
    return tuple(out)


def _distribution(value: object, at: _At, numeric: bool) -> Distribution:
    if not isinstance(value, dict) or len(value) != 1:
        raise at.error(f"expected one distribution as {{KIND: ARGS}} ({', '.join(DISTRIBUTIONS)}), got {value!r}")
    (kind, args), = value.items()
    if kind not in DISTRIBUTIONS:
        raise at.error(f"unknown distribution '{kind}' (allowed: {', '.join(DISTRIBUTIONS)})")
    at = at / kind
    if kind == "fixed":
        return Distribution(kind, (_number(args, at) if numeric else _scalar(args, at),))
    if not isinstance(args, list) or not args:
        raise at.error(f"expected a list of values, got {args!r}")
    if kind in ("choice", "grid"):
        values = tuple(_number(a, at) if numeric else _scalar(a, at) for a in args)
        if kind == "grid" and len(set(values)) != len(values):
            raise at.error(f"grid values must be distinct, got {args!r}")
        return Distribution(kind, values)
    if len(args) != 2:
        raise at.error(f"expected [{'mean, sd' if kind == 'normal' else 'lo, hi'}], got {args!r}")
    a, b = (_number(x, at) for x in args)
    if kind == "normal":
        if not b > 0:
            raise at.error(f"normal needs sd > 0, got sd = {b!r} (use fixed for a constant)")
    elif not a < b:
        raise at.error(f"{kind} needs lo < hi, got lo = {a!r} >= hi = {b!r}")
    elif kind == "loguniform" and not a > 0:
        raise at.error(f"loguniform needs lo > 0, got lo = {a!r}")
    return Distribution(kind, (a, b))


def _quantity(label: str, value: object, at: _At, preset: str) -> Quantity:
    entry = _mapping(value, at, QUANTITY_KEYS, required=("params",))
    if ("value" in entry) == ("factor" in entry):
        raise at.error("give exactly one of 'value' (a distribution of the value) or 'factor' "
                       "(a distribution of a multiplier of the nominal)")
    mode = "value" if "value" in entry else "factor"
    raw = entry["params"] if isinstance(entry["params"], list) else [entry["params"]]
    if not raw:
        raise (at / "params").error("expected at least one NODE/NAME")
    params = tuple(_param_ref(p, at / "params") for p in raw)
    if len(set(params)) != len(params):
        raise (at / "params").error(f"a parameter is listed twice: {raw!r}")
    dist = _distribution(entry[mode], at / mode, numeric=mode == "factor")
    specs = [config.NODE_GROUPS[n][p] for n, p in params]
    bases = tuple(s.value_for(preset) for s in specs)
    nominal = dist.args[0] if dist.kind == "fixed" else bases[0] if mode == "value" else 1.0
    quantity = Quantity(label, params, mode, dist, nominal, bases)
    _check_support(quantity, specs, at / mode)
    if mode == "value" and dist.kind in ("choice", "grid", "fixed"):  # the first target's type
        args = tuple(specs[0].validate(a) for a in dist.args)
        quantity = Quantity(label, params, mode, Distribution(dist.kind, args),
                            args[0] if dist.kind == "fixed" else nominal, bases)
    return quantity


def _check_support(q: Quantity, specs: list[ParamSpec], at: _At) -> None:
    """Every value a run can give each target is valid for its declaration."""
    for (node, name), spec, base in zip(q.params, specs, q.bases):
        target = f"{node}/{name}"
        if (q.mode == "factor" or q.dist.kind in ("uniform", "loguniform", "normal")) \
                and spec.python_type is not float:
            raise at.error(f"{'factor' if q.mode == 'factor' else q.dist.kind} needs a double "
                           f"parameter; {target} is {spec.type_name} (use choice, grid or fixed)")
        if q.mode == "factor" and base == 0:
            raise at.error(f"a factor of {target} is meaningless: its preset value is 0")
        for x in q.dist.support():
            try:
                spec.validate(x * base if q.mode == "factor" else x)
            except ParamError as exc:
                scaled = f" times the nominal {base!r}" if q.mode == "factor" else ""
                raise at.error(f"support of {q.dist.describe()}{scaled} leaves the range of "
                               f"{target}: {exc}") from None


def _quantities(value: object, at: _At, preset: str) -> Mapping[str, Quantity]:
    if value is None:
        return MappingProxyType({})
    entries = _labels(value, at, "quantity")
    for label in entries:
        if label in RESERVED_LABELS:
            raise (at / label).error(f"quantity label '{label}' is reserved for a table column "
                                     f"({', '.join(RESERVED_LABELS)})")
    return MappingProxyType({label: _quantity(label, v, at / label, preset) for label, v in entries.items()})


def _controllers(value: object, at: _At) -> Mapping[str, Controller]:
    entries = _labels(value, at, "controller")
    if not entries:
        raise at.error("expected at least one controller")
    out = {}
    for label, raw in entries.items():
        entry = _mapping(raw, at / label, CONTROLLER_KEYS, required=("controller_type",))
        kind = entry["controller_type"]
        if kind not in LAWS:
            raise (at / label / "controller_type").error(
                f"unknown controller_type {kind!r} (choose {', '.join(LAWS)})")
        out[label] = Controller(label, kind, _settings(entry.get("set"), at / label / "set", CONTROLLER))
    return MappingProxyType(out)


def _scenarios(value: object, at: _At, preset: str, global_labels: Mapping) -> Mapping[str, Scenario]:
    entries = _labels(value, at, "scenario")
    if not entries:
        raise at.error("expected at least one scenario")
    out = {}
    for label, raw in entries.items():
        entry = _mapping(raw if raw is not None else {}, at / label, SCENARIO_KEYS)
        own = _quantities(entry.get("uncertain"), at / label / "uncertain", preset)
        for name in own:
            if name in global_labels:
                raise (at / label / "uncertain" / name).error(
                    f"quantity '{name}' is listed both in uncertain and in scenarios.{label}.uncertain")
        out[label] = Scenario(label, _settings(entry.get("set"), at / label / "set", REFERENCE), own)
    return MappingProxyType(out)


def _check_sources(spec: StudySpec, at: _At) -> None:
    """One source per parameter in each scenario (its set, a controller's set, a quantity)."""
    for scenario in spec.scenarios.values():
        owners = {(REFERENCE, n): f"scenarios.{scenario.label}.set" for n, _ in scenario.set}
        for ctl in spec.controllers.values():
            for name in ["controller_type"] + [n for n, _ in ctl.set]:
                owners.setdefault((CONTROLLER, name), f"controllers.{ctl.label}")
        for q in spec.quantities(scenario.label):
            for node, name in q.params:
                if (node, name) in owners:
                    raise (at / "scenarios" / scenario.label).error(
                        f"parameter {node}/{name} is set by both {owners[node, name]} and "
                        f"quantity '{q.label}'")
                owners[node, name] = f"quantity '{q.label}'"


def _corners(value: object, at: _At) -> "str | int | None":
    if value is None or value == "none":
        return None
    if value == "all":
        return value
    if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= MAX_VERTICES:
        raise at.error(f"expected none, all or an integer 1 ... {MAX_VERTICES}, got {value!r}")
    return value


def _figures(value: object, at: _At, labels: set[str]) -> Figures:
    if value is None:
        return Figures()
    entry = _mapping(value, at, FIGURE_KEYS)
    grid = entry.get("success_grid")
    if grid is not None:
        if not isinstance(grid, list) or len(grid) != 2 or grid[0] == grid[1]:
            raise (at / "success_grid").error(f"expected two different quantity labels, got {grid!r}")
        for name in grid:
            if name not in labels:
                raise (at / "success_grid").error(
                    f"{name!r} is not a quantity label (labels: {', '.join(sorted(labels)) or 'none'})")
        grid = tuple(grid)
    bins = entry.get("bins", 6)
    if isinstance(bins, bool) or not isinstance(bins, int) or not 1 <= bins <= 100:
        raise (at / "bins").error(f"expected an integer 1 ... 100, got {bins!r}")
    return Figures(grid, bins)


def _count_runs(spec: StudySpec, at: _At) -> int:
    total = 0
    for scenario in spec.scenarios.values():
        quantities = spec.quantities(scenario.label)
        n = sum(q.dist.ranged for q in quantities)
        if spec.corners == "all" and (1 << n) > MAX_VERTICES:
            raise (at / "corners").error(f"all: scenario '{scenario.label}' has {n} uniform/loguniform "
                                         f"quantities, 2^{n} vertices > {MAX_VERTICES}; give a number")
        corners = 0 if spec.corners is None or n == 0 else \
            (1 << n) if spec.corners == "all" else min(int(spec.corners), 1 << n)
        grid = math.prod(len(q.dist.args) for q in quantities if q.dist.kind == "grid")
        total += (int(spec.nominal) + corners + grid * spec.draws) * len(spec.controllers)
    if total > MAX_RUNS:
        raise at.error(f"the study has {total} runs, over the limit of {MAX_RUNS}")
    return total


def parse_spec(mapping: object, origin: str = "<spec>") -> StudySpec:
    """Check a spec mapping (the YAML document) and every run it defines; a :class:`StudySpec`.

    Raises :class:`ParamError`, one line naming ``origin``, the key and the problem.
    """
    at = _At(origin)
    top = _mapping(mapping, at, TOP_KEYS, required=("name", "controllers", "scenarios"))
    name = top["name"]
    if not isinstance(name, str) or LABEL.fullmatch(name) is None:
        raise (at / "name").error(f"expected a name of letters, digits, '_' and '-', got {name!r}")
    preset = top.get("preset", "default")
    if preset not in config.PRESETS:
        raise (at / "preset").error(f"unknown preset {preset!r} (choose {' or '.join(config.PRESETS)})")
    duration = _number(top.get("duration", 40.0), at / "duration", "a duration in s")
    if not duration > 0:
        raise (at / "duration").error(f"must be > 0 s, got {duration!r}")
    window = _number(top.get("steady_window", 10.0), at / "steady_window", "a duration in s")
    if not 0 < window <= duration:
        raise (at / "steady_window").error(f"must be > 0 s and <= duration = {duration!r} s, got {window!r}")
    nominal = top.get("nominal", True)
    if not isinstance(nominal, bool):
        raise (at / "nominal").error(f"expected true or false, got {nominal!r}")
    uncertain = _quantities(top.get("uncertain"), at / "uncertain", preset)
    scenarios = _scenarios(top["scenarios"], at / "scenarios", preset, uncertain)
    labels = set(uncertain) | {q for s in scenarios.values() for q in s.uncertain}
    spec = StudySpec(name=name, preset=preset, duration=duration, steady_window=window,
                     seed=_integer(top.get("seed", 0), at / "seed", 0),
                     draws=_integer(top.get("draws", 1), at / "draws", 1),
                     corners=_corners(top.get("corners"), at / "corners"), nominal=nominal,
                     controllers=_controllers(top["controllers"], at / "controllers"),
                     scenarios=scenarios, uncertain=uncertain,
                     figures=_figures(top.get("figures"), at / "figures", labels), origin=origin)
    _check_sources(spec, at)
    _count_runs(spec, at)
    spec.runs()
    return spec


class _Loader(yaml.SafeLoader):
    """Safe YAML that refuses a key given twice in one mapping."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            if isinstance(key_node, yaml.ScalarNode) and key_node.value != "<<":
                if key_node.value in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key '{key_node.value}'", key_node.start_mark)
                seen.add(key_node.value)
        return super().construct_mapping(node, deep)


def load_spec(path: "str | Path") -> StudySpec:
    """Read and check a study spec file (a regular file of at most 1 MiB, UTF-8 YAML)."""
    path = Path(path)
    try:
        st = path.stat()
        if not stat.S_ISREG(st.st_mode):
            kind = "a directory" if stat.S_ISDIR(st.st_mode) else "a FIFO or device"
            raise ParamError(f"{path}: the study spec is not a regular file ({kind})")
        if st.st_size > MAX_SPEC_FILE:
            raise ParamError(f"{path}: the study spec is {st.st_size} bytes, over the limit of "
                             f"{MAX_SPEC_FILE} bytes (1 MiB)")
        with path.open("rb") as f:
            raw = f.read(MAX_SPEC_FILE + 1)
        if len(raw) > MAX_SPEC_FILE:
            raise ParamError(f"{path}: the study spec grew over {MAX_SPEC_FILE} bytes (1 MiB) while read")
        data = yaml.load(raw.decode("utf-8"), Loader=_Loader)
    except FileNotFoundError:
        raise ParamError(f"{path}: the study spec does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamError(f"{path}: the study spec cannot be read: {exc}") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc).replace("\n", " ")
        raise ParamError(f"{path}: malformed YAML{where}: {problem}") from None
    return parse_spec(data, origin=str(path))


def simulate_command(run_spec: RunSpec, spec: StudySpec, out: "str | None" = None) -> str:
    """The ``scripts/simulate.sh`` command line (shell-quoted) that reproduces ``run_spec``;
    its output directory is ``out`` (default ``runs/<run>``)."""
    words = ["scripts/simulate.sh", "--preset", spec.preset, "--duration", repr(spec.duration)]
    for item in run_spec.sets:
        words += ["--set", item]
    words += ["--out", out if out is not None else f"runs/{run_spec.run}"]
    return " ".join(shlex.quote(w) for w in words)


def quantity_columns(spec: StudySpec) -> tuple[str, ...]:
    """Parameter columns of the per-run table: the quantity labels, global then scenario ones
    (in spec order, each once)."""
    labels = dict.fromkeys(spec.uncertain)
    for scenario in spec.scenarios.values():
        labels.update(dict.fromkeys(scenario.uncertain))
    return tuple(labels)
