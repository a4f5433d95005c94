#!/usr/bin/env bash
# Republish a recorded run (MCAP) with its recorded timing and /clock; see --help.
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "play.sh: environment set-up failed" >&2; exit 1; }
exec "$PYTHON" -m axis_common.entry axis_runtime.playback "$@"
