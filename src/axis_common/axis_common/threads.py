"""The BLAS thread count of this project's processes: one, unless the user set one.

Main entry: :func:`one_blas_thread`, called by :mod:`axis_common.entry` (every executable of
the project starts there) before anything imports numpy, and by the test session.

Why: numpy's and scipy's OpenBLAS starts a thread per core and keeps them spinning for a while
after each call. This project's matrices are small (the identification's Jacobians have a few
columns), and its processes run side by side (a graph's nodes, Dask workers, the batch engine's
threads): the spinning threads take cores from them and give nothing back. Measured on the
2 cores, ``pytest test/test_identify.py`` alone: 12.8 s of wall time and 20.4 s of CPU with
one thread, 18.4 s and 32.3 s with OpenBLAS's default (docs/PERFORMANCE.md, "The test
suite"). A value the user set is kept. Standard library only.
"""
from __future__ import annotations

import os
from typing import MutableMapping

__all__ = ["BLAS_THREADS_ENV", "one_blas_thread"]

#: the variable OpenBLAS reads once, when the library loads (numpy's import)
BLAS_THREADS_ENV = "OPENBLAS_NUM_THREADS"


def one_blas_thread(environ: MutableMapping[str, str] = os.environ) -> None:
    """One BLAS thread in this process and those it starts, unless ``environ`` names a
    count already; without effect once numpy is imported."""
    environ.setdefault(BLAS_THREADS_ENV, "1")
