#!/usr/bin/env bash
# One-time set-up on a fresh Debian/Ubuntu machine: the system library Open3D needs, then a
# project virtual environment .venv (so a stock, PEP 668 "externally managed" python3 works)
# holding the ROS 2 Jazzy Python wheels (rclpy + Fast DDS + common messages), the Python
# dependencies and this package (editable). Where ROS 2 Jazzy is installed and sourced, the venv
# sees its rclpy (system site packages) and the PyPI ROS wheels are not installed. The typed
# interfaces (modal_servo_interfaces) are built into .venv too, which takes cmake and g++.
# PYTHON=/path/to/python3 picks the interpreter (default: python3 on PATH).
set -euo pipefail
cd "$(dirname "$0")"
PYTHON="${PYTHON:-python3}"
SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
apt_packages=()
ldconfig -p 2>/dev/null | grep -q libusb-1.0 || apt_packages+=(libusb-1.0-0)
"$PYTHON" -c "import ensurepip, venv" 2>/dev/null || apt_packages+=(python3-venv)
# the typed interfaces (modal_servo_interfaces) are generated C and Python: cmake, a compiler
command -v cmake >/dev/null || apt_packages+=(cmake)
command -v g++ >/dev/null || apt_packages+=(g++)
command -v make >/dev/null || apt_packages+=(make)
py_minor="$("$PYTHON" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')"
[ -f "/usr/include/python$py_minor/Python.h" ] || [ "$(command -v "$PYTHON")" != "/usr/bin/python3" ] \
  || apt_packages+=(python3-dev)
if [ ${#apt_packages[@]} -gt 0 ]; then
  echo "setup: apt-get install ${apt_packages[*]}"
  $SUDO apt-get update -qq && $SUDO apt-get install -y -qq "${apt_packages[@]}" >/dev/null
fi

ros_from_system=0
if [ "${ROS_DISTRO:-}" = "jazzy" ] && "$PYTHON" -c "import rclpy" 2>/dev/null; then
  ros_from_system=1
fi
if [ ! -x .venv/bin/python ]; then
  if [ $ros_from_system -eq 1 ]; then
    echo "setup: ROS 2 Jazzy is sourced: .venv uses its rclpy (system site packages)"
    "$PYTHON" -m venv --system-site-packages .venv
  else
    "$PYTHON" -m venv .venv
  fi
fi
VPY=.venv/bin/python
"$VPY" -m pip install -q --upgrade pip
if [ $ros_from_system -eq 1 ]; then
  grep -v '^ros-jazzy-' requirements.txt > .venv/requirements-no-ros.txt
  "$VPY" -m pip install -q -r .venv/requirements-no-ros.txt
else
  "$VPY" -m pip install -q -r requirements.txt
fi
"$VPY" -m pip install -q -e . --no-deps
# the typed status and actions: built into .venv from the PyPI generators; on a ROS install,
# colcon builds modal_servo_interfaces in the workspace (docs/robot.md)
if [ $ros_from_system -eq 0 ]; then
  modal_servo_interfaces/build.sh "$VPY" \
    || echo "setup: modal_servo_interfaces not built; servo_node has its JSON status only" >&2
fi
echo "setup: done; the package runs as .venv/bin/python -m modal_servo (or .venv/bin/modal-servo)"
