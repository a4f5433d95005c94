"""The computational delay of a digital servo: command k is applied from sample k + d on.

A real controller needs time to compute: the command computed from the state of sample k is
applied at the next sample instant at the earliest. ``CommandDelay(d)`` models that as a FIFO of
``d`` commands between the controller and the valve: :meth:`push` takes the command of sample k
and returns the one of sample k - d (``initial``, 0 V = valve centred, before the first d
commands). ``d = 0`` is the paper's ideal zero-order hold (the command acts over the interval
of the state it was computed from), the reproduction's default; ``d = 1`` is what a realtime
loop does when the command arrives within its sample. The plant node and the in-process
simulator hold one each, so lockstep over ROS and simulate.sh stay equal bit for bit at any d.
"""
from __future__ import annotations

from collections import deque

__all__ = ["CommandDelay"]


class CommandDelay:
    """FIFO of ``samples`` commands (see the module docstring)."""

    __slots__ = ("samples", "_queue")

    def __init__(self, samples: int = 0, initial: float = 0.0) -> None:
        if int(samples) != samples or samples < 0:
            raise ValueError(f"command delay must be a whole number of samples >= 0, got "
                             f"{samples!r}")
        self.samples = int(samples)
        self._queue: deque = deque([float(initial)] * self.samples)

    def push(self, u: float) -> float:
        """The command to apply now, given the one just computed."""
        if not self.samples:
            return u
        self._queue.append(u)
        return self._queue.popleft()
