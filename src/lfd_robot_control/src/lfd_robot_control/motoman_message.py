"""Moved to `lfd_robot_control.motoros.message`; this name stays for existing imports."""
import sys

from .motoros import message as _new

sys.modules[__name__] = _new
