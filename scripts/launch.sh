#!/usr/bin/env bash
# Start the node graph for one run and wait for it to finish:
#
#   scripts/launch.sh [--scenario step|sine|constant|multisine|excitation]
#                     [--controller aappc|aac|pid]
#                     [--preset default|paper] [--params FILE.yaml] [--set [NODE/]NAME=VALUE ..]
#                     [--mode lockstep|realtime] [--duration S] [--out DIR] [--domain-id N]
#                     [--namespace NS] [--run-id ID] [--no-clock] [--no-record]
#                     [--live [PORT]] [--compose] [--rt-priority N] [--keep-cpus-awake]
#
# The launcher is axis_runtime.launcher (also `ros2 run axis_runtime launch ...`; its module
# documentation lists what it does, the files it leaves in --out and its exit statuses). This
# script sets up the environment (scripts/env.sh) and execs it: the launcher keeps this
# script's pid, which its nodes watch (AXIS_PARENT_PID), and gets the signals sent to it.
set -uo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "launch.sh: environment set-up failed" >&2; exit 1; }
exec "$PYTHON" -m axis_common.entry axis_runtime.launcher "$@"
