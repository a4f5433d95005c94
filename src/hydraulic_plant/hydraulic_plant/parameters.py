"""Declaration of every hydraulic-plant parameter: the axis model (axis_common.physics_params),
its sensors and the node's transport and run control. Values are SI; docs/PARAMETERS.md.
"""
from __future__ import annotations

from axis_common.common_params import AUTOSTART, RUN_ID, WAIT_FOR_SUBSCRIBER
from axis_common.health import LATE_WARN
from axis_common.paramspec import ParamGroup, ParamSpec
from axis_common.physics_params import AXIS_MODEL
from .joint_state import JOINT_STATE_SPECS, rate_divides_sample_rate
from .sensors import SENSOR_SPECS

#: Every parameter of the plant core (the node adds its transport parameters on top).
PLANT_CORE = ParamGroup(
    "hydraulic_plant",
    AXIS_MODEL.specs + SENSOR_SPECS,
    rules=AXIS_MODEL.rules,
    title="Hydraulic plant (Eqs. 1-3, Section 4, Table 1)",
)

# Node-only parameters (transport and run control; the core ignores them) -------------------

NODE_SPECS = (
    ParamSpec("run_mode", "lockstep", "",
              "lockstep: integrate to k+1 only when command k has arrived (deterministic); "
              "realtime: step on a 2 kHz wall-clock timer holding the latest command",
              choices=("lockstep", "realtime"), read_only=True),
    ParamSpec("duration", 40.0, "s", "Run length; the plant stops after round(duration / sample_time) "
              "samples (0 = until stopped)", min=0.0, max=1e7, read_only=True),
    ParamSpec("peer_timeout", 30.0, "s", "Startup: how long to wait for the controller and the "
              "reference generator before giving up", min=0.0, min_exclusive=True, max=3600.0, read_only=True),
    ParamSpec("command_timeout", 5.0, "s", "Lockstep: how long to wait for the command of a sample "
              "before the run fails with an error", min=0.0, min_exclusive=True, max=3600.0),
    ParamSpec("command_delay", 0, "1",
              "Samples between a command's state and its application (the computational "
              "delay of a digital servo, hydraulic_plant.delay): 0 = the paper's ideal "
              "zero-order hold, 1 = the command of state k acts from k + 1 on (0 V before "
              "the first one). Realtime: command k is due at the step k + d -> k + d + 1 and "
              "is late if it has not arrived by then (launch.sh sets 1 there, with the "
              "controller's delay_compensation)",
              min=0, max=100, read_only=True),
    ParamSpec("safe_command_timeout", 0.02, "s",
              "Realtime: after this wall time without a new valve command the plant (standing "
              "in for the valve amplifier) applies the safe command u = 0 V, valve centred, "
              "until commands return; counted in plant_status safe_samples and logged. At "
              "least one sample_time", min=0.0, min_exclusive=True, max=3600.0),
    ParamSpec("clock_divider", 50, "1", "Publish the sample clock (sample_clock in the node's "
              "namespace, and /clock if publish_clock) every N samples (1 = every sample)",
              min=1, max=100000, read_only=True),
    ParamSpec("publish_clock", True, "", "Also publish the global /clock (for use_sim_time and "
              "tools): the time master. With several graphs on one ROS_DOMAIN_ID, at most one "
              "plant may publish it (launch.sh --no-clock for the others)", read_only=True),
    ParamSpec("log_batch", 50, "1",
              "Rows per plant_log message (the plant's record for the recorder: measured "
              "state, applied command and, for checking, true state of every sample)",
              min=1, max=100000, read_only=True),
    ParamSpec("status_period", 1.0, "s", "Period of plant_status (sample time)",
              min=0.0, min_exclusive=True, max=3600.0, read_only=True),
    *JOINT_STATE_SPECS,
    LATE_WARN,
    WAIT_FOR_SUBSCRIBER,
    RUN_ID,
    AUTOSTART,
)

def _safe_timeout_rule(values) -> "str | None":
    timeout, T = values.get("safe_command_timeout"), values.get("sample_time")
    if timeout is not None and T is not None and timeout < T:
        return (f"parameter 'safe_command_timeout' = {timeout!r} s is shorter than one sample "
                f"(sample_time = {T!r} s): the safe command would replace every command")
    return None


PLANT_NODE = ParamGroup("hydraulic_plant", PLANT_CORE.specs + NODE_SPECS,
                        rules=tuple(PLANT_CORE.rules) + (_safe_timeout_rule,
                                                             rate_divides_sample_rate),
                        title="Hydraulic plant node (Eqs. 1-3, Section 4, Table 1)")
