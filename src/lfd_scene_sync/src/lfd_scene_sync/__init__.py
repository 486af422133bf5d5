"""lfd_scene_sync: ROS-free core modules (importable without a ROS master)."""
