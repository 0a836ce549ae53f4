<?xml version="1.0"?>
<package format="2">
  <name>kobuki_msgs</name>
  <version>0.7.0</version>
  <description>The two Kobuki base event messages vln-ros uses (BumperEvent, CliffEvent), vendored
    unchanged from kobuki_msgs because Debian has no package of it. On a robot with the real
    kobuki_msgs installed, remove this folder from ROS_PACKAGE_PATH or keep it: the MD5 sums match.</description>
  <maintainer email="vln-ros@example.invalid">vln-ros developers</maintainer>
  <license>BSD</license>
  <url type="repository">https://github.com/yujinrobot/kobuki_msgs</url>
  <author>Daniel Stonier</author>
  <author>Younghun Ju</author>
  <author>Jorge Santos Simon</author>
  <buildtool_depend>catkin</buildtool_depend>
  <build_depend>message_generation</build_depend>
  <exec_depend>message_runtime</exec_depend>
</package>
