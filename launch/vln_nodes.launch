<!-- The robot-independent vln-ros nodes: parser, mapper, localizer, controller and driver bridge.
     Included by sim.launch (simulated LoCoBot) and locobot.launch (the real robot). Each node loads
     config/<node>.yaml into its private namespace; pass another file with <node>_config:=PATH.

     Scaling out: the mapper (with its visual encoder) is the heavy node. Set mapper_host:=HOST to
     run it on a GPU workstation; that machine needs this repository built and an env loader script
     (default: scripts/env_loader.sh of the same checkout path on that host), and the robot's
     ROS_MASTER_URI/ROS_HOSTNAME must be reachable from it. Everything else stays on the robot. -->
<launch>
  <arg name="parser_config" default="$(find vln)/config/vln_parser.yaml"/>
  <arg name="mapper_config" default="$(find vln)/config/vln_mapper.yaml"/>
  <arg name="localizer_config" default="$(find vln)/config/vln_localizer.yaml"/>
  <arg name="controller_config" default="$(find vln)/config/vln_controller.yaml"/>
  <arg name="bridge_config" default="$(find vln)/config/vln_bridge.yaml"/>
  <!-- Where the mapper runs: empty = this machine. -->
  <arg name="mapper_host" default=""/>
  <arg name="mapper_env_loader" default="$(find vln)/../../scripts/env_loader.sh"/>
  <arg name="mapper_user" default="$(optenv USER root)"/>

  <machine if="$(eval arg('mapper_host') != '')" name="mapper_host" address="$(arg mapper_host)"
           env-loader="$(arg mapper_env_loader)" user="$(arg mapper_user)" default="never"/>

  <node pkg="vln" type="vln_parser" name="vln_parser" output="screen" required="true">
    <rosparam file="$(arg parser_config)" command="load"/>
  </node>

  <node if="$(eval arg('mapper_host') == '')" pkg="vln" type="vln_mapper" name="vln_mapper" output="screen" required="true">
    <rosparam file="$(arg mapper_config)" command="load"/>
  </node>
  <node unless="$(eval arg('mapper_host') == '')" machine="mapper_host" pkg="vln" type="vln_mapper" name="vln_mapper" output="screen" required="true">
    <rosparam file="$(arg mapper_config)" command="load"/>
  </node>

  <node pkg="vln" type="vln_localizer" name="vln_localizer" output="screen" required="true">
    <rosparam file="$(arg localizer_config)" command="load"/>
  </node>

  <node pkg="vln" type="vln_controller" name="vln_controller" output="screen" required="true">
    <rosparam file="$(arg controller_config)" command="load"/>
  </node>

  <node pkg="vln" type="vln_bridge" name="vln_bridge" output="screen" required="true">
    <rosparam file="$(arg bridge_config)" command="load"/>
  </node>
</launch>
