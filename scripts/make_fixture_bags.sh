#!/usr/bin/env bash
# Records the fixture bags of the simulated lab (rosbag v2.0, lz4) with launch/record.launch:
# vln_sim runs a script of discrete actions in simulated time and Debian's `rosbag record --lz4`
# writes every topic. Same seed and script, same messages (tests/data/bags/README.md).
#   scripts/make_fixture_bags.sh [OUT_DIR]            the small committed set (default tests/data/bags)
#   scripts/make_fixture_bags.sh --large OUT_DIR      a bigger set for heavier mapper tests
#   ONLY=lab_corner scripts/make_fixture_bags.sh      one bag of the set
# Needs the debug vln_sim binary (cargo build -p vln_nodes --bin vln_sim) and scripts/setup.sh.
set -euo pipefail
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
LARGE=0
if [[ "${1:-}" == "--large" ]]; then LARGE=1; shift; fi
OUT="${1:-$REPO/tests/data/bags}"
mkdir -p "$OUT"
OUT="$(cd "$OUT" && pwd)"
# shellcheck source=env.sh
source "$REPO/scripts/env.sh"
PORT="$(/usr/bin/python3 -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
export ROS_MASTER_URI="http://localhost:$PORT"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$(mktemp -d)}"

repeat() { local n=$1 a=$2 out=""; for ((i = 0; i < n; i++)); do out+="${out:+, }$a"; done; printf '%s' "$out"; }

# restamp BAG: sets each message's record time to its header stamp (python3-rosbag), so that
# `rosbag play` publishes at the simulated instants instead of in the bursts in which the recorder
# happened to receive them (a burst of more than 8 messages overflows a rosrust subscriber).
restamp() {
  /usr/bin/python3 - "$1" <<'PYEOF'
import os, sys, rosbag
path = sys.argv[1]
tmp = path + ".restamp"
with rosbag.Bag(path) as inbag, rosbag.Bag(tmp, "w", compression="lz4") as outbag:
    for topic, msg, t, conn in inbag.read_messages(return_connection_header=True):
        stamp = None
        if hasattr(msg, "header"):
            stamp = msg.header.stamp
        elif topic == "/tf" and msg.transforms:
            stamp = msg.transforms[0].header.stamp
        outbag.write(topic, msg, stamp if stamp is not None and not stamp.is_zero() else t, connection_header=conn)
os.replace(tmp, path)
PYEOF
}

# record NAME ARGS...: one bag, NAME.bag in OUT. roslaunch starts (and ends) its own master.
record() {
  local name=$1; shift
  if [[ -n "${ONLY:-}" && "$ONLY" != "$name" ]]; then return 0; fi   # ONLY=NAME: just that bag
  rm -f "$OUT/$name.bag" "$OUT/$name.bag.active"
  echo "[fixtures] recording $name.bag" >&2
  roslaunch -p "$PORT" vln record.launch bag:="$OUT/$name.bag" sim_config:="$SIM_CONFIG" "$@" >"$ROS_LOG_DIR/$name.log" 2>&1 || {
    tail -40 "$ROS_LOG_DIR/$name.log" >&2; exit 1; }
  restamp "$OUT/$name.bag"
  rosbag info "$OUT/$name.bag" | grep -E '^(duration|size|compression|messages)' | sed "s/^/[fixtures] $name: /" >&2
}

# Noise-free depth keeps the images compressible (see tests/data/bags/fixture_sim.yaml).
SIM_CONFIG="$REPO/tests/data/bags/fixture_sim.yaml"
TURNS="$(repeat 24 turn_left)"           # 24 x 15 deg: a full circle
if ((LARGE == 0)); then
  # A full circle at the lab centre, 2 frames per simulated second.
  record lab_spin actions:="[$TURNS]" camera_rate_hz:=2.0 pause_s:=0.25 seed:=1
  # A full circle, four steps east (1 m) towards the chairs, another full circle.
  record lab_two_spins actions:="[$TURNS, $(repeat 4 move_forward), $TURNS]" camera_rate_hz:=1.0 pause_s:=0.25 seed:=2 \
    start_x:=3.0 start_y:=2.6 start_yaw_deg:=0.0
  # From the south-east corner, a quarter and a half turn from east to north-west: the counter's
  # front face and south end, both chairs unoccluded, the box (the localizer's where-is test).
  record lab_corner actions:="[$(repeat 10 turn_left)]" camera_rate_hz:=3.0 pause_s:=0.25 seed:=3 \
    start_x:=6.3 start_y:=1.2 start_yaw_deg:=0.0
else
  SIM_CONFIG="$REPO/config/vln_sim.yaml"    # with the D435 depth noise
  record lab_spin_large actions:="[$TURNS]" camera_rate_hz:=10.0 seed:=1
  record lab_walk_large actions:="[$TURNS, $(repeat 4 move_forward), $TURNS, $(repeat 6 turn_left), $(repeat 4 move_forward), $TURNS]" \
    camera_rate_hz:=5.0 seed:=2 start_x:=3.0 start_y:=2.6 start_yaw_deg:=0.0
fi
