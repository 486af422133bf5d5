"""Moved to `lfd_robot_control.simulated.abb_rapid`; this name stays for existing imports."""
import sys

from .simulated import abb_rapid as _new

if __name__ == "__main__":          # `python -m lfd_robot_control.abb_controller` as documented before
    sys.exit(_new.main())
sys.modules[__name__] = _new
