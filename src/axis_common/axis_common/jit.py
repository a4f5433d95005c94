"""Compiled kernels whose compiler is imported when a kernel is first needed, not before.

Main entries: :func:`njit` (numba's decorator, applied lazily), :func:`compile_all`,
:func:`compiled`. A process that only declares parameters, records or reports never imports
numba: docs/ARCHITECTURE.md, "One implementation, three paths: the kernels". No rclpy.
"""
from __future__ import annotations

import sys
from typing import Callable

from . import aot, kernel_cache

__all__ = ["njit", "compile_all", "compiled", "LazyKernel", "PACKAGES", "NOT_FOR_NUMBA"]

#: packages whose module globals are rebound from pending kernels to their dispatchers
PACKAGES = ("axis_common", "hydraulic_plant", "reference_gen", "ppc_controller",
            "axis_runtime", "axis_offline")
_pending: list["LazyKernel"] = []
_numba = None


class LazyKernel:
    """A kernel not compiled yet: calling it (from Python) compiles every pending kernel and
    calls its dispatcher. ``py_func`` is the Python function, as on a numba dispatcher."""

    __slots__ = ("py_func", "options", "dispatcher", "__weakref__")

    def __init__(self, fn: Callable, options: dict) -> None:
        self.py_func, self.options, self.dispatcher = fn, options, None

    def __call__(self, *args):
        if self.dispatcher is None:
            _bind(self)
        return self.dispatcher(*args)

    def __repr__(self) -> str:
        return f"LazyKernel({self.py_func.__module__}.{self.py_func.__qualname__})"


def njit(**options) -> Callable:
    """``numba.njit(**options)``, applied when the first kernel is needed."""
    def wrap(fn: Callable):
        if _numba is not None:
            return _numba.njit(**options)(fn)
        kernel = LazyKernel(fn, options)
        _pending.append(kernel)
        return kernel
    return wrap


def compile_all() -> None:
    """Import numba, make every pending kernel a dispatcher and rebind the project's module
    globals that hold one (idempotent)."""
    global _numba
    if _numba is None:
        kernel_cache.refresh(PACKAGES)  # before numba loads a cached kernel
        _numba = _import_numba()
    if not _pending:
        return
    for kernel in _pending:
        kernel.dispatcher = _numba.njit(**kernel.options)(kernel.py_func)
    _pending.clear()
    for name, module in list(sys.modules.items()):
        if name.split(".")[0] not in PACKAGES or module is None:
            continue
        namespace = vars(module)
        for key, value in list(namespace.items()):
            if isinstance(value, LazyKernel):
                namespace[key] = value.dispatcher


#: modules numba imports for options no kernel here uses, kept out while numba loads
#: (:func:`_import_numba`): scipy.linalg for its BLAS probe, coverage for its coverage hooks
NOT_FOR_NUMBA = ("scipy.linalg", "coverage")


def _import_numba():
    """numba with its array functions loaded, without the modules of :data:`NOT_FOR_NUMBA`.

    Loading numba's array functions (``numba.np.arraymath``, on the first kernel compiled or
    loaded from the cache) probes for a BLAS by importing ``scipy.linalg``, and numba imports
    ``coverage`` (installed here with colcon) to report jitted lines: 0.3 s of every process
    that runs a kernel (docs/PERFORMANCE.md, "Start-up"). Only ``np.convolve`` and
    ``np.correlate`` in a kernel depend on the probe (a loop instead of BLAS; no kernel here
    calls them); ``np.dot`` and ``np.linalg`` look for scipy when a kernel using them is
    compiled; coverage of jitted lines needs coverage running before numba is imported, and
    then it is in ``sys.modules`` already. So numba loads with each of them absent (Python's
    import system: a ``None`` in ``sys.modules`` makes the import fail) and the entries are
    removed at once: the process imports them as usual afterwards. A module already loaded is
    left as it is."""
    absent = [name for name in NOT_FOR_NUMBA if name not in sys.modules]
    for name in absent:
        sys.modules[name] = None
    try:
        import numba
        import numba.np.arraymath  # noqa: F401  (the BLAS probe, now)
    finally:
        for name in absent:
            if name in sys.modules and sys.modules[name] is None:
                del sys.modules[name]
    return numba


def _bind(kernel: LazyKernel) -> None:
    """The kernel's ahead-of-time compiled function if there is one (:mod:`axis_common.aot`:
    no numba import), else its dispatcher (:func:`compile_all`)."""
    kernel.dispatcher = aot.function(kernel.py_func)
    if kernel.dispatcher is None:
        compile_all()


def compiled(kernel):
    """What runs ``kernel``: its ahead-of-time compiled function, or else its numba dispatcher
    (compiling every pending kernel first if it is still lazy), for callers that call it every
    sample and keep it: no wrapper call per sample."""
    if isinstance(kernel, LazyKernel):
        if kernel.dispatcher is None:
            _bind(kernel)
        return kernel.dispatcher
    return kernel
