#!/usr/bin/env bash
# The realtime goals (each default law and scenario in realtime against lockstep); see
# scripts/bench_realtime.py --help. Printed figures, not a test.
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "bench_realtime.sh: environment set-up failed" >&2; exit 1; }
exec "$PYTHON" "$here/bench_realtime.py" "$@"
