<?xml version="1.0"?>
<package format="2">
  <name>vln_msgs</name>
  <version>0.1.0</version>
  <description>Messages and services of vln-ros: macro-action plans, point goals, discrete actions,
    episode status and the visual-language map query.</description>
  <maintainer email="vln-ros@example.invalid">vln-ros developers</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>catkin</buildtool_depend>
  <build_depend>message_generation</build_depend>
  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <exec_depend>message_runtime</exec_depend>
</package>
