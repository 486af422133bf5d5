"""lfd_task_planner: ROS-free core (importable without a ROS master), in layers:

- the shared vocabulary: `transforms`, `error_codes` (MoveIt's codes), `unity` (frames);
- `description/`: the robot and its cell: `model` (URDF/xacro, FK) with `xacro_compat` and
  `srdf`, `cell` (a robot as nodes load it), `cell_generator` (a cell from a support
  package) with `cell_setup` (SRDF and allowed collisions) and `joint_space_cover`, and
  `joint_convention` (controller axes); the former flat names (`robot_model`, `cell` ...)
  still import, as the same modules;
- `kinematics/`: analytic (`opw`) and numeric (`kdl_ik`) IK behind `ArmKinematics`, and the
  compute_ik / compute_fk service logic;
- `collision/`: the FCL checker, the planning world the planner checks against, and the
  physical validity of places;
- the task: `mtdf` (the task format the recorder writes) and `task/`, the planner in MTC's
  stages;
nodes (`nodes/`) only translate messages and parameters to these.
"""
