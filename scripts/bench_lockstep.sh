#!/usr/bin/env bash
# Benchmark the node graph over ROS (lockstep samples/s, realtime lateness and jitter); see
# scripts/bench_lockstep.py --help. Printed figures, not a test.
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "bench_lockstep.sh: environment set-up failed" >&2; exit 1; }
exec "$PYTHON" "$here/bench_lockstep.py" "$@"
