#!/usr/bin/env bash
# Start N PX4 SIH (software-in-the-loop, no Gazebo) instances, each with its own home, and stop
# exactly those processes on exit (Ctrl-C, SIGTERM, or when one of them dies).
#
#   PX4_BUILD_DIR=~/PX4-Autopilot/build/px4_sitl_default deploy/px4-sitl-fleet.sh 3 [-c CONFIG | --plan PLAN.json]
#
# Instance i: MAV_SYS_ID i+1, sends its API/offboard link to 127.0.0.1:14540+i (what
# deploy/px4-sitl.yaml connects to). Homes (PX4_HOME_LAT/LON/ALT) are the launch points of the
# plan or config (deploy/px4_sitl_homes.py prints them), so the preflight's home check passes.
# Logs and per-instance working directories go to $PX4_SITL_RUN_DIR (default: a new temp dir).
# Environment overrides: PX4_SIM_MODEL (sihsim_quadx), PX4_SYS_AUTOSTART (10040),
# PX4_SIM_SPEED_FACTOR, PYTHON (the repo's .venv python).
set -euo pipefail

usage() { echo "usage: PX4_BUILD_DIR=... $0 N [-c CONFIG | --plan PLAN.json]" >&2; exit 2; }
[ $# -ge 1 ] || usage
N=$1; shift
[[ "$N" =~ ^[1-9]$ ]] || { echo "$0: N must be 1 to 9, got '$N'" >&2; exit 2; }
: "${PX4_BUILD_DIR:?set PX4_BUILD_DIR to a PX4 SITL build directory (…/build/px4_sitl_default)}"
PX4_BIN="$PX4_BUILD_DIR/bin/px4"
[ -x "$PX4_BIN" ] || { echo "$0: no px4 binary at $PX4_BIN" >&2; exit 2; }
[ -d "$PX4_BUILD_DIR/etc" ] || { echo "$0: no $PX4_BUILD_DIR/etc (ROMFS)" >&2; exit 2; }

HERE=$(cd "$(dirname "$0")" && pwd)
REPO=$(dirname "$HERE")
PY=${PYTHON:-$REPO/.venv/bin/python}
RUN_DIR=${PX4_SITL_RUN_DIR:-$(mktemp -d -t reconfleet-sitl.XXXXXX)}
mkdir -p "$RUN_DIR"

HOMES=$("$PY" "$HERE/px4_sitl_homes.py" -n "$N" "$@")

# PX4's startup scripts call the px4-* module clients (links to px4 beside it). A copy that
# turned those links into small text files (shared/px4-sih) fails with "px4-param: Permission
# denied" / "no autostart file found": run from a shadow build of symlinks instead.
if [ -e "$PX4_BUILD_DIR/bin/px4-param" ] && [ ! -x "$PX4_BUILD_DIR/bin/px4-param" ]; then
    SHADOW="$RUN_DIR/px4-build"
    mkdir -p "$SHADOW/bin"
    ln -sfn "$(cd "$PX4_BUILD_DIR" && pwd)/etc" "$SHADOW/etc"
    ln -sf "$(cd "$PX4_BUILD_DIR/bin" && pwd)/px4" "$SHADOW/bin/px4"
    for c in "$PX4_BUILD_DIR"/bin/px4-*; do
        name=$(basename "$c")
        if [ -x "$c" ]; then ln -sf "$(cd "$(dirname "$c")" && pwd)/$name" "$SHADOW/bin/$name"
        else ln -sf px4 "$SHADOW/bin/$name"; fi
    done
    PX4_BUILD_DIR="$SHADOW"; PX4_BIN="$SHADOW/bin/px4"
fi

PIDS=()
cleanup() {
    trap - EXIT INT TERM
    for pid in "${PIDS[@]}"; do
        kill -TERM "$pid" 2>/dev/null || true
    done
    for pid in "${PIDS[@]}"; do
        for _ in $(seq 50); do kill -0 "$pid" 2>/dev/null || break; sleep 0.1; done
        kill -KILL "$pid" 2>/dev/null || true
        wait "$pid" 2>/dev/null || true
    done
    echo "px4-sitl-fleet: stopped ${#PIDS[@]} PX4 instances (pids ${PIDS[*]:-none})" >&2
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

while read -r idx sysid lat lon alt; do
    wd="$RUN_DIR/instance_$idx"
    mkdir -p "$wd"
    (
        cd "$wd"
        export PX4_SIM_MODEL="${PX4_SIM_MODEL:-sihsim_quadx}"
        export PX4_SIMULATOR=sihsim
        export PX4_SYS_AUTOSTART="${PX4_SYS_AUTOSTART:-10040}"
        export PX4_HOME_LAT="$lat" PX4_HOME_LON="$lon" PX4_HOME_ALT="$alt"
        exec "$PX4_BIN" -i "$idx" -d "$PX4_BUILD_DIR/etc" >out.log 2>err.log
    ) &
    PIDS+=("$!")
    echo "px4-sitl-fleet: instance $idx (sysid $sysid) pid $! home $lat $lon $alt -> udp 127.0.0.1:$((14540 + idx)), logs $wd" >&2
done <<< "$HOMES"
# written whole, then renamed: a reader never sees the file created but not yet written
echo "${PIDS[*]}" > "$RUN_DIR/pids.tmp" && mv -f "$RUN_DIR/pids.tmp" "$RUN_DIR/pids"

# Run until stopped, or until one instance exits (then stop the others).
wait -n "${PIDS[@]}" || true
echo "px4-sitl-fleet: an instance exited; stopping the others" >&2
