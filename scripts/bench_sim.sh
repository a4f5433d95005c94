#!/usr/bin/env bash
# Benchmark: wall time of a 40 s in-process run (printed figures, not a test).
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "bench_sim.sh: environment set-up failed" >&2; exit 1; }
exec "$PYTHON" $REPO_ROOT/scripts/bench_sim.py "$@"
