"""Resolve a run configuration: preset, parameter file, ``--set`` overrides, shortcuts.

Main entries: :func:`resolve` (-> :class:`RunConfig`), :func:`add_run_arguments`,
:func:`parse_set`. Shared by the in-process simulator, tuning, reproduction and launch.sh, so a
run over ROS and in process see the same parameters. Precedence and the ``NODE/NAME`` rules:
docs/ARCHITECTURE.md, "The path of one parameter". No rclpy.
"""
from __future__ import annotations

import argparse
import math
import stat
from pathlib import Path
from typing import Iterable, Mapping

import yaml

from axis_common.paramspec import ParamError, ParamGroup
from hydraulic_plant.parameters import PLANT_CORE, PLANT_NODE
from reference_gen.parameters import REFERENCE, REFERENCE_NODE
from ppc_controller.parameters import CONTROLLER_CORE, CONTROLLER_NODE
from ppc_controller.registry import LAWS

__all__ = ["add_run_arguments", "duration_seconds", "CORE_GROUPS", "NODE_GROUPS", "RunConfig", "resolve", "load_params_file", "parse_set",
           "PRESETS", "node_of_key", "flatten_params"]

PRESETS = ("default", "paper")

#: largest parameter file read (bytes); config/default.yaml is about 10 KiB
MAX_PARAMS_FILE = 1 << 20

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
    flattened with dots (``step: {period: 8.0}`` -> ``step.period``). Checked before it is
    read: a regular file (not a FIFO or a device) of at most :data:`MAX_PARAMS_FILE` bytes.
    """
    path = Path(path)
    try:
        st = path.stat()
        if not stat.S_ISREG(st.st_mode):
            raise ParamError(f"parameter file '{path}' is not a regular file "
                             f"({'a directory' if stat.S_ISDIR(st.st_mode) else 'a FIFO or device'})")
        if st.st_size > MAX_PARAMS_FILE:
            raise ParamError(f"parameter file '{path}' is {st.st_size} bytes, over the limit of "
                             f"{MAX_PARAMS_FILE} bytes (1 MiB) for a parameter file")
        with path.open("rb") as f:
            raw = f.read(MAX_PARAMS_FILE + 1)
        if len(raw) > MAX_PARAMS_FILE:
            raise ParamError(f"parameter file '{path}' grew over the limit of "
                             f"{MAX_PARAMS_FILE} bytes (1 MiB) while read")
        data = yaml.safe_load(raw.decode("utf-8"))
    except FileNotFoundError:
        raise ParamError(f"parameter file '{path}' does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamError(f"parameter file '{path}' cannot be read: {exc}") from None
    except yaml.YAMLError as exc:
        raise ParamError(f"parameter file '{path}' is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ParamError(f"parameter file '{path}': expected 'node_name: {{ros__parameters: ...}}'")
    out: dict[str, dict[str, object]] = {}
    for node, section in data.items():
        name = node_of_key(str(node))
        if not isinstance(section, dict) or "ros__parameters" not in section:
            raise ParamError(f"parameter file '{path}': section '{node}' has no 'ros__parameters'")
        params = section["ros__parameters"] or {}
        if not isinstance(params, dict):
            raise ParamError(f"parameter file '{path}': '{node}.ros__parameters' is not a mapping")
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
    """``[NODE/]NAME=VALUE`` -> (node or None, name, value converted like ``ros2 param set``)."""
    if "=" not in item:
        raise ParamError(f"--set expects NAME=VALUE, got '{item}'")
    key, text = item.split("=", 1)
    key = key.strip()
    node = None
    if "/" in key:
        node, key = key.split("/", 1)
    if not key:
        raise ParamError(f"--set expects NAME=VALUE, got '{item}'")
    try:
        value = yaml.safe_load(text) if text.strip() else ""
    except yaml.YAMLError:
        value = text
    if isinstance(value, str):  # YAML 1.1 reads '5e-05' as text; a number is meant
        try:
            value = float(value) if value.strip().lower() not in ("nan", "inf", "-inf", "+inf") else value
        except ValueError:
            pass
    return node, key, value


def resolve(preset: str = "default", params_file: str | Path | None = None,
            sets: Iterable[str] = (), scenario: str | None = None,
            controller: str | None = None,
            groups: Mapping[str, ParamGroup] | None = None) -> RunConfig:
    """Effective, validated parameters of every node. Raises :class:`ParamError`."""
    groups = dict(groups or NODE_GROUPS)
    if preset not in PRESETS:
        raise ParamError(f"unknown preset '{preset}' (choose {' or '.join(PRESETS)})")
    values = {node: group.preset(preset) for node, group in groups.items()}

    def assign(node: str | None, name: str, value: object, origin: str) -> None:
        targets = [node] if node else [n for n, g in groups.items() if name in g]
        if node and node not in groups:
            raise ParamError(f"{origin}: unknown node '{node}' (nodes: {', '.join(groups)})")
        if not targets or (node and name not in groups[node]):
            where = f"node '{node}'" if node else "any node"
            raise ParamError(f"{origin}: unknown parameter '{name}' for {where}")
        for target in targets:
            values[target][name] = groups[target][name].validate(value)

    if params_file is not None:
        for node, params in load_params_file(params_file).items():
            nodes = list(groups) if node == "**" else [node]
            if node != "**" and node not in groups:
                raise ParamError(f"parameter file '{params_file}': unknown node '{node}' "
                                 f"(nodes: {', '.join(groups)})")
            for name, value in params.items():
                for target in nodes:
                    if node == "**" and name not in groups[target]:
                        continue
                    assign(target, name, value, f"parameter file '{params_file}'")
    for item in sets:
        node, name, value = parse_set(item)
        assign(node, name, value, f"--set {item}")
    if scenario is not None:
        assign(REFERENCE.node_name, "scenario", scenario, "--scenario")
    if controller is not None:
        assign(CONTROLLER_CORE.node_name, "controller_type", controller, "--controller")
    config = RunConfig({node: groups[node].validate(v) for node, v in values.items()})
    config.preset = preset
    _check_across_nodes(config)
    times = {node: v["sample_time"] for node, v in config.items() if "sample_time" in v}
    if len(set(times.values())) > 1:
        raise ParamError("inconsistent parameters: 'sample_time' differs between nodes: "
                         + ", ".join(f"{n}={t}" for n, t in times.items()))
    return config


def _check_across_nodes(config: RunConfig) -> None:
    """Rules across nodes: the plant and the reference generator hold the same stroke limits;
    the controller's valve-lag term takes its one sample of prediction, so a command delay of
    the plant (which would need a second) is refused."""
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
    if float(controller.get("valve_compensation.natural_frequency", 0.0)) > 0.0 and \
            int(plant.get("command_delay", 0)) > 0:
        raise ParamError("inconsistent parameters: ppc_controller/valve_compensation."
                         "natural_frequency > 0 with hydraulic_plant/command_delay = "
                         f"{plant['command_delay']}: the valve-lag term uses the controller's "
                         "one sample of prediction, a command delay would need another (not "
                         "implemented; the realtime timing runs without the term)")


def duration_seconds(text: str) -> float:
    """argparse type of a run duration: a finite number of seconds > 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"duration must be a number of seconds, got '{text}'") from None
    if not (math.isfinite(value) and value > 0.0):
        raise argparse.ArgumentTypeError(f"duration must be > 0 s, got '{text}'")
    return value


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
