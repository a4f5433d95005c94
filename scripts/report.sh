#!/usr/bin/env bash
# Figures, metrics table, metrics.json and CSV tables from recorded runs (MCAP); see --help.
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "report.sh: environment set-up failed" >&2; exit 1; }
exec "$PYTHON" -m axis_common.entry axis_offline.report "$@"
