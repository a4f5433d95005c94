"""The kernels compiled ahead of time: one extension module that loads without numba.

Main entries: :func:`build` (in a process where every entry kernel has run once:
``scripts/dev/warm_kernels.py``), :func:`function` (what :mod:`axis_common.jit` asks before
it imports numba), :data:`MODE_ENV`. No rclpy.

Why: importing numba and loading its cached kernels costs about 0.8 s of CPU in every process
that runs a kernel (docs/PERFORMANCE.md, "Start-up"). numba's ahead-of-time compiler
(``numba.pycc``: the same front end, the same LLVM, this machine's CPU as the target) turns
the same Python functions into an extension module that needs numpy only. Each entry kernel (one
called from Python) is exported with the one signature the warm-up called it with, its callees
compiled into it; a kernel seen with several signatures is left to the JIT.

The module is used only for what it was built from: the manifest beside it holds the hash of
the source of every project module loaded when it was built (the kernels' modules and those
their constants come from: a layout offset imported from a module without kernels is frozen
into the code too), the numba, llvmlite and Python versions and the CPU; any
difference, a missing module, or ``AXIS_KERNELS=jit`` and the kernels are JIT-compiled as
before. Bit for bit the same results either way: test/test_aot.py.
"""
from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.metadata
import importlib.util
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

__all__ = ["MODE_ENV", "MODULE", "build", "function", "directory", "status"]

#: ``AXIS_KERNELS=jit``: never load the ahead-of-time module (``aot``, the default: use it
#: when it is current)
MODE_ENV = "AXIS_KERNELS"
MODULE = "axis_kernels"
_MANIFEST = "manifest.json"
_loaded: dict | None = None  # (module, qualname) -> exported function, once looked up
_why = ""  # why the module is not used ("" while it is, or before the first look)


def directory() -> Path:
    """Where the module and its manifest live: beside numba's cache of this package."""
    return Path(__file__).parent / "__pycache__" / "aot"


def _digest(path: str) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _cpu() -> str:
    """This machine's CPU: model and feature flags (the module is compiled for them)."""
    try:
        text = Path("/proc/cpuinfo").read_text()
    except OSError:
        return ""
    lines = [ln for ln in text.splitlines() if ln.startswith(("model name", "flags"))]
    return hashlib.sha256("\n".join(sorted(set(lines))).encode()).hexdigest()


def _environment() -> dict:
    return {"numba": importlib.metadata.version("numba"),
            "llvmlite": importlib.metadata.version("llvmlite"),
            "python": sys.version, "cpu": _cpu()}


def _manifest() -> dict | None:
    try:
        return json.loads((directory() / _MANIFEST).read_text())
    except (OSError, ValueError):
        return None


def _lookup(mode: bool = True) -> dict:
    """The exported functions if the module is current, else {} (``_why`` says why);
    ``mode``: heed :data:`MODE_ENV`. A manifest that cannot be read is not current."""
    global _why
    try:
        return _read(mode)
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        _why = f"its manifest cannot be read ({type(exc).__name__}: {exc})"
        return {}


def _read(mode: bool) -> dict:
    global _why
    if mode and os.environ.get(MODE_ENV, "aot") == "jit":
        _why = f"{MODE_ENV}=jit"
        return {}
    manifest = _manifest()
    if manifest is None:
        _why = "not built (scripts/dev/warm_kernels.py builds it)"
        return {}
    if manifest.get("environment") != _environment():
        _why = "built for another numba, llvmlite, Python or CPU"
        return {}
    for module, (origin, digest) in manifest["sources"].items():
        try:
            current = _digest(origin)
        except (OSError, TypeError):
            current = None
        if current != digest:
            _why = f"built from another {module}"
            return {}
    path = directory() / manifest["file"]
    loader = importlib.machinery.ExtensionFileLoader(MODULE, str(path))
    spec = importlib.util.spec_from_file_location(MODULE, path, loader=loader)
    try:
        extension = importlib.util.module_from_spec(spec)
        loader.exec_module(extension)
    except (ImportError, OSError) as exc:
        _why = f"cannot be loaded: {exc}"
        return {}
    _why = ""
    return {(module, name): getattr(extension, exported)
            for module, name, exported, _ in manifest["functions"]}


def function(py_func):
    """The ahead-of-time compiled ``py_func`` (a kernel's Python function), or None."""
    global _loaded
    if _loaded is None:
        _loaded = _lookup()
    return _loaded.get((py_func.__module__, py_func.__qualname__))


def status() -> str:
    """One line: whether the module is in use, and if not why."""
    function(status)  # looks once
    return f"ahead-of-time kernels: {len(_loaded)} in use" if _loaded else \
        f"ahead-of-time kernels: not in use ({_why})"


def _entries(packages: tuple[str, ...]) -> tuple[list, dict]:
    """Every kernel of ``packages`` called from Python so far with exactly one signature
    and not parallel ((module, name, dispatcher, signature)), and (file, source digest) of
    every module of ``packages`` loaded (a callee's or a constant's module changes the code
    of the entry kernels that inline it)."""
    from numba.core.registry import CPUDispatcher

    entries, sources = [], {}
    for name, module in sorted(sys.modules.items()):
        if module is None or name.split(".")[0] not in packages:
            continue
        if getattr(module, "__file__", None):
            sources[name] = (module.__file__, _digest(module.__file__))
        for key, value in sorted(vars(module).items()):
            if not isinstance(value, CPUDispatcher) or value.py_func.__module__ != name:
                continue
            if len(value.signatures) == 1 and key == value.py_func.__qualname__ \
                    and not value.targetoptions.get("parallel"):  # pycc: no prange
                entries.append((name, key, value, value.signatures[0]))
    return entries, sources


def build(packages: tuple[str, ...]) -> str:
    """Compile the entry kernels of ``packages`` into the module, unless it is current; one
    line saying what was done. Each must have been called once in this process through its
    numba dispatcher (with ``AXIS_KERNELS=jit``: the signatures are the dispatchers')."""
    entries, sources = _entries(packages)
    wanted = [[module, name, str(dispatcher.overloads[args].signature)]
              for module, name, dispatcher, args in entries]
    if _lookup(mode=False) and [[m, n, sig] for m, n, _, sig in _manifest()["functions"]] \
            == wanted:
        return f"ahead-of-time kernels: {len(wanted)} current"
    try:
        from numba.pycc import CC
    except ImportError as exc:
        return f"ahead-of-time kernels: not built ({exc})"
    t0 = time.perf_counter()
    work = Path(tempfile.mkdtemp(prefix="axis-aot-"))
    try:
        cc = CC(MODULE, source_module=__name__)
        cc.output_dir, cc.target_cpu, cc.verbose = str(work), "host", False
        functions = []
        for i, (module, name, dispatcher, args) in enumerate(entries):
            exported = f"k{i}_{name}"
            signature = dispatcher.overloads[args].signature
            cc.export(exported, signature)(dispatcher.py_func)
            functions.append((module, name, exported, str(signature)))
        cc.compile()
        built = next(work.glob(f"{MODULE}*"))
        target = directory()
        target.mkdir(parents=True, exist_ok=True)
        for old in target.glob(f"{MODULE}*"):
            old.unlink()
        shutil.move(str(built), target / built.name)
        manifest = {"environment": _environment(), "sources": sources,
                    "file": built.name, "functions": functions}
        (target / _MANIFEST).write_text(json.dumps(manifest, indent=1))
    except Exception as exc:  # noqa: BLE001 - no C compiler, a kernel pycc cannot take: JIT
        return f"ahead-of-time kernels: not built ({type(exc).__name__}: {exc})"
    finally:
        shutil.rmtree(work, ignore_errors=True)
    global _loaded
    _loaded = None
    return f"ahead-of-time kernels: {len(functions)} built in {time.perf_counter() - t0:.1f} s"
