"""rosbag2 bag directories: the recorder's MCAP file inside, ``metadata.yaml`` beside it.

Main entries: :func:`write_metadata` (at open and at close), :func:`serialized_metadata` (the
``rosbag2`` metadata record), :func:`resolve` (a bag directory or ``.mcap`` file -> the MCAP file
to read). The bag's layout: docs/NODES.md, "Recording". No rclpy.
"""
from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Optional, Union

import yaml

from axis_common.yaml_io import YamlError, parse_yaml, read_yaml

from .mcap_schema import RecordingError

__all__ = ["BAG_VERSION", "METADATA_FILE", "ROS_DISTRO", "BagTopic", "mcap_name",
           "bagfile_information", "serialized_metadata", "write_metadata", "resolve"]

BAG_VERSION = 9
METADATA_FILE = "metadata.yaml"
ROS_DISTRO = "jazzy"
PathLike = Union[str, os.PathLike]


@dataclass
class BagTopic:
    """One topic of a bag: what ``topics_with_message_count`` lists."""

    name: str
    type: str
    offered_qos_profiles: str  # rosbag2 YAML text (a sequence of maps), as in the MCAP channel
    type_description_hash: str
    message_count: int = 0


def mcap_name(bag_dir: PathLike) -> str:
    """File name of the bag's (only) MCAP file: ``NAME_0.mcap`` for ``NAME/``, rosbag2's rule."""
    return f"{Path(bag_dir).name}_0.mcap"


def bagfile_information(bag_dir: PathLike, topics: Iterable[BagTopic], start_ns: int,
                        end_ns: int, custom: Optional[dict[str, str]] = None) -> dict:
    """The ``rosbag2_bagfile_information`` mapping (version 9) of a one-file bag."""
    topics = list(topics)
    count = sum(t.message_count for t in topics)
    start = int(start_ns) if count else 0
    duration = max(0, int(end_ns) - start) if count else 0
    name = mcap_name(bag_dir)
    return {
        "version": BAG_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {"topic_metadata": {"name": t.name, "type": t.type, "serialization_format": "cdr",
                                "offered_qos_profiles":
                                    parse_yaml(t.offered_qos_profiles,
                                               f"QoS profiles of {t.name}") or [],
                                "type_description_hash": t.type_description_hash},
             "message_count": int(t.message_count)} for t in topics],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [name],
        "files": [{"path": name, "starting_time": {"nanoseconds_since_epoch": start},
                   "duration": {"nanoseconds": duration}, "message_count": count}],
        "custom_data": dict(custom or {}),
        "ros_distro": ROS_DISTRO,
    }


def serialized_metadata(information: dict) -> str:
    """The text of the MCAP ``rosbag2`` metadata record's ``serialized_metadata``."""
    return yaml.safe_dump(information, sort_keys=False).strip()


def write_metadata(bag_dir: PathLike, information: dict) -> Path:
    """Write ``metadata.yaml`` atomically (a temporary file, then a rename)."""
    path = Path(bag_dir) / METADATA_FILE
    tmp = path.with_suffix(".yaml.tmp")
    tmp.write_text(yaml.safe_dump({"rosbag2_bagfile_information": information},
                                  sort_keys=False))
    tmp.replace(path)
    return path


def resolve(path: PathLike) -> tuple[Path, str]:
    """The MCAP file to read for ``path`` (a bag directory or a file) and a warning ('').

    A directory must be a bag: its ``metadata.yaml`` names one MCAP file, which must exist.
    A directory without ``metadata.yaml`` (a recorder killed before it wrote one, or a copy)
    holding exactly one ``.mcap`` file is read with a warning. Raises :class:`RecordingError`
    naming the problem otherwise."""
    p = Path(path)
    if not p.is_dir():
        return p, ""
    meta = p / METADATA_FILE
    if not meta.exists():
        found = sorted(p.glob("*.mcap"))
        if len(found) == 1:
            return found[0], (f"'{p}' has no {METADATA_FILE} (not a complete bag): reading "
                              f"{found[0].name}")
        raise RecordingError(f"'{p}' is a directory without {METADATA_FILE} and "
                             f"{'no' if not found else len(found)} .mcap files: not a bag")
    try:
        info = (read_yaml(meta, str(meta)) or {}).get("rosbag2_bagfile_information")
    except (YamlError, AttributeError) as exc:
        why = " ".join(str(exc).split())  # one line
        raise RecordingError(f"{meta}: not a rosbag2 metadata file ({why[:160]})") from None
    if not isinstance(info, dict):
        raise RecordingError(f"{meta}: no rosbag2_bagfile_information mapping")
    storage, files = info.get("storage_identifier"), info.get("relative_file_paths") or []
    if storage != "mcap":
        raise RecordingError(f"{p}: storage '{storage}', only mcap bags are read here")
    if len(files) != 1:
        raise RecordingError(f"{p}: {len(files)} files in {METADATA_FILE}; bags of exactly "
                             f"one MCAP file are read here")
    target = p / str(files[0])
    if not target.is_file():
        raise RecordingError(f"{p}: {METADATA_FILE} names {files[0]}, which is missing")
    return target, ""
