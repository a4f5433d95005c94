"""Resolve a run configuration: preset, parameter file, ``--set`` overrides, shortcuts.

Main entries: :func:`resolve` (-> :class:`RunConfig`), :func:`add_run_arguments`,
:func:`parse_set`. Shared by the in-process simulator, tuning, reproduction and launch.sh, so a
run over ROS and in process see the same parameters. Precedence and the ``NODE/NAME`` rules:
docs/ARCHITECTURE.md, "The path of one parameter". No rclpy.
"""
from __future__ import annotations

import argparse
from pathlib import Path
from typing import Iterable, Mapping

from axis_common.paramspec import ParamError, ParamGroup, show_text, show_value
from axis_common.yaml_io import read_number, read_value, read_yaml
from hydraulic_plant.parameters import PLANT_CORE, PLANT_NODE
from reference_gen.parameters import REFERENCE, REFERENCE_NODE
from ppc_controller.parameters import CONTROLLER_CORE, CONTROLLER_NODE, node_group
from ppc_controller.registry import LAWS

__all__ = ["add_run_arguments", "duration_seconds", "check_duration", "foreign_law_sets",
           "CORE_GROUPS", "NODE_GROUPS", "RunConfig", "resolve", "load_params_file", "parse_set",
           "PRESETS", "node_of_key", "flatten_params", "MAX_DURATION"]

PRESETS = ("default", "paper")

#: largest parameter file read (bytes); config/default.yaml is about 10 KiB
MAX_PARAMS_FILE = 1 << 20

#: longest run [s] of simulate.sh and launch.sh: the range of hydraulic_plant/duration
MAX_DURATION = float(PLANT_NODE["duration"].max)

#: node name -> parameter group of the core that node wraps
CORE_GROUPS: dict[str, ParamGroup] = {
    PLANT_CORE.node_name: PLANT_CORE,
    CONTROLLER_CORE.node_name: CONTROLLER_CORE,
    REFERENCE.node_name: REFERENCE,
}

#: node name -> every parameter of that node (core + transport); the config/ files hold these
NODE_GROUPS: dict[str, ParamGroup] = {g.node_name: g for g in (PLANT_NODE, CONTROLLER_NODE, REFERENCE_NODE)}


class RunConfig(dict):
    """``{node_name: {param: value}}`` of validated values, plus the run's labels."""

    @property
    def plant(self) -> dict:
        return self[PLANT_CORE.node_name]

    @property
    def controller(self) -> dict:
        return self[CONTROLLER_CORE.node_name]

    @property
    def reference(self) -> dict:
        return self[REFERENCE.node_name]

    @property
    def labels(self) -> dict[str, str]:
        return {"scenario": self.reference["scenario"],
                "controller": self.controller["controller_type"],
                "preset": self.preset}

    preset: str = "default"


def load_params_file(path: str | Path) -> dict[str, dict[str, object]]:
    """Read a ROS 2 parameter file: ``node: {ros__parameters: {...}}`` with nested keys.

    Node keys may carry a leading ``/``; ``/**`` applies to every node. Nested mappings are
    flattened with dots (``step: {period: 8.0}`` -> ``step.period``). Read with
    :func:`axis_common.yaml_io.read_yaml`: a regular file (not a FIFO or a device) of at most
    :data:`MAX_PARAMS_FILE` bytes, aliases expanded to at most ``yaml_io.MAX_VALUES`` values,
    numbers by the grammar of :mod:`axis_common.numbers`.
    """
    data = read_yaml(path, f"parameter file '{path}'", MAX_PARAMS_FILE)
    if not isinstance(data, dict):
        raise ParamError(f"parameter file '{path}': expected 'node_name: {{ros__parameters: ...}}'")
    out: dict[str, dict[str, object]] = {}
    for node, section in data.items():
        name = node_of_key(str(node)[:200])
        if not isinstance(section, dict) or "ros__parameters" not in section:
            raise ParamError(f"parameter file '{path}': section {show_value(node)} has no "
                             f"'ros__parameters'")
        params = section["ros__parameters"] or {}
        if not isinstance(params, dict):
            raise ParamError(f"parameter file '{path}': {show_value(node)}.ros__parameters is "
                             f"not a mapping")
        out.setdefault(name, {}).update(flatten_params(params))
    return out


def node_of_key(key: str) -> str:
    """Section key of a parameter file -> node name: ``hydraulic_plant``, ``/hydraulic_plant``
    and ``/**/hydraulic_plant`` (any namespace, what config/*.yaml use) name the same node;
    ``/**`` is every node. A namespaced key (``/axis2/hydraulic_plant``) is taken by its node
    name too: the namespace is launch.sh's choice, not the file's."""
    parts = [p for p in key.strip().split("/") if p]
    if not parts:
        return "**"
    return parts[-1]


def flatten_params(tree: Mapping, prefix: str = "") -> dict[str, object]:
    """Nested parameter mappings -> dotted names (``step: {period: 8.0}`` -> ``step.period``)."""
    flat: dict[str, object] = {}
    for key, value in tree.items():
        name = f"{prefix}{key}"
        if isinstance(value, dict):
            flat.update(flatten_params(value, name + "."))
        else:
            flat[name] = value
    return flat


def parse_set(item: str) -> tuple[str | None, str, object]:
    """``[NODE/]NAME=VALUE`` -> (node or None, name, value): the value text read with the
    number grammar (:func:`axis_common.yaml_io.read_value`: ``500`` int, ``5e-4`` float,
    ``true`` bool, ``'0123'`` text)."""
    if "=" not in item:
        raise ParamError(f"--set expects NAME=VALUE, got {show_value(item)}")
    key, text = item.split("=", 1)
    key = key.strip()
    node = None
    if "/" in key:
        node, key = key.split("/", 1)
    if not key:
        raise ParamError(f"--set expects NAME=VALUE, got {show_value(item)}")
    return node, key, read_value(text, f"--set {show_text(item)}")


def resolve(preset: str = "default", params_file: str | Path | None = None,
            sets: Iterable[str] = (), scenario: str | None = None,
            controller: str | None = None,
            groups: Mapping[str, ParamGroup] | None = None) -> RunConfig:
    """Effective, validated parameters of every node. Raises :class:`ParamError`."""
    groups = dict(groups or NODE_GROUPS)
    if preset not in PRESETS:
        raise ParamError(f"unknown preset '{preset}' (choose {' or '.join(PRESETS)})")
    # each value is validated where it is assigned (below) or with its preset: what is left
    # for the whole set is its rules (ParamGroup.changed with no change)
    values = {node: group.valid_preset(preset) for node, group in groups.items()}

    def assign(node: str | None, name: str, value: object, origin: str) -> None:
        targets = [node] if node else [n for n, g in groups.items() if name in g]
        if node and node not in groups:
            raise ParamError(f"{origin}: unknown node {show_value(node)} (nodes: "
                             f"{', '.join(groups)})")
        if not targets or (node and name not in groups[node]):
            where = f"node '{node}'" if node else "any node"
            raise ParamError(f"{origin}: unknown parameter {show_value(name)} for {where}")
        for target in targets:
            try:
                values[target][name] = groups[target][name].validate(value)
            except ParamError as exc:
                raise ParamError(f"{origin}: {exc}") from None

    if params_file is not None:
        for node, params in load_params_file(params_file).items():
            nodes = list(groups) if node == "**" else [node]
            if node != "**" and node not in groups:
                raise ParamError(f"parameter file '{params_file}': unknown node "
                                 f"{show_value(node)} (nodes: {', '.join(groups)})")
            for name, value in params.items():
                for target in nodes:
                    if node == "**" and name not in groups[target]:
                        continue
                    assign(target, name, value, f"parameter file '{params_file}'")
    for item in sets:
        node, name, value = parse_set(item)
        assign(node, name, value, f"--set {show_text(item)}")
    if scenario is not None:
        assign(REFERENCE.node_name, "scenario", scenario, "--scenario")
    if controller is not None:
        assign(CONTROLLER_CORE.node_name, "controller_type", controller, "--controller")
    config = RunConfig({node: groups[node].changed(v, {}) for node, v in values.items()})
    config.preset = preset
    _check_across_nodes(config)
    times = {node: v["sample_time"] for node, v in config.items() if "sample_time" in v}
    if len(set(times.values())) > 1:
        raise ParamError("inconsistent parameters: 'sample_time' differs between nodes: "
                         + ", ".join(f"{n}={t}" for n, t in times.items()))
    return config


def _check_across_nodes(config: RunConfig) -> None:
    """Rules across nodes: the plant and the reference generator hold the same stroke limits;
    the controller's valve-lag term takes one sample of prediction besides the plant's
    command delay: delay_compensation = 1 + command_delay."""
    controller, plant = config.get(CONTROLLER_CORE.node_name), config.get(PLANT_CORE.node_name)
    reference = config.get(REFERENCE.node_name)
    if plant and reference:
        for name in ("stroke.position_min", "stroke.position_max"):
            if name in plant and name in reference and plant[name] != reference[name]:
                raise ParamError(f"inconsistent parameters: '{name}' differs between "
                                 f"hydraulic_plant ({plant[name]!r} m) and reference_gen "
                                 f"({reference[name]!r} m): set it without a node prefix")
    if not controller or not plant:
        return
    delay = int(plant.get("command_delay", 0))
    if float(controller.get("valve_compensation.natural_frequency", 0.0)) > 0.0 and \
            int(controller.get("delay_compensation", 0)) != 1 + delay:
        raise ParamError("inconsistent parameters: ppc_controller/valve_compensation."
                         f"natural_frequency > 0 with hydraulic_plant/command_delay = {delay} "
                         f"needs ppc_controller/delay_compensation = {1 + delay} (the valve-lag "
                         "term's sample and the command delay are both predicted; it is "
                         f"{controller.get('delay_compensation', 0)})")


def duration_seconds(text: str) -> float:
    """argparse type of a run duration: a finite number of seconds > 0 (the number grammar
    of :mod:`axis_common.numbers`); :func:`check_duration` then checks it against the run."""
    try:
        value = read_number(text)
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"{exc} (a duration is a number of seconds > 0)") \
            from None
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0 s, got {show_value(value)}")
    if value > MAX_DURATION:
        shown = f"{value:g}" if isinstance(value, float) else show_value(value)
        raise argparse.ArgumentTypeError(f"{shown} s is over the longest run, "
                                         f"{MAX_DURATION:g} s (hydraulic_plant/duration's range)")
    return float(value)


def check_duration(duration: float, sample_time: float, origin: str = "--duration") -> None:
    """A run of ``duration`` seconds has at least one sample: ``duration >= sample_time``
    (T; a shorter run would end before its first). Raises :class:`ParamError` naming
    ``origin``."""
    if duration < sample_time:
        raise ParamError(f"{origin} {duration:g} s: under one sample (sample_time = "
                         f"{sample_time:g} s), the run would have no sample; give at least "
                         f"{sample_time:g} s")


def foreign_law_sets(config: RunConfig, sets: Iterable[str]) -> str | None:
    """Why one of ``sets`` (``--set`` items) names a controller parameter that the chosen law
    does not declare (it would be accepted and never used), or None."""
    chosen = str(config.controller["controller_type"])
    own = set(node_group(chosen).names())
    for item in sets:
        node, name, _ = parse_set(item)
        if node not in (None, CONTROLLER_NODE.node_name) or name in own \
                or name not in CONTROLLER_NODE:
            continue
        laws = [law for law in LAWS if name in node_group(law)]
        return (f"--set {show_text(item)}: controller_type '{chosen}' has no parameter "
                f"'{name}' ({'it is a parameter of ' + ', '.join(laws) if laws else 'unused'}"
                f"); choose --controller {laws[0] if laws else chosen} or drop the --set")
    return None


def add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments shared by simulate.sh and launch.sh."""
    parser.add_argument("--scenario", choices=REFERENCE["scenario"].choices, default=None,
                        help="reference command (default: the preset's, step)")
    parser.add_argument("--controller", choices=tuple(LAWS), default=None,
                        help="control law, a key of ppc_controller.registry.LAWS (default: the "
                        "preset's, aappc)")
    parser.add_argument("--preset", choices=PRESETS, default="default", help="parameter preset")
    parser.add_argument("--params", metavar="FILE.yaml", default=None,
                        help="ROS 2 parameter file applied on top of the preset")
    parser.add_argument("--set", dest="sets", action="append", default=[], metavar="NAME=VALUE",
                        help="override one parameter ([NODE/]NAME=VALUE); repeatable")
    parser.add_argument("--duration", type=duration_seconds, default=40.0, metavar="S",
                        help="simulated time [s] (default 40)")
