"""Moved to `lfd_robot_control.ros_industrial.connection`; this name stays for existing imports."""
import sys

from .ros_industrial import connection as _new

sys.modules[__name__] = _new
