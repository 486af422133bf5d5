<?xml version="1.0"?>
<!-- Helpers shared by the arm macros of lfd_robots. -->
<robot xmlns:xacro="http://ros.org/wiki/xacro">

  <!-- Colours (RGBA). -->
  <xacro:property name="lfd_rgba_yaskawa_blue" value="${33/255} ${38/255} ${191/255} 1.0"/>
  <xacro:property name="lfd_rgba_abb_orange" value="0.7372549 0.3490196 0.1607843 1"/>
  <xacro:property name="lfd_rgba_gripper_grey" value="0.35 0.35 0.37 1"/>

  <!--
    One arm link. With use_meshes true, visual and collision are the given mesh URIs
    placed at the link origin; otherwise both use the primitive passed as block
    (an element whose children are an <origin> and a <geometry>).
  -->
  <xacro:macro name="lfd_arm_link"
               params="name use_meshes visual_mesh collision_mesh material_name rgba **primitive">
    <link name="${name}">
      <visual>
        <xacro:if value="${use_meshes}">
          <origin xyz="0 0 0" rpy="0 0 0"/>
          <geometry>
            <mesh filename="${visual_mesh}"/>
          </geometry>
        </xacro:if>
        <xacro:unless value="${use_meshes}">
          <xacro:insert_block name="primitive"/>
        </xacro:unless>
        <material name="${material_name}">
          <color rgba="${rgba}"/>
        </material>
      </visual>
      <collision>
        <xacro:if value="${use_meshes}">
          <origin xyz="0 0 0" rpy="0 0 0"/>
          <geometry>
            <mesh filename="${collision_mesh}"/>
          </geometry>
        </xacro:if>
        <xacro:unless value="${use_meshes}">
          <xacro:insert_block name="primitive"/>
        </xacro:unless>
      </collision>
    </link>
  </xacro:macro>

</robot>
