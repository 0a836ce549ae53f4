//! rosrust reads the .msg files at compile time; cargo must know when they change.
fn main() {
    println!("cargo:rerun-if-env-changed=ROSRUST_MSG_PATH");
    println!("cargo:rerun-if-env-changed=CMAKE_PREFIX_PATH");
    println!("cargo:rerun-if-changed=../../msg/vln_msgs/msg");
    println!("cargo:rerun-if-changed=../../msg/vln_msgs/srv");
    println!("cargo:rerun-if-changed=../../msg/kobuki_msgs/msg");
}
