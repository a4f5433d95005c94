"""scripts/env.sh sourced again where it was set up already: a command started from a shell (or
a test run) that sourced it checks the exported mark and returns without starting Python."""
from __future__ import annotations

import os
import subprocess

import pytest

from ros_helpers import REPO_ROOT

pytestmark = pytest.mark.graph  # starts bash and the set-up's interpreters

_DIGEST = 'printf "%s" "$_PPC_ENV_READY" | sha256sum | cut -c1-16'


def _bash(script: str, **env) -> subprocess.CompletedProcess:
    base = {k: v for k, v in os.environ.items() if k != "_PPC_ENV_READY"}
    return subprocess.run(["bash", "-c", script], cwd=REPO_ROOT, env={**base, **env},
                          capture_output=True, text=True, timeout=300)


def _started(trace: str) -> list[str]:
    """The programs the traced ``source scripts/env.sh`` ran (bash -x lines), besides itself."""
    lines = [ln for ln in trace.splitlines() if ln.startswith("+") and "scripts/env.sh" not in ln]
    commands = [ln.lstrip("+ ").split(" ", 1)[0].strip("'") for ln in lines]
    return [c for c in commands if c.endswith(("python", "python3", "python3.11"))
            or c in ("env", "source", ".", "pip") or "colcon" in c]


def test_sourcing_again_starts_no_interpreter_and_a_stale_mark_sets_up_again():
    again = _bash(f"source scripts/env.sh >/dev/null 2>&1 || exit 9; {_DIGEST}; set -x; "
                  "source scripts/env.sh; echo rc=$?")
    assert again.returncode == 0 and "rc=0" in again.stdout, (again.stdout, again.stderr)
    assert _started(again.stderr) == [], again.stderr  # the mark matched: only the check ran
    # a mark that does not match (another checkout, changed requirements or packages): the
    # whole set-up runs (its interpreters seen in the trace) and exports the real mark
    stale = _bash(f"set -x; source scripts/env.sh || exit 9; set +x; {_DIGEST}",
                  _PPC_ENV_READY="stale")
    assert stale.returncode == 0, stale.stderr
    assert "source" in _started(stale.stderr) and any(
        c.endswith("python") for c in _started(stale.stderr)), stale.stderr
    assert stale.stdout.splitlines()[-1] == again.stdout.splitlines()[0]
