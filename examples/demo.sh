#!/usr/bin/env bash
# The quick-start demo: start the grasp_planner node, send the bundled cube request with
# grasp_client (which prints the result document, then a summary of the contacts and the
# form-closure flag), and stop the node again. DDS stays on this machine (localhost discovery).
# BIN: folder with the console scripts (default: .venv/bin of this checkout).
set -euo pipefail
cd "$(dirname "$0")/.."
BIN="${BIN:-.venv/bin}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$((40 + RANDOM % 50))}"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$(mktemp -d)}"
namespace="formclosure_demo_$$"

"$BIN/grasp_planner" --ros-args -r __ns:=/"$namespace" -p publish_markers:=false &
node=$!
stop_node() {
  kill -INT "$node" 2>/dev/null || true
  for _ in $(seq 50); do kill -0 "$node" 2>/dev/null || break; sleep 0.1; done
  kill -TERM "$node" 2>/dev/null || true
  wait "$node" 2>/dev/null || true
}
trap stop_node EXIT
"$BIN/grasp_client" --namespace "/$namespace" --timeout 30 examples/plan_cube.json
