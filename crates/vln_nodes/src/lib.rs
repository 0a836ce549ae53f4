//! ROS 1 node binaries of vln-ros; each binary's main loads its config, builds its core and runs.
