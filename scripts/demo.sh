#!/usr/bin/env bash
# The demo: set up, run the default study over ROS and write the report.
#
#   scripts/demo.sh [extra launch.sh arguments, e.g. --duration 10]
#
# 1. source scripts/env.sh (venv or system ROS 2 Jazzy, colcon build);
# 2. scripts/launch.sh for every control law of the registry (ppc_controller/registry.py: AAPPC,
#    AAC, PID, backstepping): Case 1 (step), default preset, lockstep, 40 s, recorded to out/demo/<law>/
#    (the bag run/ with run_0.mcap, params.yaml, logs);
# 3. scripts/report.sh on the recordings -> out/demo/report.
# Earlier demo output (out/demo/<law>, report) is replaced. DEMO_OUT=DIR moves it.
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "demo.sh: environment set-up failed" >&2; exit 1; }

# the kernels compiled once here (and ahead of time, so that the nodes start without numba),
# not in each node of the first run: seconds when they are current
"$PYTHON" "$REPO_ROOT/scripts/dev/warm_kernels.py" || {
    echo "demo.sh: compiling the kernels failed" >&2; exit 1; }

out="${DEMO_OUT:-$REPO_ROOT/out/demo}"
laws="$("$PYTHON" -c 'from ppc_controller.registry import LAWS; print(" ".join(LAWS))')" || {
    echo "demo.sh: cannot read the control-law registry" >&2; exit 1; }
mkdir -p "$out" || exit 1
rm -rf -- "$out/report"
for controller in $laws; do rm -rf -- "${out:?}/$controller"; done

recordings=()
for controller in $laws; do
    echo "demo.sh: $controller run -> $out/$controller"
    "$here/launch.sh" --controller "$controller" --scenario step --mode lockstep \
        --out "$out/$controller" "$@"
    rc=$?
    if [ "$rc" != 0 ]; then
        echo "demo.sh: the $controller run failed (launch.sh status $rc); see $out/$controller" >&2
        exit "$rc"
    fi
    recordings+=("$out/$controller/run")
done

"$here/report.sh" "${recordings[@]}" --out "$out/report" || {
    echo "demo.sh: the report failed (status $?)" >&2
    exit 1
}
echo "demo.sh: report in $out/report"
