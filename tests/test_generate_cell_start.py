"""The cell's default start (issue 13.3) through the real nodes: the scene server starts at
the SRDF's group state 'home' and resets unnamed joints to it; a scene file's joint_state
that puts the robot into the table is refused naming the colliding links; when a scene file
does not load, the server stops and leaves its reason, which plan_mtdf shows instead of
"planning scene service unavailable". Core parts (SRDF group states, cell.default_start,
the generator's home search and its errors) need no master."""
import re
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest

from lfd_task_planner.description import cell, cell_setup, srdf
from lfd_task_planner.description.model import RobotModel, expand_xacro

REPO = Path(__file__).resolve().parents[1]
GP8 = REPO / "robots/gp8"
WORKCELL = REPO / "src/lfd_scene_sync/scenes/usecase_workcell.yaml"
TASK = REPO / "tests/data/usecase_task.mtdf.yaml"
ARM_JOINTS = ["joint_1_s", "joint_2_l", "joint_3_u", "joint_4_r", "joint_5_b", "joint_6_t"]


def gp8_srdf_with_home(values):
    s = srdf.parse((GP8 / "config/gp8.srdf").read_text())
    s.group_states = [srdf.GroupState("home", "manipulator", dict(zip(ARM_JOINTS, values)))]
    return s.to_xml()


# ------------------------------------------------------------------------------- core
def test_group_state_round_trip_and_default_start():
    text = gp8_srdf_with_home([0.1, 0.2, -0.3, 0.0, 0.5, 0.0])
    again = srdf.parse(text)
    assert again.group_state("home").joints["joint_3_u"] == -0.3 and again.to_xml() == text
    robot = cell.load_robot(expand_xacro(GP8 / "urdf/gp8_cell.xacro"), text)
    start = cell.default_start(robot)
    assert start["joint_2_l"] == 0.2 and start["joint_left_finger"] == 0.0
    assert set(start) == set(robot.model.joint_names)
    # without an SRDF home: zero moved into the limits
    plain = cell.load_robot(expand_xacro(GP8 / "urdf/gp8_cell.xacro"))
    assert plain.home is None and set(cell.default_start(plain).values()) == {0.0}
    with pytest.raises(srdf.SrdfError, match="not a number"):
        srdf.parse('<robot name="r"><group_state name="home" group="g"><joint name="j" value="x"/></group_state></robot>')


def test_committed_cells_start_at_zero():
    for name in ("gp8", "irb1600"):
        s = srdf.parse((REPO / f"robots/{name}/config/{name}.srdf").read_text())
        assert set(s.group_state("home", "manipulator").joints.values()) == {0.0}


def _arm_in_the_floor():
    """A 2-joint arm whose zero puts its tool 5 cm below the mounting plane."""
    box = '<collision><origin xyz="{}"/><geometry><box size="{}"/></geometry></collision>'
    return RobotModel.from_xml(f"""<robot name="low">
      <link name="base_link">{box.format("0 0 0.05", "0.2 0.2 0.1")}</link>
      <link name="upper">{box.format("0.25 0 0", "0.4 0.06 0.06")}</link>
      <link name="fore">{box.format("0 0 -0.1", "0.06 0.06 0.2")}</link>
      <link name="tool0"/>
      <joint name="j1" type="revolute"><parent link="base_link"/><child link="upper"/>
        <origin xyz="0 0 0.15"/><axis xyz="0 -1 0"/><limit lower="-1" upper="2" effort="1" velocity="1"/></joint>
      <joint name="j2" type="revolute"><parent link="upper"/><child link="fore"/>
        <origin xyz="0.45 0 0"/><axis xyz="0 1 0"/><limit lower="-2" upper="2" effort="1" velocity="1"/></joint>
      <joint name="fore-tool0" type="fixed"><parent link="fore"/><child link="tool0"/><origin xyz="0 0 -0.2"/></joint>
    </robot>""")


def test_home_is_zero_when_free_else_the_nearest_valid_start():
    model = _arm_in_the_floor()
    details = {}
    s, _ = cell_setup.generate(model, samples=2000, details=details)
    home = s.group_state("home", "manipulator").joints
    assert details["home_source"] == "nearest valid to zero"
    state = cell_setup.StartState(model, s.disabled_collisions)
    q = np.array([home["j1"], home["j2"]])
    assert state.problems(q) == [] and np.linalg.norm(q) > 0.05
    assert any("below the mounting plane" in p for p in state.problems(np.zeros(2)))


def test_requested_home_that_collides_names_the_links():
    model = RobotModel.from_file(GP8 / "urdf/gp8_cell.xacro")
    with pytest.raises(cell_setup.CellSetupError) as info:
        cell_setup.generate(model, samples=2000, home=[0.0, 1.5, -1.0, 0.0, -1.5, 0.0])
    message = str(info.value)
    assert "\n" not in message and "base_link - link_4_r" in message and "--home" in message
    with pytest.raises(cell_setup.CellSetupError, match="outside the joint limits"):
        cell_setup.generate(model, samples=2000, home={"joint_2_l": 9.0})
    s, _ = cell_setup.generate(model, samples=2000, home={"joint_2_l": 0.3})
    assert s.group_state("home").joints["joint_2_l"] == 0.3


# ------------------------------------------------------------------------------- nodes
@pytest.fixture
def gp8_params(rospy_client):
    urdf = expand_xacro(GP8 / "urdf/gp8_cell.xacro")

    def put(ns, srdf_text):
        rospy_client.set_param(f"{ns}/robot_description", urdf)
        rospy_client.set_param(f"{ns}/robot_description_semantic", srdf_text)
    return put


def _joints(rospy_client, ns):
    from lfd_msgs.msg import PlanningSceneComponents
    from lfd_msgs.srv import GetPlanningScene
    res = rospy_client.ServiceProxy(f"{ns}/get_planning_scene", GetPlanningScene)(
        components=PlanningSceneComponents(components=PlanningSceneComponents.ROBOT_STATE))
    js = res.scene.robot_state.joint_state
    return dict(zip(js.name, js.position))


def test_scene_server_starts_at_home_and_checks_the_file_start(rosrun, rospy_client, gp8_params, tmp_path):
    from lfd_msgs.srv import SceneFile
    ns = "/home_gp8"
    gp8_params(ns, gp8_srdf_with_home([0.25, 0.1, -0.2, 0.0, -0.4, 0.0]))
    node = rosrun("lfd_scene_sync", "scene_server_node", f"__ns:={ns}", name="scene_home")
    node.wait_for_service(f"{ns}/get_planning_scene", timeout=60)
    joints = _joints(rospy_client, ns)
    assert joints["joint_1_s"] == pytest.approx(0.25) and joints["joint_5_b"] == pytest.approx(-0.4)
    load = rospy_client.ServiceProxy(f"{ns}/scene_server_node/load_scene", SceneFile)
    # a partial joint_state: the joints it names, the others back at home
    text = WORKCELL.read_text()
    partial = tmp_path / "partial.yaml"
    partial.write_text(text + "\njoint_state: {joint_2_l: 0.3}\n")
    res = load(str(partial))
    assert res.success, res.message
    joints = _joints(rospy_client, ns)
    assert joints["joint_2_l"] == pytest.approx(0.3) and joints["joint_1_s"] == pytest.approx(0.25)
    # a start inside the table is refused, naming the links; the scene stays as it was
    inside = tmp_path / "inside.yaml"
    inside.write_text(text + "\njoint_state: {joint_1_s: 0.0, joint_2_l: 1.5, joint_5_b: -1.5}\n")
    res = load(str(inside))
    assert not res.success and "in collision" in res.message and "link_6_t - table" in res.message
    assert _joints(rospy_client, ns)["joint_2_l"] == pytest.approx(0.3)


def test_plan_mtdf_shows_the_scene_servers_error(rosrun, rospy_client, gp8_params, tmp_path, ros_master):
    ns = "/badscene_gp8"
    gp8_params(ns, (GP8 / "config/gp8.srdf").read_text())
    bad = tmp_path / "cell.yaml"
    bad.write_text(WORKCELL.read_text().replace("box: [0.04, 0.05, 0.0474]", "box: [0.04, 0.05]"))
    assert bad.read_text() != WORKCELL.read_text()
    scene = rosrun("lfd_scene_sync", "scene_server_node", f"__ns:={ns}", f"_scene_file:={bad}", name="scene_bad")
    planner = rosrun("lfd_task_planner", "task_planner_node", f"__ns:={ns}",
                     f"_grasp_data:={GP8 / 'config/grasp_data.yaml'}", name="planner_bad")
    planner.wait_for_service(f"{ns}/compute_motion_plan_from_task", timeout=120)
    deadline = time.monotonic() + 60
    while scene.alive() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not scene.alive()
    proc = subprocess.run(["rosrun", "lfd_task_planner", "plan_mtdf", str(TASK), "--ns", ns, "--origin",
                           "0.309", "0.534", "-0.001"], capture_output=True, text=True, timeout=120,
                          env={**__import__("os").environ, **ros_master.env()})
    assert proc.returncode == 1
    assert "task origin 0.309 0.534 -0.001" in proc.stdout      # plan_mtdf says where the origin came from
    line = next((ln for ln in proc.stdout.splitlines() if "error_code" in ln), proc.stdout)
    assert "unavailable" not in line, line
    assert "BOX needs 3 dimensions" in line and str(bad) in line and "stopped" in line, line
    assert re.search(r"error_code: -25 ", line)
