#!/usr/bin/env bash
# The fault-injection suite and the other reliability cases (real processes, signals, full
# disks, foreign publishers), then docs/RELIABILITY.md from their measured outcomes:
#
#   scripts/reliability.sh [pytest args]
#
# The same tests run in every scripts/test.sh run (table in out/reliability/RELIABILITY.md).
# These modules are the `faults` kind (pytestmark = pytest.mark.faults; test/conftest.py):
# a new fault-injection module gets that marker and its place in the list below. Their
# in-process tests are `unit` (in scripts/test.sh --fast) and run here too.
set -uo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "reliability.sh: environment set-up failed" >&2; exit 1; }
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export AXIS_RELIABILITY_DOCS=1
cd "$REPO_ROOT" || exit 1
exec "$PYTHON" -m pytest -q test/test_faults.py test/test_run_identity.py test/test_orphans.py \
    test/test_long_runs.py test/test_fail_safe.py test/test_exit_timer.py test/test_hostile_input.py \
    test/test_interruptions.py test/test_param_burst.py test/test_teardown.py "$@"
