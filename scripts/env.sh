# Source this file for a shell in which roscore, rostopic, roslaunch and the vln binaries work:
#   source scripts/env.sh
# It only sets variables; scripts/setup.sh installs what they point at.
_vln_repo="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)"
export VLN_REPO="$_vln_repo"
# Debian's python3 first: ROS scripts start with '#!/usr/bin/env python3' and need rospy.
export PATH="/usr/bin:$_vln_repo/ros/vln/bin:$PATH"
export ROS_PACKAGE_PATH="$_vln_repo/ros:$_vln_repo/msg:/usr/share"
export ROS_MASTER_URI="${ROS_MASTER_URI:-http://localhost:11311}"
export ROS_HOSTNAME="${ROS_HOSTNAME:-localhost}"
export PYTHONPATH="$_vln_repo/.vendor/ros_py${PYTHONPATH:+:$PYTHONPATH}"
export ROSRUST_MSG_PATH="$_vln_repo/msg:/usr/share"
export ORT_DYLIB_PATH="${ORT_DYLIB_PATH:-$_vln_repo/.vendor/onnxruntime/libonnxruntime.so}"
export VLN_TEST_MODELS_DIR="${VLN_TEST_MODELS_DIR:-$_vln_repo/models/generated}"
unset _vln_repo
