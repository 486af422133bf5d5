<?xml version="1.0"?>
<!--
  The use-case two-finger parallel gripper (appendix B of the thesis), as a
  macro - lfd_two_finger_gripper(prefix, parent, xyz:='0 0 0', rpy:='0 pi/2 0').

  Mounting - xyz and rpy place gripper_base in 'parent'. The defaults suit a
  ROS-I 'flange' (x out of the tool plate), as in the gp8 and irb1600 cells.
  On the ROS-I 'tool0' (z out of the tool plate, every support package has it)
  mount with rpy="0 0 0" - gripper_base then coincides with tool0 (approach
  along tool0's z, closing along its y). Where tool0 is the flange turned by
  pi/2 about y (ABB, KUKA, GP8) both mounts give the same gripper pose; other
  arms turn tool0 about z as well (Fanuc - rpy pi -pi/2 0 from the flange), and
  some have no flange at all (IRB 2400, GP8 support package). Generated cells
  (generate_cell) mount on tool0.

  Frames
    gripper_base  origin at the centre of the mounting face (on 'parent', normally
                  the ROS-I flange); z points away from the flange (approach
                  direction), y is the closing direction (the left finger sits at
                  +y), x = y cross z.  On a ROS-I flange (x out of the tool plate)
                  this is the mount rotation rpy "0 pi/2 0".
    left_finger / right_finger
                  origin at the centre of the finger's inner (gripping) face at the
                  palm top; both prismatic joints move along +y of gripper_base.
    tcp           fixed, same orientation as gripper_base, centred between the
                  finger pads, grasp_max_depth (0.006) inside the fingertips.

  Widths (metres, from grasp_data.yaml of appendix B)
    gap between the inner finger faces = min_finger_width + q_left - q_right
      q = (0, 0)            -> 0.030  (min_finger_width, fully closed)
      q = (0.0095, -0.0095) -> 0.049  (max_finger_width, fully open)
    each finger is gripper_finger_width (0.006) thick along y.

  Note on postures - appendix B lists pregrasp_posture [0.04, -0.04]; those values
  are not metres of travel for this gripper (0.04 per finger would open it to
  0.110).  The cells' grasp_data.yaml therefore use [0.0095, -0.0095], which is
  exactly the fully open joint state, so joint values and widths agree.
-->
<robot xmlns:xacro="http://ros.org/wiki/xacro">
  <xacro:include filename="$(find lfd_robots)/common/urdf/link_geometry.xacro"/>

  <xacro:property name="lfd_grip_min_width" value="0.030"/>
  <xacro:property name="lfd_grip_max_width" value="0.049"/>
  <xacro:property name="lfd_grip_finger_thickness" value="0.006"/>
  <xacro:property name="lfd_grip_finger_length" value="0.05"/>
  <xacro:property name="lfd_grip_finger_depth" value="0.02"/>
  <xacro:property name="lfd_grip_palm_height" value="0.03"/>
  <xacro:property name="lfd_grip_palm_x" value="0.04"/>
  <xacro:property name="lfd_grip_palm_y" value="0.07"/>
  <xacro:property name="lfd_grip_grasp_depth" value="0.006"/>
  <!-- travel per finger = (max_width - min_width) / 2, written out so the limits read 0.0095 -->
  <xacro:property name="lfd_grip_finger_travel" value="0.0095"/>
  <xacro:property name="lfd_grip_finger_effort" value="20.0"/>
  <xacro:property name="lfd_grip_finger_velocity" value="0.1"/>

  <!-- side - +1 for the left finger, -1 for the right one -->
  <xacro:macro name="lfd_gripper_finger" params="name side">
    <link name="${name}">
      <visual>
        <origin xyz="0 ${side * lfd_grip_finger_thickness / 2} ${lfd_grip_finger_length / 2}" rpy="0 0 0"/>
        <geometry><box size="${lfd_grip_finger_depth} ${lfd_grip_finger_thickness} ${lfd_grip_finger_length}"/></geometry>
        <material name="lfd_gripper_grey"><color rgba="${lfd_rgba_gripper_grey}"/></material>
      </visual>
      <collision>
        <origin xyz="0 ${side * lfd_grip_finger_thickness / 2} ${lfd_grip_finger_length / 2}" rpy="0 0 0"/>
        <geometry><box size="${lfd_grip_finger_depth} ${lfd_grip_finger_thickness} ${lfd_grip_finger_length}"/></geometry>
      </collision>
    </link>
  </xacro:macro>

  <xacro:macro name="lfd_two_finger_gripper" params="prefix parent xyz:='0 0 0' rpy:='0 ${pi/2} 0'">

    <link name="${prefix}gripper_base">
      <visual>
        <origin xyz="0 0 ${lfd_grip_palm_height / 2}" rpy="0 0 0"/>
        <geometry><box size="${lfd_grip_palm_x} ${lfd_grip_palm_y} ${lfd_grip_palm_height}"/></geometry>
        <material name="lfd_gripper_grey"><color rgba="${lfd_rgba_gripper_grey}"/></material>
      </visual>
      <collision>
        <origin xyz="0 0 ${lfd_grip_palm_height / 2}" rpy="0 0 0"/>
        <geometry><box size="${lfd_grip_palm_x} ${lfd_grip_palm_y} ${lfd_grip_palm_height}"/></geometry>
      </collision>
    </link>

    <xacro:lfd_gripper_finger name="${prefix}left_finger" side="1"/>
    <xacro:lfd_gripper_finger name="${prefix}right_finger" side="-1"/>
    <link name="${prefix}tcp"/>

    <joint name="${prefix}gripper_mount" type="fixed">
      <parent link="${parent}"/>
      <child link="${prefix}gripper_base"/>
      <origin xyz="${xyz}" rpy="${rpy}"/>
    </joint>

    <joint name="${prefix}joint_left_finger" type="prismatic">
      <parent link="${prefix}gripper_base"/>
      <child link="${prefix}left_finger"/>
      <origin xyz="0 ${lfd_grip_min_width / 2} ${lfd_grip_palm_height}" rpy="0 0 0"/>
      <axis xyz="0 1 0"/>
      <limit lower="0" upper="${lfd_grip_finger_travel}"
             effort="${lfd_grip_finger_effort}" velocity="${lfd_grip_finger_velocity}"/>
    </joint>

    <joint name="${prefix}joint_right_finger" type="prismatic">
      <parent link="${prefix}gripper_base"/>
      <child link="${prefix}right_finger"/>
      <origin xyz="0 ${-lfd_grip_min_width / 2} ${lfd_grip_palm_height}" rpy="0 0 0"/>
      <axis xyz="0 1 0"/>
      <limit lower="${-lfd_grip_finger_travel}" upper="0"
             effort="${lfd_grip_finger_effort}" velocity="${lfd_grip_finger_velocity}"/>
    </joint>

    <joint name="${prefix}gripper_base-tcp" type="fixed">
      <parent link="${prefix}gripper_base"/>
      <child link="${prefix}tcp"/>
      <origin xyz="0 0 ${lfd_grip_palm_height + lfd_grip_finger_length - lfd_grip_grasp_depth}" rpy="0 0 0"/>
    </joint>
  </xacro:macro>
</robot>
