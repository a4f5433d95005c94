"""Shared by the independent-reference tests (test_independent_references.py,
test_independent_signals.py): the state columns of a run, a configuration, a bound check."""
from __future__ import annotations

import numpy as np

from axis_runtime.config import resolve

STATE = ("y", "v", "P1", "P2")


def states(run) -> np.ndarray:
    """``(n, 4)`` y, v, P1, P2 of a simulate() result."""
    return np.column_stack([run[name] for name in STATE])


def config(controller="pid", scenario="step", sets=()):
    return resolve(controller=controller, scenario=scenario, sets=list(sets))


def assert_within(got, expected, atol, what=""):
    """|got - expected| <= atol elementwise (atol broadcast, e.g. one per state entry)."""
    error = np.abs(np.asarray(got, dtype=float) - np.asarray(expected, dtype=float))
    assert np.all(error <= atol), f"{what}: |error| {error.max(axis=0)} over {atol}"
