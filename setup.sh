#!/usr/bin/env bash
# One-time set-up on a fresh Debian/Ubuntu machine with Python 3 and pip: system library for
# Open3D, the ROS 2 Jazzy Python wheels (rclpy + Fast DDS + common messages), this package.
set -euo pipefail
cd "$(dirname "$0")"
if ! ldconfig -p 2>/dev/null | grep -q libusb-1.0; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq && $SUDO apt-get install -y -qq libusb-1.0-0 >/dev/null
fi
python3 -m pip install -q -r requirements.txt
python3 -m pip install -q -e . --no-deps
