"""The reference rows the controller has received and not used yet, kept as the blocks they came in.

Main entry: :class:`ReferenceQueue` (``add`` a decoded block, ``take(k)`` one row by index).
Blocks are kept as they came, not unpacked into a table, so a block's arrival costs the
controller's sample nothing (docs/NODES.md, "Realtime on one thread"). No rclpy.
"""
from __future__ import annotations

from collections import deque
from typing import Optional, Sequence

__all__ = ["ReferenceQueue"]


class ReferenceQueue:
    """Rows ``(r, r_dot, r_ddot)`` by sample ``k`` from blocks of contract rows.

    Parameters
    ----------
    width : int
        Doubles per row (``REFERENCE.width``).
    k_index, signal_index : int, tuple of 3 ints
        Where ``k`` and ``r, r_dot, r_ddot`` are in a row.
    """

    def __init__(self, width: int, k_index: int, signal_index: Sequence[int]) -> None:
        self.width, self.k_index = width, k_index
        self.i_r, self.i_rd, self.i_rdd = signal_index
        self.blocks: deque = deque()  # (k0, k_end, values): rows k0 .. k_end - 1, in order

    def add(self, values: Sequence[float], n: int) -> None:
        """A decoded message of ``n`` rows (``values`` flat, row-major). Rows that are not
        consecutive in ``k`` (not what the reference generator sends) are kept row by row; a
        block older than the newest one is put in its place."""
        w, ik = self.width, self.k_index
        if n <= 0:
            return
        k0 = int(values[ik])
        if int(values[(n - 1) * w + ik]) != k0 + n - 1:
            for i in range(0, n * w, w):
                self.add(values[i:i + w], 1)
            return
        block, blocks = (k0, k0 + n, values), self.blocks
        if not blocks or k0 >= blocks[-1][0]:
            blocks.append(block)
        else:
            blocks.insert(next(j for j, b in enumerate(blocks) if b[0] > k0), block)

    def passed(self, k: int) -> bool:
        """True when every row held is of a sample after ``k``: the row of ``k`` will not
        come (one generator publishes in order; a reader that matched late gets the
        writer's history, which may start after ``k``)."""
        return bool(self.blocks) and self.blocks[0][0] > k

    def oldest(self) -> Optional[int]:
        """The first sample of the rows held (None: none)."""
        return self.blocks[0][0] if self.blocks else None

    def take(self, k: int) -> Optional[tuple[float, float, float]]:
        """The row of sample ``k`` (None if it has not come), after dropping every block that
        ends before ``k``: ``k`` must not decrease from one call to the next."""
        blocks = self.blocks
        while blocks and blocks[0][1] <= k:
            blocks.popleft()
        if not blocks or blocks[0][0] > k:
            return None
        k0, _, values = blocks[0]
        i = (k - k0) * self.width
        return values[i + self.i_r], values[i + self.i_rd], values[i + self.i_rdd]
