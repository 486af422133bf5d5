"""Moved to `lfd_robot_control.simulated.base`; this name stays for existing imports."""
import sys

from .simulated import base as _new

sys.modules[__name__] = _new
