#!/usr/bin/env bash
# Build PX4 SITL with the SIH simulator (px4_sitl_default), out of this repository.
#
#   bash scripts/build_px4_sitl.sh SRC_DIR BUILD_DIR
#
# SRC_DIR   a PX4-Autopilot checkout; made if it does not exist, cloned from $PX4_REPO
#           (default the upstream repository) at $PX4_REF (default its HEAD), docs left out.
# BUILD_DIR the CMake build directory; the binary ends up in BUILD_DIR/bin/px4 and the
#           start-up files in BUILD_DIR/etc (give both to `mpc-landing run --profile
#           px4_sitl --px4-build BUILD_DIR`).
#
# Idempotent: every step checks what is already there (a cloned source, a submodule at its
# recorded commit, the board trims, the Python venv) and the build itself is incremental.
#
# Environment (all optional):
#   PX4_REPO, PX4_REF       where the PX4 sources come from
#   PX4_SUB_MAVLINK, PX4_SUB_PYMAVLINK, PX4_SUB_LIBEVENTS, PX4_SUB_GPSDRIVERS,
#   PX4_SUB_HEATSHRINK      a git URL or local git dir per submodule (default: the URL in
#                           .gitmodules); each is checked out at the commit the superproject
#                           records (`git ls-tree HEAD <path>`)
#   PX4_VENV                the Python venv for PX4's build scripts (default dirname(SRC)/venv)
#   PX4_JOBS                parallel compile jobs (default: nproc)
#   PX4_NO_APT=1            skip the apt-get install of the Debian build deps
set -euo pipefail

if [ $# -ne 2 ]; then
    echo "usage: $0 SRC_DIR BUILD_DIR" >&2
    exit 2
fi
SRC=$(realpath -m "$1")
BUILD=$(realpath -m "$2")
PX4_REPO=${PX4_REPO:-https://github.com/PX4/PX4-Autopilot.git}
PX4_VENV=${PX4_VENV:-$(dirname "$SRC")/venv}
JOBS=${PX4_JOBS:-$(nproc)}
GIT="git -c protocol.file.allow=always -c advice.detachedHead=false"

log() { echo "[build_px4_sitl] $*"; }

# 1. Debian build deps ------------------------------------------------------------------
if [ "${PX4_NO_APT:-0}" != 1 ]; then
    missing=""
    for pkg in cmake ninja-build g++ make git python3-venv; do
        dpkg -s "$pkg" >/dev/null 2>&1 || missing="$missing $pkg"
    done
    if [ -n "$missing" ]; then
        log "apt-get install$missing"
        apt-get update -q && apt-get install -y -q $missing
    fi
fi

# 2. PX4 sources (sparse: no docs, a few large doc assets may be missing upstream) ---------
if [ ! -e "$SRC/.git" ]; then
    log "cloning $PX4_REPO into $SRC"
    $GIT clone --no-checkout "$PX4_REPO" "$SRC"
    $GIT -C "$SRC" sparse-checkout set --no-cone '/*' '!/docs/'
    $GIT -C "$SRC" checkout "${PX4_REF:-HEAD}"
fi

# PX4's CMake takes its version from `git describe --tags`; a snapshot without tags gets a
# local one (lightweight, only in SRC_DIR).
if ! $GIT -C "$SRC" describe --tags >/dev/null 2>&1; then
    log "no tags in $SRC: tagging HEAD v1.17.0-dev locally for PX4's version string"
    $GIT -C "$SRC" tag v1.17.0-dev HEAD
fi

# 3. The four submodules SITL/SIH needs, at the recorded commits ---------------------------
submodule() {  # path env_var_value
    local path=$1 url=$2 commit
    commit=$($GIT -C "$SRC" ls-tree HEAD "$path" | awk '{print $3}')
    [ -n "$commit" ] || { log "no submodule $path recorded in $SRC"; exit 1; }
    if [ -e "$SRC/$path/.git" ] && \
       [ "$($GIT -C "$SRC/$path" rev-parse HEAD 2>/dev/null)" = "$commit" ]; then
        return 0
    fi
    log "submodule $path at $commit from $url"
    rm -rf "${SRC:?}/$path"
    $GIT clone --no-checkout "$url" "$SRC/$path"
    $GIT -C "$SRC/$path" checkout "$commit"
}
gm_url() { $GIT -C "$SRC" config -f .gitmodules "submodule.$1.url"; }
submodule src/modules/mavlink/mavlink \
    "${PX4_SUB_MAVLINK:-$(gm_url src/modules/mavlink/mavlink)}"
# pymavlink is a submodule of mavlink (PX4's MAVLink headers are generated with it)
if [ ! -e "$SRC/src/modules/mavlink/mavlink/pymavlink/.git" ] || \
   [ "$($GIT -C "$SRC/src/modules/mavlink/mavlink/pymavlink" rev-parse HEAD 2>/dev/null)" != \
     "$($GIT -C "$SRC/src/modules/mavlink/mavlink" ls-tree HEAD pymavlink | awk '{print $3}')" ]
then
    pm_commit=$($GIT -C "$SRC/src/modules/mavlink/mavlink" ls-tree HEAD pymavlink | awk '{print $3}')
    pm_url=${PX4_SUB_PYMAVLINK:-$($GIT -C "$SRC/src/modules/mavlink/mavlink" \
        config -f .gitmodules submodule.pymavlink.url)}
    log "submodule mavlink/pymavlink at $pm_commit from $pm_url"
    rm -rf "$SRC/src/modules/mavlink/mavlink/pymavlink"
    $GIT clone --no-checkout "$pm_url" "$SRC/src/modules/mavlink/mavlink/pymavlink"
    $GIT -C "$SRC/src/modules/mavlink/mavlink/pymavlink" checkout "$pm_commit"
fi
submodule src/lib/events/libevents \
    "${PX4_SUB_LIBEVENTS:-$(gm_url src/lib/events/libevents)}"
submodule src/drivers/gps/devices \
    "${PX4_SUB_GPSDRIVERS:-$(gm_url src/drivers/gps/devices)}"
submodule src/lib/heatshrink/heatshrink \
    "${PX4_SUB_HEATSHRINK:-$(gm_url src/lib/heatshrink/heatshrink)}"

# 4. Board trims: off what needs other submodules (uXRCE-DDS client, Gazebo) or only costs
#    compile time (gyro FFT, fixed-wing, VTOL, rover, UUV, airship, examples). replay stays
#    on: rcS ends with `replay trystart`.
BOARD="$SRC/boards/px4/sitl/default.px4board"
for key in MODULES_UXRCE_DDS_CLIENT MODULES_GYRO_FFT \
           MODULES_SIMULATION_GZ_MSGS MODULES_SIMULATION_GZ_BRIDGE MODULES_SIMULATION_GZ_PLUGINS \
           MODULES_FW_ATT_CONTROL MODULES_FW_AUTOTUNE_ATTITUDE_CONTROL MODULES_FW_MODE_MANAGER \
           MODULES_FW_LATERAL_LONGITUDINAL_CONTROL MODULES_FW_RATE_CONTROL FIGURE_OF_EIGHT \
           MODULES_VTOL_ATT_CONTROL MODE_NAVIGATOR_VTOL_TAKEOFF MODULES_AIRSHIP_ATT_CONTROL \
           MODULES_ROVER_ACKERMANN MODULES_ROVER_DIFFERENTIAL MODULES_ROVER_MECANUM \
           MODULES_UUV_ATT_CONTROL MODULES_UUV_POS_CONTROL MODULES_AIRSPEED_SELECTOR \
           EXAMPLES_DYN_HELLO EXAMPLES_FAKE_GPS EXAMPLES_FAKE_IMU EXAMPLES_FAKE_MAGNETOMETER \
           EXAMPLES_HELLO EXAMPLES_PX4_MAVLINK_DEBUG EXAMPLES_PX4_SIMPLE_APP EXAMPLES_WORK_ITEM
do
    sed -i "s/^CONFIG_${key}=y$/CONFIG_${key}=n/" "$BOARD"
done

# 5. PX4's Python build deps, in their own venv -----------------------------------------
if ! "$PX4_VENV/bin/python" -c 'import jinja2, em, yaml, jsonschema, kconfiglib, genmsg, \
        packaging, future, numpy, lxml' 2>/dev/null; then
    log "python venv $PX4_VENV"
    python3 -m venv "$PX4_VENV"
    "$PX4_VENV/bin/pip" install -q jinja2 empy==3.3.4 pyyaml jsonschema kconfiglib \
        pyros-genmsg packaging future numpy lxml
fi
export PATH="$PX4_VENV/bin:$PATH"
export GIT_SUBMODULES_ARE_EVIL=1   # the submodules are placed above; PX4 must not update them

# 6. Configure and build (what `make px4_sitl_default` does, into BUILD_DIR) --------------
if [ ! -f "$BUILD/build.ninja" ]; then
    log "cmake configure into $BUILD"
    cmake -S "$SRC" -B "$BUILD" -G Ninja -DCONFIG=px4_sitl_default \
        -DPython3_EXECUTABLE="$PX4_VENV/bin/python" -DPYTHON_EXECUTABLE="$PX4_VENV/bin/python"
fi
log "ninja -j$JOBS in $BUILD"
ninja -C "$BUILD" -j "$JOBS"
test -x "$BUILD/bin/px4" && test -d "$BUILD/etc"
log "done: $BUILD/bin/px4 and $BUILD/etc"
