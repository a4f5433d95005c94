#!/usr/bin/env python3
"""Seconds per test module from a pytest ``--durations=0`` report: the table that orders the
suite's parallel phase (test/module_durations.txt, read by test/conftest.py).

    source scripts/env.sh
    "$PYTHON" -m pytest test/ -q -m "not serial" -n 3 --dist loadfile --no-loadscope-reorder \\
        --durations=0 > /tmp/durations.log
    python scripts/dev/module_durations.py /tmp/durations.log > test/module_durations.txt

Each line of the output: the module's setup, call and teardown seconds summed (one decimal),
then its file name, longest first. Lines of the report that are not durations are skipped.
"""
from __future__ import annotations

import re
import sys
from collections import defaultdict

_LINE = re.compile(r"^(\d+(?:\.\d+)?)s (?:setup|call|teardown)\s+(?:\S*/)?(test_\w+\.py)::")


def module_seconds(lines) -> dict[str, float]:
    """``{module file name: seconds}`` from the lines of a ``--durations`` report."""
    seconds: dict[str, float] = defaultdict(float)
    for line in lines:
        match = _LINE.match(line)
        if match:
            seconds[match.group(2)] += float(match.group(1))
    return dict(seconds)


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: module_durations.py PYTEST_DURATIONS_LOG", file=sys.stderr)
        return 2
    try:
        with open(argv[0], encoding="utf-8") as report:
            seconds = module_seconds(report)
    except OSError as exc:
        print(f"module_durations.py: cannot read {argv[0]}: {exc.strerror}", file=sys.stderr)
        return 2
    if not seconds:
        print(f"module_durations.py: {argv[0]} holds no durations (run pytest with "
              f"--durations=0)", file=sys.stderr)
        return 1
    print("# seconds per test module in the parallel phase, longest first: "
          "scripts/dev/module_durations.py")
    for name, total in sorted(seconds.items(), key=lambda kv: (-kv[1], kv[0])):
        print(f"{total:.1f} {name}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
