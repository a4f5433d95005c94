"""The graph's wire contract: topic names and the field order of every Float64MultiArray.

Declared once here; nodes, recorder, simulator CSV and report all use it. Every array is a
table of ``rows x fields`` (row-major). Its ``layout.dim`` carries the labels, so a recording
can be read without this code:

* ``dim[0]``: ``label = "samples"``, ``size = rows``, ``stride = rows * len(fields)``
* ``dim[1]``: ``label = "k,t,y,..."`` (comma-separated field names), ``size = len(fields)``,
  ``stride = len(fields)``

Every row starts with ``k`` (sample index, integral) and ``t`` (sample time ``k * T`` [s]).
This module does not import rclpy.
"""
from __future__ import annotations

from dataclasses import dataclass

__all__ = ["ArrayContract", "STATE", "REFERENCE", "COMMAND", "DIAGNOSTICS", "PLANT_STATUS",
           "ALL_ARRAYS", "CLOCK_TOPIC", "sample_time_of", "by_topic"]


@dataclass(frozen=True)
class ArrayContract:
    """Topic name, field names (with SI units) and meaning of one Float64MultiArray stream."""

    topic: str
    fields: tuple[str, ...]
    units: tuple[str, ...]
    description: str

    def __post_init__(self) -> None:
        assert self.fields[:2] == ("k", "t"), self.topic
        assert len(self.fields) == len(self.units), self.topic
        assert len(set(self.fields)) == len(self.fields), self.topic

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
    "/axis/state",
    *_fields(*_KT, ("y", "m"), ("v", "m/s"), ("P1", "Pa"), ("P2", "Pa")),
    "Plant state at sample k (published by the plant, before integrating to k+1)",
)

REFERENCE = ArrayContract(
    "/axis/reference",
    *_fields(*_KT, ("r", "m"), ("r_dot", "m/s"), ("r_ddot", "m/s^2")),
    "Reference command r, r', r'' at sample k",
)

COMMAND = ArrayContract(
    "/axis/valve_command",
    *_fields(*_KT, ("u", "V")),
    "Valve command u applied by the plant from sample k to k+1 (zero-order hold)",
)

_THETA = tuple((f"theta{i}", "see docs") for i in range(1, 7))

DIAGNOSTICS = ArrayContract(
    "/axis/controller_diagnostics",
    *_fields(*_KT, ("u", "V"), ("u_unsaturated", "V"),
             ("z1", "m"), ("z2", "m/s"), ("z3", "m/s^2"),
             ("chi1", "1"), ("chi2", "1"), ("chi3", "1"),
             ("Phi1", "m"), ("Phi2", "m/s"), ("Phi3", "m/s^2"),
             *_THETA,
             ("alpha1", "m/s"), ("alpha2", "m/s^2"), ("alpha1f", "m/s"), ("alpha2f", "m/s^2"),
             ("eps1", "m/s"), ("eps2", "m/s^2"),
             ("fault", "1"), ("compute_time", "s"), ("param_revision", "1")),
    "Controller internals at sample k; fault = 0 ok, 1 bound violated, 2 non-finite; "
    "param_revision counts accepted parameter changes",
)

PLANT_STATUS = ArrayContract(
    "/axis/plant_status",
    *_fields(*_KT, ("late_commands", "1"), ("missing_commands", "1"),
             ("period_p50", "s"), ("period_p99", "s"), ("period_max", "s"), ("fault", "1"),
             ("finished", "1"), ("states_published", "1")),
    "Plant run statistics (realtime mode: commands late / missing, step-period jitter); "
    "fault = 1 plant fault (end-stop, non-finite), 2 missing peer or command timeout; "
    "finished = 1 on the last message of a completed run",
)

ALL_ARRAYS = (STATE, REFERENCE, COMMAND, DIAGNOSTICS, PLANT_STATUS)
CLOCK_TOPIC = "/clock"


def by_topic(topic: str) -> ArrayContract:
    for c in ALL_ARRAYS:
        if c.topic == topic:
            return c
    raise KeyError(f"no array contract for topic '{topic}'")


def sample_time_of(k: int, sample_time: float) -> float:
    """Sample instant t_k = k * T, computed the same way everywhere (bit-identical)."""
    return k * sample_time
