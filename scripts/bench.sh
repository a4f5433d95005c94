#!/usr/bin/env bash
# Run one benchmark of scripts/bench/: scripts/bench.sh NAME [ARGS ...] (NAME --help for its
# options); without NAME, list them. Each prints its figures; docs/PERFORMANCE.md quotes them.
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
list() {
    local f
    for f in "$here"/bench/*.py; do
        grep -q '__main__' "$f" || continue  # a helper module, not a benchmark
        printf '  %-14s %s\n' "$(basename "$f" .py)" \
            "$(grep -m1 '^"""' "$f" | sed 's/^"""//;s/"""$//')"
    done
}
if [ $# = 0 ] || [ "$1" = -h ] || [ "$1" = --help ]; then
    echo "usage: scripts/bench.sh NAME [ARGS ...]; benchmarks:"; list; exit 0
fi
name="$1"; shift
if [[ ! "$name" =~ ^[a-z_]+$ ]] || [ ! -f "$here/bench/$name.py" ] || ! grep -q '__main__' "$here/bench/$name.py"; then
    echo "bench.sh: no benchmark '$name'; one of:" >&2; list >&2; exit 2
fi
source "$here/env.sh" || { echo "bench.sh: environment set-up failed" >&2; exit 1; }
exec "$PYTHON" "$here/bench/$name.py" "$@"
