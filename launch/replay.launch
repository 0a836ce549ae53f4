<!-- Offline evaluation of a recorded bag: rosbag play publishes the RealSense, odometry and tf
     topics with /clock, the mapper builds the map and the localizer grounds instructions on it.
       roslaunch vln replay.launch bag:=/path/to/run.bag rate:=1.0 rviz:=true
       vln where-is "green chair"      (or send a plan: vln instruct "Go to the chair")
     The controller and bridge do not run: nothing drives a bag. -->
<launch>
  <arg name="bag"/>
  <arg name="rate" default="1.0"/>
  <arg name="start_s" default="0"/>
  <arg name="rviz" default="false"/>
  <arg name="mapper_config" default="$(find vln)/config/vln_mapper.yaml"/>
  <arg name="localizer_config" default="$(find vln)/config/vln_localizer.yaml"/>
  <arg name="parser_config" default="$(find vln)/config/vln_parser.yaml"/>

  <param name="/use_sim_time" value="true"/>

  <node pkg="rosbag" type="play" name="rosbag_play" output="screen" required="true"
        args="--clock --quiet --rate $(arg rate) --start $(arg start_s) $(arg bag)"/>

  <node pkg="vln" type="vln_parser" name="vln_parser" output="screen" respawn="true" respawn_delay="1">
    <rosparam file="$(arg parser_config)" command="load"/>
  </node>
  <node pkg="vln" type="vln_mapper" name="vln_mapper" output="screen" respawn="true" respawn_delay="1">
    <rosparam file="$(arg mapper_config)" command="load"/>
  </node>
  <node pkg="vln" type="vln_localizer" name="vln_localizer" output="screen" respawn="true" respawn_delay="1">
    <rosparam file="$(arg localizer_config)" command="load"/>
  </node>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find vln)/config/vln.rviz"/>
</launch>
