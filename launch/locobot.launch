<!-- vln-ros on the real LoCoBot WX250: the RealSense D435 and Kobuki drivers (not Debian packages:
     install realsense2_camera and kobuki_node from the Interbotix / ROS sources on the robot) and
     the five vln nodes. drivers:=false leaves the drivers out, for checking this file on a machine
     without them or when they are already running. See docs/locobot.md for the driver settings
     (aligned depth, 640x480 at 30 Hz) and topic remaps. -->
<launch>
  <arg name="drivers" default="true"/>
  <arg name="rviz" default="false"/>
  <arg name="mapper_host" default=""/>
  <!-- The mapper kernels' SIMD path (portable, avx2, avx512; empty: the best). -->
  <arg name="simd" default="$(optenv VLN_SIMD)"/>
  <arg name="mapper_config" default="$(find vln)/config/vln_mapper.yaml"/>
  <!-- The exported models (models/README.md; check them with `vln models check`). Empty policy:
       the map planner decides. -->
  <arg name="visual_encoder" default="$(dirname)/../models/lseg_vit_l16_480.onnx"/>
  <arg name="text_encoder" default="$(dirname)/../models/clip_text_vit_b32.onnx"/>
  <arg name="policy" default=""/>
  <!-- Depth pose correction: the mapper publishes map -> odom (vln_nodes.launch). -->
  <arg name="pose_correction" default="false"/>

  <group if="$(arg drivers)">
    <!-- RealSense D435: colour and depth at 640x480, 30 Hz, depth aligned to colour. -->
    <include file="$(find realsense2_camera)/launch/rs_camera.launch">
      <arg name="camera" value="camera"/>
      <arg name="align_depth" value="true"/>
      <arg name="color_width" value="640"/>
      <arg name="color_height" value="480"/>
      <arg name="color_fps" value="30"/>
      <arg name="depth_width" value="640"/>
      <arg name="depth_height" value="480"/>
      <arg name="depth_fps" value="30"/>
      <arg name="enable_sync" value="true"/>
    </include>
    <!-- Kobuki base: velocity in on /mobile_base/commands/velocity, /odom and bumper events out. -->
    <include file="$(find kobuki_node)/launch/minimal.launch"/>
  </group>

  <include file="$(find vln)/launch/vln_nodes.launch">
    <arg name="mapper_host" value="$(arg mapper_host)"/>
    <arg name="simd" value="$(arg simd)"/>
    <arg name="pose_correction" value="$(arg pose_correction)"/>
    <arg name="mapper_config" value="$(arg mapper_config)"/>
    <arg name="visual_encoder" value="$(arg visual_encoder)"/>
    <arg name="text_encoder" value="$(arg text_encoder)"/>
    <arg name="policy" value="$(arg policy)"/>
  </include>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find vln)/config/vln.rviz"/>
</launch>
