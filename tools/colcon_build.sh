#!/usr/bin/env bash
# `make colcon`: build every package with colcon into install/, the layout `ros2 run` uses
# on a real ROS 2 install (install/<pkg>/lib/<pkg>/<exe>), against the venv's ROS prefix.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=${KAPVIK_VENV:-$root/.venv}
export PATH="$venv/bin:$PATH" AMENT_PREFIX_PATH="$venv"
cd "$root"
colcon --log-base log build --base-paths src --build-base build/colcon --install-base install \
  --event-handlers console_cohesion- summary+ \
  --cmake-args -DPython3_EXECUTABLE="$venv/bin/python" -DBUILD_TESTING=OFF -G Ninja "$@"
