<?xml version="1.0"?>
<package format="2">
  <name>lfd_robot_control</name>
  <version>0.1.0</version>
  <description>Robot control server: ROS-Industrial driver interface over a simulated controller or simple_message.</description>
  <maintainer email="maintainers@example.com">LfD stack maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>lfd_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
</package>
