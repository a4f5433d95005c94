"""Specification of a robustness study: a YAML file -> the list of runs to execute.

Main entries: :func:`load_spec`, :func:`parse_spec` (-> :class:`~axis_offline.study_runs.
StudySpec`). Whatever is wrong with the file is reported before any run starts, as one
:class:`~axis_common.paramspec.ParamError` line naming the file, the key and the problem. The
format, the distributions and how points and runs follow: docs/ARCHITECTURE.md, "The study
spec". No rclpy.
"""
from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from axis_common.numbers import SHORTHAND, non_finite_word
from axis_common.paramspec import ParamError, ParamSpec, show_text, show_value
from axis_common.yaml_io import parse_yaml, read_text
from ppc_controller.registry import LAWS
from axis_runtime import config
from .study_runs import (CONTROLLER, MAX_VERTICES, NORMAL_SDS, REFERENCE, Controller,
                         Distribution, Figures, Quantity, RunSpec, Scenario, StudySpec,
                         quantity_columns, simulate_command)

__all__ = ["StudySpec", "RunSpec", "Quantity", "Distribution", "Controller", "Scenario",
           "Figures", "load_spec", "parse_spec", "simulate_command", "quantity_columns",
           "MAX_SPEC_FILE", "MAX_VERTICES", "MAX_RUNS", "MAX_DURATION", "MAX_SIMULATED"]

MAX_SPEC_FILE = 1 << 20  #: largest spec file read [bytes] (1 MiB)
MAX_RUNS = 100_000  #: most runs of one study (each is resolved once before any runs)
#: longest run of a study [s] (2e8 samples at 0.5 ms, about 17 minutes of one core)
MAX_DURATION = 1e5
#: most simulated time of one study, runs times duration [s]: about a day of one core (the
#: batch engine runs a closed loop at about 100 times real time here)
MAX_SIMULATED = 1e7

LABEL = re.compile(r"[A-Za-z0-9_-]+")
TOP_KEYS = ("name", "preset", "duration", "steady_window", "seed", "draws", "corners", "nominal",
            "controllers", "scenarios", "uncertain", "figures")
DISTRIBUTIONS = ("uniform", "loguniform", "normal", "choice", "grid", "fixed")
RESERVED_LABELS = ("run", "controller", "scenario", "point", "kind")


class _ReadOnly(dict):
    """A dict that refuses changes (and pickles, for workers of another process)."""
    def _refuse(self, *args, **kwargs):
        raise TypeError("the mappings of a StudySpec are read-only")

    __setitem__ = __delitem__ = clear = pop = popitem = setdefault = update = __ior__ = _refuse

    def __reduce__(self):
        return (_ReadOnly, (dict(self),))


@dataclass(frozen=True)
class _At:
    """Where in the spec (file and dotted key); makes the one-line errors."""
    origin: str
    key: str = ""

    def __truediv__(self, key: object) -> "_At":
        key = show_text(key, 60) if isinstance(key, str) else show_value(key, 60)
        return _At(self.origin, f"{self.key}.{key}" if self.key else key)

    def error(self, message: str) -> ParamError:
        return ParamError(f"{self.origin}: {self.key or 'top level'}: {message}")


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


def _labels(value: object, at: _At, what: str, least_one: bool = True) -> dict:
    """A mapping label -> entry, every label of ``[A-Za-z0-9_-]+``."""
    if value is None and not least_one:
        return {}
    if not isinstance(value, dict) or (least_one and not value):
        raise at.error(f"expected a mapping of {what} labels (at least one), got {show_value(value)}")
    for key in value:
        if not isinstance(key, str) or LABEL.fullmatch(key) is None:
            raise (at / key).error(f"{what} label {show_value(key)} is not valid: use letters, digits, '_' "
                                   f"and '-' (quote words YAML reads as booleans or numbers)")
        if what == "quantity" and key in RESERVED_LABELS:
            raise (at / key).error(f"quantity label '{key}' is reserved ({', '.join(RESERVED_LABELS)})")
    return value


def _scalar(value: object, at: _At, numeric: bool = False) -> Any:
    """A finite number, text or bool (``numeric``: a number); a text such as ``1e-12`` (the
    number grammar's shorthand, for a mapping not read by :func:`load_spec`) is the number."""
    if isinstance(value, str) and SHORTHAND.fullmatch(value.strip()):
        value = float(value)
    word = non_finite_word(value)
    if word and (numeric or not isinstance(value, str)):
        raise at.error(f"{word} is not a finite number")
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if (numeric and not number) or not isinstance(value, (int, float, str, bool)):
        raise at.error(f"expected {'a number' if numeric else 'a number, text or bool'}, got "
                       f"{show_value(value)}")
    if numeric and isinstance(value, int) and not -2 ** 1023 < value < 2 ** 1023:
        raise at.error(f"{show_value(value)} is beyond the range of a double")
    return float(value) if numeric else value


def _integer(value: object, at: _At, least: int, most: float = math.inf) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not least <= value <= most:
        raise at.error(f"expected an integer {least} ... {most:g}, got {show_value(value)}" if most < math.inf
                       else f"expected an integer >= {least}, got {show_value(value)}")
    return value


def _unknown_param(node: str, name: str) -> str:
    close = difflib.get_close_matches(name, config.NODE_GROUPS[node].names(), n=3)
    hint = f" (did you mean {', '.join(close)}?)" if close else ""
    return f"unknown parameter '{name}' for node '{node}'{hint}"


def _param_ref(text: object, at: _At) -> tuple[str, str]:
    nodes = ", ".join(config.NODE_GROUPS)
    if not isinstance(text, str) or "/" not in text:
        raise at.error(f"expected NODE/NAME (nodes: {nodes}), got {show_value(text)}")
    node, name = text.split("/", 1)
    if node not in config.NODE_GROUPS:
        raise at.error(f"unknown node '{node}' (nodes: {nodes})")
    if name not in config.NODE_GROUPS[node]:
        raise at.error(_unknown_param(node, name))
    return node, name


def _settings(value: object, at: _At, node: str) -> tuple[tuple[str, Any], ...]:
    """``set:`` of a scenario or controller: parameters of ``node`` (nested or dotted), validated."""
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
        try:
            numeric = group[name].python_type in (float, int) and isinstance(raw, str)
            out.append((name, group[name].validate(_scalar(raw, at / name) if numeric else raw)))
        except ParamError as exc:
            raise (at / name).error(str(exc)) from None
    return tuple(out)


def _distribution(value: object, at: _At, numeric: bool) -> Distribution:
    if not isinstance(value, dict) or len(value) != 1:
        raise at.error(f"expected one distribution {{KIND: ARGS}} ({', '.join(DISTRIBUTIONS)}), "
                       f"got {show_value(value)}")
    (kind, args), = value.items()
    if kind not in DISTRIBUTIONS:
        raise at.error(f"unknown distribution '{kind}' (allowed: {', '.join(DISTRIBUTIONS)})")
    at = at / kind
    if kind == "fixed":
        return Distribution(kind, (_scalar(args, at, numeric),))
    if not isinstance(args, list) or not args:
        raise at.error(f"expected a list of values, got {show_value(args)}")
    if kind in ("choice", "grid"):
        values = tuple(_scalar(a, at, numeric) for a in args)
        if kind == "grid" and len(set(values)) != len(values):
            raise at.error(f"grid values must be distinct, got {show_value(args)}")
        return Distribution(kind, values)
    if len(args) != 2:
        raise at.error(f"expected [{'mean, sd' if kind == 'normal' else 'lo, hi'}], got {show_value(args)}")
    a, b = (_scalar(x, at, numeric=True) for x in args)
    if kind == "normal" and not b > 0:
        raise at.error(f"normal needs sd > 0, got sd = {b!r} (use fixed for a constant)")
    if kind != "normal" and not a < b:
        raise at.error(f"{kind} needs lo < hi, got lo = {a!r} >= hi = {b!r}")
    if kind == "loguniform" and not a > 0:
        raise at.error(f"loguniform needs lo > 0, got lo = {a!r}")
    return Distribution(kind, (a, b))


def _quantity(label: str, value: object, at: _At, preset: str) -> Quantity:
    entry = _mapping(value, at, ("params", "value", "factor"), required=("params",))
    if ("value" in entry) == ("factor" in entry):
        raise at.error("give exactly one of 'value' (a distribution of the value) or 'factor' "
                       "(a distribution of a multiplier of the nominal)")
    mode = "value" if "value" in entry else "factor"
    raw = entry["params"] if isinstance(entry["params"], list) else [entry["params"]]
    params = tuple(_param_ref(p, at / "params") for p in raw)
    if not params or len(set(params)) != len(params):
        raise (at / "params").error(f"expected distinct NODE/NAME entries, got {show_value(raw)}")
    dist = _distribution(entry[mode], at / mode, numeric=mode == "factor")
    specs = [config.NODE_GROUPS[n][p] for n, p in params]
    bases = tuple(s.value_for(preset) for s in specs)
    _check_support(Quantity(label, params, mode, dist, None, bases), specs, at / mode)
    if mode == "value" and dist.kind in ("choice", "grid", "fixed"):  # the first target's type
        dist = Distribution(dist.kind, tuple(specs[0].validate(a) for a in dist.args))
    nominal = dist.args[0] if dist.kind == "fixed" else bases[0] if mode == "value" else 1.0
    return Quantity(label, params, mode, dist, nominal, bases)


def _check_support(q: Quantity, specs: list[ParamSpec], at: _At) -> None:
    """Every value a run can give each target is valid for its declaration."""
    for (node, name), spec, base in zip(q.params, specs, q.bases):
        if (q.mode == "factor" or q.dist.kind in ("uniform", "loguniform", "normal")) \
                and spec.python_type is not float:
            raise at.error(f"{'factor' if q.mode == 'factor' else q.dist.kind} needs a double "
                           f"parameter; {node}/{name} is {spec.type_name} (use choice, grid or fixed)")
        if q.mode == "factor" and base == 0:
            raise at.error(f"a factor of {node}/{name} is meaningless: its preset value is 0")
        for x in q.dist.support():
            try:
                spec.validate(x * base if q.mode == "factor" else x)
            except ParamError as exc:
                what = f"normal mean +- {NORMAL_SDS:g} sd =" if q.dist.kind == "normal" else q.dist.kind
                scaled = f" times the nominal {base!r}" if q.mode == "factor" else ""
                raise at.error(f"support of {what} {list(q.dist.support())!r}{scaled} leaves the "
                               f"range of {node}/{name}: {exc}") from None


def _quantities(value: object, at: _At, preset: str) -> Mapping[str, Quantity]:
    entries = _labels(value, at, "quantity", least_one=False)
    return _ReadOnly({k: _quantity(k, v, at / k, preset) for k, v in entries.items()})


def _controllers(value: object, at: _At) -> Mapping[str, Controller]:
    out = {}
    for label, raw in _labels(value, at, "controller").items():
        entry = _mapping(raw, at / label, ("controller_type", "set"), required=("controller_type",))
        if entry["controller_type"] not in LAWS:
            raise (at / label / "controller_type").error(
                f"unknown controller_type {show_value(entry['controller_type'])} (choose {', '.join(LAWS)})")
        out[label] = Controller(label, entry["controller_type"],
                                _settings(entry.get("set"), at / label / "set", CONTROLLER))
    return _ReadOnly(out)


def _scenarios(value: object, at: _At, preset: str, global_labels: Mapping) -> Mapping[str, Scenario]:
    out = {}
    for label, raw in _labels(value, at, "scenario").items():
        entry = _mapping({} if raw is None else raw, at / label, ("set", "uncertain"))
        own = _quantities(entry.get("uncertain"), at / label / "uncertain", preset)
        clash = [name for name in own if name in global_labels]
        if clash:
            raise (at / label / "uncertain" / clash[0]).error(
                f"quantity '{clash[0]}' is listed both in uncertain and in scenarios.{label}.uncertain")
        out[label] = Scenario(label, _settings(entry.get("set"), at / label / "set", REFERENCE), own)
    return _ReadOnly(out)


def _check_sources(spec: StudySpec, at: _At) -> None:
    """One source per parameter in each scenario (its set, a controller's set, a quantity)."""
    for s in spec.scenarios.values():
        owners = {(REFERENCE, n): f"scenarios.{s.label}.set" for n, _ in s.set}
        for ctl in spec.controllers.values():
            for name in ["controller_type"] + [n for n, _ in ctl.set]:
                owners.setdefault((CONTROLLER, name), f"controllers.{ctl.label}")
        for q in spec.quantities(s.label):
            where = at / "uncertain" if q.label in spec.uncertain else \
                at / "scenarios" / s.label / "uncertain"
            for node, name in q.params:
                if (node, name) in owners:
                    raise (where / q.label / "params").error(
                        f"parameter {node}/{name} is set by both {owners[node, name]} and "
                        f"quantity '{q.label}'")
                owners[node, name] = f"quantity '{q.label}'"


def _figures(value: object, at: _At, labels: set[str]) -> Figures:
    entry = _mapping({} if value is None else value, at, ("success_grid", "bins"))
    grid = entry.get("success_grid")
    if grid is not None:
        if not isinstance(grid, list) or len(grid) != 2 or grid[0] == grid[1]:
            raise (at / "success_grid").error(f"expected two different quantity labels, got {show_value(grid)}")
        for name in grid:
            if name not in labels:
                raise (at / "success_grid").error(
                    f"{show_value(name)} is not a quantity label (labels: {', '.join(sorted(labels)) or 'none'})")
        grid = tuple(grid)
    return Figures(grid, _integer(entry.get("bins", 6), at / "bins", 1, 100))


def _duration(value: object, at: _At, preset: str) -> float:
    """The runs' duration: at least one sample of the preset, at most :data:`MAX_DURATION`."""
    duration = _scalar(value, at, numeric=True)
    sample_time = float(config.NODE_GROUPS["hydraulic_plant"]["sample_time"].value_for(preset))
    if not duration > 0:
        raise at.error(f"must be > 0 s, got {duration!r}")
    if duration < sample_time:
        raise at.error(f"{duration:g} s is under one sample (sample_time = {sample_time:g} s of "
                       f"preset '{preset}'): every run would end with no sample")
    if duration > MAX_DURATION:
        raise at.error(f"{duration:g} s is over the limit of {MAX_DURATION:g} s per run")
    return duration


def _count_runs(spec: StudySpec, at: _At) -> None:
    """Refuses ``corners: all`` over 4096 vertices of a scenario, and over MAX_RUNS runs."""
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
    if total * spec.duration > MAX_SIMULATED:
        raise at.error(f"the study simulates {total} runs of {spec.duration:g} s = "
                       f"{total * spec.duration:.3g} s, over the limit of {MAX_SIMULATED:g} s "
                       f"(about a day of one core at 100 times real time)")


def parse_spec(mapping: object, origin: str = "<spec>") -> StudySpec:
    """Check a study spec and every run it defines.

    Parameters
    ----------
    mapping : object
        The YAML document (format: docs/OFFLINE.md, "The study spec").
    origin : str
        Its file, the start of every error message.

    Returns
    -------
    StudySpec
        Its runs generated and validated; a problem raises a one-line :class:`ParamError`.
    """
    at = _At(origin)
    top = _mapping(mapping, at, TOP_KEYS, required=("name", "controllers", "scenarios"))
    if not isinstance(top["name"], str) or LABEL.fullmatch(top["name"]) is None:
        raise (at / "name").error(f"expected a name of letters, digits, '_' and '-', got {show_value(top['name'])}")
    preset = top.get("preset", "default")
    if preset not in config.PRESETS:
        raise (at / "preset").error(f"unknown preset {show_value(preset)} (choose {' or '.join(config.PRESETS)})")
    duration = _duration(top.get("duration", 40.0), at / "duration", preset)
    window = _scalar(top.get("steady_window", 10.0), at / "steady_window", numeric=True)
    if not 0 < window <= duration:
        raise (at / "steady_window").error(f"must be > 0 s and <= duration = {duration!r} s, got {window!r}")
    if not isinstance(top.get("nominal", True), bool):
        raise (at / "nominal").error(f"expected true or false, got {show_value(top['nominal'])}")
    corners = top.get("corners")
    if corners not in (None, "none", "all") and (isinstance(corners, bool) or not isinstance(corners, int)
                                                or not 1 <= corners <= MAX_VERTICES):
        raise (at / "corners").error(f"expected none, all or an integer 1 ... {MAX_VERTICES}, "
                                     f"got {show_value(corners)}")
    uncertain = _quantities(top.get("uncertain"), at / "uncertain", preset)
    scenarios = _scenarios(top["scenarios"], at / "scenarios", preset, uncertain)
    labels = set(uncertain) | {q for s in scenarios.values() for q in s.uncertain}
    spec = StudySpec(top["name"], preset, duration, window, _integer(top.get("seed", 0), at / "seed", 0),
                     _integer(top.get("draws", 1), at / "draws", 1), None if corners == "none" else corners,
                     top.get("nominal", True), _controllers(top["controllers"], at / "controllers"),
                     scenarios, uncertain, _figures(top.get("figures"), at / "figures", labels), origin)
    _check_sources(spec, at)
    _count_runs(spec, at)
    spec.runs()
    return spec


def load_spec(path: "str | Path") -> StudySpec:
    """:func:`parse_spec` of ``path``, a regular UTF-8 YAML file of at most 1 MiB, read with
    :mod:`axis_common.yaml_io` (bounded aliases and nesting, no key twice in a mapping)."""
    text = read_text(path, f"{path}: the study spec", MAX_SPEC_FILE)
    return parse_spec(parse_yaml(text, str(path), MAX_SPEC_FILE), origin=str(path))
