"""The robot and cell description lives in lfd_task_planner.description (issue 22 item 2):
the former flat module names are those modules themselves, `python -m` runs the xacro
command line under either name, and the collision checker and the joint-space cover run
the same numba kernels (collision/kernels.py). No ROS master."""
import importlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
MOVED = {"robot_model": "model", "srdf": "srdf", "xacro_compat": "xacro_compat", "cell": "cell",
         "cell_generator": "cell_generator", "cell_setup": "cell_setup", "link_cover": "joint_space_cover",
         "joint_convention": "joint_convention"}


@pytest.mark.parametrize("old", sorted(MOVED))
def test_old_name_is_the_new_module(old):
    new = importlib.import_module(f"lfd_task_planner.description.{MOVED[old]}")
    assert importlib.import_module(f"lfd_task_planner.{old}") is new
    package = importlib.import_module("lfd_task_planner")
    assert getattr(package, old) is new


def test_documented_imports():
    from lfd_task_planner.cell import load_robot
    from lfd_task_planner.joint_convention import j23_coupling
    from lfd_task_planner.robot_model import RobotModel, expand_xacro
    from lfd_task_planner.description import cell, joint_convention, model
    assert (RobotModel, expand_xacro, load_robot, j23_coupling) == \
        (model.RobotModel, model.expand_xacro, cell.load_robot, joint_convention.j23_coupling)


@pytest.mark.parametrize("module", ["lfd_task_planner.xacro_compat", "lfd_task_planner.description.xacro_compat"])
def test_xacro_command_line_under_both_names(module):
    xacro = REPO / "robots/gp8/urdf/gp8_cell.xacro"
    proc = subprocess.run([sys.executable, "-m", module, str(xacro), "use_meshes:=false"],
                          capture_output=True, text=True, timeout=120, env=os.environ.copy())
    assert proc.returncode == 0, proc.stderr
    from lfd_task_planner.description.model import RobotModel
    assert RobotModel.from_xml(proc.stdout).joint_names[0] == "joint_1_s"


def test_checker_and_cover_share_the_kernels():
    from lfd_task_planner.collision import checker, kernels
    from lfd_task_planner.description import joint_space_cover as cover
    assert checker.moving_frames is kernels.moving_frames and checker.broad_phase is kernels.broad_phase
    assert cover.frames_batch is kernels.frames_batch and cover.overlap_batch is kernels.overlap_batch
    assert not [n for n, v in vars(cover).items() if hasattr(v, "py_func") and v.__module__ != kernels.__name__]
    assert not [n for n, v in vars(checker).items() if hasattr(v, "py_func") and v.__module__ != kernels.__name__]


def test_checker_and_cover_frames_agree():
    from lfd_task_planner.collision import CollisionChecker
    from lfd_task_planner.description.joint_space_cover import LinkGeometry
    from lfd_task_planner.description.model import RobotModel, expand_xacro
    model = RobotModel.from_xml(expand_xacro(str(REPO / "robots/irb1600/urdf/irb1600_cell.xacro")))
    links = [n for n in model.link_order if model.links[n].collisions]
    cover, checker = LinkGeometry(model, links), CollisionChecker(model)
    rng = np.random.default_rng(1)
    for q in rng.uniform(-2.0, 2.0, (5, len(model.joint_names))):
        frames = cover.frames(q)[0]
        poses = checker.link_poses(q, links)
        reference = model.link_transforms(dict(zip(model.joint_names, q)))
        for link in links:
            moving, offset = model.rigidly_attached(link)
            t = np.eye(4)
            t[:3] = frames[cover.frame_of[moving]]
            np.testing.assert_allclose(t @ offset, poses[link], atol=1e-12)
            np.testing.assert_allclose(poses[link], reference[link], atol=1e-9)
