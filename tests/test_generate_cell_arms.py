"""Cells made with the one command from the five ROS-Industrial support packages in
../shared/ros-industrial (issue 13, done-when): each generated through generate_cell's
main() (one through `rosrun lfd_task_planner generate_cell`), its forward kinematics
compared with the package's own URDF expanded independently (the pinned `xacro` command,
URDF parsed here with ElementTree), IK on random poses, and the use-case task planned on
it (lfd_demo.usecase's workcell, tests/data/usecase_task.mtdf.yaml) from the cell's default
start, or the named reason why the arm cannot. One generated cell then runs on the real
nodes: scene server, kinematics_node, task_planner_node, control_server_node.

Skipped without ../shared."""
import importlib.machinery
import importlib.util
import math
import os
import subprocess
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
ROS_INDUSTRIAL = REPO.parent / "shared" / "ros-industrial"
pytestmark = pytest.mark.skipif(not ROS_INDUSTRIAL.is_dir(), reason="../shared is absent")
TASK = REPO / "tests/data/usecase_task.mtdf.yaml"

# name: (input of generate_cell, the package's robot description for the FK reference,
#        controller protocol, what the use case gives: "plans" or the reason it cannot)
ARMS = {
    "gp8": ("motoman_gp8_support/urdf/gp8.xacro", "motoman_gp8_support/urdf/gp8.xacro", "motoros", "plans"),
    "irb1600": ("abb_irb1600_support/urdf/irb1600_6_12_macro.xacro", "abb_irb1600_support/urdf/irb1600_6_12.xacro",
                "abb_rapid", "plans"),
    "irb2400": ("abb_irb2400_support/urdf/irb2400.urdf", "abb_irb2400_support/urdf/irb2400.xacro", "abb_rapid",
                "plans"),
    "kr6": ("kuka_kr6_support/urdf/kr6r900sixx_macro.xacro", "kuka_kr6_support/urdf/kr6r900sixx.xacro",
            "kuka_rsi", "plans"),
    "lrmate": ("fanuc_lrmate200ic_support/urdf/lrmate200ic.xacro", "fanuc_lrmate200ic_support/urdf/lrmate200ic.xacro",
               "ros_industrial", "plans"),
}
# the joint convention each cell's controller.yaml states (1-based, as written there): the
# Fanuc J2/J3 linkage (fanuc_driver J23_factor 1), the IRB 2400's (abb_driver J23_coupled)
COUPLINGS = {"gp8": [], "irb1600": [], "irb2400": [{"axis": 3, "from": 2, "factor": 1.0}], "kr6": [],
             "lrmate": [{"axis": 3, "from": 2, "factor": -1.0}]}
BY_COMMAND = "irb2400"          # made with the real rosrun command; the others through main()


@pytest.fixture(scope="module")
def package_path():
    saved = os.environ.get("ROS_PACKAGE_PATH", "")
    if str(ROS_INDUSTRIAL) not in saved.split(os.pathsep):
        os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join(p for p in (saved, str(ROS_INDUSTRIAL)) if p)
    yield os.environ["ROS_PACKAGE_PATH"]
    os.environ["ROS_PACKAGE_PATH"] = saved


def _generate_cell_main():
    path = REPO / "src/lfd_task_planner/nodes/generate_cell"
    loader = importlib.machinery.SourceFileLoader("generate_cell_node", str(path))
    module = importlib.util.module_from_spec(importlib.util.spec_from_loader(loader.name, loader))
    loader.exec_module(module)
    return module.main


@pytest.fixture(scope="module")
def cells(package_path, tmp_path_factory):
    """name -> (cell folder, seconds, printed summary)."""
    root = tmp_path_factory.mktemp("cells")
    main = _generate_cell_main()
    out = {}
    for name, (source, _, _, _) in ARMS.items():
        args = [str(ROS_INDUSTRIAL / source), "--name", name, "--out", str(root / name)]
        t0 = time.perf_counter()
        if name == BY_COMMAND:
            proc = subprocess.run(["rosrun", "lfd_task_planner", "generate_cell", *args], capture_output=True,
                                  text=True, timeout=120)
            assert proc.returncode == 0, proc.stderr
            printed = proc.stdout
        else:
            import contextlib
            import io
            buf = io.StringIO()
            with contextlib.redirect_stdout(buf):
                assert main(args) == 0
            printed = buf.getvalue()
        out[name] = (root / name, time.perf_counter() - t0, printed)
    return out


# ------------------------------------------------------------------- independent FK
def _floats(text, default):
    return [float(v) for v in text.split()] if text else list(default)


def _rpy(r, p, y):
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return np.array([[cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
                     [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
                     [-sp, cp * sr, cp * cr]])


def _axis_angle(axis, angle):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


class UrdfFk:
    """Forward kinematics straight from URDF XML (no project code)."""

    def __init__(self, text):
        root = ET.fromstring(text)
        self.parent = {}
        self.limits = {}
        for j in root.findall("joint"):
            origin = j.find("origin")
            xyz = _floats(origin.get("xyz") if origin is not None else None, (0, 0, 0))
            rpy = _floats(origin.get("rpy") if origin is not None else None, (0, 0, 0))
            axis = j.find("axis")
            t = np.eye(4)
            t[:3, :3], t[:3, 3] = _rpy(*rpy), xyz
            self.parent[j.find("child").get("link")] = (j.find("parent").get("link"), j.get("type"), j.get("name"), t,
                                                        _floats(axis.get("xyz") if axis is not None else None,
                                                                (1, 0, 0)))
            limit = j.find("limit")
            if j.get("type") in ("revolute", "prismatic") and limit is not None:
                self.limits[j.get("name")] = (float(limit.get("lower")), float(limit.get("upper")))
        self.links = [link.get("name") for link in root.findall("link")]

    def pose(self, link, q):
        if link not in self.parent:
            return np.eye(4)
        parent, kind, name, origin, axis = self.parent[link]
        motion = np.eye(4)
        if kind in ("revolute", "continuous"):
            motion[:3, :3] = _axis_angle(axis, q.get(name, 0.0))
        elif kind == "prismatic":
            motion[:3, 3] = np.asarray(axis) / np.linalg.norm(axis) * q.get(name, 0.0)
        return self.pose(parent, q) @ origin @ motion


def _reference_urdf(path, package_path):
    if path.endswith(".urdf"):
        return (ROS_INDUSTRIAL / path).read_text()
    proc = subprocess.run(["xacro", str(ROS_INDUSTRIAL / path)], capture_output=True, text=True, timeout=60,
                          env={**os.environ, "ROS_PACKAGE_PATH": package_path})
    assert proc.returncode == 0, proc.stderr
    return proc.stdout


def _load(folder):
    from lfd_task_planner.description import cell
    files = cell.locate(folder)
    robot, grasp_text = files.load()
    return files, robot, grasp_text


# ----------------------------------------------------------------------------- tests
@pytest.mark.parametrize("name", list(ARMS))
def test_cell_folder(cells, name):
    from lfd_task_planner.description import srdf
    folder, seconds, printed = cells[name]
    print(f"{name}: generated in {seconds:.1f} s")   # a figure, not a bound: bench/ measures it
    files, robot, _ = _load(folder)
    assert files.name == name and files.xacro.read_text().count("$(find ") >= 2
    xacro_text = files.xacro.read_text()
    assert str(ROS_INDUSTRIAL) not in xacro_text          # by package, not by path
    assert 'parent="tool0" rpy="0 0 0"' in xacro_text
    s = srdf.parse(files.srdf.read_text())
    assert s.name == f"{name}_cell" and [g.name for g in s.groups] == ["manipulator", "gripper"]
    assert s.group_state("home", "manipulator") is not None
    controller = yaml.safe_load(files.controller.read_text())
    assert controller["controller_protocol"] == ARMS[name][2]
    assert controller["joint_convention"]["couplings"] == COUPLINGS[name]
    assert controller["joint_convention"]["source"] and "joint convention from " in printed
    names = yaml.safe_load(files.joint_names.read_text())["controller_joint_names"]
    assert names == robot.model.chain("base_link", "tool0").joint_names
    # the arm's limits in MoveIt's joint_limits.yaml: the URDF's speeds, accelerations marked as placeholders
    from lfd_task_planner.task.joint_limits import read_joint_limits
    limits = read_joint_limits(folder / "config/joint_limits.yaml")
    assert list(limits) == names
    for j, lim in limits.items():
        assert lim.max_velocity == pytest.approx(robot.model.joints[j].velocity, abs=1e-6)
        assert lim.max_acceleration == pytest.approx(robot.model.joints[j].velocity / 0.5, abs=1e-5)
    assert "placeholder" in yaml.safe_load((folder / "config/joint_limits.yaml").read_text())["source"]["acceleration"]
    grasp = yaml.safe_load(files.grasp_data.read_text())
    assert grasp["hand"]["eef_parent_link"] == "tool0" and grasp["hand"]["tcp_link"] == "tcp"
    assert (folder / "package.xml").is_file()
    assert "analytic IK" in printed and "home [" in printed


@pytest.mark.parametrize("name", list(ARMS))
def test_forward_kinematics_equal_the_support_package(cells, name, package_path):
    reference = UrdfFk(_reference_urdf(ARMS[name][1], package_path))
    _, robot, _ = _load(cells[name][0])
    model = robot.model
    arm_links = [link for link in reference.links if link in model.links]
    assert {"base_link", "tool0", "link_1" if "link_1" in model.links else model.link_order[1]} <= set(arm_links)
    rng = np.random.default_rng(13)
    worst = 0.0
    for _ in range(40):
        q = {j: rng.uniform(lo, hi) for j, (lo, hi) in reference.limits.items()}
        mine = model.link_transforms(q)
        for link in arm_links:
            worst = max(worst, float(np.abs(mine[link] - reference.pose(link, q)).max()))
    assert worst < 1e-9, f"{name}: FK differs by {worst:.2e}"
    # the gripper sits on tool0 with tool0's axes: approach = tool0's z
    t = model.link_transforms({})
    assert np.allclose(t["gripper_base"], t["tool0"], atol=1e-12)
    assert np.allclose(np.linalg.inv(t["tool0"]) @ t["tcp"][:, 3], [0, 0, 0.074, 1], atol=1e-12)


@pytest.mark.parametrize("name", list(ARMS))
def test_inverse_kinematics_on_random_poses(cells, name):
    from lfd_task_planner.kinematics import ArmKinematics
    _, robot, _ = _load(cells[name][0])
    kin = yaml.safe_load((cells[name][0] / "config/kinematics.yaml").read_text())["manipulator"]
    arm = ArmKinematics(robot.model, "base_link", "tool0")
    assert arm.method == kin["solver"] == "analytic"
    rng = np.random.default_rng(7)
    lo, hi = arm.chain.lower, arm.chain.upper
    found = 0
    for _ in range(300):
        q = rng.uniform(lo, hi)
        target = arm.fk(q)
        sols = arm.ik(target, seed=np.zeros(len(q)))
        if sols:
            s = sols[0]
            assert arm.chain.within_limits(s)
            assert np.abs(arm.fk(s) - target).max() < 1e-6
            found += 1
    assert found == 300, f"{name}: IK found {found} of 300"


@pytest.mark.parametrize("name", list(ARMS))
def test_use_case_plans_or_says_why(cells, name):
    from lfd_demo.usecase import workcell
    from lfd_task_planner import mtdf
    from lfd_task_planner.description import cell
    from lfd_task_planner.kinematics import ArmKinematics
    from lfd_task_planner.task import TaskPlanner
    from lfd_task_planner.task.grasps import GraspData
    _, robot, grasp = _load(cells[name][0])
    objects, origin = workcell()
    planner = TaskPlanner(robot.model, ArmKinematics(robot.model, *robot.groups["manipulator"]),
                          GraspData.from_yaml(grasp), robot.disabled_pairs)
    result = planner.plan(mtdf.parse(TASK.read_text()), objects, origin, cell.default_start(robot), 30.0)
    expected = ARMS[name][3]
    if expected == "plans":
        assert result.code == 1, f"{name}: {result.message}"
        assert len(result.trajectory.segments) > 0 and result.trajectory.duration > 0
    else:
        assert result.code != 1 and expected in result.message, result.message


def test_cells_are_found_by_folder_package_and_name(cells, package_path):
    from lfd_task_planner.description import cell
    folder = cells["kr6"][0]
    assert cell.locate(folder).xacro == folder.resolve() / "urdf/kr6_cell.xacro"
    saved = os.environ["ROS_PACKAGE_PATH"]
    os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join([str(folder.parent), saved])
    try:
        assert cell.locate("package://kr6_cell").root == folder.resolve()
    finally:
        os.environ["ROS_PACKAGE_PATH"] = saved
    assert cell.locate("gp8").xacro == REPO / "robots/gp8/urdf/gp8_cell.xacro"
    with pytest.raises(cell.CellError, match="generate_cell"):
        cell.locate(folder / "nothing")


def test_generated_cell_runs_on_the_nodes(cells, rosrun, rospy_client, ros_master):
    """KR 6 R900 (x-out flange, gripper on tool0) on the real nodes: scene server at home,
    compute_ik, the use case through compute_motion_plan_from_task, joint_path_command
    accepted by the simulated control server (its start equals the plan's)."""
    from geometry_msgs.msg import Pose
    from lfd_msgs.msg import PlanningSceneComponents
    from lfd_msgs.srv import (CmdJointTrajectory, GetPlanningScene, GetPositionIK, GetPositionIKRequest, StopMotion,
                              TaskPlanning)
    from lfd_task_planner.description import cell
    files = cell.locate(cells["kr6"][0])
    ns = "/kr6gen"
    for key, value in files.parameters().items():
        rospy_client.set_param(f"{ns}/{key}", value)
    env = {"ROS_PACKAGE_PATH": os.environ["ROS_PACKAGE_PATH"]}
    workcell = REPO / "src/lfd_scene_sync/scenes/usecase_workcell.yaml"
    nodes = [rosrun("lfd_scene_sync", "scene_server_node", f"__ns:={ns}", f"_scene_file:={workcell}",
                    name="scene_kr6", env=env),
             rosrun("lfd_task_planner", "kinematics_node", f"__ns:={ns}", name="kin_kr6", env=env),
             rosrun("lfd_task_planner", "task_planner_node", f"__ns:={ns}", f"_grasp_data:={files.grasp_data}",
                    name="planner_kr6", env=env),
             rosrun("lfd_robot_control", "control_server_node", f"__ns:={ns}", "_backend:=simulated",
                    name="control_kr6", env=env)]
    for node, service in zip(nodes, ("get_planning_scene", "compute_ik", "compute_motion_plan_from_task",
                                     "joint_path_command")):
        node.wait_for_service(f"{ns}/{service}", timeout=180)
    scene = rospy_client.ServiceProxy(f"{ns}/get_planning_scene", GetPlanningScene)(
        components=PlanningSceneComponents(components=PlanningSceneComponents.ROBOT_STATE)).scene
    home = dict(zip(scene.robot_state.joint_state.name, scene.robot_state.joint_state.position))
    robot, _ = files.load()
    assert all(home[j] == pytest.approx(v) for j, v in robot.home.items())
    req = GetPositionIKRequest()
    req.ik_request.group_name, req.ik_request.ik_link_name = "manipulator", "tcp"
    req.ik_request.pose_stamped.header.frame_id = "base_link"
    p = req.ik_request.pose_stamped.pose
    p.position.x, p.position.y, p.position.z = 0.45, 0.0, 0.2
    p.orientation.y = 1.0
    res = rospy_client.ServiceProxy(f"{ns}/compute_ik", GetPositionIK)(req)
    assert res.error_code.val == 1
    origin = Pose()
    origin.position.x, origin.position.y, origin.position.z = 0.13, 0.53, -0.001
    origin.orientation.w = 1.0
    plan = rospy_client.ServiceProxy(f"{ns}/compute_motion_plan_from_task", TaskPlanning)(
        TASK.read_text(), origin, 30.0)
    assert plan.error_code.val == 1, plan.message
    reply = rospy_client.ServiceProxy(f"{ns}/joint_path_command", CmdJointTrajectory)(plan.trajectory)
    assert reply.code.val == 1
    time.sleep(0.5)
    rospy_client.ServiceProxy(f"{ns}/stop_motion", StopMotion)()
