"""The thesis use case as data: the workcell of lfd_scene_sync (objects and task origin)
and the robot cells of lfd_robots, loaded the way the nodes load them."""
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[4]
WORKCELL = REPO / "src/lfd_scene_sync/scenes/usecase_workcell.yaml"
CELLS = ("gp8", "irb1600")


def cell_paths(cell):
    """(xacro, srdf, grasp_data) paths of a robot cell of robots/."""
    root = REPO / "robots" / cell
    return root / f"urdf/{cell}_cell.xacro", root / f"config/{cell}.srdf", root / "config/grasp_data.yaml"


def workcell(path=WORKCELL):
    """(objects id -> WorldObject, task origin 4x4) of a scene file, through the scene
    server's file reader and message conversion."""
    from lfd_scene_sync import messages, scene_file
    from lfd_scene_sync.geometry import pose_to_matrix
    from lfd_task_planner.task.scene_messages import world_objects

    loaded = scene_file.load(str(path))
    msg = messages.scene_diff_to_msg(loaded.diff)
    origin = pose_to_matrix(loaded.task_origin) if loaded.task_origin is not None else np.eye(4)
    return world_objects(msg), origin


def planner(cell, config=None):
    """A TaskPlanner for a cell of robots/ (core objects, no ROS)."""
    from lfd_task_planner.description import srdf
    from lfd_task_planner.task.grasps import GraspData
    from lfd_task_planner.kinematics import ArmKinematics
    from lfd_task_planner.description.model import RobotModel
    from lfd_task_planner.task import TaskPlanner

    xacro, srdf_path, grasp = cell_paths(cell)
    model = RobotModel.from_file(xacro)
    semantic = srdf.parse(srdf_path.read_text())
    limits = REPO / "robots" / cell / "config/joint_limits.yaml"
    if limits.exists() and (config is None or config.joint_limits is None):
        import dataclasses
        from lfd_task_planner.task import PlannerConfig
        from lfd_task_planner.task.joint_limits import read_joint_limits
        config = dataclasses.replace(config or PlannerConfig(), joint_limits=read_joint_limits(limits))
    return TaskPlanner(model, ArmKinematics(model), GraspData.from_yaml(grasp.read_text()),
                       semantic.disabled_collisions, config)
