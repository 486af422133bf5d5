"""Former path of `lfd_task_planner.description.cell_generator`: this name is that module itself
(every name, private ones and patches included), so old imports keep working."""
import sys

from .description import cell_generator as _module

sys.modules[__name__] = _module
