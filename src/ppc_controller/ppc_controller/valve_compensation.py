"""The controller's valve-lag term: the law's command through the inverse of a second-order valve.

Main entries: :data:`VALVE_COMPENSATION_SPECS` (``valve_compensation.*``), :func:`pack`,
:func:`compensate` (compiled: the command sent for the law's command of this sample). Off by
default (natural frequency 0): then the law's command is sent as it is, bit for bit. Why and
what it costs: docs/CONTROLLER.md, "The valve-lag term". No rclpy.

A servo valve whose spool follows its command as ``x_v'' = w_n^2 (u - x_v) - 2 zeta w_n x_v'``
lags the law's command by about ``2 zeta / w_n`` (2.2 ms at 100 Hz, four samples). The laws are
designed for the paper's valve, whose spool is the command. Sent through the inverse,
``u_sent = u + (2 zeta / w_n) u' + u'' / w_n^2`` with backward differences of ``u`` over the
sample, the spool of such a valve follows the law's command within the differences' error;
``u_sent`` is limited to ``valve_command_limit``. The backward differences make the inverse act
a sample late, so the term goes with the one-sample prediction of ``delay_compensation = 1``
(:func:`predicted_with`), which leaves no sample for a command delay of the plant
(``command_delay``, the realtime timing): not implemented, refused.
"""
from __future__ import annotations

import math
from typing import Mapping

import numpy as np

from axis_common.jit import njit
from axis_common.paramspec import ParamSpec

__all__ = ["VALVE_COMPENSATION_SPECS", "VALVE_COMPENSATION_VECTOR", "pack", "compensate", "compensating",
           "ValveCompensation", "predicted_with"]

VALVE_COMPENSATION_SPECS = (
    ParamSpec("valve_compensation.natural_frequency", 0.0, "Hz",
              "The controller's valve-lag term: natural frequency f_n of the servo valve's "
              "spool (second order) the command is sent through the inverse of (0 = off: the "
              "law's command is sent as it is, the paper's ideal valve)",
              min=0.0, max=1e5, read_only=True),
    ParamSpec("valve_compensation.damping", 0.7, "1",
              "The controller's valve-lag term: damping ratio zeta of the valve's spool",
              min=0.0, min_exclusive=True, max=10.0, read_only=True),
)

#: the packed vector: switch, 2 zeta / (w_n T), 1 / (w_n T)^2, the command limit [V], then the
#: running state: whether a command was seen, the law's last two commands [V]
VALVE_COMPENSATION_VECTOR = ("on", "first", "second", "limit", "started", "u_last", "u_before")
_ON, _FIRST, _SECOND, _LIMIT, _STARTED, _U1, _U2 = range(len(VALVE_COMPENSATION_VECTOR))


def predicted_with(values: Mapping[str, object]) -> str | None:
    """Rule (ParamGroup form): the valve-lag term needs ``delay_compensation >= 1`` (1, or 2
    with a command delay of the plant: checked across the nodes, ``axis_runtime.config``)."""
    if float(values["valve_compensation.natural_frequency"]) > 0.0 and \
            int(values["delay_compensation"]) < 1:  # type: ignore[arg-type]
        return ("inconsistent parameters: 'valve_compensation.natural_frequency' > 0 needs "
                "'delay_compensation' = 1, or 2 with hydraulic_plant/command_delay = 1 (the "
                "valve-lag term's inverse acts a sample late; the prediction makes up for it)")
    return None


def pack(values: Mapping[str, object]) -> np.ndarray:
    """The :data:`VALVE_COMPENSATION_VECTOR` of a controller value set (``sample_time``,
    ``valve_command_limit`` and :data:`VALVE_COMPENSATION_SPECS`)."""
    out = np.zeros(len(VALVE_COMPENSATION_VECTOR))
    f_n = float(values["valve_compensation.natural_frequency"])  # type: ignore[arg-type]
    if f_n > 0.0:
        w_T = 2.0 * math.pi * f_n * float(values["sample_time"])  # type: ignore[arg-type]
        zeta = float(values["valve_compensation.damping"])  # type: ignore[arg-type]
        out[_ON], out[_FIRST], out[_SECOND] = 1.0, 2.0 * zeta / w_T, 1.0 / (w_T * w_T)
    out[_LIMIT] = float(values["valve_command_limit"])  # type: ignore[arg-type]
    return out


@njit(cache=True, error_model="numpy", inline="always")
def compensating(cv):
    """Whether ``cv`` is on (else :func:`compensate` returns the law's command unchanged)."""
    return cv[_ON] != 0.0


@njit(cache=True, error_model="numpy", inline="always")
def compensate(cv, u):
    """The command [V] to send for the law's command ``u`` [V] of this sample (``u`` itself
    when off); advances the running state of ``cv``."""
    if not compensating(cv):
        return u
    if cv[_STARTED] == 0.0:  # the first command: as if held before (no step from 0 V)
        cv[_STARTED], cv[_U1], cv[_U2] = 1.0, u, u
    u1, u2 = cv[_U1], cv[_U2]
    sent = u + cv[_FIRST] * (u - u1) + cv[_SECOND] * (u - 2.0 * u1 + u2)
    cv[_U2], cv[_U1] = u1, u
    limit = cv[_LIMIT]
    return max(-limit, min(limit, sent))


class ValveCompensation:
    """The node's holder of a packed compensation (:func:`pack`, :func:`compensate`)."""

    def __init__(self, values: Mapping[str, object]) -> None:
        self.vector = pack(values)
        from axis_common.jit import compiled

        self._compensate = compiled(compensate)

    @property
    def on(self) -> bool:
        return self.vector[_ON] != 0.0

    def update(self, values: Mapping[str, object]) -> None:
        """New values (a live change of the limit); the last commands are kept."""
        self.adopt(pack(values))

    def adopt(self, packed: np.ndarray) -> None:
        """:meth:`update` with the new values packed already (:func:`pack`): the last
        commands are carried over into ``packed``."""
        packed[_STARTED:] = self.vector[_STARTED:]
        self.vector = packed

    def warm_up(self) -> None:
        """Load (or compile) the compensation now, not at the first sample: one call on a copy
        of the vector, its result thrown away."""
        self._compensate(self.vector.copy(), 0.0)

    def __call__(self, u: float) -> float:
        return self._compensate(self.vector, u) if self.vector[_ON] != 0.0 else u
