"""Where the recorder writes: a rosbag2 bag directory (default) or a bare MCAP file.

Main entry: :func:`open_output` (checks ``output_path`` and ``overwrite`` before anything is
recorded, creates the bag with its first ``metadata.yaml``). No rclpy.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

from axis_common.paramspec import ParamError
from .bag import METADATA_FILE, bagfile_information, mcap_name, write_metadata
from .mcap_writer import RecordingError, RunWriter

__all__ = ["open_output"]


def open_output(p) -> tuple[RunWriter, Optional[Path]]:
    """The MCAP writer of ``output_path``: the file itself (``*.mcap``), or ``NAME_0.mcap``
    in the bag directory ``NAME`` (created; its ``metadata.yaml`` written at once)."""
    path = str(p["output_path"])
    if not path:
        raise ParamError("parameter 'output_path' is required (a bag directory or an MCAP "
                         "file to write), e.g. --ros-args -p output_path:=out/run")
    target = Path(path)
    bag_dir = None if target.suffix == ".mcap" else target
    if bag_dir is not None:
        if bag_dir.exists() and not bag_dir.is_dir():
            raise ParamError(f"output_path '{path}' exists and is not a directory; give a "
                             f"new bag directory, or NAME.mcap for a bare MCAP file")
        if bag_dir.is_dir() and any(bag_dir.iterdir()) and not p["overwrite"]:
            raise ParamError(f"output_path '{path}' is a directory that is not empty; "
                             f"remove it or set overwrite:=true")
        target = bag_dir / mcap_name(bag_dir)
    elif target.is_dir():
        raise ParamError(f"output_path '{path}' is a directory; give a file name")
    elif target.exists() and not p["overwrite"]:
        raise ParamError(f"output_path '{path}' exists; remove it or set "
                         f"overwrite:=true")
    parent = target.parent
    for up in (parent, *parent.parents):  # the nearest existing ancestor must be a dir
        if up.exists():
            if not up.is_dir():
                raise RecordingError(f"cannot create '{path}': '{up}' is not a directory")
            break
    try:
        parent.mkdir(parents=True, exist_ok=True)
        if bag_dir is not None:
            (bag_dir / METADATA_FILE).unlink(missing_ok=True)
            write_metadata(bag_dir, bagfile_information(bag_dir, (), 0, 0))
    except OSError as exc:
        raise RecordingError(f"cannot create '{path}': {exc.strerror or exc}") from None
    writer = RunWriter(target, compression=str(p["compression"]),
                       chunk_size=int(p["chunk_size"]),
                       max_chunk_age=float(p["max_chunk_age"]))
    return writer, bag_dir
