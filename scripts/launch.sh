#!/usr/bin/env bash
# Start the node graph for one run and wait for it to finish:
#
#   scripts/launch.sh [--scenario step|sine|constant|multisine] [--controller aappc|aac|pid]
#                     [--preset default|paper] [--params FILE.yaml] [--set [NODE/]NAME=VALUE ..]
#                     [--mode lockstep|realtime] [--duration S] [--out DIR] [--domain-id N]
#                     [--namespace NS] [--run-id ID] [--no-clock] [--no-record]
#                     [--live [PORT]] [--compose] [--rt-priority N] [--keep-cpus-awake]
#
# Defaults: preset default, scenario step (Case 1), controller aappc, lockstep, 40 s,
# namespace /axis, out/run-<timestamp>, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless set.
# Every node runs in the namespace (--ros-args -r __ns:=NS) and talks on relative topics, so
# graphs in two namespaces run side by side on one ROS_DOMAIN_ID; the plant of each publishes
# the global /clock unless --no-clock (give it to every graph but one).
#
# 1. `python -m axis_runtime.launch_config` resolves the parameters exactly as simulate.sh
#    does and writes DIR/params.yaml (every effective parameter of every node; mode and duration
#    included). A bad argument exits 2 with a message before anything starts.
# 2. Starts the recorder (the rosbag2 bag DIR/run/: run_0.mcap and metadata.yaml; waits until it
#    is subscribed), the reference generator,
#    the controller and the plant last, each with `--ros-args --params-file DIR/params.yaml`,
#    through `ros2 run PKG EXE` when the ros2 CLI exists, else the executables installed under
#    $(get_package_prefix PKG)/lib/PKG/. Each logs to DIR/<node name>.log and runs in its own
#    process group (Ctrl-C reaches only this script, which stops the nodes in order).
# 3. Waits for the plant to finish and the others to exit by themselves (then SIGINT, SIGTERM,
#    SIGKILL). A node exiting non-zero stops the rest; the script then exits with that node's
#    status, naming it and printing the tail of its log. Ctrl-C / SIGTERM / SIGHUP (the
#    terminal closed) stop every node, the recorder last with SIGINT so it finishes the file
#    (exit 130 / 143 / 129). SIGKILL of this script cannot be trapped: every node gets
#    AXIS_PARENT_PID=<this script's pid> and arms a parent-death SIGTERM with it
#    (axis_common.node_support.arm_parent_death), so it ends, the recorder finishing its file.
# Leaves DIR/ with the bag run/, params.yaml, the logs and fastdds.xml (the Fast DDS profile the
# nodes used, see below); prints a one-line summary (samples, loop wall time, x real time).
# Exit status: 0 done (every node finished, the recording complete); 2 bad arguments; the
# status of the node that failed (1 fault, 3 missing peer, 4 a message of another run on its
# topics, 5 the recorder lost samples (the count is printed), 128+N killed by signal N);
# 130 / 143 / 129 interrupted (SIGINT / SIGTERM / SIGHUP).
# Environment: ROS_AUTOMATIC_DISCOVERY_RANGE (default LOCALHOST), ROS_DOMAIN_ID (or
# --domain-id), FASTRTPS_DEFAULT_PROFILES_FILE (yours replaces ours), PPC_RECORDER_ARGS (more
# -p options for the recorder), PPC_NODE_WRAPPER="CMD ARGS" (profiling: each node is started as
# CMD ARGS NAME EXECUTABLE --ros-args ...).
set -uo pipefail

here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
# shellcheck source=env.sh
source "$here/env.sh" || { echo "launch.sh: environment set-up failed" >&2; exit 1; }

cfg="$("$PYTHON" -m axis_runtime.launch_config "$@")"
rc=$?
[ "$rc" = 0 ] || exit "$rc"
if ! grep -q '^LAUNCH_OUT=' <<<"$cfg"; then  # --help
    printf '%s\n' "$cfg"
    exit 0
fi
eval "$cfg"  # KEY=VALUE lines, shell-quoted by launch_config
[ -n "$LAUNCH_DOMAIN_ID" ] && export ROS_DOMAIN_ID="$LAUNCH_DOMAIN_ID"
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export PYTHONUNBUFFERED=1
export AXIS_PARENT_PID=$$  # the nodes end with this script, even if it is SIGKILLed
OUT="$LAUNCH_OUT"
PARAMS="$LAUNCH_PARAMS"

log() { printf 'launch.sh: %s\n' "$*"; }

# Fast DDS announces a participant every 3 s after its first 0.5 s: with localhost-only
# discovery a node started after the recorder did not see it for up to 3 s (measured), and the
# first messages went unrecorded. Unless the user has a profile of their own, the nodes get one
# that announces every 0.25 s (discovery traffic only; on this machine only).
if [ -z "${FASTRTPS_DEFAULT_PROFILES_FILE:-}${FASTDDS_DEFAULT_PROFILES_FILE:-}" ] \
        && [[ "${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}" == rmw_fastrtps* ]]; then
    cat >"$OUT/fastdds.xml" <<'EOF'
<?xml version="1.0" encoding="UTF-8" ?>
<!-- written by scripts/launch.sh: SPDP announcement every 0.25 s instead of 3 s -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="ppc_launch_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement><sec>0</sec><nanosec>250000000</nanosec></leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
</profiles>
EOF
    export FASTRTPS_DEFAULT_PROFILES_FILE="$OUT/fastdds.xml"
fi

# ---------------------------------------------------------------- executables
declare -A EXE=()
USE_ROS2=0
command -v ros2 >/dev/null 2>&1 && USE_ROS2=1
# What `ros2 run PKG EXE` executes: $(get_package_prefix PKG)/lib/PKG/EXE (checked either way).
exes="$("$PYTHON" - <<'EOF'
import os
from ament_index_python.packages import PackageNotFoundError, get_package_prefix
for pkg, exe in (("hydraulic_plant", "plant_node"), ("reference_gen", "reference_node"),
                 ("ppc_controller", "controller_node"), ("axis_runtime", "recorder_node"),
                 ("axis_runtime", "live_bridge"), ("axis_runtime", "composed_node")):
    try:
        path = os.path.join(get_package_prefix(pkg), "lib", pkg, exe)
    except PackageNotFoundError:
        path = ""
    print(f"{pkg}/{exe}={path}")
EOF
)" || { log "ERROR: cannot query the ament index" >&2; exit 1; }
while IFS='=' read -r key path; do
    if [ -z "$path" ] || [ ! -x "$path" ]; then
        log "ERROR: executable ${key/\// } not found (package not built? source scripts/env.sh)" >&2
        exit 1
    fi
    EXE[$key]="$path"
done <<<"$exes"

# ---------------------------------------------------------------- idle CPUs
# --keep-cpus-awake: one SCHED_IDLE busy loop per CPU (chrt -i: any user may), so no CPU halts
# while the graph runs. Each loop checks every few ms that this script is alive, so they end
# with it even when it is SIGKILLed; the EXIT trap ends them at once otherwise.
AWAKE_PIDS=()
stop_awake() {  # end them and wait until they are gone (a SCHED_IDLE loop may wait for a slice)
    [ "${#AWAKE_PIDS[@]}" -gt 0 ] || return 0
    kill -KILL "${AWAKE_PIDS[@]}" 2>/dev/null
    wait "${AWAKE_PIDS[@]}" 2>/dev/null
    AWAKE_PIDS=()
}
if [ "${LAUNCH_KEEP_AWAKE:-0}" = 1 ]; then
    trap stop_awake EXIT
    for _ in $(seq "$(nproc)"); do
        chrt -i 0 sh -c 'while kill -0 "$1" 2>/dev/null; do i=0
            while [ "$i" -lt 5000 ]; do i=$((i + 1)); done; done' ppc-keep-awake "$$" &
        AWAKE_PIDS+=("$!")
    done
    log "keeping $(nproc) CPU(s) awake: SCHED_IDLE busy loops ${AWAKE_PIDS[*]}"
fi

# ---------------------------------------------------------------- process bookkeeping
declare -A PID=() RC=() STOPPED=()
NAMES=()
INTERRUPT=""
trap 'INTERRUPT=INT' INT
trap 'INTERRUPT=TERM' TERM
trap 'INTERRUPT=HUP' HUP  # the terminal closed: stop the nodes like Ctrl-C (they have no tty)

start_node() {  # name pkg exe [args...]
    local name="$1" pkg="$2" exe="$3"
    shift 3
    local logfile="$OUT/$name.log"
    set -m  # own process group: the terminal's Ctrl-C goes to this script only
    local prio=()  # --rt-priority: the graph's nodes (not the recorder / live bridge)
    if [ "$LAUNCH_RT_PRIORITY" != 0 ] && { [ "$pkg" != axis_runtime ] || [ "$exe" = composed_node ]; }; then
        prio=(chrt -f "$LAUNCH_RT_PRIORITY")
    fi
    if [ -n "${PPC_NODE_WRAPPER:-}" ]; then  # e.g. a profiler: WRAPPER NAME EXECUTABLE ARGS..
        $PPC_NODE_WRAPPER "$name" "${EXE[$pkg/$exe]}" "$@" </dev/null >"$logfile" 2>&1 &
    elif [ "${#prio[@]}" -gt 0 ]; then
        "${prio[@]}" "${EXE[$pkg/$exe]}" "$@" </dev/null >"$logfile" 2>&1 &
    elif [ "$USE_ROS2" = 1 ]; then
        ros2 run "$pkg" "$exe" "$@" </dev/null >"$logfile" 2>&1 &
    else
        "${EXE[$pkg/$exe]}" "$@" </dev/null >"$logfile" 2>&1 &
    fi
    PID[$name]=$!
    set +m
    NAMES+=("$name")
    log "started $name (pid ${PID[$name]}) -> $logfile"
}

running() {  # name: true while the process exists and is not a zombie
    local pid="${PID[$1]}" state=""
    [ -n "${RC[$1]:-}" ] && return 1
    if [ -r "/proc/$pid/stat" ]; then
        read -r _ _ state _ <"/proc/$pid/stat" 2>/dev/null || return 1
        [ "$state" != Z ]
    else
        kill -0 "$pid" 2>/dev/null
    fi
}

reap() {  # name: collect the exit status once the process has ended
    local name="$1"
    if [ -z "${RC[$name]:-}" ] && ! running "$name"; then
        wait "${PID[$name]}" 2>/dev/null
        RC[$name]=$?
        return 0
    fi
    return 1
}

describe() {  # exit status -> text
    local rc="$1"
    if [ "$rc" = 4 ]; then
        printf 'stopped on a message of another run (status 4: a foreign publisher, see its log)'
    elif [ "$rc" = 5 ]; then
        printf 'reported an incomplete recording (status 5): %s' \
            "$(grep -o 'lost_total=[0-9]* samples' "$OUT/recorder.log" 2>/dev/null | tail -n 1)"
    elif [ "$rc" -gt 128 ]; then
        printf 'was killed by signal %s (status %s)' "$(kill -l $((rc - 128)) 2>/dev/null || echo $((rc - 128)))" "$rc"
    else
        printf 'exited with status %s' "$rc"
    fi
}

signal_and_wait() {  # seconds signal names...: send, then wait until they are gone
    local secs="$1" sig="$2" name deadline
    shift 2
    for name in "$@"; do  # to the node's process group (it leads it; under `ros2 run` the
        # node is a child of ros2, which does not pass the signal on)
        running "$name" && { kill -s "$sig" -- "-${PID[$name]}" 2>/dev/null \
            || kill -s "$sig" "${PID[$name]}" 2>/dev/null; } && STOPPED[$name]=1
    done
    deadline=$((SECONDS + secs))
    while [ "$SECONDS" -lt "$deadline" ]; do
        local left=0
        for name in "$@"; do
            reap "$name" || { running "$name" && left=1; }
        done
        [ "$left" = 0 ] && return 0
        sleep 0.1
    done
    return 1
}

stop_group() {  # names...: SIGINT, then SIGTERM, then SIGKILL
    local alive=() name
    for name in "$@"; do running "$name" && alive+=("$name"); done
    [ "${#alive[@]}" = 0 ] && return 0
    signal_and_wait 5 INT "${alive[@]}" && return 0
    log "still running after SIGINT: $(running_names "${alive[@]}"): sending SIGTERM"
    signal_and_wait 3 TERM "${alive[@]}" && return 0
    log "still running after SIGTERM: $(running_names "${alive[@]}"): sending SIGKILL"
    signal_and_wait 2 KILL "${alive[@]}"
}

running_names() {  # names...: those still running, comma-separated
    local name out=()
    for name in "$@"; do running "$name" && out+=("$name"); done
    local IFS=,
    echo "${out[*]}"
}

stop_all() {  # the nodes first, the recorder last (SIGINT: it finishes the file)
    local others=() name
    for name in "${NAMES[@]}"; do [ "$name" != recorder ] && others+=("$name"); done
    [ "${#others[@]}" -gt 0 ] && stop_group "${others[@]}"
    [ -n "${PID[recorder]:-}" ] && stop_group recorder
    for name in "${NAMES[@]}"; do reap "$name"; done
}

fail() {  # name rc
    local name="$1" rc="$2"
    log "ERROR: node $name $(describe "$rc"); stopping the others. Last lines of $OUT/$name.log:" >&2
    tail -n 15 "$OUT/$name.log" 2>/dev/null | sed 's/^/    /' >&2
    stop_all
    finish_message
    [ "$rc" = 0 ] && rc=1
    exit "$rc"
}

finish_message() {
    if [ -d "$OUT/run" ]; then
        log "recording: $OUT/run (rosbag2 bag: metadata.yaml, run_0.mcap)"
    fi
    log "parameters: $PARAMS; logs: $OUT/*.log"
}

check_interrupt() {
    [ -z "$INTERRUPT" ] && return 0
    log "$INTERRUPT received: stopping every node (recorder last)"
    stop_all
    finish_message
    case "$INTERRUPT" in
        INT) exit 130 ;;
        HUP) exit 129 ;;
    esac
    exit 143
}

wait_ready() {  # name text what: until the node logs text (30 s); else stop all, exit 1
    local name="$1" text="$2" deadline=$((SECONDS + 30))
    until grep -q "$text" "$OUT/$name.log" 2>/dev/null; do
        check_interrupt
        reap "$name" && fail "$name" "${RC[$name]}"
        [ "$SECONDS" -ge "$deadline" ] && { log "ERROR: $3 did not get ready within 30 s" >&2; stop_all; exit 1; }
        sleep 0.1
    done
}

watch_others() {  # a node other than the plant exiting non-zero is a failure
    local name
    for name in "${NAMES[@]}"; do
        [ "$name" = "$PLANT" ] && continue
        if reap "$name"; then
            if [ "$name" = live_bridge ] && [ -z "${STOPPED[$name]:-}" ]; then
                # the viewer's bridge is optional: the run goes on without it
                STOPPED[$name]=1
                log "WARNING: the live bridge $(describe "${RC[$name]}"); the run goes on without the live view (see $OUT/live_bridge.log)" >&2
                continue
            fi
            [ "${RC[$name]}" != 0 ] && [ -z "${STOPPED[$name]:-}" ] && fail "$name" "${RC[$name]}"
        fi
    done
    return 0
}

# ---------------------------------------------------------------- the run
ROS=(--ros-args -r "__ns:=$LAUNCH_NAMESPACE" --params-file "$PARAMS")
log "run $LAUNCH_RUN_ID: $LAUNCH_LABELS, ${LAUNCH_DURATION} s ($LAUNCH_SAMPLES samples), ROS_DOMAIN_ID=${ROS_DOMAIN_ID:-0}, discovery ${ROS_AUTOMATIC_DISCOVERY_RANGE} -> $OUT"
START=$SECONDS
if [ -n "$LAUNCH_LIVE" ]; then  # first: a busy port fails before anything else starts
    start_node live_bridge axis_runtime live_bridge --ros-args -r "__ns:=$LAUNCH_NAMESPACE" \
        -p "port:=$LAUNCH_LIVE"
    wait_ready live_bridge "live view on ws://" "the live bridge"
    log "$(grep -o 'live view on ws://[0-9.:]*' "$OUT/live_bridge.log" | head -n 1): open it in Foxglove (Open connection > Foxglove WebSocket)"
fi
if [ "$LAUNCH_RECORD" = 1 ]; then
    # The recorder's queue_depth default (20000) is sized for this: with 1000 (0.36 s at 1.4x
    # real time) its reader history overflowed while it was starved on the shared cores (379
    # states lost in 1 of 3 10 s runs). PPC_RECORDER_ARGS adds -p options.
    start_node recorder axis_runtime recorder_node "${ROS[@]}" \
        -p "output_path:=$OUT/run" -p "run_config:=$PARAMS" -p "run_id:='$LAUNCH_RUN_ID'" \
        ${PPC_RECORDER_ARGS:-}
    wait_ready recorder "recording " "the recorder"
fi
PLANT=hydraulic_plant  # the process whose end is the run's end (and whose log has the summary)
if [ "$LAUNCH_COMPOSE" = 1 ]; then  # the three nodes in one process (axis_runtime.composed)
    PLANT=composed_node
    start_node composed_node axis_runtime composed_node "${ROS[@]}"
else
    start_node reference_gen reference_gen reference_node "${ROS[@]}"
    start_node ppc_controller ppc_controller controller_node "${ROS[@]}"
    start_node hydraulic_plant hydraulic_plant plant_node "${ROS[@]}"
fi

PLANT_DONE=""
until [ -n "$PLANT_DONE" ]; do
    check_interrupt
    watch_others
    if reap "$PLANT"; then
        [ "${RC[$PLANT]}" != 0 ] && fail "$PLANT" "${RC[$PLANT]}"
        PLANT_DONE=1
    else
        sleep 0.2
    fi
done

# the plant finished: the others stop on its final status
deadline=$((SECONDS + 15))
while :; do
    check_interrupt
    watch_others
    left=0
    for name in "${NAMES[@]}"; do [ "$name" != live_bridge ] && running "$name" && left=1; done
    [ "$left" = 0 ] && break
    if [ "$SECONDS" -ge "$deadline" ]; then
        log "nodes still running 15 s after the plant finished: stopping them"
        stop_all
        break
    fi
    sleep 0.2
done
[ -n "${PID[live_bridge]:-}" ] && stop_group live_bridge  # the viewer's bridge ends with the run
for name in "${NAMES[@]}"; do
    # a node this script stopped may exit non-zero, except the recorder: its status says
    # whether the file is finished and complete (5: samples lost, 4: foreign messages)
    if [ "${RC[$name]:-0}" != 0 ] && { [ -z "${STOPPED[$name]:-}" ] || [ "$name" = recorder ]; }; then
        fail "$name" "${RC[$name]}"
    fi
done

summary="$(grep -o 'run finished: .*' "$OUT/$PLANT.log" | tail -n 1)"
read_field() { sed -n "s/.* $1=\([^ ]*\).*/\1/p" <<<" ${summary#run finished: }"; }
samples="$(read_field samples)"
wall="$(read_field wall)"
ratio="$(read_field realtime_ratio)"
extra=""
if [ "$LAUNCH_MODE" = realtime ]; then
    extra=", late commands $(read_field late), period p50 $(read_field period_p50) ms p99 $(read_field period_p99) ms max $(read_field period_max) ms"
fi
log "done: $LAUNCH_LABELS: ${samples:-?} samples in ${wall:-?} s wall (${ratio:-?}x real time)${extra}; $((SECONDS - START)) s in all"
finish_message
exit 0
