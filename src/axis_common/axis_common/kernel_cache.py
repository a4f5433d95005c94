"""numba's cached machine code of the project's kernels, dropped when any kernel source changed.

Main entry: :func:`refresh` (called by :func:`axis_common.jit.compile_all` before numba
compiles or loads a kernel). No rclpy, no numba.

Why: numba checks a cached function against its own source file only. A kernel compiles the
kernels it calls and the module constants it reads into its own code, so after an edit of
another file (a callee in another module, a layout offset imported from a module without
kernels) it would go on running its old code: a silently wrong result, or, when the edited
module was removed or renamed, a traceback while the cache is loaded. The hash of every Python
file of the kernel packages (:data:`axis_common.jit.PACKAGES`) is kept beside numba's cache of
the first one; when it differs, every cached kernel of those packages is removed before
anything is compiled or loaded, and numba compiles afresh (some 30 s here, once). A cache moved
elsewhere with ``NUMBA_CACHE_DIR`` is not covered.
"""
from __future__ import annotations

import hashlib
import importlib.util
from pathlib import Path

__all__ = ["refresh", "package_dirs", "STAMP"]

#: the stamp's name, in ``__pycache__`` of the first package
STAMP = "kernel_sources.sha256"


def package_dirs(packages: tuple[str, ...]) -> list[Path]:
    """The directories of ``packages`` that are installed (a package may be absent)."""
    dirs = []
    for name in packages:
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.submodule_search_locations:
            dirs.extend(Path(d) for d in spec.submodule_search_locations)
    return dirs


def _digest(dirs: list[Path]) -> str:
    digest = hashlib.sha256()
    for folder in dirs:
        for path in sorted(folder.glob("*.py")):
            digest.update(path.name.encode())
            digest.update(path.read_bytes())
    return digest.hexdigest()


def refresh(packages: tuple[str, ...]) -> bool:
    """Remove the cached kernels of ``packages`` when their sources are not those they were
    cached from (the stamp differs or is missing); True if the stamp was (re)written."""
    dirs = package_dirs(packages)
    if not dirs:
        return False
    want = _digest(dirs)
    stamp = dirs[0] / "__pycache__" / STAMP
    try:
        if stamp.read_text() == want:
            return False
    except OSError:
        pass
    for folder in dirs:
        for old in (folder / "__pycache__").glob("*.nb[ic]"):
            old.unlink(missing_ok=True)
    try:
        stamp.parent.mkdir(exist_ok=True)
        stamp.write_text(want)
    except OSError:  # a read-only install: numba then caches elsewhere or not at all
        return False
    return True
