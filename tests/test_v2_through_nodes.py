"""MTDF version 2 through the real nodes (rosrun, one cell per parameter in its namespace:
scene server with the example's scene, task planner, control server with the simulated robot,
scene follower): the valve lever is turned 90 degrees and let go, and the scene server then
shows it turned; the use case by rule descriptors plans over the service and says which box
each rule matched."""
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.spatial.transform import Rotation

from polling import wait_until

REPO = Path(__file__).resolve().parents[1]
DATA = REPO / "tests/data"


@pytest.fixture(scope="module", params=["gp8", "irb1600"])
def cell(request, ros_master, rospy_client):
    from lfd_demo import usecase
    from lfd_demo.processes import Node
    from lfd_task_planner.description.model import expand_xacro
    name = request.param
    ns = f"/v2_{name}"
    xacro, srdf, grasp = usecase.cell_paths(name)
    rospy_client.set_param(f"{ns}/robot_description", expand_xacro(xacro))
    rospy_client.set_param(f"{ns}/robot_description_semantic", srdf.read_text())
    for f in ("joint_names.yaml", "controller.yaml"):
        for key, value in yaml.safe_load((REPO / f"robots/{name}/config/{f}").read_text()).items():
            rospy_client.set_param(f"{ns}/{key}", value)
    arg = f"__ns:={ns}"
    nodes = {
        "scene": Node(ros_master, "lfd_scene_sync", "scene_server_node",
                      [arg, f"_scene_file:={DATA / 'valve_scene.yaml'}"], name=f"v2_scene_{name}"),
        "planner": Node(ros_master, "lfd_task_planner", "task_planner_node", [arg, f"_grasp_data:={grasp}"],
                        name=f"v2_planner_{name}"),
        "control": Node(ros_master, "lfd_robot_control", "control_server_node", [arg], name=f"v2_control_{name}"),
        "follower": Node(ros_master, "lfd_scene_sync", "scene_follower_node", [arg], name=f"v2_follower_{name}"),
    }
    try:
        for n in nodes.values():
            n.start()
        nodes["scene"].wait_for_service(f"{ns}/get_planning_scene", timeout=60)
        nodes["control"].wait_for_service(f"{ns}/joint_path_command", timeout=60)
        nodes["follower"].wait_for_service(f"{ns}/scene_follower_node/ready", timeout=60)
        nodes["planner"].wait_for_service(f"{ns}/compute_motion_plan_from_task", timeout=180)
        yield {"ns": ns, "nodes": nodes, "rospy": rospy_client}
    except BaseException:
        for n in nodes.values():
            print(f"--- {n.name} ---\n{n.log_text(20000)}")
        raise
    finally:
        for n in reversed(list(nodes.values())):
            n.stop()


def world(rospy, ns):
    from lfd_msgs.msg import PlanningSceneComponents as C
    from lfd_msgs.srv import GetPlanningScene
    from lfd_task_planner.task.scene_messages import pose_matrix
    s = rospy.ServiceProxy(f"{ns}/get_planning_scene", GetPlanningScene)(
        components=C(components=C.WORLD_OBJECT_GEOMETRY | C.ROBOT_STATE_ATTACHED_OBJECTS)).scene
    return ({o.id: pose_matrix(o.pose) for o in s.world.collision_objects},
            [a.object.id for a in s.robot_state.attached_collision_objects])


def load(rospy, ns, scene):
    from lfd_msgs.srv import SceneFile
    res = rospy.ServiceProxy(f"{ns}/scene_server_node/load_scene", SceneFile)(str(scene))
    assert res.success, res.message


def plan(rospy, ns, text, origin):
    from geometry_msgs.msg import Pose
    from lfd_msgs.srv import TaskPlanning
    o = Pose()
    o.position.x, o.position.y, o.position.z = origin
    o.orientation.w = 1.0
    return rospy.ServiceProxy(f"{ns}/compute_motion_plan_from_task", TaskPlanning)(text, o, 30.0)


def test_the_valve_is_turned_and_the_scene_shows_it_turned(cell):
    from lfd_msgs.srv import CmdJointTrajectory
    rospy, ns = cell["rospy"], cell["ns"]
    load(rospy, ns, DATA / "valve_scene.yaml")
    before, _ = world(rospy, ns)
    res = plan(rospy, ns, (DATA / "turn_valve_v2.mtdf.yaml").read_text(), (0.0, 0.0, -0.001))
    assert res.error_code.val == 1, res.message
    stages = [s.stage for s in res.segments]
    assert stages[-3:] == ["articulate", "release", "retreat"], stages
    assert rospy.ServiceProxy(f"{ns}/joint_path_command", CmdJointTrajectory)(res.trajectory).code.val == 1
    axis = np.array([0.60, 0.15, 0.06])
    turn = Rotation.from_rotvec([0.0, 0.0, np.pi / 2]).as_matrix()
    target = axis + turn @ (before["valve_lever"][:3, 3] - axis)

    def turned():
        w, attached = world(rospy, ns)
        return not attached and np.linalg.norm(w["valve_lever"][:3, 3] - target) < 1e-3
    assert wait_until(turned, 60, step=0.2), cell["nodes"]["follower"].log_text(4000)
    w, _ = world(rospy, ns)
    assert np.allclose(w["valve_lever"][:3, :3], turn @ before["valve_lever"][:3, :3], atol=1e-3)
    assert np.array_equal(w["valve_body"], before["valve_body"])


def test_rule_descriptors_over_the_service_say_what_they_matched(cell):
    rospy, ns = cell["rospy"], cell["ns"]
    load(rospy, ns, REPO / "src/lfd_scene_sync/scenes/usecase_workcell.yaml")
    text = (DATA / "usecase_rules_v2.mtdf.yaml").read_text()
    res = plan(rospy, ns, text, (0.309, 0.534, -0.001))
    assert res.error_code.val == 1, res.message
    for colour in ("blue", "yellow", "red", "green"):
        assert f"the_{colour}_box -> {colour}_box" in res.message, res.message
    bad = text.replace("color: red", "color: purple")
    res = plan(rospy, ns, bad, (0.309, 0.534, -0.001))
    assert res.error_code.val != 1 and "the_red_box" in res.message and "matches no object" in res.message
