"""ROS-free parts of the recorder: topics, message classes, run metadata, versions.

Main entries: :func:`default_topics` and :func:`parse_topics` (the graph's relative topics
resolved in the recorder's namespace, absolute ones kept), :func:`run_metadata`,
:func:`message_class` (also for playback). What the rules mean: docs/NODES.md,
"Recording". No rclpy.
"""
from __future__ import annotations

import datetime as _dt
import importlib
import os
import re
import subprocess
from pathlib import Path
from typing import Mapping, Optional

from axis_common.codec import CLOCK_TYPE, FLOAT64_MULTIARRAY
from axis_common.contract import (CLOCK_TOPIC, COMMAND, DEFAULT_NAMESPACE, DIAGNOSTICS_NAME,
                                  JOINT_STATE_TYPE, JOINT_STATES, PLANT_LOG, PLANT_STATUS,
                                  REFERENCE, SAMPLE_CLOCK, STATE, normalize_namespace, qualify)
from axis_common.health import DIAGNOSTIC_ARRAY_TYPE, DIAGNOSTICS_TOPIC
from axis_common.paramspec import ParamError
from axis_common.yaml_io import parse_yaml, read_text
from .config import flatten_params, node_of_key
from .mcap_schema import metadata_strings, qos_profiles_yaml, split_type_name
from .mcap_writer import LIBRARY

__all__ = ["DEFAULT_TOPICS", "KNOWN_TOPICS", "default_topics", "graph_topics", "message_class",
           "parse_topics", "qos_text",
           "software_versions", "run_metadata", "renice"]

#: topic -> type recorded by default: the graph's relative topics (resolved in the recorder's
#: namespace by :func:`default_topics`) and the global ``/parameter_events`` and ``/rosout``.
DEFAULT_TOPICS: dict[str, str] = {
    **{name: FLOAT64_MULTIARRAY for name in (PLANT_LOG.name, REFERENCE.name, DIAGNOSTICS_NAME,
                                             PLANT_STATUS.name)},
    SAMPLE_CLOCK: CLOCK_TYPE,
    JOINT_STATES: JOINT_STATE_TYPE,
    "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
    "/rosout": "rcl_interfaces/msg/Log",
    DIAGNOSTICS_TOPIC: DIAGNOSTIC_ARRAY_TYPE,
}
#: Topics whose type is known without being recorded by default (``topics:=/clock``); the
#: relative ones are the 2 kHz control topics, which the recorder leaves to the control loop
#: (their content is in plant_log and the diagnostics) unless asked.
KNOWN_TOPICS: dict[str, str] = {CLOCK_TOPIC: CLOCK_TYPE, STATE.name: FLOAT64_MULTIARRAY,
                                COMMAND.name: FLOAT64_MULTIARRAY}


def default_topics(namespace: str = DEFAULT_NAMESPACE) -> dict[str, str]:
    """:data:`DEFAULT_TOPICS` resolved in ``namespace``: ``{fully qualified topic: type}``
    (``/axis/state``, ..., ``/axis/sample_clock``, ``/parameter_events``, ``/rosout``)."""
    return {qualify(name, namespace): type_name for name, type_name in DEFAULT_TOPICS.items()}


def graph_topics(namespace: str = DEFAULT_NAMESPACE) -> dict[str, str]:
    """Every topic of the graph in ``namespace``: :func:`default_topics` and the 2 kHz control
    topics ``state`` and ``valve_command`` (what a live viewer may want to see)."""
    ns = normalize_namespace(namespace)
    extra = {qualify(n, ns): t for n, t in KNOWN_TOPICS.items() if not n.startswith("/")}
    return {**default_topics(ns), **extra}


def message_class(type_name: str):
    """The Python message class of ``pkg/msg/Type`` (``std_msgs/msg/Float64MultiArray`` ->
    ``std_msgs.msg.Float64MultiArray``). Raises ``ImportError`` with the reason."""
    pkg, ns, name = split_type_name(type_name)
    try:
        module = importlib.import_module(f"{pkg}.{ns}")
        return getattr(module, name)
    except (ImportError, AttributeError) as exc:
        raise ImportError(f"message type '{type_name}' is not importable as {pkg}.{ns}.{name} "
                          f"({exc}); install its ROS 2 package") from None


def parse_topics(text: str, namespace: str = DEFAULT_NAMESPACE) -> dict[str, str]:
    """``topics`` parameter -> ``{fully qualified topic: type}``. Empty: :func:`default_topics`.

    Entries are separated by commas or blanks: ``name`` (relative: qualified in
    ``namespace``) or ``/name`` (absolute), each optionally ``=pkg/msg/Type``; without a type
    the entry must be a graph topic of ``namespace`` or ``/clock``. Raises
    :class:`ParamError` for an entry without a known type or with an invalid name.
    """
    ns = normalize_namespace(namespace)
    known = {**default_topics(ns), **{qualify(n, ns): t for n, t in KNOWN_TOPICS.items()}}
    entries = [e for e in re.split(r"[,\s]+", text.strip()) if e]
    if not entries:
        return default_topics(ns)
    out: dict[str, str] = {}
    for entry in entries:
        name, _, type_name = entry.partition("=")
        if not re.fullmatch(r"/?[A-Za-z_][A-Za-z0-9_]*(/[A-Za-z_][A-Za-z0-9_]*)*", name):
            raise ParamError(f"parameter 'topics': '{name}' is not a valid topic name")
        topic = qualify(name, ns)
        type_name = type_name or known.get(topic, "")
        if not type_name:
            raise ParamError(f"parameter 'topics': '{topic}' is not a graph topic; give its "
                             f"type as {name}=pkg/msg/Type (graph topics: {', '.join(known)})")
        out[topic] = type_name
    return out


def qos_text(profile) -> str:
    """rosbag2's ``offered_qos_profiles`` YAML of one rclpy ``QoSProfile`` (a publisher's, as
    the graph reports it), for the channel of its topic."""
    def name(policy) -> str:
        return policy.name.lower()

    return qos_profiles_yaml(depth=profile.depth, reliability=name(profile.reliability),
                             durability=name(profile.durability), history=name(profile.history),
                             liveliness=name(profile.liveliness))


def _package_version(package: str) -> str:
    try:
        from ament_index_python.packages import get_package_share_directory
        text = Path(get_package_share_directory(package), "package.xml").read_text()
        m = re.search(r"<version>\s*([^<\s]+)\s*</version>", text)
        if m:
            return m.group(1)
    except Exception:  # not installed in an ament prefix (source tree)
        pass
    try:
        from importlib.metadata import version
        return version(package)
    except Exception:
        return "unknown"


def _git_revision() -> str:
    here = Path(__file__).resolve().parent
    try:
        out = subprocess.run(["git", "-C", str(here), "describe", "--always", "--dirty",
                              "--abbrev=12"], capture_output=True, text=True, timeout=2.0)
    except (OSError, subprocess.SubprocessError):
        return ""
    return out.stdout.strip() if out.returncode == 0 else ""


def software_versions() -> dict[str, str]:
    """Versions of the project's packages (package.xml), its git revision and mcap."""
    versions = {f"version/{p}": _package_version(p)
                for p in ("axis_common", "hydraulic_plant", "reference_gen", "ppc_controller",
                          "axis_runtime")}
    versions["software_version"] = versions["version/axis_runtime"]
    rev = _git_revision()
    if rev:
        versions["software_revision"] = rev
    versions["mcap_library"] = LIBRARY
    return versions


_LABEL_RE = re.compile(r"\b(scenario|controller|preset)\s*[=:]\s*([A-Za-z0-9_.-]+)")


def run_metadata(run_config: str = "", labels: Optional[Mapping[str, str]] = None,
                 namespace: Optional[str] = None) -> dict[str, str]:
    """The ``run`` metadata record (string -> string).

    From ``run_config`` (a ROS params YAML ``node: {ros__parameters: {...}}``, e.g. the
    ``params.yaml`` of ``simulation.write_outputs``): every parameter as ``<node>/<name>``
    (nested keys joined with dots, values by :func:`~axis_runtime.mcap_schema.metadata_strings`:
    floats exact), the whole text as ``params_yaml``. ``namespace`` (the graph's, e.g. the
    recorder's own ``/axis``) is stored normalized as ``namespace``: what a report looks up the
    run's topics in. Labels ``scenario``, ``controller``, ``preset``, first found wins:
    ``labels`` (non-empty values), a top-level ``labels:`` mapping of the YAML, ``key=value``
    in its leading comment lines, then ``reference_gen/scenario`` and
    ``ppc_controller/controller_type``. Plus :func:`software_versions` and ``recorded_at``.
    Raises :class:`ParamError` if the file cannot be read or is not a parameter file.
    """
    meta: dict[str, object] = {}
    found: dict[str, str] = {}
    if run_config:
        path = Path(run_config)
        text = read_text(path, f"run_config '{run_config}'")
        data = parse_yaml(text, f"run_config '{run_config}'") or {}
        if not isinstance(data, dict):
            raise ParamError(f"run_config '{run_config}': expected node: {{ros__parameters: ...}}")
        file_labels = data.pop("labels", None)
        for line in text.splitlines():
            if not line.startswith("#"):
                break
            for key, value in _LABEL_RE.findall(line):
                found.setdefault(key, value)
        if isinstance(file_labels, dict):
            found.update({k: str(v) for k, v in file_labels.items()
                          if k in ("scenario", "controller", "preset")})
        for node, section in data.items():
            params = section.get("ros__parameters") if isinstance(section, dict) else None
            if not isinstance(params, dict):
                raise ParamError(f"run_config '{run_config}': section '{node}' has no "
                                 f"'ros__parameters' mapping")
            node_name = node_of_key(str(node))  # /**/plant -> plant
            for name, value in flatten_params(params).items():
                meta[f"{node_name}/{name}"] = value
        meta["run_config"] = str(path.resolve())
        meta["params_yaml"] = text
    fallback = {"scenario": meta.get("reference_gen/scenario"),
                "controller": meta.get("ppc_controller/controller_type")}
    for key in ("scenario", "controller", "preset"):
        given = (labels or {}).get(key) or found.get(key) or fallback.get(key) or ""
        meta[key] = str(given)
    if namespace is not None:
        meta["namespace"] = normalize_namespace(namespace)
    meta.update(software_versions())
    meta["recorded_at"] = _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")
    return metadata_strings(meta)


def renice(increment: int, spare_prefix: str = "dds.") -> list[int]:
    """Add ``increment`` to the niceness of this process's threads, except the DDS ones.

    Linux ``setpriority(PRIO_PROCESS, tid)`` acts on one thread; threads started later inherit
    the niceness of the thread that starts them. Threads whose name starts with
    ``spare_prefix`` (Fast DDS names its receive, event and watchdog threads ``dds.*``) keep
    their priority: they move each sample from the shared-memory port into the subscription's
    queue and must keep up, or DDS drops samples; the Python thread that writes the file may
    lag (the queues hold ``queue_depth`` messages). Returns the thread ids reniced.
    """
    if increment <= 0:
        return []
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:  # not Linux: the calling thread only
        try:
            os.nice(increment)
        except OSError:
            pass
        return []
    done = []
    for tid in tids:
        try:
            name = Path(f"/proc/self/task/{tid}/comm").read_text().strip()
            if spare_prefix and name.startswith(spare_prefix):
                continue
            now = os.getpriority(os.PRIO_PROCESS, tid)
            os.setpriority(os.PRIO_PROCESS, tid, min(19, now + increment))
            done.append(tid)
        except OSError:  # the thread ended meanwhile
            pass
    return done
