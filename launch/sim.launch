<!-- vln-ros on the simulated LoCoBot: vln_sim stands in for the Kobuki and RealSense drivers
     (same topics, frames and sim time on /clock), and the five vln nodes run as on the robot.
       roslaunch vln sim.launch world:=$(rospack find vln)/config/worlds/lab.yaml seed:=7 rviz:=true
     then give an instruction:  vln instruct "Go to the left side of the green chair."
     (or rostopic pub -1 /vln/instruction std_msgs/String "data: '...'"). -->
<launch>
  <arg name="world" default="$(find vln)/config/worlds/lab.yaml"/>
  <arg name="seed" default="0"/>
  <arg name="sim_config" default="$(find vln)/config/vln_sim.yaml"/>
  <arg name="rviz" default="false"/>
  <arg name="mapper_host" default=""/>
  <arg name="mapper_config" default="$(find vln)/config/vln_mapper_sim.yaml"/>

  <param name="/use_sim_time" value="true"/>

  <node pkg="vln" type="vln_sim" name="vln_sim" output="screen" required="true">
    <rosparam file="$(arg sim_config)" command="load"/>
    <param name="world" value="$(arg world)"/>
    <param name="seed" value="$(arg seed)"/>
  </node>

  <include file="$(find vln)/launch/vln_nodes.launch">
    <arg name="mapper_host" value="$(arg mapper_host)"/>
    <arg name="mapper_config" value="$(arg mapper_config)"/>
  </include>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find vln)/config/vln.rviz"/>
</launch>
