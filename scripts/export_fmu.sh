#!/usr/bin/env bash
# Build an FMI 2.0 co-simulation FMU of the hydraulic plant; see --help and docs/FMU.md.
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "export_fmu.sh: environment set-up failed" >&2; exit 1; }
exec "$PYTHON" -m axis_common.entry axis_offline.fmu_export "$@"
