"""Moved to `lfd_robot_control.ros_industrial.streaming`; this name stays for existing imports."""
import sys

from .ros_industrial import streaming as _new

sys.modules[__name__] = _new
