#!/usr/bin/env bash
# `make colcon`: build every package with colcon into install/, the layout `ros2 run` uses
# on a real ROS 2 install (install/<pkg>/lib/<pkg>/<exe>), against the venv's ROS prefix.
set -euo pipefail
root=$(cd "$(dirname "$0")/.." && pwd)
venv=${KAPVIK_VENV:-$root/.venv}
export PATH="$venv/bin:$PATH" AMENT_PREFIX_PATH="$venv"
# control_msgs comes from the underlay, never from this workspace (src/control_msgs has a
# COLCON_IGNORE): here the copy make setup built into the venv.
if [ ! -f "$venv/share/ament_index/resource_index/packages/control_msgs" ]; then
  echo "colcon_build: no control_msgs in $venv: run make setup (it builds src/control_msgs)" >&2
  exit 1
fi
cd "$root"
colcon --log-base log build --base-paths src --build-base build/colcon --install-base install \
  --event-handlers console_cohesion- summary+ \
  --cmake-args -DPython3_EXECUTABLE="$venv/bin/python" -DBUILD_TESTING=OFF -G Ninja "$@"
