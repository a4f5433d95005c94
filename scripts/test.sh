#!/usr/bin/env bash
# Run the test suite: set up/refresh the environment (scripts/env.sh: venv or system ROS 2
# Jazzy, colcon build of the workspace), then pytest. Extra arguments go to pytest, e.g.
#     scripts/test.sh -k packaging -x
# ROS_DOMAIN_ID defaults to 42 for isolation (tests that start processes get their own
# domain ids from the ros_domain_id fixture); DDS discovery stays on localhost.
set -uo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "test.sh: environment set-up failed" >&2; exit 1; }

export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"

cd "$REPO_ROOT" || exit 1
# compile every kernel once here (a fresh checkout has no numba cache), not in many node
# processes at once during the tests
"$PYTHON" scripts/dev/warm_kernels.py || { echo "test.sh: compiling the kernels failed" >&2; exit 1; }
exec "$PYTHON" -m pytest test/ -q --durations=25 "$@"
