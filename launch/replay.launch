<!-- Offline evaluation of a recorded bag: rosbag play publishes the RealSense, odometry and tf
     topics with /clock, the mapper builds the map and the localizer grounds instructions on it.
       roslaunch vln replay.launch bag:=$PWD/tests/data/bags/lab_corner.bag rviz:=true
       rosservice call /vln_localizer/where_is "label: 'chair'"
       (or send a plan: vln instruct "Go to the chair." - nothing drives a bag, so it ends at the
       first motion)
     encoder:=ground_truth (default): the simulator's label images, when the bag carries them (the
     fixture bags do), with the generated text encoder; a bag without them maps geometry only, and
     the mapper says so. encoder:=onnx visual_encoder:=... text_encoder:=... for real models,
     encoder:=none for geometry only. A bag recorded with image_transport's compressed streams or
     without align_depth: color_topic:= / depth_topic:= / depth_camera_info_topic:= (docs/vln_mapper.md,
     "Recordings"). -->
<launch>
  <arg name="bag"/>
  <arg name="rate" default="1.0"/>
  <arg name="start_s" default="0"/>
  <arg name="rviz" default="false"/>
  <!-- The mapper kernels' SIMD path (portable, avx2, avx512; empty: the best). -->
  <arg name="simd" default="$(optenv VLN_SIMD)"/>
  <!-- Seconds between advertising the bag's topics and playing it, so the nodes have subscribed. -->
  <arg name="delay_s" default="3"/>
  <!-- false: the nodes stay up when the bag ends, to be queried (Ctrl-C ends); true: all end with it. -->
  <arg name="exit_at_end" default="false"/>
  <arg name="mapper_config" default="$(find vln)/config/vln_mapper.yaml"/>
  <arg name="localizer_config" default="$(find vln)/config/vln_localizer.yaml"/>
  <arg name="parser_config" default="$(find vln)/config/vln_parser.yaml"/>
  <arg name="encoder" default="ground_truth"/>
  <!-- The repository's models folder (the launch folder's sibling). -->
  <arg name="models_dir" default="$(dirname)/../models"/>
  <arg name="visual_encoder" default="$(arg models_dir)/generated/visual_encoder_palette480.onnx"/>
  <!-- The generated bag-of-words text encoder pairs with exact ground-truth semantics, its 512-d
       version with the generated palette encoder (encoder:=onnx); real models need the CLIP text
       tower (models/README.md). -->
  <arg name="text_encoder" default="$(eval arg('models_dir') + '/generated/' + ('text_encoder_c512.onnx' if arg('encoder') == 'onnx' else 'text_encoder.onnx'))"/>
  <!-- An evaluation profile whose `semantics` the mapper uses for encoder ground_truth (for
       instance config/profiles/paper_locobot.yaml with text_encoder:=.../text_encoder_lexical.onnx);
       empty: the mapper config's. -->
  <arg name="profile_file" default=""/>
  <!-- The bag's image topics, when not the mapper config's (empty: the config's): image_transport's
       .../compressed colour and .../compressedDepth depth are read by their names; unaligned depth
       (/camera/depth/image_rect_raw) needs depth_camera_info_topic:=/camera/depth/camera_info. -->
  <arg name="color_topic" default=""/>
  <arg name="depth_topic" default=""/>
  <arg name="depth_camera_info_topic" default=""/>

  <!-- One id per roslaunch run (a new roslaunch on the same roscore gets a new one): a respawned
       mapper resumes its own run's autosave and a respawned localizer knows its own run's plan,
       never a previous launch's (vln_ros::launch_run_id). -->
  <param name="/vln/launch_id" value="$(anon vln_launch)"/>

  <param name="/use_sim_time" value="true"/>

  <node pkg="rosbag" type="play" name="rosbag_play" output="screen" required="$(arg exit_at_end)"
        args="--clock --quiet --delay $(arg delay_s) --rate $(arg rate) --start $(arg start_s) $(arg bag)"/>

  <node pkg="vln" type="vln_parser" name="vln_parser" output="screen" respawn="true" respawn_delay="1">
    <rosparam file="$(arg parser_config)" command="load"/>
  </node>
  <node pkg="vln" type="vln_mapper" name="vln_mapper" output="screen" respawn="true" respawn_delay="1">
    <rosparam file="$(arg mapper_config)" command="load"/>
    <param name="encoder" value="$(arg encoder)"/>
    <param name="profile" value="$(arg profile_file)"/>
    <param name="visual_encoder/model_path" value="$(arg visual_encoder)"/>
    <param name="text_encoder/model_path" value="$(arg text_encoder)"/>
    <env name="VLN_SIMD" value="$(arg simd)"/>
    <param if="$(eval color_topic != '')" name="topics/color" value="$(arg color_topic)"/>
    <param if="$(eval depth_topic != '')" name="topics/depth" value="$(arg depth_topic)"/>
    <param if="$(eval depth_camera_info_topic != '')" name="topics/depth_camera_info"
           value="$(arg depth_camera_info_topic)"/>
  </node>
  <node pkg="vln" type="vln_localizer" name="vln_localizer" output="screen" respawn="true" respawn_delay="1">
    <rosparam file="$(arg localizer_config)" command="load"/>
    <param name="text_encoder/model_path" value="$(arg text_encoder)"/>
  </node>

  <node if="$(arg rviz)" pkg="rviz" type="rviz" name="rviz" args="-d $(find vln)/config/vln.rviz"/>
</launch>
