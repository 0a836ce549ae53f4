#!/usr/bin/env bash
# The main job (README): builds the nodes, starts roscore, the simulated lab and the five nodes
# (launch/sim.launch), sends the paper's complex instruction, prints each step as it happens,
# and shuts everything down. Outputs go to out/demo/. Usage: scripts/demo.sh [INSTRUCTION]
# VLN_DEMO_PROFILE (default ideal: the calibrated simulator and exact semantics, where the system
# is known to succeed) chooses the evaluation profile, e.g. paper_locobot (README "Results").
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$REPO"
INSTRUCTION="${1:-Go to the left side of the green chair. Then, navigate to the right of the red chair ahead. Turn right by 45 degrees and then navigate in between the box and the counter.}"
OUT="$REPO/out/demo"

# VLN_PROFILE=debug reuses the test build (faster to build, slower to run).
PROFILE="${VLN_PROFILE:-release}"
case "$PROFILE" in
  release) scripts/setup.sh --build release; cargo_profile=(--release) ;;
  debug) scripts/setup.sh --build debug; cargo_profile=() ;;
  *) echo "VLN_PROFILE must be release or debug, not '$PROFILE'" >&2; exit 2 ;;
esac
# shellcheck source=env.sh
source scripts/env.sh
cargo build "${cargo_profile[@]}" --locked --bins
mkdir -p "$OUT"

# A private master, so that a roscore the user already runs is left alone.
port=$(/usr/bin/python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')
export ROS_MASTER_URI="http://localhost:$port/"
roslaunch -p "$port" vln sim.launch profile:="${VLN_DEMO_PROFILE:-ideal}" >"$OUT/roslaunch.log" 2>&1 &
launch_pid=$!
trap 'kill -INT $launch_pid 2>/dev/null; wait $launch_pid 2>/dev/null || true' EXIT

echo "[demo] roslaunch vln sim.launch profile:=${VLN_DEMO_PROFILE:-ideal} (log: $OUT/roslaunch.log)"
for _ in $(seq 1 120); do
  rosparam get /run_id >/dev/null 2>&1 && break
  sleep 0.5
done
# vln instruct waits for the parser, prints the plan and each step, and writes the final map
# (map.png, semantic.png), the trajectory (trajectory.png) and summary.json into $OUT.
set +e
vln instruct --timeout-s "${VLN_DEMO_TIMEOUT_S:-1800}" --out "$OUT" "$INSTRUCTION"
code=$?
set -e
case $code in
  0) echo "[demo] the robot completed the instruction; outputs in $OUT" ;;
  *) echo "[demo] the episode did not succeed (vln instruct exit $code); outputs and log in $OUT" ;;
esac
exit $code
