<?xml version="1.0"?>
<package format="2">
  <name>lfd_robots</name>
  <version>0.1.0</version>
  <description>
    Robot cells of the LfD pick-and-place stack: Motoman GP8 and ABB IRB 1600-6/1.2
    arms (ROS-Industrial frame conventions, primitive or support-package geometry)
    with the use-case two-finger gripper, plus their grasp and joint-name configs.
  </description>
  <maintainer email="maintainers@example.com">LfD stack maintainers</maintainer>
  <license>BSD-3-Clause</license>

  <buildtool_depend>catkin</buildtool_depend>

  <exec_depend>xacro</exec_depend>

  <export>
    <architecture_independent/>
  </export>
</package>
