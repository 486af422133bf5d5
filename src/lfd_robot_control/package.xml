<?xml version="1.0"?>
<package format="2">
  <name>lfd_robot_control</name>
  <version>0.1.0</version>
  <description>Robot control server: ROS-Industrial driver interface (joint_states, robot_status, feedback_states, joint_path_command, stop_motion, get_robot_info) over a simulated controller or a simple_message controller, plus a simulated simple_message controller.</description>
  <maintainer email="maintainers@example.com">LfD stack maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>rospy</exec_depend>
  <exec_depend>lfd_msgs</exec_depend>
  <exec_depend>lfd_task_planner</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
</package>
