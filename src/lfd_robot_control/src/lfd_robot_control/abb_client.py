"""Moved to `lfd_robot_control.abb_rapid.client`; this name stays for existing imports."""
import sys

from .abb_rapid import client as _new

sys.modules[__name__] = _new
