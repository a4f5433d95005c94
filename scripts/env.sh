# shellcheck shell=bash
# Project environment. SOURCE this file (bash), do not run it:
#
#     source scripts/env.sh
#
# It exports REPO_ROOT, PYTHON (the interpreter to use) and ROS_AUTOMATIC_DISCOVERY_RANGE
# (LOCALHOST unless already set), provides ROS 2 Jazzy, builds the workspace with colcon into
# <repo>/build, <repo>/install (logs in <repo>/log) and sources <repo>/install/setup.bash, so
# that `ament_index_python.get_package_prefix()` finds the packages of src/, exactly as after `source install/setup.bash` in a normal ROS 2 workspace.
#
# Where ROS 2 comes from:
#   * a sourced system ROS 2 Jazzy (ROS_DISTRO=jazzy and `python3 -c 'import rclpy'` works):
#     that python3 is used; the few Python extras it lacks (mcap, mcap-ros2-support,
#     matplotlib, pytest, ...) go into <repo>/.venv made with --system-site-packages.
#   * otherwise: <repo>/.venv made with `python3.11 -m venv`, holding the ROS 2 Jazzy binary
#     wheels and everything else, pinned in requirements.txt (+ requirements-lock.txt).
#
# Fast when already set up: pip runs only when the requirements files change (a hash is kept
# in .venv/.ppc-env-stamp), colcon only when package metadata, the package set or the config
# file list change (hash in install/.ppc-build-stamp; --symlink-install makes edits to Python
# modules and config files visible without a rebuild). PPC_ENV_FORCE_BUILD=1 forces a build.
# Sourced again where it was set up (a command run from a shell that sourced it: the exported
# _PPC_ENV_READY mark matches) it checks the mark and returns.
# On an error it prints a message and returns non-zero; it never exits the calling shell and
# leaves the caller's shell options (set -e/-u) as they were.

_ppc_env_log() { printf 'env.sh: %s\n' "$*" >&2; }

_ppc_env_hash() { sha256sum | cut -d' ' -f1; }

# Python modules the project needs at run and test time -> pip requirement name.
_PPC_ENV_MODULES="numpy:numpy yaml:PyYAML mcap:mcap mcap_ros2:mcap-ros2-support matplotlib:matplotlib pytest:pytest xdist:pytest-xdist hypothesis:hypothesis colcon_core:colcon-common-extensions tqdm:tqdm foxglove:foxglove-sdk websockets:websockets rosbags:rosbags numba:numba dask:dask distributed:distributed"

# Pinned requirement line ("name==version") of $1 in requirements.txt.
_ppc_env_pin() {
    local name="$1" line
    line="$(grep -i -E "^${name}==" "$REPO_ROOT/requirements.txt" | head -n 1 | sed 's/[[:space:]]*#.*$//')"
    printf '%s\n' "${line:-$name}"
}

_ppc_env_pip_install() {  # args: pip arguments. Output goes to .venv/pip-install.log.
    local log="$REPO_ROOT/.venv/pip-install.log"
    if ! "$REPO_ROOT/.venv/bin/python" -m pip install --disable-pip-version-check --no-input \
            "$@" >"$log" 2>&1; then
        _ppc_env_log "ERROR: pip install failed; last lines of $log:"
        grep -v "is ignored: it is neither a file nor a directory" "$log" | tail -n 25 >&2
        return 1
    fi
}

_ppc_env_make_venv() {  # args: base python, extra venv options
    local base="$1"; shift
    local venv="$REPO_ROOT/.venv"
    if [ -e "$venv" ]; then
        _ppc_env_log "removing $venv (made for another set-up or broken)"
        rm -rf -- "$venv"
    fi
    _ppc_env_log "creating $venv with $base ($("$base" --version 2>&1)${*:+, $*})"
    if ! "$base" -m venv "$@" "$venv" >&2; then
        _ppc_env_log "ERROR: '$base -m venv $* $venv' failed (Debian/Ubuntu: apt-get install python3-venv)"
        rm -rf -- "$venv"
        return 1
    fi
}

_ppc_env_setup_system() {  # system ROS 2 Jazzy is sourced; $1 = its python3
    local syspy="$1" venv="$REPO_ROOT/.venv" missing="" pkg py
    py="$syspy"
    if [ -x "$venv/bin/python" ] && [ "$(cat "$venv/.ppc-env-mode" 2>/dev/null)" = "system:$syspy" ] \
            && "$venv/bin/python" -c '' >/dev/null 2>&1; then
        py="$venv/bin/python"
    fi
    for pkg in $("$py" -c '
import importlib.util, sys
for spec in sys.argv[1:]:
    mod, pkg = spec.split(":")
    if importlib.util.find_spec(mod) is None:
        print(pkg)' $_PPC_ENV_MODULES); do
        missing="$missing $(_ppc_env_pin "$pkg")"
    done
    if [ -z "$missing" ]; then
        PYTHON="$py"
        return 0
    fi
    if [ "$py" = "$syspy" ]; then
        _ppc_env_make_venv "$syspy" --system-site-packages || return 1
        printf '%s\n' "system:$syspy" >"$venv/.ppc-env-mode"
    fi
    _ppc_env_log "installing into $venv (system ROS 2 Jazzy + extras):$missing"
    # shellcheck disable=SC2086  # word splitting of the list is intended
    _ppc_env_pip_install $missing || return 1
    PYTHON="$venv/bin/python"
}

_ppc_env_setup_wheels() {  # no system ROS 2 Jazzy: ROS wheels in a python3.11 venv
    local venv="$REPO_ROOT/.venv" base want have ldp
    want="wheels:$(cat "$REPO_ROOT/requirements.txt" "$REPO_ROOT/requirements-lock.txt" | _ppc_env_hash)"
    have="$(cat "$venv/.ppc-env-stamp" 2>/dev/null)"
    if [ "$want" != "$have" ] || ! "$venv/bin/python" -c '' >/dev/null 2>&1; then
        if [ "$(cat "$venv/.ppc-env-mode" 2>/dev/null)" != "wheels" ] \
                || ! "$venv/bin/python" -c '' >/dev/null 2>&1; then
            base="$(command -v python3.11)"
            if [ -z "$base" ]; then
                _ppc_env_log "ERROR: python3.11 not found. The ROS 2 Jazzy wheels need CPython" \
                    "3.11: install python3.11 (with its venv module), or source a system ROS 2 Jazzy."
                return 1
            fi
            _ppc_env_make_venv "$base" || return 1
            printf 'wheels\n' >"$venv/.ppc-env-mode"
        fi
        rm -f -- "$venv/.ppc-env-stamp"
        _ppc_env_log "installing pinned requirements into $venv (about half a minute into a new venv)"
        _ppc_env_pip_install -r "$REPO_ROOT/requirements.txt" -c "$REPO_ROOT/requirements-lock.txt" \
            || return 1
        if ! "$venv/bin/python" -c 'import rclpy, std_msgs.msg, rosgraph_msgs.msg, rcl_interfaces.msg' \
                >>"$venv/pip-install.log" 2>&1; then
            _ppc_env_log "ERROR: the ROS 2 wheels installed but 'import rclpy' fails; see $venv/pip-install.log"
            tail -n 5 "$venv/pip-install.log" >&2
            return 1
        fi
        printf '%s\n' "$want" >"$venv/.ppc-env-stamp"
    fi
    PYTHON="$venv/bin/python"
    # The wheels' bootstrapper (ros_wheels_bootstrapper.pth) re-executes every interpreter once
    # to put the ROS libraries on LD_LIBRARY_PATH. Export the result and its guard so that the
    # processes started from here skip that second start-up.
    ldp="$(env -u _ROS_WHEELS_BOOTSTRAP_COMPLETE "$PYTHON" -c \
        'import os; print(os.environ.get("LD_LIBRARY_PATH", ""))' 2>/dev/null)"
    if [ -n "$ldp" ]; then
        export LD_LIBRARY_PATH="$ldp"
        export _ROS_WHEELS_BOOTSTRAP_COMPLETE=1
    fi
}

# What a rebuild depends on (with --symlink-install, module and config edits need none).
_ppc_env_build_inputs() {
    local d
    printf 'python=%s\n' "$PYTHON"
    for d in "$REPO_ROOT"/src/*/; do
        [ -f "$d/package.xml" ] || continue
        printf '== %s\n' "$d"
        cat "$d/package.xml" "$d/setup.py" "$d/setup.cfg" 2>/dev/null
        ls -1 "$d/resource" 2>/dev/null
        [ -d "$REPO_ROOT/build/$(basename "$d")" ] || printf 'not built: %s\n' "$d"
    done
    # the config files src/axis_runtime/setup.py installs (a new one needs a build)
    ls -1 "$REPO_ROOT"/config/*.yaml "$REPO_ROOT"/config/*.json "$REPO_ROOT"/config/*.xml \
        "$REPO_ROOT"/config/*.urdf 2>/dev/null
    return 0
}

# What the whole set-up depends on: the same mark where it was done already (the shell or script
# that sourced this file before) means there is nothing to do.
_ppc_env_mark() {
    printf '%s|%s|%s|' "$REPO_ROOT" "${ROS_DISTRO:-}" "${PYTHON:-}"
    cat "$REPO_ROOT/requirements.txt" "$REPO_ROOT/requirements-lock.txt" "$REPO_ROOT/.venv/.ppc-env-stamp" \
        "$REPO_ROOT/install/.ppc-build-stamp" 2>/dev/null | _ppc_env_hash
    _ppc_env_build_inputs | _ppc_env_hash
}

_ppc_env_build() {
    local want have start log="$REPO_ROOT/log/env-colcon-build.log"
    want="$(_ppc_env_build_inputs | _ppc_env_hash)"
    have="$(cat "$REPO_ROOT/install/.ppc-build-stamp" 2>/dev/null)"
    if [ "$want" = "$have" ] && [ -f "$REPO_ROOT/install/setup.bash" ] \
            && [ "${PPC_ENV_FORCE_BUILD:-0}" != 1 ]; then
        return 0
    fi
    if ! "$PYTHON" -c 'import colcon_core' >/dev/null 2>&1; then
        _ppc_env_log "ERROR: colcon is not importable by $PYTHON (pip install colcon-common-extensions)"
        return 1
    fi
    mkdir -p "$REPO_ROOT/log"
    start=$SECONDS
    # Run colcon with $PYTHON so that the executables' shebangs name that interpreter.
    if ! (cd "$REPO_ROOT" && "$PYTHON" -c \
            'import sys; from colcon_core.command import main; sys.argv[0] = "colcon"; sys.exit(main())' \
            --log-base "$REPO_ROOT/log" build --symlink-install \
            --base-paths "$REPO_ROOT/src" \
            --build-base "$REPO_ROOT/build" --install-base "$REPO_ROOT/install" \
            ) >"$log" 2>&1; then
        _ppc_env_log "ERROR: colcon build failed; last lines of $log (details under $REPO_ROOT/log/latest_build):"
        tail -n 30 "$log" >&2
        rm -f -- "$REPO_ROOT/install/.ppc-build-stamp"
        return 1
    fi
    # Byte-compile the packages' modules (--symlink-install installs none): where
    # PYTHONDONTWRITEBYTECODE is set no process writes them, and every process would compile
    # each module it imports again (about 0.5 s of CPU per launch.sh run, measured)
    "$PYTHON" -m compileall -q -j 0 "$REPO_ROOT/src" >/dev/null 2>&1 \
        || _ppc_env_log "warning: byte-compiling $REPO_ROOT/src failed (the modules still load)"
    # Stamp what was built (recomputed: build/<pkg> exists now).
    _ppc_env_build_inputs | _ppc_env_hash >"$REPO_ROOT/install/.ppc-build-stamp"
    _ppc_env_log "colcon build done in $((SECONDS - start)) s ($(grep -c '^Finished' "$log") packages)"
}

_ppc_env_main() {
    local here syspy lockfd="" rc=0 opts

    if [ -z "${BASH_VERSION:-}" ]; then
        echo "env.sh: needs bash" >&2
        return 1
    fi
    here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)" || return 1
    REPO_ROOT="$(cd "$here/.." && pwd)" || return 1
    export REPO_ROOT
    export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
    # Sourced again below a shell or script that set it up (its exports inherited): about
    # 0.3 s of interpreter starts saved per command when nothing changed since
    if [ -n "${_PPC_ENV_READY:-}" ] && [ -x "${PYTHON:-}" ] \
            && [ "$_PPC_ENV_READY" = "$(_ppc_env_mark)" ]; then
        return 0
    fi

    # One set-up at a time (scripts may source this concurrently).
    mkdir -p "$REPO_ROOT/log"
    if command -v flock >/dev/null 2>&1; then
        exec {lockfd}>"$REPO_ROOT/log/.env.lock"
        if ! flock -w 900 "$lockfd"; then
            _ppc_env_log "ERROR: could not lock $REPO_ROOT/log/.env.lock (another set-up running?)"
            exec {lockfd}>&-
            return 1
        fi
    fi

    syspy=""
    if [ "${ROS_DISTRO:-}" = "jazzy" ] && command -v python3 >/dev/null 2>&1 \
            && python3 -c 'import rclpy' >/dev/null 2>&1; then
        # The base interpreter: after a first `source`, python3 on PATH is .venv's own.
        syspy="$(python3 -c 'import os, sys
print(os.path.realpath(sys._base_executable if sys.prefix != sys.base_prefix else sys.executable))' \
            2>/dev/null)"
        [ -n "$syspy" ] || syspy="$(command -v python3)"
    elif [ -n "${ROS_DISTRO:-}" ]; then
        _ppc_env_log "warning: ROS_DISTRO=$ROS_DISTRO is sourced but is not a usable Jazzy;" \
            "using the ROS 2 Jazzy wheels in .venv (a mixed environment may misbehave)"
    fi

    if [ -n "$syspy" ]; then
        _ppc_env_setup_system "$syspy" || rc=$?
    else
        _ppc_env_setup_wheels || rc=$?
    fi
    if [ "$rc" = 0 ]; then
        export PYTHON
        if [ "$PYTHON" = "$REPO_ROOT/.venv/bin/python" ]; then
            export VIRTUAL_ENV="$REPO_ROOT/.venv"
            case ":$PATH:" in
                *":$VIRTUAL_ENV/bin:"*) ;;
                *) export PATH="$VIRTUAL_ENV/bin:$PATH" ;;
            esac
        fi
        _ppc_env_build || rc=$?
    fi
    if [ -n "$lockfd" ]; then
        exec {lockfd}>&-
    fi
    [ "$rc" = 0 ] || return "$rc"

    # colcon's setup scripts are not nounset-clean; source them with -u off, then restore.
    opts="$-"
    set +u
    # shellcheck disable=SC1091
    source "$REPO_ROOT/install/setup.bash" || rc=$?
    case "$opts" in *u*) set -u ;; esac
    if [ "$rc" != 0 ]; then
        _ppc_env_log "ERROR: sourcing $REPO_ROOT/install/setup.bash failed"
        return "$rc"
    fi
    _PPC_ENV_READY="$(_ppc_env_mark)"
    export _PPC_ENV_READY
    return 0
}

if [ "${BASH_SOURCE[0]}" = "${0}" ]; then
    echo "env.sh: source this file instead of running it:  source ${0}" >&2
    exit 2
fi

_ppc_env_rc=0
_ppc_env_main "$@" || _ppc_env_rc=$?
unset -f _ppc_env_log _ppc_env_hash _ppc_env_pin _ppc_env_pip_install _ppc_env_make_venv \
    _ppc_env_setup_system _ppc_env_setup_wheels _ppc_env_build_inputs _ppc_env_mark _ppc_env_build \
    _ppc_env_main
unset _PPC_ENV_MODULES
eval "unset _ppc_env_rc; return $_ppc_env_rc"
