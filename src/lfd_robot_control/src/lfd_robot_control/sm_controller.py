"""Moved to `lfd_robot_control.simulated.ros_industrial`; this name stays for existing imports."""
import sys

from .simulated import ros_industrial as _new

if __name__ == "__main__":          # `python -m lfd_robot_control.sm_controller` as documented before
    sys.exit(_new.main())
sys.modules[__name__] = _new
