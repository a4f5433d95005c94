"""The graph's wire contract: relative topic names and the field order of every array topic.

Main entries: the contracts (:data:`STATE`, :data:`REFERENCE`, ...), :func:`diagnostics_contract`
(a law's layout) and :func:`qualify`. The message layout and why the names are relative:
docs/NODES.md, "The wire format" and "One graph, one namespace". No rclpy.
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ArrayContract", "STATE", "REFERENCE", "COMMAND", "PLANT_LOG", "PLANT_STATUS",
           "FIXED_ARRAYS",
           "DIAGNOSTICS_NAME", "DIAGNOSTICS_TAIL", "diagnostics_contract", "SAMPLE_CLOCK",
           "CLOCK_TOPIC", "JOINT_STATES", "JOINT_STATE_TYPE", "DEFAULT_NAMESPACE", "qualify",
           "normalize_namespace",
           "sample_time_of", "BLOCK_PHASE", "first_block_rows"]

#: Namespace of a graph when none is given (``launch.sh --namespace``, ``__ns:=``).
DEFAULT_NAMESPACE = "/axis"
#: The plant's sample clock (``rosgraph_msgs/Clock``, every ``clock_divider`` samples), relative:
#: what the reference generator paces on. Each graph has its own.
SAMPLE_CLOCK = "sample_clock"
#: The global ROS time (``use_sim_time``, playback), published by one time master at most.
CLOCK_TOPIC = "/clock"
#: The axis as a ROS joint (``sensor_msgs/JointState``, ``joint_state.rate``), relative: what
#: joint-state consumers (robot_state_publisher, RViz, Foxglove) read in the graph's namespace.
JOINT_STATES = "joint_states"
JOINT_STATE_TYPE = "sensor_msgs/msg/JointState"


def normalize_namespace(namespace: str) -> str:
    """``axis``, ``/axis`` and ``/axis/`` -> ``/axis``; ``""`` and ``/`` -> ``""`` (root)."""
    ns = "/" + namespace.strip().strip("/")
    return "" if ns == "/" else ns


def qualify(name: str, namespace: str = DEFAULT_NAMESPACE) -> str:
    """Fully qualified topic of relative ``name`` in ``namespace`` (absolute names unchanged)."""
    if name.startswith("/"):
        return name
    return f"{normalize_namespace(namespace)}/{name}"


@dataclass(frozen=True)
class ArrayContract:
    """Relative topic name, field names (with SI units) and meaning of one Float64MultiArray
    stream."""

    name: str
    fields: tuple[str, ...]
    units: tuple[str, ...]
    description: str

    def __post_init__(self) -> None:
        if self.fields[:2] != ("k", "t"):
            raise ValueError(f"{self.name}: every row starts with k, t; got {self.fields[:2]}")
        if len(self.fields) != len(self.units):
            raise ValueError(f"{self.name}: {len(self.fields)} fields but {len(self.units)} units")
        if len(set(self.fields)) != len(self.fields):
            raise ValueError(f"{self.name}: field names repeat: {self.fields}")
        if any(not f or "," in f for f in self.fields):
            raise ValueError(f"{self.name}: a field name is empty or holds a comma")

    def topic(self, namespace: str = DEFAULT_NAMESPACE) -> str:
        """Fully qualified topic in ``namespace`` (``/axis/state``)."""
        return qualify(self.name, namespace)

    @property
    def width(self) -> int:
        return len(self.fields)

    @property
    def label(self) -> str:
        """Comma-separated field names, the label of ``layout.dim[1]``."""
        return ",".join(self.fields)

    def index(self, name: str) -> int:
        return self.fields.index(name)

    def row(self, values: dict[str, float]) -> list[float]:
        """Row in contract order from a name -> value mapping (all fields required)."""
        return [float(values[f]) for f in self.fields]


def _fields(*pairs: tuple[str, str]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    return tuple(p[0] for p in pairs), tuple(p[1] for p in pairs)


_KT = (("k", "1"), ("t", "s"))

STATE = ArrayContract(
    "state",
    *_fields(*_KT, ("y", "m"), ("v", "m/s"), ("P1", "Pa"), ("P2", "Pa"),
             ("command_applied", "1")),
    "Plant state at sample k (published by the plant, before integrating to k+1); "
    "command_applied = 1 if the step from k-1 to k applied the command due for it, 0 if the "
    "valve held an older one (the due command came late or not at all) or the safe command "
    "(a safety limit, a stale command), nan if not known (a source that cannot tell): the "
    "controller's predictor learns only from steps whose command it knows",
)

REFERENCE = ArrayContract(
    "reference",
    *_fields(*_KT, ("r", "m"), ("r_dot", "m/s"), ("r_ddot", "m/s^2"), ("param_revision", "1")),
    "Reference command r, r', r'' at sample k; param_revision = accepted parameter changes of "
    "the reference generator in effect for this row",
)

COMMAND = ArrayContract(
    "valve_command",
    *_fields(*_KT, ("u", "V")),
    "Valve command u applied by the plant from sample k to k+1 (zero-order hold)",
)

PLANT_LOG = ArrayContract(
    "plant_log",
    *_fields(*_KT, ("y", "m"), ("v", "m/s"), ("P1", "Pa"), ("P2", "Pa"),
             ("command_applied", "1"), ("u", "V"),
             ("y_true", "m"), ("v_true", "m/s"), ("P1_true", "Pa"), ("P2_true", "Pa")),
    "The plant's own record, in blocks of log_batch rows for the recorder (which then needs no "
    "reader on the 2 kHz control topics): the state of sample k as the sensors measured it "
    "(y, v, P1, P2 and command_applied: exactly the row published on state, which the "
    "recorder rebuilds from these first columns), the command u the plant applied from k to "
    "k+1 (nan after the last state: none), then the simulator's true state of sample k (y_true ... P2_true), kept beside it "
    "only for checking: a real axis has no such columns")

DIAGNOSTICS_NAME = "controller_diagnostics"
#: What the controller node appends to the law's own fields in every diagnostics row.
DIAGNOSTICS_TAIL = (("fault", "1"), ("compute_time", "s"), ("param_revision", "1"))


def diagnostics_contract(law_fields) -> ArrayContract:
    """The diagnostics layout of a control law: ``k, t``, the law's ``(name, unit)`` fields in
    its order, then :data:`DIAGNOSTICS_TAIL` (``fault`` 0 ok, 1 bound violated, 2 non-finite;
    the compute time of the law; ``param_revision``, accepted parameter changes)."""
    return ArrayContract(
        DIAGNOSTICS_NAME, *_fields(*_KT, *tuple(law_fields), *DIAGNOSTICS_TAIL),
        "Controller internals at sample k; fault = 0 ok, 1 bound violated, 2 non-finite; "
        "param_revision counts accepted parameter changes")


PLANT_STATUS = ArrayContract(
    "plant_status",
    *_fields(*_KT, ("late_commands", "1"), ("missing_commands", "1"),
             ("period_p50", "s"), ("period_p99", "s"), ("period_max", "s"), ("fault", "1"),
             ("finished", "1"), ("states_published", "1"), ("param_revision", "1"),
             ("safe_samples", "1"), ("limit_samples", "1")),
    "Plant run statistics (realtime mode: commands late / missing, step-period jitter); "
    "fault = 1 plant fault (end-stop, non-finite), 2 missing peer or command timeout, "
    "3 interrupted (SIGINT/SIGTERM), 4 a command of another run, 5 a stroke or velocity "
    "limit (stroke.limit_action = stop); safe_samples = realtime samples stepped with the "
    "safe command u = 0 V (no command within safe_command_timeout); limit_samples = samples "
    "stepped with the safe command because a limit was active (stroke.limit_action = hold); "
    "finished = 1 on the last message of a completed run; param_revision = accepted parameter "
    "changes of the plant applied so far",
)

#: The arrays whose layout does not depend on the control law.
FIXED_ARRAYS = (STATE, REFERENCE, COMMAND, PLANT_LOG, PLANT_STATUS)


#: Where the blocks of the batched topics end, as a fraction of a block after the plant's sample
#: clock (``k = 0 mod clock_divider``, when the reference generator publishes its next block):
#: with equal block sizes the plant_log, reference and diagnostics publications fall on three
#: samples, not one (docs/NODES.md, "Realtime on one thread").
BLOCK_PHASE = {PLANT_LOG.name: 1.0 / 3.0, DIAGNOSTICS_NAME: 2.0 / 3.0}


def first_block_rows(name: str, rows: int) -> int:
    """Rows of the first block of topic ``name`` (blocks of ``rows`` rows from then on), so that
    its blocks end after samples ``k`` with ``k + 1 = first (mod rows)``: :data:`BLOCK_PHASE`
    of a block, at least one row (``rows`` itself for a topic without a phase)."""
    return max(1, round(rows * BLOCK_PHASE.get(name, 1.0)))


def sample_time_of(k: int, sample_time: float) -> float:
    """Sample instant t_k = k * T, computed the same way everywhere (bit-identical)."""
    return k * sample_time
