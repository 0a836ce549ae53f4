<!-- The navigation nodes: language localizer, local controller and Kobuki bridge. Include this
     from a launch file that also starts the mapper and either the simulator or the robot's
     drivers (docs/locobot.md). Each node reads config/<node>.yaml into its private namespace;
     model paths are made absolute here because roslaunch starts nodes in ROS_HOME. -->
<launch>
  <arg name="localizer_config" default="$(find vln)/config/vln_localizer.yaml"/>
  <arg name="controller_config" default="$(find vln)/config/vln_controller.yaml"/>
  <arg name="bridge_config" default="$(find vln)/config/vln_bridge.yaml"/>
  <!-- The CLIP text tower (models/export_clip_text.py); its size must match the mapper's encoder. -->
  <arg name="text_encoder" default="$(dirname)/../models/clip_text_vit_b32.onnx"/>
  <!-- Empty: the map planner decides. A path: the DD-PPO policy (models/export_ddppo.py). -->
  <arg name="policy" default=""/>

  <node pkg="vln" type="vln_localizer" name="vln_localizer" output="screen" respawn="true" respawn_delay="1">
    <rosparam file="$(arg localizer_config)" command="load"/>
    <param name="text_encoder/model_path" value="$(arg text_encoder)"/>
  </node>

  <node pkg="vln" type="vln_controller" name="vln_controller" output="screen" respawn="true" respawn_delay="1">
    <rosparam file="$(arg controller_config)" command="load"/>
    <param if="$(eval policy != '')" name="policy/model_path" value="$(arg policy)"/>
  </node>

  <node pkg="vln" type="vln_bridge" name="vln_bridge" output="screen" respawn="true" respawn_delay="1">
    <rosparam file="$(arg bridge_config)" command="load"/>
  </node>
</launch>
