"""Moved to `lfd_robot_control.simulated.motoros`; this name stays for existing imports."""
import sys

from .simulated import motoros as _new

if __name__ == "__main__":          # `python -m lfd_robot_control.motoros_controller` as documented before
    sys.exit(_new.main())
sys.modules[__name__] = _new
