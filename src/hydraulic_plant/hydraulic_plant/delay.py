"""The computational delay of a digital servo: command k is applied from sample k + d on.

Main entry: :class:`CommandDelay` (a FIFO of d commands, 0 V before the first d). The plant node
and the in-process loop hold one each, so they stay equal bit for bit at any d; why d = 0 and
d = 1: docs/MODEL.md, "Between the controller and the valve: delay and the safe command".
"""
from __future__ import annotations

from collections import deque

__all__ = ["CommandDelay"]


class CommandDelay:
    """FIFO of ``samples`` commands: :meth:`push` takes command k, returns command k - d."""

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
