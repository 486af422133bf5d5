"""Former path of `lfd_task_planner.description.joint_convention`: this name is that module itself
(every name, private ones and patches included), so old imports keep working."""
import sys

from .description import joint_convention as _module

sys.modules[__name__] = _module
