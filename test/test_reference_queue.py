"""ppc_controller.reference_queue: rows by sample from the blocks they came in."""
from __future__ import annotations

import pytest

from axis_common.contract import REFERENCE
from ppc_controller.reference_queue import ReferenceQueue

pytestmark = pytest.mark.unit

W = REFERENCE.width
I_K = REFERENCE.index("k")
SIGNAL = tuple(REFERENCE.index(n) for n in ("r", "r_dot", "r_ddot"))


def block(ks) -> tuple:
    """Contract rows of samples ``ks``: r = k, r_dot = 10 k, r_ddot = 100 k."""
    out = []
    for k in ks:
        row = [0.0] * W
        row[I_K], row[REFERENCE.index("t")] = float(k), k * 5e-4
        for scale, i in zip((1.0, 10.0, 100.0), SIGNAL):
            row[i] = scale * k
        out.extend(row)
    return tuple(out)


def queue() -> ReferenceQueue:
    return ReferenceQueue(W, I_K, SIGNAL)


def test_rows_come_from_their_blocks_and_old_blocks_are_dropped():
    q = queue()
    q.add(block(range(0, 50)), 50)
    q.add(block(range(50, 100)), 50)
    assert q.take(0) == (0.0, 0.0, 0.0)
    assert q.take(49) == (49.0, 490.0, 4900.0)
    assert q.take(49) == (49.0, 490.0, 4900.0)  # asked again (a pending row): still there
    assert len(q.blocks) == 2
    assert q.take(73) == (73.0, 730.0, 7300.0)  # skipped samples: the first block is gone
    assert len(q.blocks) == 1
    assert q.take(100) is None and not q.blocks  # not come yet


def test_a_missing_row_is_none_until_its_block_comes():
    q = queue()
    q.add(block(range(100, 150)), 50)
    assert q.take(60) is None
    q.add(block(range(50, 100)), 50)  # an older block, put in its place
    assert q.take(60) == (60.0, 600.0, 6000.0)
    assert q.take(120) == (120.0, 1200.0, 12000.0)


def test_rows_that_are_not_consecutive_are_kept_row_by_row():
    q = queue()
    q.add(block([3, 5, 9]), 3)
    assert [q.take(k) for k in (3, 4, 5, 9)] == [(3.0, 30.0, 300.0), None,
                                                 (5.0, 50.0, 500.0), (9.0, 90.0, 900.0)]
    q.add((), 0)  # a malformed message decodes to no rows
    assert q.take(10) is None and not q.blocks


def test_a_row_older_than_every_block_held_has_passed():
    """A reader that matched late gets the writer's history, which may start after the state
    it has: that row will not come (the controller skips the state instead of waiting)."""
    q = queue()
    assert not q.passed(0) and q.oldest() is None  # nothing yet: it may still come
    q.add(block(range(850, 900)), 50)
    assert q.oldest() == 850
    assert q.passed(0) and q.passed(849) and q.take(849) is None
    assert not q.passed(850) and q.take(850) == (850.0, 8500.0, 85000.0)
    assert not q.passed(2000)  # after every row held: not come yet
