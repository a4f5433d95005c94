#!/usr/bin/env bash
# Run the tests: set up/refresh the environment (scripts/env.sh: venv or system ROS 2
# Jazzy, colcon build of the workspace), compile the kernels, then pytest.
#     scripts/test.sh                    # every test (what .ci/run calls)
#     scripts/test.sh --fast             # the fast lane: unit tests that are not slow
#     scripts/test.sh --fast -k packaging -x   # other arguments go to pytest
# Kinds of tests (markers unit, graph, faults, slow): test/conftest.py.
# `colcon test` runs no test: colcon runs pytest in each package directory (src/PKG), and
# test/ belongs to no package. To run test/ under colcon (junit in build/axis_offline/),
# without this script's kernel warm-up and ROS_DOMAIN_ID default:
#     colcon test --packages-select axis_offline --pytest-args "$REPO_ROOT/test" [-m ...]
# ROS_DOMAIN_ID defaults to 42 for isolation (tests that start processes get their own
# domain ids from the ros_domain_id fixture); DDS discovery stays on localhost.
set -uo pipefail

usage() {
    cat <<'EOF'
usage: scripts/test.sh [--fast] [pytest arguments...]

Sets up the environment (scripts/env.sh), compiles the kernels, runs pytest on test/.

  (no flag)   every test: unit, graph (processes, DDS) and faults (fault injection)
  --fast      only -m "unit and not slow": no processes, no DDS, nothing over ~15 s
  -h, --help  this text

Other arguments go to pytest, e.g. `scripts/test.sh --fast -k packaging -x`
(a -m of yours replaces the --fast selection). pytest's own options:
`source scripts/env.sh && "$PYTHON" -m pytest --help`.
EOF
}

fast=0
args=()
for arg in "$@"; do
    case "$arg" in
        --fast) fast=1 ;;
        -h|--help) usage; exit 0 ;;
        *) args+=("$arg") ;;
    esac
done

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "test.sh: environment set-up failed" >&2; exit 1; }

export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"

cd "$REPO_ROOT" || exit 1
# compile every kernel once here (a fresh checkout has no numba cache), not in many node
# processes at once during the tests
"$PYTHON" scripts/dev/warm_kernels.py || { echo "test.sh: compiling the kernels failed" >&2; exit 1; }
select=()
if [ "$fast" = 1 ]; then
    select=(-m "unit and not slow")
fi
exec "$PYTHON" -m pytest test/ -q --durations=25 ${select[@]+"${select[@]}"} ${args[@]+"${args[@]}"}
