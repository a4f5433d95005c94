#!/usr/bin/env bash
# From a recording of an axis to its model: record an identification experiment, fit the
# axis's physical parameters to a recording; see --help and docs/IDENTIFICATION.md.
#
#   scripts/identify.sh experiment --out DIR [--mode lockstep|realtime] [--duration 60] [--set ...]
#   scripts/identify.sh fit RECORDING --out DIR [--set NAME=VALUE ...]
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "identify.sh: environment set-up failed" >&2; exit 1; }
exec "$PYTHON" -m axis_common.entry axis_offline.identify_cli "$@"
