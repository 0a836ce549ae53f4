<!-- Records a rosbag (v2.0, lz4 chunks) of the simulated LoCoBot driving a script of discrete
     actions: vln_sim waits until the recorder subscribes, runs the script in simulated time and
     exits; it is required, so the launch ends and rosbag closes the bag. Stamps are simulated
     time (/use_sim_time), frames are the realsense2_camera / kobuki names.
       roslaunch vln record.launch bag:=/tmp/lab.bag actions:="[turn_left, turn_left, move_forward]"
     scripts/make_fixture_bags.sh uses it to make tests/data/bags/. -->
<launch>
  <arg name="bag" default="/tmp/vln_sim.bag"/>
  <arg name="world" default="lab"/>
  <arg name="actions" default="[turn_left, turn_left, turn_left, turn_left, turn_left, turn_left]"/>
  <arg name="seed" default="0"/>
  <arg name="camera_rate_hz" default="5.0"/>
  <arg name="real_time_factor" default="1.0"/>
  <arg name="pause_s" default="0.5"/>
  <arg name="start_x" default="4.0"/>
  <arg name="start_y" default="3.0"/>
  <arg name="start_yaw_deg" default="0.0"/>
  <arg name="sim_config" default="$(find vln)/config/vln_sim.yaml"/>
  <arg name="topics" default="/tf /tf_static /odom /camera/color/image_raw /camera/color/camera_info
    /camera/aligned_depth_to_color/image_raw /vln/sim/ground_truth /vln/sim/label_image
    /vln/sim/label_names /mobile_base/events/bumper"/>

  <param name="/use_sim_time" value="true"/>

  <node pkg="vln" type="vln_sim" name="vln_sim" output="screen" required="true">
    <rosparam file="$(arg sim_config)" command="load"/>
    <param name="world" value="$(find vln)/config/worlds/$(arg world).yaml"/>
    <param name="camera_rate_hz" value="$(arg camera_rate_hz)" type="double"/>
    <param name="real_time_factor" value="$(arg real_time_factor)" type="double"/>
    <param name="start/x_m" value="$(arg start_x)" type="double"/>
    <param name="start/y_m" value="$(arg start_y)" type="double"/>
    <param name="start/yaw_deg" value="$(arg start_yaw_deg)" type="double"/>
    <param name="sim/seed" value="$(arg seed)" type="int"/>
    <rosparam param="script/actions" subst_value="true">$(arg actions)</rosparam>
    <param name="script/pause_s" value="$(arg pause_s)" type="double"/>
    <param name="script/wait_for_subscribers" value="1" type="int"/>
    <param name="script/on_end" value="exit"/>
  </node>

  <node pkg="rosbag" type="record" name="record" output="screen" args="--lz4 -O $(arg bag) $(arg topics)"/>
</launch>
