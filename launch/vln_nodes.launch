<!-- The robot-independent vln-ros nodes: parser, mapper, and (navigation.launch) localizer,
     controller and driver bridge. Included by sim.launch (simulated LoCoBot) and locobot.launch
     (the real robot). Each node loads config/<node>.yaml into its private namespace; pass another
     file with <node>_config:=PATH. Model paths are made absolute here because roslaunch starts
     nodes in ROS_HOME.

     Scaling out: the mapper (with its visual encoder) is the heavy node. Set mapper_host:=HOST to
     run it on a GPU workstation; that machine needs this repository built at the same path (or
     mapper_env_loader:=its scripts/env_loader.sh) and must reach the robot's ROS master
     (ROS_MASTER_URI, and ROS_HOSTNAME/ROS_IP set to addresses both machines resolve). -->
<launch>
  <arg name="parser_config" default="$(find vln)/config/vln_parser.yaml"/>
  <arg name="mapper_config" default="$(find vln)/config/vln_mapper.yaml"/>
  <arg name="localizer_config" default="$(find vln)/config/vln_localizer.yaml"/>
  <arg name="controller_config" default="$(find vln)/config/vln_controller.yaml"/>
  <arg name="bridge_config" default="$(find vln)/config/vln_bridge.yaml"/>
  <!-- The mapper's encoder: onnx (LSeg-style visual encoder) or ground_truth (simulator only). -->
  <arg name="encoder" default="onnx"/>
  <arg name="visual_encoder" default="$(dirname)/../models/lseg_vit_l16_480.onnx"/>
  <!-- The CLIP text tower shared by mapper and localizer (sizes must match the visual encoder). -->
  <arg name="text_encoder" default="$(dirname)/../models/clip_text_vit_b32.onnx"/>
  <!-- An evaluation profile (config/profiles/*.yaml, sim.launch's profile:=) whose `semantics` the
       mapper uses for encoder ground_truth; empty on the real robot. -->
  <arg name="profile_file" default=""/>
  <!-- Empty: the map planner decides. A path: the DD-PPO policy (models/export_ddppo.py). -->
  <arg name="policy" default=""/>
  <!-- The mapper kernels' SIMD path: portable, avx2 or avx512; empty = the best this CPU runs
       (VLN_SIMD in the environment, when set, is the default). -->
  <arg name="simd" default="$(optenv VLN_SIMD)"/>
  <!-- Depth pose correction: true switches on the mapper's pose_correction.enabled (false leaves
       mapper_config's setting): it maps at the corrected pose and publishes map -> odom on /tf;
       localizer, controller and bridge then work in map. -->
  <arg name="pose_correction" default="false"/>
  <!-- Where the mapper runs: empty = this machine. -->
  <arg name="mapper_host" default=""/>
  <arg name="mapper_env_loader" default="$(dirname)/../scripts/env_loader.sh"/>
  <arg name="mapper_user" default="$(optenv USER root)"/>

  <!-- One id per roslaunch run (a new roslaunch on the same roscore gets a new one): a respawned
       mapper resumes its own run's autosave and a respawned localizer knows its own run's plan,
       never a previous launch's (vln_ros::launch_run_id). -->
  <param name="/vln/launch_id" value="$(anon vln_launch)"/>

  <machine if="$(eval mapper_host != '')" name="mapper_host" address="$(arg mapper_host)"
           env-loader="$(arg mapper_env_loader)" user="$(arg mapper_user)" default="never"/>

  <node pkg="vln" type="vln_parser" name="vln_parser" output="screen" respawn="true" respawn_delay="1">
    <rosparam file="$(arg parser_config)" command="load"/>
  </node>

  <node pkg="vln" type="vln_mapper" name="vln_mapper" output="screen" respawn="true" respawn_delay="1"
        machine="$(eval 'mapper_host' if mapper_host != '' else '')">
    <rosparam file="$(arg mapper_config)" command="load"/>
    <param name="encoder" value="$(arg encoder)"/>
    <param name="profile" value="$(arg profile_file)"/>
    <param name="visual_encoder/model_path" value="$(arg visual_encoder)"/>
    <param name="text_encoder/model_path" value="$(arg text_encoder)"/>
    <!-- Only switched on here: with the argument false, mapper_config's pose_correction rules. -->
    <param if="$(arg pose_correction)" name="pose_correction/enabled" value="true" type="bool"/>
    <env name="VLN_SIMD" value="$(arg simd)"/>
  </node>

  <include file="$(find vln)/launch/navigation.launch">
    <arg name="localizer_config" value="$(arg localizer_config)"/>
    <arg name="controller_config" value="$(arg controller_config)"/>
    <arg name="bridge_config" value="$(arg bridge_config)"/>
    <arg name="text_encoder" value="$(arg text_encoder)"/>
    <arg name="policy" value="$(arg policy)"/>
  </include>
</launch>
