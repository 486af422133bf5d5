"""lfd_robot_control: ROS-free core modules (importable without a ROS master)."""
