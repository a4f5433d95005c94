"""ROS-free parts of the recorder: topics, sample-time stamps, run metadata, versions.

Used by :mod:`axis_tools.recorder_node` (and :mod:`axis_tools.playback` for
:func:`message_class`). No rclpy: the stamping rules and the ``run`` metadata can be used and
tested without ROS. See the recorder node's docstring for what the rules mean.
"""
from __future__ import annotations

import datetime as _dt
import importlib
import os
import re
import struct
import subprocess
from pathlib import Path
from typing import Mapping, Optional

import yaml

from axis_common.contract import ALL_ARRAYS, CLOCK_TOPIC
from axis_common.paramspec import ParamError
from . import mcap_io
from .mcap_io import FLOAT64_MULTIARRAY, metadata_strings

__all__ = ["DEFAULT_TOPICS", "message_class", "parse_topics", "sample_time_ns",
           "array_layout", "fast_sample_time_ns", "clock_time_ns", "software_versions",
           "run_metadata", "renice"]

#: topic -> type recorded by default
DEFAULT_TOPICS: dict[str, str] = {
    **{c.topic: FLOAT64_MULTIARRAY for c in ALL_ARRAYS},
    CLOCK_TOPIC: "rosgraph_msgs/msg/Clock",
    "/parameter_events": "rcl_interfaces/msg/ParameterEvent",
    "/rosout": "rcl_interfaces/msg/Log",
}


def message_class(type_name: str):
    """The Python message class of ``pkg/msg/Type`` (``std_msgs/msg/Float64MultiArray`` ->
    ``std_msgs.msg.Float64MultiArray``). Raises ``ImportError`` with the reason."""
    pkg, ns, name = mcap_io._split_type(type_name)
    try:
        module = importlib.import_module(f"{pkg}.{ns}")
        return getattr(module, name)
    except (ImportError, AttributeError) as exc:
        raise ImportError(f"message type '{type_name}' is not importable as {pkg}.{ns}.{name} "
                          f"({exc}); install its ROS 2 package") from None


def parse_topics(text: str) -> dict[str, str]:
    """``topics`` parameter -> ``{topic: type}``. Empty: :data:`DEFAULT_TOPICS`.

    Entries are separated by commas or blanks: ``/name`` (a default topic) or
    ``/name=pkg/msg/Type``. Raises :class:`ParamError` for an entry without a known type.
    """
    entries = [e for e in re.split(r"[,\s]+", text.strip()) if e]
    if not entries:
        return dict(DEFAULT_TOPICS)
    out: dict[str, str] = {}
    for entry in entries:
        name, _, type_name = entry.partition("=")
        name = name if name.startswith("/") else "/" + name
        type_name = type_name or DEFAULT_TOPICS.get(name, "")
        if not type_name:
            raise ParamError(f"parameter 'topics': '{name}' is not a graph topic; give its type "
                             f"as {name}=pkg/msg/Type (graph topics: {', '.join(DEFAULT_TOPICS)})")
        out[name] = type_name
    return out


_F64 = {"<": struct.Struct("<d").unpack_from, ">": struct.Struct(">d").unpack_from}
_U32 = {"<": struct.Struct("<I").unpack_from, ">": struct.Struct(">I").unpack_from}
_CLOCK = {"<": struct.Struct("<iI").unpack_from, ">": struct.Struct(">iI").unpack_from}


def sample_time_ns(cdr: bytes) -> Optional[int]:
    """``t`` of row 0 of a contract ``Float64MultiArray`` (CDR) in ns, or ``None``.

    Only the layout and the one double are decoded (:func:`mcap_io._parse_f64ma`, ~3 us).
    ``None`` if the message is malformed, has no rows, is not labelled ``k,t,...`` or its
    ``t`` is negative or not finite.
    """
    try:
        dims, offset, start, n, bo = mcap_io._parse_f64ma(cdr)
        if len(dims) < 2 or dims[0][1] < 1 or not dims[1][0].startswith("k,t") or n < offset + 2:
            return None
        t = _F64[bo](cdr, start + 8 * (offset + 1))[0]
    except (ValueError, struct.error, UnicodeDecodeError):
        return None
    if not 0.0 <= t < 1.8e10:  # also refuses nan
        return None
    return int(round(t * 1e9))


def array_layout(cdr: bytes) -> Optional[tuple]:
    """What locates ``t`` of row 0 in every message of one stream, or ``None``.

    In a contract array only ``dim[0].size``/``stride`` (rows) and the data length vary from
    message to message; the bytes before them (encapsulation, ``dim[0]`` label) and between
    them and the data (``dim[1]`` label, size, stride, ``data_offset``) do not, so neither does
    the position of ``t``. Returns ``(head, tail_start, tail, t_pos, unpack)``:
    :func:`fast_sample_time_ns` checks ``head`` and ``tail`` (``bytes.startswith``, no copy) and
    reads one double; any other message is parsed in full again.
    """
    try:
        dims, offset, start, n, bo = mcap_io._parse_f64ma(cdr)
    except (ValueError, struct.error, UnicodeDecodeError):
        return None
    if len(dims) != 2 or not dims[1][0].startswith("k,t") or n < offset + 2:
        return None
    u32 = _U32[bo]
    head_end = 12 + u32(cdr, 8)[0]  # encapsulation, ndim, dim[0] label length and label
    o = head_end + ((-(head_end - 4)) & 3) + 8  # padding, dim[0] size and stride
    tail_start = o
    o += 4 + u32(cdr, o)[0]  # dim[1] label
    o += ((-(o - 4)) & 3) + 12  # padding, dim[1] size and stride, data_offset
    return (bytes(cdr[:head_end]), tail_start, bytes(cdr[tail_start:o]),
            start + 8 * (offset + 1), _F64[bo])


def fast_sample_time_ns(layout: Optional[tuple], cdr: bytes) -> tuple[Optional[int], tuple]:
    """``(sample_time_ns(cdr), layout)`` reusing ``layout`` from :func:`array_layout` (~0.4 us
    instead of ~3 us); the returned layout is the one to pass next time."""
    if layout is None or len(cdr) < layout[3] + 8 or not cdr.startswith(layout[0]) \
            or not cdr.startswith(layout[2], layout[1]):
        layout = array_layout(cdr)
        if layout is None:
            return None, None
    t = layout[4](cdr, layout[3])[0]
    if not 0.0 <= t < 1.8e10:
        return None, layout
    return int(round(t * 1e9)), layout


def clock_time_ns(cdr: bytes) -> Optional[int]:
    """Time of a ``rosgraph_msgs/Clock`` (CDR) in ns, or ``None``."""
    try:
        sec, nsec = _CLOCK["<" if cdr[1] & 1 else ">"](cdr, 4)
    except (IndexError, struct.error):
        return None
    return sec * 1_000_000_000 + nsec if sec >= 0 else None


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
                for p in ("axis_common", "hydraulic_plant", "reference_gen", "ppc_controller", "axis_tools")}
    versions["software_version"] = versions["version/axis_tools"]
    rev = _git_revision()
    if rev:
        versions["software_revision"] = rev
    versions["mcap_library"] = mcap_io.LIBRARY
    return versions


def _flatten(tree: Mapping, prefix: str = "") -> dict[str, object]:
    flat: dict[str, object] = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


_LABEL_RE = re.compile(r"\b(scenario|controller|preset)\s*[=:]\s*([A-Za-z0-9_.-]+)")


def run_metadata(run_config: str = "", labels: Optional[Mapping[str, str]] = None
                 ) -> dict[str, str]:
    """The ``run`` metadata record (string -> string).

    From ``run_config`` (a ROS params YAML ``node: {ros__parameters: {...}}``, e.g. the
    ``params.yaml`` of ``simulation.write_outputs``): every parameter as ``<node>/<name>`` (nested
    keys joined with dots, values by :func:`mcap_io.metadata_strings`: floats exact), the whole
    text as ``params_yaml``. Labels ``scenario``, ``controller``, ``preset``, first found wins:
    ``labels`` (non-empty values), a top-level ``labels:`` mapping of the YAML, ``key=value``
    in its leading comment lines, then ``reference_gen/scenario`` and
    ``ppc_controller/controller_type``. Plus :func:`software_versions` and ``recorded_at``.
    Raises :class:`ParamError` if the file cannot be read or is not a parameter file.
    """
    meta: dict[str, object] = {}
    found: dict[str, str] = {}
    if run_config:
        path = Path(run_config)
        try:
            text = path.read_text()
            data = yaml.safe_load(text) or {}
        except (OSError, UnicodeDecodeError) as exc:
            raise ParamError(f"run_config '{run_config}' cannot be read: "
                             f"{getattr(exc, 'strerror', None) or exc}") from None
        except yaml.YAMLError as exc:
            raise ParamError(f"run_config '{run_config}' is not valid YAML: {exc}") from None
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
            for name, value in _flatten(params).items():
                meta[f"{str(node).lstrip('/')}/{name}"] = value
        meta["run_config"] = str(path.resolve())
        meta["params_yaml"] = text
    fallback = {"scenario": meta.get("reference_gen/scenario"),
                "controller": meta.get("ppc_controller/controller_type")}
    for key in ("scenario", "controller", "preset"):
        given = (labels or {}).get(key) or found.get(key) or fallback.get(key) or ""
        meta[key] = str(given)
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
