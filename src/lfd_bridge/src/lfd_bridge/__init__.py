"""lfd_bridge: ROS-free core modules (importable without a ROS master)."""
