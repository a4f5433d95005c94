"""Declaration of every recorder-node parameter (one ``ParamSpec`` each; no rclpy).

Declared with :func:`axis_common.ros_params.declare_group` like every node's; all structural
(``read_only``): a recording's set-up does not change while it is written.
"""
from __future__ import annotations

from axis_common.common_params import RUN_ID
from axis_common.paramspec import ParamGroup, ParamSpec

from .mcap_writer import DEFAULT_CHUNK_SIZE, DEFAULT_COMPRESSION, DEFAULT_MAX_CHUNK_AGE

__all__ = ["RECORDER", "RECORDER_SPECS"]

RECORDER_SPECS = (
    ParamSpec("output_path", "", "",
              "Where to record (required): a rosbag2 bag directory NAME (created, with "
              "NAME_0.mcap and metadata.yaml inside; a non-empty directory is refused unless "
              "overwrite is true), or a bare MCAP file if the path ends in .mcap (an existing "
              "file is refused unless overwrite is true)", read_only=True),
    ParamSpec("overwrite", False, "", "Replace an existing output_path", read_only=True),
    ParamSpec("run_config", "", "",
              "The run's effective parameters (params.yaml: node: {ros__parameters: ...}); "
              "written into the MCAP metadata record 'run' (optional)", read_only=True),
    ParamSpec("scenario", "", "",
              "Label of the run in the metadata (default: from run_config)", read_only=True),
    ParamSpec("controller", "", "",
              "Label of the run in the metadata (default: from run_config)", read_only=True),
    ParamSpec("preset", "", "",
              "Label of the run in the metadata (default: from run_config)", read_only=True),
    ParamSpec("topics", "", "",
              "Comma-separated topics to record; a relative name is resolved in the "
              "recorder's namespace. Empty = the graph's topics there except the 2 kHz "
              "control topics (plant_log, reference, controller_diagnostics, plant_status, "
              "sample_clock; state is rebuilt from plant_log), "
              "/parameter_events and /rosout. Any other topic (except /clock) needs its type: "
              "name=pkg/msg/Type", read_only=True),
    ParamSpec("split_rows", True, "",
              "Write every row of the batched topics (plant_log, reference, "
              "controller_diagnostics) as a message of its own, stamped with its sample time, "
              "and the plant_log rows also as state messages, so that plots show every sample; "
              "false = every message exactly as published", read_only=True),
    ParamSpec("stop_on_finish", True, "",
              "Close the file and exit once plant_status reports finished = 1 (or a "
              "fault), after drain_time", read_only=True),
    ParamSpec("drain_time", 0.5, "s",
              "Wall time to keep recording after the plant's last status (late diagnostics "
              "batches, final log lines)", min=0.0, max=3600.0, read_only=True),
    ParamSpec("peer_lost_time", 3.0, "s",
              "Close the file and exit once the plant_status topic, after having had a "
              "publisher, has had none for this wall time (the plant was killed or interrupted "
              "without a final status); 0 = never (e.g. to record several plant runs)",
              min=0.0, max=3600.0, read_only=True),
    ParamSpec("queue_depth", 20000, "1",
              "keep_last depth of every subscription (reliable, volatile): messages a "
              "subscription buffers between two reads", min=1, max=1000000, read_only=True),
    ParamSpec("read_period", 0.05, "s",
              "Minimum wall time between two reads of the subscription queues: messages "
              "accumulate meanwhile and are written together, so the recorder wakes ~20 times "
              "per second instead of once per message (CPU on the shared cores: 0.05 s took "
              "~25 % less recorder CPU than 0.01 s in a lockstep run)",
              min=0.0, max=0.5, read_only=True),
    ParamSpec("nice", 0, "1",
              "Niceness added to the recorder's Python threads (the DDS receive threads keep "
              "theirs). Leave 0 for lockstep runs: they use all the CPU, and a niced recorder "
              "fell behind its queues and lost messages (4 of 8 two-second runs at 10); a "
              "paced realtime run may use it to give way to the loop",
              min=0, max=19, read_only=True),
    ParamSpec("compression", DEFAULT_COMPRESSION, "", "Chunk compression",
              choices=("zstd", "lz4", "none"), read_only=True),
    ParamSpec("chunk_size", DEFAULT_CHUNK_SIZE, "B",
              "Uncompressed bytes after which a chunk is written", min=1024, max=1 << 30,
              read_only=True),
    ParamSpec("max_chunk_age", DEFAULT_MAX_CHUNK_AGE, "s",
              "Wall time after which an open chunk is written even if not full (bounds what a "
              "SIGKILL can lose)", min=0.0, min_exclusive=True, max=60.0, read_only=True),
    RUN_ID,
)

RECORDER = ParamGroup("recorder", RECORDER_SPECS, title="Recorder node (MCAP, ros2 profile)")
