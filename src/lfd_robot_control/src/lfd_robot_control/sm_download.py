"""Moved to `lfd_robot_control.ros_industrial.download`; this name stays for existing imports."""
import sys

from .ros_industrial import download as _new

sys.modules[__name__] = _new
