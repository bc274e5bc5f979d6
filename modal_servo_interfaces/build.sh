#!/usr/bin/env bash
# Build modal_servo_interfaces (ServoStatus, ServoToShape, RunTask) with the PyPI ROS 2 Jazzy
# generator wheels and install it into a Python environment's prefix, where rclpy finds it.
# On a ROS 2 Jazzy install, build it with colcon in the workspace instead (docs/robot.md).
# Needs cmake and a C/C++ compiler. Usage: build.sh [python] (default: the repository's .venv).
set -euo pipefail
here="$(cd "$(dirname "$0")" && pwd)"
PY="${1:-$here/../.venv/bin/python}"
prefix="$("$PY" -c 'import sys; print(sys.prefix)')"
"$PY" -m pip install -q -r "$here/requirements.txt"
build="$(mktemp -d)"
trap 'rm -rf "$build"' EXIT
export AMENT_PREFIX_PATH="$prefix${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export PATH="$prefix/bin:$PATH"
cmake -S "$here" -B "$build" -DCMAKE_INSTALL_PREFIX="$prefix" -DCMAKE_PREFIX_PATH="$prefix" \
  -DPython3_EXECUTABLE="$prefix/bin/python" -DBUILD_TESTING=OFF >"$build/log" 2>&1 \
  && cmake --build "$build" -j 2 >>"$build/log" 2>&1 \
  && cmake --install "$build" >>"$build/log" 2>&1 \
  || { tail -40 "$build/log"; echo "modal_servo_interfaces: build failed" >&2; exit 1; }
"$PY" -c "from modal_servo_interfaces.action import RunTask, ServoToShape" \
  || { echo "modal_servo_interfaces: built but not importable from $PY" >&2; exit 1; }
echo "modal_servo_interfaces: installed into $prefix"
