"""numba's cache of a kernel that calls a kernel of another module, after that module changed.

numba checks a cached function against its own source file only; ``axis_common.kernel_cache``
drops every cached kernel of the project when any of its sources changed. Here, in a copy of
the packages: the controller's delay predictor (``ppc_controller.predictor.predict``) holds the
code of the plant's step (``axis_common.physics``); after an edit of the plant's equations a
fresh process must predict with the edited plant: the value of the edited source run by the
Python interpreter (``NUMBA_DISABLE_JIT=1``, the same operations in the same order, so the same
bits), not the cached kernel's.
"""
from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from axis_common import jit, kernel_cache

pytestmark = pytest.mark.unit

ROOT = Path(__file__).resolve().parents[1]

_PREDICT = """
from axis_runtime.config import resolve
from ppc_controller.registry import make_law
from ppc_controller.predictor import predict
config = resolve("default", sets=["ppc_controller/delay_compensation=1"], scenario="step",
                 controller="pid")
pv = make_law(config.controller).predictor_vector()
import ppc_controller.predictor as module
value = module.predict(pv, 0.0, 0.001, 0.01, 6.0e6, 4.0e6, 1.0)
print(repr(tuple(float(x) for x in value)), module.__file__)
"""


def _copy_packages(dest: Path) -> None:
    for folder in kernel_cache.package_dirs(jit.PACKAGES):
        shutil.copytree(folder, dest / folder.name, ignore=shutil.ignore_patterns("__pycache__"))


def _predict(pkgs: Path, interpreted: bool = False) -> str:
    """The predictor's value in a fresh process on the copy ``pkgs``: its kernels loaded from
    the copy's cache or compiled into it; ``interpreted``: run as Python, nothing compiled.
    NUMBA_OPT=1: these tests ask which code runs, not how fast (a compile 7.4 s instead of
    10.4 s at the default 3, measured; without fast-math the level changes no bits). Not 0:
    at that level numba cannot cache a kernel that reads a global array (vmath's powers of
    two), so nothing stale could be loaded and these tests could not fail."""
    env = dict(os.environ, PYTHONPATH=f"{pkgs}{os.pathsep}{os.environ.get('PYTHONPATH', '')}",
               AXIS_KERNELS="jit", NUMBA_OPT="1")
    env.pop("NUMBA_CACHE_DIR", None)
    if interpreted:
        env["NUMBA_DISABLE_JIT"] = "1"
    out = subprocess.run([sys.executable, "-c", _PREDICT], env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    value, where = out.stdout.split(" /", 1)
    assert ("/" + where.strip()).startswith(str(pkgs)), where  # the copy ran, not the tree
    return value


def test_an_edit_of_a_callee_in_another_module_and_a_module_removed_since(tmp_path):
    """One copy of the packages, a fresh process after each change:

    1. as they are: the predictor compiled and cached;
    2. the plant's Eq. (1) edited in physics.py through a kernel of a new module (the
       acceleration's 1/m doubled by ``gone_helper.twice``), predictor.py untouched: the
       prediction is the edited plant's (the edited sources run by the interpreter), not the
       stale cached one; the new cache holds the helper's code;
    3. the helper removed and physics.py as it was (a helper renamed away in an update): a
       cached kernel names that module, and the next process must still load, or compile,
       and predict as in 1."""
    pkgs = tmp_path / "pkgs"
    _copy_packages(pkgs)
    before = _predict(pkgs)
    assert _cached(pkgs, "predictor.predict-") and _cached(pkgs, "physics.plant_step-")

    helper = pkgs / "axis_common" / "gone_helper.py"
    helper.write_text("from axis_common.jit import njit\n\n\n"
                      "@njit(cache=True)\ndef twice(x):\n    return 2.0 * x\n")
    physics = pkgs / "axis_common" / "physics.py"
    original = physics.read_text()
    edited = original.replace("from axis_common.jit import njit",
                              "from axis_common.jit import njit\n"
                              "from axis_common.gone_helper import twice", 1)
    edited = edited.replace("+ f) * inv_m", "+ f) * twice(inv_m)", 1)
    assert edited.count("twice(") == 1
    physics.write_text(edited)
    after = _predict(pkgs)
    source = _predict(pkgs, interpreted=True)
    assert after == source and after != before, (before, after, source)
    assert _cached(pkgs, "predictor.predict-") and _cached(pkgs, "gone_helper.twice-")

    helper.unlink()
    physics.write_text(original)
    assert _predict(pkgs) == before


def _cached(pkgs: Path, prefix: str) -> list[Path]:
    """The cache index files of the kernels whose names start with ``prefix``."""
    return [p for p in pkgs.glob("*/__pycache__/*.nbi") if p.name.startswith(prefix)]
