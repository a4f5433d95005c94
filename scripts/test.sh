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

  (no flag)   every test: unit, graph (processes, DDS) and faults (fault injection);
              first the tests that measure no timing on 3 workers, then the serial ones
  --fast      only -m "unit and not slow": no processes, no DDS, nothing over ~15 s;
              on two workers
  -h, --help  this text

Other arguments go to pytest, e.g. `scripts/test.sh --fast -k packaging -x`
(a -m of yours replaces the --fast selection); without --fast they run as one pytest
without workers. pytest's own options:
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
# the tests' processes write their bytecode (into this checkout's __pycache__ folders): with
# PYTHONDONTWRITEBYTECODE set, each of them compiled every module it imported again, and each
# pytest process rewrote every test module (collection 7.0 s instead of 2.6 s, measured)
unset PYTHONDONTWRITEBYTECODE
# compile every kernel once here (a fresh checkout has no numba cache), not in many node
# processes at once during the tests
"$PYTHON" scripts/dev/warm_kernels.py || { echo "test.sh: compiling the kernels failed" >&2; exit 1; }
if [ "$fast" = 1 ]; then
    # on two workers, one per core here: unit tests wait on nothing (102 s on one, measured)
    exec "$PYTHON" -m pytest test/ -q --durations=25 -m "unit and not slow" -n 2 --dist load \
        ${args[@]+"${args[@]}"}
fi
if [ "${#args[@]}" != 0 ]; then  # a selection of yours: one pytest, no workers
    exec "$PYTHON" -m pytest test/ -q --durations=25 "${args[@]}"
fi
# The whole suite in two phases. 1: every test whose outcome does not depend on wall-clock
# timing, on three workers (pytest-xdist; a module stays on one worker, so its module fixtures
# are made once; every test leases its own ROS_DOMAIN_ID), lockstep fault injection among them
# (marker untimed). 2: the serial tests (realtime runs, the other fault injection: marker
# serial, test/conftest.py) alone.
# 3 workers on 2 cores: a graph test waits on its processes part of the time; measured on
# this machine, phase 1 took 285 s on 3 workers (CPU 96 % busy) against 299 s on 2
workers=3
status=0
# Fast DDS's shared-memory files of processes that died without closing them (the fault tests
# SIGKILL nodes on purpose) stay in /dev/shm, in RAM, until removed: Fast DDS's own
# `fastdds shm clean` removes those whose owner is gone, before each phase
clean_shm() {
    if command -v fastdds > /dev/null 2>&1; then
        fastdds shm clean 2>&1 | tr '\n' ' ' | sed 's/^/test.sh: /; s/ *$/\n/'
    fi
}
clean_shm
echo "test.sh: phase 1 of 2: the tests that measure no timing, on $workers workers"
# modules handed out longest first (test/conftest.py), not reordered by their number of tests
"$PYTHON" -m pytest test/ -q --durations=15 -m "not serial" -n "$workers" --dist loadfile \
    --no-loadscope-reorder || status=$?
clean_shm
echo "test.sh: phase 2 of 2: the serial tests (realtime runs, timed fault injection), one at a time"
"$PYTHON" -m pytest test/ -q --durations=15 -m serial || { rc=$?; [ "$status" = 0 ] && status=$rc; }
exit "$status"
