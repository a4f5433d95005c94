"""The old tree the benchmarks measure today's transport against, taken from git history.

Revision 53d0361 is the last one whose nodes ran the hand-made wait-set loop on rclpy's private
layer; its code is not in today's tree (private rclpy APIs are not allowed under src/), so the
benchmarks extract it with ``git archive`` into a temporary directory.
"""
from __future__ import annotations

import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
#: The revision of the old lean loop.
BASELINE_REV = "53d0361"


def extract(rev: str, dest: Path, *paths: str, prog: str = "benchmark") -> Path:
    """``git archive rev [paths]`` unpacked into ``dest``; exits with a message on failure."""
    archive = subprocess.run(["git", "-C", str(REPO), "archive", rev, *paths],
                             capture_output=True)
    if archive.returncode != 0:
        raise SystemExit(f"{prog}: cannot extract revision {rev}: "
                         f"{archive.stderr.decode(errors='replace').strip()}")
    subprocess.run(["tar", "-x", "-C", str(dest)], input=archive.stdout, check=True)
    return dest
