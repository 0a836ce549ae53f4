<!-- The vln-ros nodes on the simulated LoCoBot. Nodes are added here as they are implemented
     (see README "Status"). Each node reads config/<node>.yaml into its private namespace. -->
<launch>
  <arg name="parser_config" default="$(find vln)/config/vln_parser.yaml"/>

  <node pkg="vln" type="vln_parser" name="vln_parser" output="screen" required="true">
    <rosparam file="$(arg parser_config)" command="load"/>
  </node>
</launch>
