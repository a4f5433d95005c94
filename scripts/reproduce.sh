#!/usr/bin/env bash
# Regenerate docs/REPRODUCTION.md and docs/figures (Cases 1 and 2, AAPPC vs AAC).
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "reproduce.sh: environment set-up failed" >&2; exit 1; }
exec "$PYTHON" -m axis_common.entry axis_offline.reproduction --docs "$REPO_ROOT/docs" --out "$REPO_ROOT/out/reproduce" "$@"
