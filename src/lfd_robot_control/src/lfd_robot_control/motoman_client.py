"""Moved to `lfd_robot_control.motoros.client`; this name stays for existing imports."""
import sys

from .motoros import client as _new

sys.modules[__name__] = _new
