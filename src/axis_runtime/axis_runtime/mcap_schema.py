"""The ROS 2 side of a recording's MCAP records: schemas, type hashes, QoS, metadata strings.

Main entries: :func:`ros2msg_schema` (a type's schema exactly as rosbag2 Jazzy stores it),
:func:`type_hash`, :func:`qos_profiles_yaml`, :func:`metadata_strings`, the recording errors.
Shared by the writer, the reader and the recorder (docs/NODES.md, "MCAP files"). No
rclpy, no mcap.
"""
from __future__ import annotations

import json
import os
import re
import sys
from functools import lru_cache
from pathlib import Path
from typing import Any, Mapping

import numpy as np

__all__ = ["RecordingError", "MessageDefinitionError", "MCAP_MAGIC", "split_type_name",
           "full_type_name", "definition_file", "ros2msg_schema", "type_hash", "qos_profiles_yaml",
           "metadata_strings"]

#: The 8 bytes that open (and close) every MCAP file.
MCAP_MAGIC = b"\x89MCAP0\r\n"


class RecordingError(Exception):
    """A recording cannot be read (missing, not MCAP, corrupt) or written."""


class MessageDefinitionError(LookupError):
    """The .msg definition of a message type (or of a type nested in it) is not installed."""


# --------------------------------------------------------------------------------------------
# Schemas: the ros2msg text exactly as rosbag2 (rosbag2_cpp LocalMessageDefinitionSource) writes
# --------------------------------------------------------------------------------------------

# rosbag2 finds field types with this regex over the whole .msg text (comment lines start with
# '#', which the type class excludes) and keeps them in a std::set, i.e. sorted, de-duplicated.
_MSG_FIELD_TYPE_RE = re.compile(r"(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+")
_PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string"})
_SEPARATOR = "=" * 80 + "\n"
_ROS_NAME = r"[a-zA-Z][a-zA-Z0-9_]*"
_TYPE_RE = re.compile(rf"^({_ROS_NAME})/(?:({_ROS_NAME})/)?({_ROS_NAME})$")


def split_type_name(type_name: str) -> tuple[str, str, str]:
    """``(package, interface kind, name)`` of ``pkg/msg/Type`` or ``pkg/Type`` (kind ``msg``).

    Raises :class:`MessageDefinitionError` for any other form.
    """
    m = _TYPE_RE.match(type_name)
    if not m:
        raise MessageDefinitionError(
            f"message type name '{type_name}' is not of the form pkg/msg/Type or pkg/Type")
    return m.group(1), m.group(2) or "msg", m.group(3)


def full_type_name(type_name: str) -> str:
    """``pkg/msg/Type`` of ``pkg/Type`` or ``pkg/msg/Type`` (raises MessageDefinitionError)."""
    return "/".join(split_type_name(type_name))


def _share_prefixes() -> list[Path]:
    """Install prefixes searched for ``share/<pkg>/msg/<Type>.msg``, in order.

    AMENT_PREFIX_PATH first (as ament_index does), then this Python's prefix (the pip wheels of
    ROS 2 put ``share/`` there), then the prefixes of installed ``rosidl`` Python packages, then
    ``/opt/ros/$ROS_DISTRO`` (default jazzy).
    """
    out: list[Path] = []
    for p in os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep):
        if p:
            out.append(Path(p))
    out += [Path(sys.prefix), Path(sys.base_prefix)]
    for mod in ("std_msgs", "builtin_interfaces", "rclpy"):
        m = sys.modules.get(mod)
        f = getattr(m, "__file__", None) if m else None
        parents = Path(f).resolve().parents if f else ()
        if len(parents) > 4:  # <prefix>/lib/pythonX.Y/site-packages/<mod>/__init__.py
            out.append(parents[4])
    out.append(Path("/opt/ros") / os.environ.get("ROS_DISTRO", "jazzy"))
    seen: set[Path] = set()
    uniq = []
    for p in out:
        if p not in seen:
            seen.add(p)
            uniq.append(p)
    return uniq


def definition_file(type_name: str, ext: str = ".msg") -> Path:
    """The installed ``share/<pkg>/<kind>/<Type><ext>`` of a type (first prefix that has it);
    raises :class:`MessageDefinitionError` naming the type and the prefixes searched."""
    pkg, ns, name = split_type_name(type_name)
    prefixes = _share_prefixes()
    for prefix in prefixes:
        cand = prefix / "share" / pkg / ns / f"{name}{ext}"
        if cand.is_file():
            return cand
    raise MessageDefinitionError(
        f"no {ext} definition of '{type_name}' found: looked for share/{pkg}/{ns}/{name}{ext} "
        f"under {', '.join(str(p) for p in prefixes)} (install the ROS 2 package '{pkg}' or "
        f"set AMENT_PREFIX_PATH)")


#: types the recorder writes whose package may not be installed (tf2_msgs has no wheel here:
#: axis_runtime.recorder_tf): the ROS 2 Jazzy .msg text and the fields as rosidl describes them
#: (name, type_description_interfaces/FieldType id, nested type), for the type hash
KNOWN_TYPES = {"tf2_msgs/msg/TFMessage": (
    "geometry_msgs/TransformStamped[] transforms\n",
    (("transforms", 145, "geometry_msgs/msg/TransformStamped"),))}  # 145: unbounded sequence


@lru_cache(maxsize=None)
def _msg_text(type_name: str) -> str:
    # bytes as stored: rosbag2 copies the file contents unchanged (comments, trailing newline)
    try:
        return definition_file(type_name, ".msg").read_bytes().decode("utf-8")
    except MessageDefinitionError:
        if type_name in KNOWN_TYPES:
            return KNOWN_TYPES[type_name][0]
        raise


def _msg_dependencies(text: str, package: str) -> list[str]:
    deps = set()
    for m in _MSG_FIELD_TYPE_RE.finditer(text):
        t = m.group(1)
        if t in _PRIMITIVES:
            continue
        deps.add(t if "/" in t else f"{package}/{t}")
    return sorted(deps)  # std::set<std::string> order (byte-wise)


@lru_cache(maxsize=None)
def ros2msg_schema(type_name: str) -> str:
    """Complete ``ros2msg`` definition of ``type_name`` as rosbag2 Jazzy stores it in MCAP.

    The root .msg text comes first, unchanged; then, depth-first, each not yet included nested
    type, in sorted order of the names as written in the parent's text (a type without package
    gets the parent's package), as ``"\\n" + "=" * 80 + "\\n" + "MSG: pkg/Type\\n" + text``.
    Texts are read from the installed ``share/<pkg>/msg/<Type>.msg`` files.

    Raises :class:`MessageDefinitionError` naming the type whose .msg file is missing.
    """
    seen: set[str] = set()

    def append(tname: str, depth: int) -> str:
        if depth <= 0:
            raise MessageDefinitionError(f"nesting too deep resolving '{type_name}'")
        try:
            text = _msg_text(tname)
        except MessageDefinitionError as e:
            if tname == type_name:
                raise
            raise MessageDefinitionError(f"{e} (nested in '{type_name}')") from None
        out = text
        for dep in _msg_dependencies(text, split_type_name(tname)[0]):
            if dep not in seen:
                seen.add(dep)
                out += "\n" + _SEPARATOR + f"MSG: {dep}\n" + append(dep, depth - 1)
        return out

    split_type_name(type_name)
    return append(type_name, 50)


def computed_type_hash(description: dict, referenced: list) -> str:
    """The RIHS01 hash of a type description (REP 2011, as rosidl computes it: the description
    and its sorted referenced descriptions without default values, as JSON with ``", "`` and
    ``": "`` separators, then SHA-256)."""
    import copy
    import hashlib

    doc = copy.deepcopy({"type_description": description,
                         "referenced_type_descriptions": referenced})
    for desc in (doc["type_description"], *doc["referenced_type_descriptions"]):
        for field in desc["fields"]:
            field.pop("default_value", None)
    text = json.dumps(doc, separators=(", ", ": "))
    return "RIHS01_" + hashlib.sha256(text.encode("utf-8")).hexdigest()


def described_type_hash(type_name: str, described: tuple) -> str:
    """The hash of a type from its fields ``(name, type id, nested type)`` (nested types only,
    as :data:`KNOWN_TYPES` holds them) and the installed descriptions of the types it holds
    ('' if one is missing)."""
    fields, referenced = [], {}
    for name, type_id, nested in described:
        fields.append({"name": name, "type": {"type_id": type_id, "capacity": 0,
                                              "string_capacity": 0,
                                              "nested_type_name": nested},
                       "default_value": ""})
        try:
            doc = json.loads(definition_file(nested, ".json").read_text())
        except (MessageDefinitionError, OSError, ValueError):
            return ""
        msg = doc["type_description_msg"]
        for desc in (msg["type_description"], *msg["referenced_type_descriptions"]):
            referenced[desc["type_name"]] = desc
    return computed_type_hash({"type_name": type_name, "fields": fields},
                              [referenced[n] for n in sorted(referenced)])


@lru_cache(maxsize=None)
def type_hash(type_name: str) -> str:
    """ROS 2 type hash (``RIHS01_<sha256 hex>``) from the installed ``<Type>.json`` (of a
    :data:`KNOWN_TYPES` type not installed: computed), or ''."""
    try:
        path = definition_file(type_name, ".json")
        doc = json.loads(path.read_text())
    except (MessageDefinitionError, OSError, ValueError):
        full = "/".join(split_type_name(type_name))
        return described_type_hash(full, KNOWN_TYPES[full][1]) if full in KNOWN_TYPES else ""
    pkg, ns, name = split_type_name(type_name)
    full = f"{pkg}/{ns}/{name}"
    for h in doc.get("type_hashes", []):
        if h.get("type_name") == full:
            return str(h.get("hash_string", ""))
    return ""


# rmw's RMW_DURATION_INFINITE, as rosbag2 writes an unset deadline / lifespan / lease duration
_INFINITE = (9223372036, 854775807)


def qos_profiles_yaml(depth: int = 10, reliability: str = "reliable",
                      durability: str = "volatile", history: str = "keep_last",
                      liveliness: str = "automatic", count: int = 1) -> str:
    """``offered_qos_profiles`` channel metadata in rosbag2's format (metadata version >= 9).

    rosbag2 (rosbag2_storage/qos.cpp) emits ``YAML::Dump`` of a sequence with one map per
    offering publisher; policies as rmw strings, durations as ``{sec, nsec}``, infinite =
    ``9223372036 / 854775807``. No trailing newline. ``count`` repeats the profile (one per
    publisher).
    """
    allowed = {"history": ("keep_last", "keep_all", "system_default", "unknown"),
               "reliability": ("reliable", "best_effort", "system_default", "best_available",
                               "unknown"),
               "durability": ("volatile", "transient_local", "system_default",
                              "best_available", "unknown"),
               "liveliness": ("automatic", "manual_by_topic", "system_default",
                              "best_available", "unknown")}
    for key, val in (("history", history), ("reliability", reliability),
                     ("durability", durability), ("liveliness", liveliness)):
        if val not in allowed[key]:
            raise ValueError(f"{key} must be one of {allowed[key]}, not {val!r}")
    sec, nsec = _INFINITE
    dur = f"\n    sec: {sec}\n    nsec: {nsec}"
    one = (f"- history: {history}\n"
           f"  depth: {int(depth)}\n"
           f"  reliability: {reliability}\n"
           f"  durability: {durability}\n"
           f"  deadline:{dur}\n"
           f"  lifespan:{dur}\n"
           f"  liveliness: {liveliness}\n"
           f"  liveliness_lease_duration:{dur}\n"
           f"  avoid_ros_namespace_conventions: false")
    return "\n".join([one] * max(1, int(count)))


def metadata_strings(values: Mapping[str, Any]) -> dict[str, str]:
    """Format a parameter mapping as MCAP metadata strings (round-trip exact).

    floats as ``repr`` (shortest exact), bools ``true``/``false`` (YAML, as ``ros2 param``),
    ints ``str``, str unchanged, sequences / mappings as JSON.
    """
    out = {}
    for k, v in values.items():
        if isinstance(v, str):
            s = v
        elif isinstance(v, (bool, np.bool_)):
            s = "true" if v else "false"
        elif isinstance(v, (int, np.integer)):
            s = str(int(v))
        elif isinstance(v, (float, np.floating)):
            s = repr(float(v))
        elif v is None:
            s = ""
        else:
            s = json.dumps(v, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
        out[str(k)] = s
    return out
