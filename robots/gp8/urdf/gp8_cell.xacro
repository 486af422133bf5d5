<?xml version="1.0"?>
<!-- Cell 'gp8' - Motoman GP8 with the use-case two-finger gripper on its flange. -->
<robot name="gp8_cell" xmlns:xacro="http://ros.org/wiki/xacro">
  <!-- true - arm links use the motoman_gp8_support meshes; false - primitives only -->
  <xacro:arg name="use_meshes" default="false"/>

  <xacro:include filename="$(find lfd_robots)/gp8/urdf/gp8_macro.xacro"/>
  <xacro:include filename="$(find lfd_robots)/gripper/urdf/two_finger_gripper.xacro"/>

  <xacro:lfd_motoman_gp8 prefix="" use_meshes="$(arg use_meshes)"/>
  <xacro:lfd_two_finger_gripper prefix="" parent="flange"/>
</robot>
