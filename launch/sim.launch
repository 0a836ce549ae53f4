<!-- vln-ros on the simulated LoCoBot: vln_sim stands in for the Kobuki and RealSense drivers
     (same topics, frames and sim time on /clock), and the five vln nodes run as on the robot.
       roslaunch vln sim.launch world:=lab seed:=7 start_x:=1.0 start_y:=1.0 start_yaw_deg:=45 rviz:=true
     (world:=NAME is config/worlds/NAME.yaml; world_file:=PATH takes any world file;
     profile:=NAME is config/profiles/NAME.yaml: ideal, paper_locobot (default) or slippery, the
     simulator's noise and the semantic stand-in, laid over config/vln_sim.yaml and vln_mapper.yaml;
     profile_file:=PATH takes any profile file)
     then give an instruction:  vln instruct "Go to the left side of the green chair."
     (or rostopic pub -1 /vln/instruction std_msgs/String "data: '...'"). -->
<launch>
  <arg name="world" default="lab"/>
  <arg name="world_file" default="$(find vln)/config/worlds/$(arg world).yaml"/>
  <arg name="seed" default="0"/>
  <arg name="start_x" default="4.0"/>
  <arg name="start_y" default="3.0"/>
  <arg name="start_yaw_deg" default="0.0"/>
  <arg name="real_time_factor" default="1.0"/>
  <arg name="sim_config" default="$(find vln)/config/vln_sim.yaml"/>
  <arg name="profile" default="paper_locobot"/>
  <arg name="profile_file" default="$(find vln)/config/profiles/$(arg profile).yaml"/>
  <arg name="rviz" default="false"/>
  <arg name="mapper_host" default=""/>
  <!-- Depth pose correction: the mapper publishes map -> odom (vln_nodes.launch). -->
  <arg name="pose_correction" default="false"/>
  <!-- The mapper kernels' SIMD path (portable, avx2, avx512; empty: the best). -->
  <arg name="simd" default="$(optenv VLN_SIMD)"/>
  <!-- The simulator's semantics (the profile's stand-in: exact ground truth or LSeg-like) with the
       profile's generated text encoder: no real model weights needed. encoder:=onnx runs the ONNX
       path on the rendered colour images, by default with the generated palette encoder (the
       exported LSeg's 480 x 480 geometry, C = 512; its features are the colour words of the
       generated 512-d text encoder, so "the green chair" is found); visual_encoder:= and
       text_encoder:= for real ones (models/README.md). -->
  <arg name="encoder" default="ground_truth"/>
  <!-- The repository's models folder (the launch folder's sibling). -->
  <arg name="models_dir" default="$(dirname)/../models"/>
  <arg name="visual_encoder" default="$(arg models_dir)/generated/visual_encoder_palette480.onnx"/>
  <!-- The profile's text encoder (its `text_encoder:`; a test checks they agree): the bag-of-words
       one for ideal, its 512-d version for encoder:=onnx with the palette encoder, else the lexical one. -->
  <arg name="text_encoder" default="$(eval arg('models_dir') + '/generated/' + ('text_encoder_c512.onnx' if arg('encoder') == 'onnx' else 'text_encoder.onnx' if arg('profile') == 'ideal' or arg('encoder') != 'ground_truth' else 'text_encoder_lexical.onnx'))"/>
  <arg name="policy" default=""/>

  <param name="/use_sim_time" value="true"/>

  <node pkg="vln" type="vln_sim" name="vln_sim" output="screen" required="true">
    <rosparam file="$(arg sim_config)" command="load"/>
    <param name="profile" value="$(arg profile_file)"/>
    <param name="world" value="$(arg world_file)"/>
    <param name="sim/seed" value="$(arg seed)" type="int"/>
    <param name="start/x_m" value="$(arg start_x)" type="double"/>
    <param name="start/y_m" value="$(arg start_y)" type="double"/>
    <param name="start/yaw_deg" value="$(arg start_yaw_deg)" type="double"/>
    <param name="real_time_factor" value="$(arg real_time_factor)" type="double"/>
  </node>

  <include file="$(find vln)/launch/vln_nodes.launch">
    <arg name="mapper_host" value="$(arg mapper_host)"/>
    <arg name="simd" value="$(arg simd)"/>
    <arg name="pose_correction" value="$(arg pose_correction)"/>
    <arg name="encoder" value="$(arg encoder)"/>
    <arg name="profile_file" value="$(arg profile_file)"/>
    <arg name="visual_encoder" value="$(arg visual_encoder)"/>
    <arg name="text_encoder" value="$(arg text_encoder)"/>
    <arg name="policy" value="$(arg policy)"/>
  </include>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find vln)/config/vln.rviz"/>
</launch>
