<?xml version="1.0"?>
<package format="2">
  <name>lfd_msgs</name>
  <version>0.1.0</version>
  <description>
    Message, service and action types of the LfD stack: our own task planning
    interface plus types that are wire-identical (same layout and md5sum) to
    moveit_msgs 0.11.4, industrial_msgs, octomap_msgs, object_recognition_msgs
    and control_msgs types, defined here under the lfd_msgs package name.
  </description>
  <maintainer email="maintainers@example.com">LfD stack maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <build_depend>message_generation</build_depend>
  <exec_depend>message_runtime</exec_depend>

  <depend>std_msgs</depend>
  <depend>geometry_msgs</depend>
  <depend>sensor_msgs</depend>
  <depend>shape_msgs</depend>
  <depend>trajectory_msgs</depend>
  <depend>actionlib_msgs</depend>
</package>
