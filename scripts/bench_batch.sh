#!/usr/bin/env bash
# Benchmark: the batch engine beside the single-run simulator (printed figures, not a test).
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "bench_batch.sh: environment set-up failed" >&2; exit 1; }
exec "$PYTHON" $REPO_ROOT/scripts/bench_batch.py "$@"
