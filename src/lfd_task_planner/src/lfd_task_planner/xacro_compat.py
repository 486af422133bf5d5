"""Former path of `lfd_task_planner.description.xacro_compat`: this name is that module
itself (every name, private ones and patches included), so old imports keep working;
`python -m lfd_task_planner.xacro_compat` runs its command line."""
import sys

from .description import xacro_compat as _module

if __name__ == "__main__":
    sys.exit(_module.main())
sys.modules[__name__] = _module
