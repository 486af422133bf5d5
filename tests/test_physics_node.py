"""The task planner's ~physics_check through the real nodes (GP8 cell in /phys: scene server
with tests/data/overhang_scene.yaml, task_planner_node _physics_check:=true): a cube set on
a pedestal with 60 % of its base over the edge passes the geometric place check but is
refused (fell off, naming the keyframe); with 20 % it plans and the answer carries the
physics line."""
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests/data"
NS = "/phys"


@pytest.fixture(scope="module")
def cell(ros_master, rospy_client):
    from lfd_demo import usecase
    from lfd_demo.processes import Node
    from lfd_task_planner.description.model import expand_xacro
    xacro, srdf, grasp = usecase.cell_paths("gp8")
    rospy_client.set_param(f"{NS}/robot_description", expand_xacro(xacro))
    rospy_client.set_param(f"{NS}/robot_description_semantic", srdf.read_text())
    for name in ("joint_names.yaml", "controller.yaml"):
        for key, value in yaml.safe_load((REPO / f"robots/gp8/config/{name}").read_text()).items():
            rospy_client.set_param(f"{NS}/{key}", value)
    ns = f"__ns:={NS}"
    nodes = [Node(ros_master, "lfd_scene_sync", "scene_server_node",
                  [ns, f"_scene_file:={DATA / 'overhang_scene.yaml'}"], name="phys_scene"),
             Node(ros_master, "lfd_task_planner", "task_planner_node",
                  [ns, f"_grasp_data:={grasp}", "_physics_check:=true", "_start_state:=scene"], name="phys_planner"),
             Node(ros_master, "lfd_task_planner", "task_planner_node",
                  [ns, f"_grasp_data:={grasp}", "_physics_check:=true", "_start_state:=scene",
                   "_physics_properties:={cube: {mass: 5.0}}", "__name:=slippery_planner",
                   "compute_motion_plan_from_task:=slippery/compute_motion_plan_from_task",
                   "planned_task:=slippery/planned_task", "plan_task:=slippery/plan_task"], name="phys_slippery")]
    try:
        for n in nodes:
            n.start()
        nodes[0].wait_for_service(f"{NS}/get_planning_scene", timeout=60)
        nodes[1].wait_for_service(f"{NS}/compute_motion_plan_from_task", timeout=180)
        nodes[2].wait_for_service(f"{NS}/slippery/compute_motion_plan_from_task", timeout=180)
        yield rospy_client
    except BaseException:
        for n in nodes:
            print(f"--- {n.name} ---\n{n.log_text(20000)}")
        raise
    finally:
        for n in reversed(nodes):
            n.stop()


def plan(rospy, name, service="compute_motion_plan_from_task"):
    from geometry_msgs.msg import Pose
    from lfd_msgs.srv import TaskPlanning
    o = Pose()
    o.orientation.w = 1.0
    return rospy.ServiceProxy(f"{NS}/{service}", TaskPlanning)(
        (DATA / f"{name}.mtdf.yaml").read_text(), o, 30.0)


def test_a_cube_mostly_over_the_edge_is_refused_by_the_physics_check(cell):
    res = plan(cell, "overhang_60")
    assert res.error_code.val != 1, res.message
    assert res.message.startswith("physics check (~physics_check): keyframe 1 (place 'cube'): fell off"), res.message
    assert res.failed_keyframe == 1 and not res.trajectory.points


def test_a_cube_a_fifth_over_the_edge_stands_and_the_answer_says_so(cell):
    res = plan(cell, "overhang_20")
    assert res.error_code.val == 1, res.message
    assert "physics: 1 placed objects stand" in res.message, res.message


def test_plan_mtdf_physics_prints_each_object_and_its_verdict(cell, ros_master):
    """rosrun lfd_task_planner plan_mtdf --physics: the plan played offline in MuJoCo with the
    namespace's robot_description, scene and planned_task events."""
    import os
    import subprocess
    env = dict(os.environ, ROS_MASTER_URI=ros_master.uri)
    proc = subprocess.run(["rosrun", "lfd_task_planner", "plan_mtdf", str(DATA / "overhang_20.mtdf.yaml"),
                           "--ns", NS, "--physics"], env=env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    line = next(l for l in proc.stdout.splitlines() if l.strip().startswith("cube"))
    assert "stands" in line and "mm from its place" in line, proc.stdout
    assert "physics: 1 placed objects stand" in proc.stdout


def test_physics_properties_reach_the_check(cell):
    """~physics_properties: the same cube weighing 5 kg (49 N against 2 x 20 N of grip at friction 0.6)
    does not stay in the fingers."""
    res = plan(cell, "overhang_20", "slippery/compute_motion_plan_from_task")
    assert res.error_code.val != 1, res.message
    assert "physics check (~physics_check): keyframe" in res.message and "'cube'" in res.message, res.message
    assert "slip" in res.message or "fell" in res.message, res.message


def test_the_scene_files_mass_reaches_the_check(cell):
    """A scene file's `mass:` (the scene server leaves it in scene_physics_properties): the
    cube loaded again weighing 5 kg is refused by the planner that has no ~physics_properties."""
    from lfd_msgs.srv import SceneFile
    heavy = (DATA / "overhang_scene.yaml").read_text().replace(
        "- id: cube\n  type: box\n", "- id: cube\n  type: box\n  mass: 5.0\n")
    assert "mass: 5.0" in heavy
    path = Path(__import__("tempfile").mkdtemp()) / "heavy_scene.yaml"
    path.write_text(heavy)
    load = cell.ServiceProxy(f"{NS}/scene_server_node/load_scene", SceneFile)
    try:
        assert load(str(path)).success
        assert cell.get_param(f"{NS}/scene_physics_properties") == {"cube": {"mass": 5.0}}
        res = plan(cell, "overhang_20")
        assert res.error_code.val != 1 and "physics check (~physics_check): keyframe" in res.message, res.message
    finally:
        assert load(str(DATA / "overhang_scene.yaml")).success
    assert cell.get_param(f"{NS}/scene_physics_properties") == {}
    assert plan(cell, "overhang_20").error_code.val == 1
