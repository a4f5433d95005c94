#!/usr/bin/env bash
# ros2 param get/set/describe/list for machines without ros2cli (same service calls).
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "param.sh: environment set-up failed" >&2; exit 1; }
exec "$PYTHON" -m axis_common.entry axis_runtime.param_cli "$@"
