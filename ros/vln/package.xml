<?xml version="1.0"?>
<!-- The ROS package through which roslaunch and rosrun find the vln-ros node binaries
     (bin/ holds links into target/, made by scripts/setup.sh) and the launch and config files. -->
<package format="2">
  <name>vln</name>
  <version>0.1.0</version>
  <description>vln-ros: zero-shot vision-and-language navigation with an online visual-language map</description>
  <maintainer email="vln-ros@example.invalid">vln-ros developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>vln_msgs</exec_depend>
</package>
