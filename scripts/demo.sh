#!/usr/bin/env bash
# The demo: set up, run the default study over ROS and write the report.
#
#   scripts/demo.sh [extra launch.sh arguments, e.g. --duration 10]
#
# 1. source scripts/env.sh (venv or system ROS 2 Jazzy, colcon build);
# 2. scripts/launch.sh: AAPPC, Case 1 (step), default preset, lockstep, 40 s, recorded to
#    out/demo/aappc/ (run.mcap, params.yaml, logs), then the same with AAC to out/demo/aac/;
# 3. scripts/report.sh on both recordings -> out/demo/report.
# Earlier demo output (out/demo/aappc, aac, report) is replaced. DEMO_OUT=DIR moves it.
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "demo.sh: environment set-up failed" >&2; exit 1; }

out="${DEMO_OUT:-$REPO_ROOT/out/demo}"
mkdir -p "$out" || exit 1
rm -rf -- "$out/aappc" "$out/aac" "$out/report"

for controller in aappc aac; do
    echo "demo.sh: $controller run -> $out/$controller"
    "$here/launch.sh" --controller "$controller" --scenario step --mode lockstep \
        --out "$out/$controller" "$@"
    rc=$?
    if [ "$rc" != 0 ]; then
        echo "demo.sh: the $controller run failed (launch.sh status $rc); see $out/$controller" >&2
        exit "$rc"
    fi
done

if [ ! -x "$here/report.sh" ]; then
    echo "demo.sh: scripts/report.sh is missing; the recordings are $out/aappc/run.mcap and" \
        "$out/aac/run.mcap" >&2
fi
"$here/report.sh" "$out/aappc/run.mcap" "$out/aac/run.mcap" --out "$out/report" || {
    echo "demo.sh: the report failed (status $?)" >&2
    exit 1
}
echo "demo.sh: report in $out/report"
