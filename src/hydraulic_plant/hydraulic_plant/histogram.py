"""The plant's 1 us histograms of durations (realtime step periods, command latencies).

Main entry: :class:`Histogram`. A module of its own so that the plant node keeps to its loop and
its topics.
"""
from __future__ import annotations

import math
from array import array

import numpy as np

__all__ = ["Histogram"]

_HIST_US = 50_000     # 1 us bins up to 50 ms, plus one overflow bin


class Histogram:
    """Durations in a 1 us histogram: O(1) per value, percentiles at any time.

    ``tick(now)`` adds the time since the previous tick (step periods), ``add(seconds)`` a value.
    A percentile sums the bins up to the highest one used only (``top``): a sum over all
    50 001 bins at every ``plant_status`` stalled the realtime loop long enough for late
    commands (docs/PERFORMANCE.md, "Figures behind constants in the code").
    """

    def __init__(self) -> None:
        self.hist = array("q", bytes(8 * (_HIST_US + 1)))
        self.count = 0
        self.max = 0.0
        self.last = None
        self.top = 0  # highest bin holding a value

    def tick(self, now: float) -> None:
        last, self.last = self.last, now
        if last is not None:
            self.add(now - last)

    def add(self, seconds: float) -> None:
        i = int(seconds * 1e6)
        i = i if 0 <= i < _HIST_US else _HIST_US
        self.hist[i] += 1
        if i > self.top:
            self.top = i
        self.count += 1
        if seconds > self.max:
            self.max = seconds

    def percentile(self, q: float) -> float:
        """Upper edge of the 1 us bin holding quantile ``q`` [s] (nan without data)."""
        if not self.count:
            return math.nan
        cum = np.cumsum(np.frombuffer(self.hist, dtype=np.int64)[:self.top + 1])
        i = int(np.searchsorted(cum, q * self.count))
        return self.max if i >= _HIST_US else min((i + 1) * 1e-6, self.max)
