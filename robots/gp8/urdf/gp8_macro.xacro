<?xml version="1.0"?>
<!--
  Yaskawa Motoman GP8 arm for the lfd_robots cells.

  Kinematics (link and joint names, origins, axes, limits) follow the
  ROS-Industrial package motoman_gp8_support. One addition - a 'flange' link
  on link_6_t at the tool-plate face; tool0 hangs below it, so tool0 keeps its
  pose relative to link_6_t.

  Geometry - by default one primitive per link, sized from the bounding box of
  the support package's collision mesh plus about 5 mm. use_meshes:=true swaps
  in the support package's meshes (package://motoman_gp8_support/...).
-->
<robot xmlns:xacro="http://ros.org/wiki/xacro">
  <xacro:include filename="$(find lfd_robots)/common/urdf/link_geometry.xacro"/>

  <xacro:macro name="lfd_motoman_gp8" params="prefix use_meshes:=false">
    <xacro:property name="gp8_mesh_dir" value="package://motoman_gp8_support/meshes"/>

    <!-- links -->
    <xacro:lfd_arm_link name="${prefix}base_link" use_meshes="${use_meshes}"
        visual_mesh="${gp8_mesh_dir}/visual/gp8_base_link.stl"
        collision_mesh="${gp8_mesh_dir}/collision/gp8_base_link.stl"
        material_name="lfd_yaskawa_blue" rgba="${lfd_rgba_yaskawa_blue}">
      <primitive>
        <origin xyz="-0.02 0 0.1025" rpy="0 0 0"/>
        <geometry><box size="0.25 0.21 0.205"/></geometry>
      </primitive>
    </xacro:lfd_arm_link>

    <xacro:lfd_arm_link name="${prefix}link_1_s" use_meshes="${use_meshes}"
        visual_mesh="${gp8_mesh_dir}/visual/gp8_link_1_s.stl"
        collision_mesh="${gp8_mesh_dir}/collision/gp8_link_1_s.stl"
        material_name="lfd_yaskawa_blue" rgba="${lfd_rgba_yaskawa_blue}">
      <primitive>
        <origin xyz="0.0025 0 -0.04" rpy="0 0 0"/>
        <geometry><box size="0.215 0.18 0.21"/></geometry>
      </primitive>
    </xacro:lfd_arm_link>

    <xacro:lfd_arm_link name="${prefix}link_2_l" use_meshes="${use_meshes}"
        visual_mesh="${gp8_mesh_dir}/visual/gp8_link_2_l.stl"
        collision_mesh="${gp8_mesh_dir}/collision/gp8_link_2_l.stl"
        material_name="lfd_yaskawa_blue" rgba="${lfd_rgba_yaskawa_blue}">
      <primitive>
        <origin xyz="-0.015 0 0.1675" rpy="0 0 0"/>
        <geometry><box size="0.17 0.24 0.475"/></geometry>
      </primitive>
    </xacro:lfd_arm_link>

    <xacro:lfd_arm_link name="${prefix}link_3_u" use_meshes="${use_meshes}"
        visual_mesh="${gp8_mesh_dir}/visual/gp8_link_3_u.stl"
        collision_mesh="${gp8_mesh_dir}/collision/gp8_link_3_u.stl"
        material_name="lfd_yaskawa_blue" rgba="${lfd_rgba_yaskawa_blue}">
      <primitive>
        <origin xyz="-0.0175 0 0.025" rpy="0 0 0"/>
        <geometry><box size="0.185 0.16 0.17"/></geometry>
      </primitive>
    </xacro:lfd_arm_link>

    <!-- forearm - the wrist end is a fork around link_5_b, so its collision is a body box
         and one box per fork arm (the tool plate turns between the arms); the visual is
         one box -->
    <link name="${prefix}link_4_r">
      <xacro:if value="${use_meshes}">
        <visual>
          <origin xyz="0 0 0" rpy="0 0 0"/>
          <geometry><mesh filename="${gp8_mesh_dir}/visual/gp8_link_4_r.stl"/></geometry>
          <material name="lfd_yaskawa_blue"><color rgba="${lfd_rgba_yaskawa_blue}"/></material>
        </visual>
        <collision>
          <origin xyz="0 0 0" rpy="0 0 0"/>
          <geometry><mesh filename="${gp8_mesh_dir}/collision/gp8_link_4_r.stl"/></geometry>
        </collision>
      </xacro:if>
      <xacro:unless value="${use_meshes}">
        <visual>
          <origin xyz="-0.1165 0 0" rpy="0 0 0"/>
          <geometry><box size="0.315 0.12 0.12"/></geometry>
          <material name="lfd_yaskawa_blue"><color rgba="${lfd_rgba_yaskawa_blue}"/></material>
        </visual>
        <collision>
          <origin xyz="-0.167 0 0" rpy="0 0 0"/>
          <geometry><box size="0.214 0.12 0.12"/></geometry>
        </collision>
        <collision>
          <origin xyz="-0.0095 0.04575 0" rpy="0 0 0"/>
          <geometry><box size="0.101 0.0285 0.12"/></geometry>
        </collision>
        <collision>
          <origin xyz="-0.0095 -0.04575 0" rpy="0 0 0"/>
          <geometry><box size="0.101 0.0285 0.12"/></geometry>
        </collision>
      </xacro:unless>
    </link>

    <xacro:lfd_arm_link name="${prefix}link_5_b" use_meshes="${use_meshes}"
        visual_mesh="${gp8_mesh_dir}/visual/gp8_link_5_b.stl"
        collision_mesh="${gp8_mesh_dir}/collision/gp8_link_5_b.stl"
        material_name="lfd_yaskawa_blue" rgba="${lfd_rgba_yaskawa_blue}">
      <primitive>
        <origin xyz="0.0175 0 0" rpy="0 0 0"/>
        <geometry><box size="0.125 0.08 0.09"/></geometry>
      </primitive>
    </xacro:lfd_arm_link>

    <!-- tool plate - a disc about x that ends at the flange face (x = 0.080) -->
    <xacro:lfd_arm_link name="${prefix}link_6_t" use_meshes="${use_meshes}"
        visual_mesh="${gp8_mesh_dir}/visual/gp8_link_6_t.stl"
        collision_mesh="${gp8_mesh_dir}/collision/gp8_link_6_t.stl"
        material_name="lfd_yaskawa_blue" rgba="${lfd_rgba_yaskawa_blue}">
      <primitive>
        <origin xyz="0.0725 0 0" rpy="0 ${pi/2} 0"/>
        <geometry><cylinder radius="0.031" length="0.015"/></geometry>
      </primitive>
    </xacro:lfd_arm_link>

    <link name="${prefix}flange"/>
    <link name="${prefix}tool0"/>
    <link name="${prefix}base"/>

    <!-- joints (numbers as in motoman_gp8_support) -->
    <joint name="${prefix}joint_1_s" type="revolute">
      <parent link="${prefix}base_link"/>
      <child link="${prefix}link_1_s"/>
      <origin xyz="0 0 0.330" rpy="0 0 0"/>
      <axis xyz="0 0 1"/>
      <limit lower="-2.9670" upper="2.9670" effort="150.92" velocity="7.9412"/>
    </joint>
    <joint name="${prefix}joint_2_l" type="revolute">
      <parent link="${prefix}link_1_s"/>
      <child link="${prefix}link_2_l"/>
      <origin xyz="0.040 0 0" rpy="0 0 0"/>
      <axis xyz="0 1 0"/>
      <limit lower="-1.1344" upper="2.5307" effort="176.4" velocity="6.7495"/>
    </joint>
    <joint name="${prefix}joint_3_u" type="revolute">
      <parent link="${prefix}link_2_l"/>
      <child link="${prefix}link_3_u"/>
      <origin xyz="0 0 0.345" rpy="0 0 0"/>
      <axis xyz="0 -1 0"/>
      <limit lower="-1.2217" upper="3.3161" effort="107.56" velocity="9.0757"/>
    </joint>
    <joint name="${prefix}joint_4_r" type="revolute">
      <parent link="${prefix}link_3_u"/>
      <child link="${prefix}link_4_r"/>
      <origin xyz="0.340 0 0.040" rpy="0 0 0"/>
      <axis xyz="-1 0 0"/>
      <limit lower="-3.3161" upper="3.3161" effort="55.86" velocity="9.5993"/>
    </joint>
    <joint name="${prefix}joint_5_b" type="revolute">
      <parent link="${prefix}link_4_r"/>
      <child link="${prefix}link_5_b"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <axis xyz="0 -1 0"/>
      <limit lower="-2.3561" upper="2.3561" effort="32.68" velocity="9.5993"/>
    </joint>
    <joint name="${prefix}joint_6_t" type="revolute">
      <parent link="${prefix}link_5_b"/>
      <child link="${prefix}link_6_t"/>
      <origin xyz="0 0 0" rpy="0 0 0"/>
      <axis xyz="-1 0 0"/>
      <limit lower="-6.2944" upper="6.2944" effort="22.54" velocity="17.4845"/>
    </joint>

    <!-- flange - x out of the tool plate, same orientation as link_6_t -->
    <joint name="${prefix}joint_6_t-flange" type="fixed">
      <parent link="${prefix}link_6_t"/>
      <child link="${prefix}flange"/>
      <origin xyz="0.080 0 0" rpy="0 0 0"/>
    </joint>
    <!-- tool0 - z out of the tool plate; same pose w.r.t. link_6_t as in the support package -->
    <joint name="${prefix}flange-tool0" type="fixed">
      <parent link="${prefix}flange"/>
      <child link="${prefix}tool0"/>
      <origin xyz="0 0 0" rpy="3.1415926 -1.570796 0"/>
    </joint>

    <!-- base - the controller's robot frame, 0.330 above base_link (height of the joint_2_l axis) -->
    <joint name="${prefix}base_link-base" type="fixed">
      <parent link="${prefix}base_link"/>
      <child link="${prefix}base"/>
      <origin xyz="0 0 0.330" rpy="0 0 0"/>
    </joint>
  </xacro:macro>
</robot>
