"""The runs of a robustness study: the parsed spec's values and how they become runs.

Main entries: :class:`StudySpec` (built and checked by
:func:`axis_offline.study_spec.parse_spec`; its points per scenario and its runs),
:class:`RunSpec` (one run with its ``--set`` overrides), :func:`simulate_command` (the command
that reproduces a run). The file format: docs/OFFLINE.md, "The study spec". No rclpy.
"""
from __future__ import annotations

import itertools
import math
import shlex
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from axis_common.paramspec import ParamError
from axis_runtime import config

__all__ = ["StudySpec", "RunSpec", "Quantity", "Distribution", "Controller", "Scenario",
           "Figures", "simulate_command", "quantity_columns", "set_text", "vertices",
           "MAX_VERTICES", "NORMAL_SDS", "CONTROLLER", "REFERENCE"]

MAX_VERTICES = 4096  #: most corner vertices of one scenario
NORMAL_SDS = 6.0  #: a normal is checked over, and truncated at, mean +- this many sd
CONTROLLER, REFERENCE = "ppc_controller", "reference_gen"


@dataclass(frozen=True)
class Distribution:
    """A distribution: ``kind`` (one of :data:`DISTRIBUTIONS`) and its ``args``."""
    kind: str
    args: tuple

    @property
    def random(self) -> bool:
        return self.kind in ("uniform", "loguniform", "normal", "choice")

    @property
    def ranged(self) -> bool:
        """Its range ends are corner values (uniform, loguniform)."""
        return self.kind in ("uniform", "loguniform")

    def support(self) -> tuple:
        """Values bounding every outcome: the range, mean +- 6 sd, or the listed values."""
        if self.kind == "normal":
            mean, sd = self.args
            return (mean - NORMAL_SDS * sd, mean + NORMAL_SDS * sd)
        return self.args

    def sample(self, rng: np.random.Generator, n: int) -> list:
        """``n`` draws (a random kind), clipped to the support against rounding."""
        if self.kind == "choice":
            return [self.args[i] for i in rng.integers(0, len(self.args), n)]
        lo, hi = self.support()
        if self.kind == "uniform":
            x = rng.uniform(lo, hi, n)
        elif self.kind == "loguniform":
            x = np.exp(rng.uniform(math.log(lo), math.log(hi), n))
        else:
            x = rng.normal(self.args[0], self.args[1], n)
            while (out := (x < lo) | (x > hi)).any():  # truncation: redraw beyond 6 sd
                x[out] = rng.normal(self.args[0], self.args[1], int(out.sum()))
        return [float(v) for v in np.clip(x, lo, hi)]


@dataclass(frozen=True)
class Quantity:
    """An uncertain quantity: target ``params`` ((node, name), ...), ``mode`` (``value`` or
    ``factor``), distribution, ``nominal`` and the targets' preset values (``bases``)."""
    label: str
    params: tuple[tuple[str, str], ...]
    mode: str
    dist: Distribution
    nominal: Any
    bases: tuple

    def sets(self, x: object) -> list[str]:
        """``NODE/NAME=VALUE`` of every target for the value (or factor) ``x``."""
        out = []
        for (node, name), base in zip(self.params, self.bases):
            value = config.NODE_GROUPS[node][name].validate(x * base if self.mode == "factor" else x)
            out.append(f"{node}/{name}={set_text(value, f'{node}/{name}')}")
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
    set: tuple[tuple[str, Any], ...]
    uncertain: Mapping[str, Quantity]


@dataclass(frozen=True)
class Figures:
    """``success_grid``: two quantity labels (or None); ``bins`` per axis."""
    success_grid: tuple[str, str] | None = None
    bins: int = 6


@dataclass(frozen=True)
class RunSpec:
    """One run: ``point`` (index in its scenario, shared by the controllers), ``kind``
    (nominal, corner or draw), ``values`` (quantity label -> value, the factor for a factor
    quantity) and ``sets`` (the ``NODE/NAME=VALUE`` overrides of the preset)."""
    run: int
    controller: str
    scenario: str
    point: int
    kind: str
    values: dict
    sets: tuple[str, ...]

    def config(self, preset: str = "default") -> config.RunConfig:
        """The validated configuration ``config.resolve(preset, sets=self.sets)`` of the run,
        ``preset`` being the study's (``StudySpec.preset``)."""
        return config.resolve(preset, sets=self.sets)


@dataclass(frozen=True)
class StudySpec:
    """A parsed and checked study (fields: docs/OFFLINE.md, "The study spec"). ``duration`` and
    ``steady_window`` are in s; ``corners`` is None, ``"all"`` or an int; ``controllers``,
    ``scenarios`` and ``uncertain`` are read-only mappings by label; ``origin`` is the file."""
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
        for bits in vertices(self.corners, len(ranged), rng):
            points.append(("corner", {**nominal, **{q.label: q.dist.args[b] for q, b in zip(ranged, bits)}}))
        grid = [q for q in quantities if q.dist.kind == "grid"]
        for combo in itertools.product(*(q.dist.args for q in grid)):
            for i in range(self.draws):
                values = {**nominal, **{q.label: v for q, v in zip(grid, combo)}}
                points.append(("draw", {**values, **{k: v[i] for k, v in drawn.items()}}))
        return points

    def runs(self) -> list[RunSpec]:
        """Every run (ordered by scenario, point, controller), each configuration validated
        once; :class:`ParamError` names the first run ``config.resolve`` refuses."""
        if self._runs is None:
            runs = []
            for scenario in self.scenarios.values():
                head = [f"{REFERENCE}/{n}={set_text(v, n)}" for n, v in scenario.set]
                quantities = {q.label: q for q in self.quantities(scenario.label)}
                for point, (kind, values) in enumerate(self.points(scenario.label)):
                    tail = [s for label, x in values.items() for s in quantities[label].sets(x)]
                    for ctl in self.controllers.values():
                        middle = [f"{CONTROLLER}/controller_type={ctl.controller_type}"]
                        middle += [f"{CONTROLLER}/{n}={set_text(v, n)}" for n, v in ctl.set]
                        runs.append(RunSpec(len(runs), ctl.label, scenario.label, point, kind,
                                            dict(values), tuple(head + middle + tail)))
            for run in runs:
                try:
                    run.config(self.preset)
                except ParamError as exc:
                    values = ", ".join(f"{k}={v!r}" for k, v in run.values.items()) or "no quantities"
                    raise ParamError(f"{self.origin}: run {run.run} (scenario '{run.scenario}', "
                                     f"controller '{run.controller}', {run.kind} point {run.point}: "
                                     f"{values}) is not a valid configuration: {exc}") from None
            object.__setattr__(self, "_runs", tuple(runs))
        return list(self._runs)


def vertices(corners: "str | int | None", n: int, rng: np.random.Generator) -> list[tuple]:
    """Corner vertices as 0/1 tuples (0 = lo, 1 = hi), the first quantity varying slowest."""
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


def set_text(value: object, where: str) -> str:
    """``value`` as a ``--set`` text that ``config.parse_set`` reads back exactly (repr for
    numbers and bools; a string as is where that reads back, else its repr)."""
    for text in ([value, repr(value)] if isinstance(value, str) else [repr(value)]):
        back = config.parse_set(f"x={text}")[2]
        if type(back) is type(value) and back == value:
            return str(text)
    raise ParamError(f"{where}: value {value!r} cannot be written as a --set value")


def simulate_command(run_spec: RunSpec, spec: StudySpec, out: "str | None" = None) -> str:
    """``scripts/simulate.sh --preset P --duration D --set ... --out DIR``, shell-quoted: the
    command that reproduces ``run_spec`` of ``spec`` in ``out`` (default ``runs/<run>``)."""
    words = ["scripts/simulate.sh", "--preset", spec.preset, "--duration", repr(spec.duration)]
    if spec.steady_window != 10.0:  # simulate.sh's default window
        words += ["--steady-window", repr(spec.steady_window)]
    for item in run_spec.sets:
        words += ["--set", item]
    words += ["--out", out if out is not None else f"runs/{run_spec.run}"]
    return " ".join(shlex.quote(w) for w in words)


def quantity_columns(spec: StudySpec) -> tuple[str, ...]:
    """The parameter columns of the per-run table: the quantity labels, the global ones then
    those of the scenarios, in spec order, each once."""
    labels = dict.fromkeys(spec.uncertain)
    for scenario in spec.scenarios.values():
        labels.update(dict.fromkeys(scenario.uncertain))
    return tuple(labels)
