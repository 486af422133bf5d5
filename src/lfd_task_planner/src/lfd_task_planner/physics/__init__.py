"""A physics check of a plan (MuJoCo, CPU): does what the plan builds still stand, does a
part slip in the fingers? model.py builds the MuJoCo model of the cell and its scene (MJCF
in code), check.py plays the trajectory and judges each object. What is modelled and what
is not: docs/physics.md. ROS-free; `mujoco` is imported only when a check runs."""
from .check import ObjectResult, PhysicsResult, check_plan, check_task, place_targets  # noqa: F401
from .model import PhysicsConfig, build  # noqa: F401
