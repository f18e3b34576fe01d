#!/usr/bin/env bash
# Set up limb-bcg on this machine, idempotently:
#   1. .venv (Python 3.11) with the pinned ROS 2 Jazzy wheels and Python dependencies;
#   2. the bcg_msgs interface package (ros_ws/src/bcg_msgs) built with cmake into the venv;
#   3. this project installed editable (the `bcg` command).
# Each step is skipped when its inputs have not changed since it last succeeded (stamps in
# .venv/.limb-bcg/), so a re-run with nothing changed takes a second or two.
# Usage: scripts/setup.sh [--force]
set -euo pipefail

root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="$root/.venv"
stamps="$venv/.limb-bcg"
py="${PYTHON:-python3.11}"
force=0
[[ "${1:-}" == "--force" ]] && force=1

die() { echo "setup: $*" >&2; exit 1; }

# --- prerequisites: one line each saying what to install -------------------------------
if ! command -v "$py" >/dev/null 2>&1; then
  if command -v python3 >/dev/null 2>&1 && [[ "$(python3 -c 'import sys; print("%d.%d" % sys.version_info[:2])')" == "3.11" ]]; then
    py=python3
  else
    die "Python 3.11 not found: install python3.11 (the ROS 2 Jazzy wheels are built for CPython 3.11), or set PYTHON=/path/to/python3.11"
  fi
fi
command -v cmake >/dev/null 2>&1 || die "cmake not found: install cmake >= 3.8 (e.g. apt-get install cmake) to build the bcg_msgs interfaces"
command -v cc >/dev/null 2>&1 || command -v gcc >/dev/null 2>&1 || die "no C compiler found: install gcc and g++ (e.g. apt-get install build-essential) to build the bcg_msgs interfaces"
command -v c++ >/dev/null 2>&1 || command -v g++ >/dev/null 2>&1 || die "no C++ compiler found: install g++ (e.g. apt-get install g++) to build the bcg_msgs interfaces"

hash_of() { cat "$@" | sha256sum | cut -c1-16; }
fresh() { [[ $force == 0 && -f "$stamps/$1" && "$(cat "$stamps/$1")" == "$2" ]]; }
stamp() { mkdir -p "$stamps"; echo "$2" > "$stamps/$1"; }

# --- 1. venv and Python packages --------------------------------------------------------
if [[ ! -x "$venv/bin/python" ]]; then
  echo "setup: creating $venv"
  "$py" -m venv "$venv"
fi
deps_hash="$(hash_of "$root/requirements.txt" "$root/constraints.txt")"
if ! fresh deps "$deps_hash"; then
  echo "setup: installing pinned packages (ROS 2 Jazzy wheels, numpy, scipy, mcap, rosbags, ...)"
  "$venv/bin/python" -m pip install --disable-pip-version-check -q \
      -r "$root/requirements.txt" -c "$root/constraints.txt"
  stamp deps "$deps_hash"
  rm -f "$stamps/msgs"   # the interface build links against these packages
fi

# --- 2. bcg_msgs interfaces -------------------------------------------------------------
msgs_src="$root/ros_ws/src/bcg_msgs"
msgs_hash="$(hash_of "$msgs_src"/CMakeLists.txt "$msgs_src"/package.xml "$msgs_src"/msg/*.msg)"
if ! fresh msgs "$msgs_hash"; then
  echo "setup: building bcg_msgs into the venv"
  # The message wheels' exported cmake files name the wheel builder's Python and numpy
  # include dirs; point them at this interpreter's (see docs/dds.md).
  read -r py_inc np_inc < <("$venv/bin/python" -c 'import sysconfig, numpy; print(sysconfig.get_paths()["include"], numpy.get_include())')
  { grep -rlZ '/opt/python/cp311-cp311' "$venv/share" --include='*.cmake' 2>/dev/null || true; } \
    | xargs -0 -r sed -i \
        -e "s#/opt/python/cp311-cp311/lib/python3.11/site-packages/numpy/_core/include#$np_inc#g" \
        -e "s#/opt/python/cp311-cp311/include/python3.11#$py_inc#g" || true
  build="$root/build/bcg_msgs"
  rm -rf "$build"
  log="$root/build/bcg_msgs.log"
  mkdir -p "$build"
  if ! ( cd "$build" && \
         CMAKE_PREFIX_PATH="$venv" AMENT_PREFIX_PATH="$venv" PATH="$venv/bin:$PATH" \
         cmake "$msgs_src" -DCMAKE_INSTALL_PREFIX="$venv" -DPython3_EXECUTABLE="$venv/bin/python" \
               -DBUILD_TESTING=OFF -DCMAKE_BUILD_TYPE=Release && \
         CMAKE_PREFIX_PATH="$venv" AMENT_PREFIX_PATH="$venv" PATH="$venv/bin:$PATH" \
         cmake --build . -j "$(nproc)" && cmake --install . ) > "$log" 2>&1; then
    tail -n 30 "$log" >&2
    die "building bcg_msgs failed; the full log is $log"
  fi
  "$venv/bin/python" -c 'from bcg_msgs.msg import PressureChunk' \
    || die "bcg_msgs was built but does not import; see $log"
  stamp msgs "$msgs_hash"
fi

# --- 3. this project, editable -----------------------------------------------------------
proj_hash="$(hash_of "$root/pyproject.toml")"
if ! fresh project "$proj_hash"; then
  echo "setup: installing limb-bcg (editable)"
  "$venv/bin/python" -m pip install --disable-pip-version-check -q --no-deps --no-build-isolation -e "$root"
  stamp project "$proj_hash"
fi
echo "setup: ready ($venv)"
