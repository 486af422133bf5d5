<?xml version="1.0"?>
<!-- Cell 'irb1600' - ABB IRB 1600-6/1.2 with the use-case two-finger gripper on its flange. -->
<robot name="irb1600_cell" xmlns:xacro="http://ros.org/wiki/xacro">
  <!-- true - arm links use the abb_irb1600_support meshes; false - primitives only -->
  <xacro:arg name="use_meshes" default="false"/>

  <xacro:include filename="$(find lfd_robots)/irb1600/urdf/irb1600_macro.xacro"/>
  <xacro:include filename="$(find lfd_robots)/gripper/urdf/two_finger_gripper.xacro"/>

  <xacro:lfd_abb_irb1600_6_12 prefix="" use_meshes="$(arg use_meshes)"/>
  <xacro:lfd_two_finger_gripper prefix="" parent="flange"/>
</robot>
