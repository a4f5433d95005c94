#!/usr/bin/env bash
# A PPC_NODE_WRAPPER for the lockstep benchmark's pinned variants (not a benchmark itself):
# launch.sh runs every node as `WRAPPER NAME EXECUTABLE ARGS`. The graph's nodes get
# SCHED_FIFO 20 (what --rt-priority 20 gives them) and, when PIN_<name> names a CPU list,
# that CPU affinity (taskset); the recorder and the live bridge are left as launch.sh starts
# them.
set -u
name="$1"; shift
var="PIN_${name}"
cpus="${!var:-}"
prefix=()
[ -n "$cpus" ] && prefix=(taskset -c "$cpus")
case "$name" in
    hydraulic_plant|ppc_controller|reference_gen|composed_node) prefix+=(chrt -f 20) ;;
esac
exec "${prefix[@]}" "$@"
