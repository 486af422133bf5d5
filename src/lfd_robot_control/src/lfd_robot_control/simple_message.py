"""Moved to `lfd_robot_control.ros_industrial.message`; this name stays for existing imports."""
import sys

from .ros_industrial import message as _new

sys.modules[__name__] = _new
