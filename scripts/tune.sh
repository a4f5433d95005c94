#!/usr/bin/env bash
# Reproducible tuning of the default preset (seeded search); see --help.
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "tune.sh: environment set-up failed" >&2; exit 1; }
exec "$PYTHON" -m axis_common.entry axis_offline.tuning "$@"
