"""Plans start where the robot stands: the task planner takes its start from the cell's
joint_states (the control server's), not from the SRDF home.

Core (no ROS): lfd_task_planner.task.start_state's rules (per joint by name, a stale or
incomplete or malformed joint_states named, fingers from the scene when not carried).

Real nodes (rosrun, one cell in /pstart for the module: scene server with the use-case
workcell, task planner, control server with the simulated robot, and a TCP bridge with
the operator profile and the recording services):
- after the robot was moved, the plan of the service and of the plan_task action starts
  exactly where joint_states says, and the control server accepts it;
- through the TCP bridge (the ROS-TCP-Connector protocol client of lfd_bridge.client):
  demonstrate -> plan -> execute -> demonstrate -> plan -> execute, both executions
  SUCCESS, the second plan starting where the first execution left the robot;
- with the control server stopped: a stale joint_states refuses the plan, naming it; an
  incomplete or malformed joint_states is named; ~start_state:=scene plans from the scene.
"""
import math
from pathlib import Path

import numpy as np
import pytest
import yaml

from lfd_task_planner.task.start_state import CurrentState, StartStateError, scene_note

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "src/lfd_scene_sync/scenes/usecase_workcell.yaml"
TASK = REPO / "tests/data/usecase_task.mtdf.yaml"
NS = "/pstart"
ARM = ["joint_1_s", "joint_2_l", "joint_3_u", "joint_4_r", "joint_5_b", "joint_6_t"]
FINGERS = ["joint_left_finger", "joint_right_finger"]


# -- the rules, without ROS ----------------------------------------------------------------
def test_start_rules_per_joint_stale_incomplete_and_malformed():
    now = [100.0]
    cs = CurrentState("/c/joint_states", clock=lambda: now[0])
    scene = {j: 0.0 for j in ARM + FINGERS}
    scene["joint_left_finger"] = 0.02
    assert cs.start(ARM, FINGERS, scene) is None                  # nothing seen: the caller falls back
    # names in any order, fingers not carried: taken from the scene, and said so
    assert cs.update(list(reversed(ARM)), [0.1 * (6 - i) for i in range(6)]) is None
    choice = cs.start(ARM, FINGERS, scene)
    assert [choice.positions[j] for j in ARM] == pytest.approx([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    assert choice.positions["joint_left_finger"] == 0.02 and choice.from_scene == FINGERS
    assert "from the robot's current state (/c/joint_states" in choice.note and "joint_left_finger" in choice.note
    # a second publisher with the fingers only: merged by name
    cs.update(FINGERS, [0.01, 0.01], [0.0, 0.0])
    assert cs.start(ARM, FINGERS, scene).positions["joint_right_finger"] == 0.01
    # malformed messages are ignored whole, and named when the state is not usable
    assert "2 names but 1 positions" in cs.update(ARM[:2], [1.0])
    assert "position of joint_2_l is nan" in cs.update(ARM[:2], [1.0, float("nan")])
    assert "named more than once" in cs.update([ARM[0], ARM[0]], [1.0, 1.0])
    assert cs.start(ARM, FINGERS, scene).positions["joint_1_s"] == pytest.approx(0.1)
    # stale: the arm's values too old
    now[0] += 2.5
    cs.update(FINGERS, [0.01, 0.01])
    with pytest.raises(StartStateError) as exc:
        cs.start(ARM, FINGERS, scene, timeout=2.0)
    text = str(exc.value)
    assert "joint_1_s" in text and "2.5 s old" in text and "control server" in text, text
    assert "joint_1_s' named more than once" in text          # the last ignored message, too
    # incomplete: a fresh message without joint_4_r; joint_4_r's old value is stale
    cs.update([j for j in ARM if j != "joint_4_r"], [0.0] * 5)
    with pytest.raises(StartStateError, match=r"joint_4_r is 2\.5 s old"):
        cs.start(ARM, FINGERS, scene, timeout=2.0)
    fresh = CurrentState("js", clock=lambda: now[0])
    fresh.update(ARM[:5], [0.0] * 5)
    with pytest.raises(StartStateError, match="js has no position for joint_6_t"):
        fresh.start(ARM, FINGERS, scene)
    # only malformed messages so far: refused, not a silent fall-back to the scene
    bad = CurrentState("js", clock=lambda: now[0])
    bad.update(ARM, [0.0])
    with pytest.raises(StartStateError, match="no usable js yet"):
        bad.start(ARM, FINGERS, scene)
    # a moving robot is reported
    moving = CurrentState("js", clock=lambda: now[0])
    moving.update(ARM + FINGERS, [0.0] * 8, [0.0, 0.4] + [0.0] * 6)
    assert "the robot was moving (joint_2_l at 0.400/s)" in moving.start(ARM, FINGERS, scene).note
    assert "SRDF's home" in scene_note(scene, scene, ARM, "why")
    assert "planning scene's robot state" in scene_note({**scene, "joint_1_s": 0.3}, scene, ARM, "why")


# -- the real nodes ----------------------------------------------------------------------------
def blue_box_task():
    """(MTDF text, grab pose, release pose in base_link): the use case's first pick and place."""
    from lfd_scene_sync.unity import position_to_ros, quaternion_to_ros
    data = yaml.safe_load(TASK.read_text())
    scene = yaml.safe_load(SCENE.read_text())
    origin = np.array(scene["task_origin"]["position"])
    place = data["keyframes"][1]
    assert place["object_descriptor"] == "blue_box"
    q = np.array(quaternion_to_ros(place["place_pose"]["orientation"]))
    release = (tuple(origin + np.array(position_to_ros(place["place_pose"]["position"]))), tuple(q / np.linalg.norm(q)))
    text = yaml.safe_dump({**data, "object_descriptors": ["blue_box"], "keyframes": data["keyframes"][:2]})
    return text, release, origin


@pytest.fixture(scope="module")
def cell(ros_master, rospy_client, tmp_path_factory):
    from lfd_demo import usecase
    from lfd_demo.processes import Node
    from lfd_task_planner.description.model import expand_xacro
    from polling import bound_port
    xacro, srdf, grasp = usecase.cell_paths("gp8")
    rospy_client.set_param(f"{NS}/robot_description", expand_xacro(xacro))
    rospy_client.set_param(f"{NS}/robot_description_semantic", srdf.read_text())
    for name in ("joint_names.yaml", "controller.yaml"):
        for key, value in yaml.safe_load((REPO / f"robots/gp8/config/{name}").read_text()).items():
            rospy_client.set_param(f"{NS}/{key}", value)
    ns = f"__ns:={NS}"
    nodes = {
        "scene": Node(ros_master, "lfd_scene_sync", "scene_server_node", [ns, f"_scene_file:={SCENE}"],
                      name="ps_scene"),
        "planner": Node(ros_master, "lfd_task_planner", "task_planner_node",
                        [ns, f"_grasp_data:={grasp}", "_joint_states_timeout:=1.0"], name="ps_planner"),
        "control": Node(ros_master, "lfd_robot_control", "control_server_node", [ns], name="ps_control"),
        "bridge": Node(ros_master, "lfd_bridge", "tcp_bridge_node",
                       [ns, "_tcp_port:=0", "_profile:=operator",
                        f"_task_library:={tmp_path_factory.mktemp('ps_tasks')}"], name="ps_bridge"),
    }
    try:
        for n in nodes.values():
            n.start()
        nodes["scene"].wait_for_service(f"{NS}/get_planning_scene", timeout=60)
        nodes["control"].wait_for_service(f"{NS}/joint_path_command", timeout=60)
        nodes["bridge"].wait_for_service(f"{NS}/tcp_bridge_node/ready", timeout=60)
        nodes["planner"].wait_for_service(f"{NS}/compute_motion_plan_from_task", timeout=180)
        port = bound_port(rospy_client, f"{NS.strip('/')}/tcp_bridge_node", nodes["bridge"])
        yield {"nodes": nodes, "rospy": rospy_client, "port": port}
    finally:
        for n in reversed(list(nodes.values())):
            n.stop()


def joint_state(rospy):
    from sensor_msgs.msg import JointState
    m = rospy.wait_for_message(f"{NS}/joint_states", JointState, timeout=10)
    return dict(zip(m.name, m.position)), m


def standing_at(rospy, target, tol=1e-6):
    """True once joint_states shows the robot standing at target (joint -> value)."""
    from polling import wait_until
    from lfd_msgs.msg import RobotStatus

    def there():
        q, _ = joint_state(rospy)
        return all(abs(q[j] - v) < tol for j, v in target.items())

    def still():
        return rospy.wait_for_message(f"{NS}/robot_status", RobotStatus, timeout=10).in_motion.val == 0
    return wait_until(lambda: there() and still(), 60, step=0.05)


def standing(rospy):
    """Where the robot stands, once it does (robot_status not in motion, joint_states still)."""
    from polling import wait_until
    seen = []

    def still():
        q, _ = joint_state(rospy)
        seen.append(q)
        return len(seen) > 1 and all(abs(seen[-2][j] - q[j]) < 1e-9 for j in q)
    assert standing_at(rospy, {}) and wait_until(still, 30, step=0.05)
    return seen[-1]


def first_point(traj):
    return dict(zip(traj.joint_names, traj.points[0].positions))


def last_point(traj):
    return dict(zip(traj.joint_names, traj.points[-1].positions))


def move_robot(rospy, delta):
    """Move the robot with joint_path_command from where it stands by delta (joint -> rad)."""
    from lfd_msgs.srv import CmdJointTrajectory
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    q, msg = joint_state(rospy)
    target = {j: q[j] + delta.get(j, 0.0) for j in msg.name}
    traj = JointTrajectory(joint_names=list(msg.name))
    traj.points = [JointTrajectoryPoint(positions=list(msg.position), velocities=[0.0] * len(msg.name),
                                        time_from_start=rospy.Duration(0.0)),
                   JointTrajectoryPoint(positions=[target[j] for j in msg.name], velocities=[0.0] * len(msg.name),
                                        time_from_start=rospy.Duration(1.0))]
    res = rospy.ServiceProxy(f"{NS}/joint_path_command", CmdJointTrajectory)(traj)
    assert res.code.val == 1
    assert standing_at(rospy, target), "the robot did not reach the moved-to state"
    return target


def origin_msg(position):
    from geometry_msgs.msg import Pose
    p = Pose()
    p.position.x, p.position.y, p.position.z = position
    p.orientation.w = 1.0
    return p


def test_the_plan_starts_where_joint_states_says_after_the_robot_was_moved(cell):
    import actionlib
    from lfd_msgs.msg import MoveItErrorCodes, PlanTaskAction, PlanTaskGoal
    from lfd_msgs.srv import CmdJointTrajectory, StopMotion, TaskPlanning
    rospy = cell["rospy"]
    text, _, origin = blue_box_task()
    home, _ = joint_state(rospy)
    moved = move_robot(rospy, {"joint_1_s": 0.3, "joint_2_l": -0.15, "joint_5_b": 0.2})
    assert abs(moved["joint_1_s"] - home["joint_1_s"]) > 0.29
    res = rospy.ServiceProxy(f"{NS}/compute_motion_plan_from_task", TaskPlanning)(text, origin_msg(origin), 30.0)
    assert res.error_code.val == MoveItErrorCodes.SUCCESS, res.message
    start = first_point(res.trajectory)
    assert set(start) == set(ARM + FINGERS)
    for j in ARM + FINGERS:                                   # exactly the reported state, fingers too
        assert start[j] == pytest.approx(moved[j], abs=1e-9), j
    assert "from the robot's current state" in res.message and "joint_states" in res.message, res.message
    # the action plans from there too
    client = actionlib.SimpleActionClient(f"{NS}/plan_task", PlanTaskAction)
    assert client.wait_for_server(rospy.Duration(30))
    client.send_goal(PlanTaskGoal(text, origin_msg(origin), 30.0))
    assert client.wait_for_result(rospy.Duration(60))
    result = client.get_result()
    assert result.error_code.val == MoveItErrorCodes.SUCCESS, result.message
    assert all(first_point(result.trajectory)[j] == pytest.approx(moved[j], abs=1e-9) for j in ARM)
    # the control server accepts it (its start check); stopped at once, the robot stands again
    assert rospy.ServiceProxy(f"{NS}/joint_path_command", CmdJointTrajectory)(res.trajectory).code.val == 1
    assert rospy.ServiceProxy(f"{NS}/stop_motion", StopMotion)().code.val == 1


def test_demonstrate_plan_execute_twice_through_the_tcp_bridge(cell):
    from lfd_bridge.client import ConnectorClient, RecorderClient
    from lfd_msgs.msg import MoveItErrorCodes
    from lfd_msgs.srv import CmdJointTrajectoryRequest, GetPlanningSceneRequest
    from lfd_msgs.msg import PlanningSceneComponents
    rospy = cell["rospy"]
    _, release, origin = blue_box_task()
    with ConnectorClient(port=cell["port"]) as c:
        scene = c.call(f"{NS}/get_planning_scene", "moveit_msgs/GetPlanningScene", GetPlanningSceneRequest(
            components=PlanningSceneComponents(components=PlanningSceneComponents.WORLD_OBJECT_GEOMETRY))).scene
        box = next(o for o in scene.world.collision_objects if o.id == "blue_box")
        grab = ((box.pose.position.x, box.pose.position.y, box.pose.position.z),
                (box.pose.orientation.x, box.pose.orientation.y, box.pose.orientation.z, box.pose.orientation.w))
        r = RecorderClient(c, NS)
        ends = []
        for cycle in range(2):
            stood = standing(rospy)
            assert r.start(f"cycle {cycle}", (tuple(origin), (0.0, 0.0, 0.0, 1.0)), overwrite=True).success
            assert r.grab("blue_box", grab).success
            assert r.release("blue_box", release).success
            assert r.complete().success
            planned = r.plan(f"cycle {cycle}", robot=NS, use_recorded_origin=True, planning_time=30.0)
            assert planned.error_code.val == MoveItErrorCodes.SUCCESS, planned.message
            start = first_point(planned.trajectory)
            assert all(start[j] == pytest.approx(stood[j], abs=1e-9) for j in ARM + FINGERS), (cycle, start, stood)
            done = c.call(f"{NS}/joint_path_command", "industrial_msgs/CmdJointTrajectory",
                          CmdJointTrajectoryRequest(planned.trajectory))
            assert done.code.val == 1, f"cycle {cycle}: the control server refused the plan"
            end = last_point(planned.trajectory)
            assert standing_at(rospy, end, tol=1e-4), f"cycle {cycle}: the robot did not reach the plan's end"
            ends.append(end)
    # the second plan started where the first left the robot, which is not the home
    assert max(abs(ends[0][j] - stood[j]) for j in ARM) < 1e-4
    home = cell_home()
    assert max(abs(stood[j] - home[j]) for j in ARM) > 0.1


def cell_home():
    from lfd_task_planner.description import cell as cell_mod
    from lfd_task_planner.description.model import expand_xacro
    from lfd_demo import usecase
    xacro, srdf, _ = usecase.cell_paths("gp8")
    return cell_mod.default_start(cell_mod.load_robot(expand_xacro(xacro), srdf.read_text()))


def test_a_stale_incomplete_or_chosen_start_is_handled_explicitly(cell):
    """Last in the module: it stops the control server."""
    from lfd_msgs.msg import MoveItErrorCodes
    from lfd_msgs.srv import TaskPlanning
    from polling import wait_until
    from sensor_msgs.msg import JointState
    rospy = cell["rospy"]
    text, _, origin = blue_box_task()
    plan = rospy.ServiceProxy(f"{NS}/compute_motion_plan_from_task", TaskPlanning)
    stood, _ = joint_state(rospy)
    cell["nodes"]["control"].stop()
    # the last joint_states ages past ~joint_states_timeout (1 s): refused, and said why
    answers = []
    assert wait_until(lambda: answers.append(plan(text, origin_msg(origin), 30.0)) or
                      answers[-1].error_code.val == MoveItErrorCodes.START_STATE_INVALID, 30, step=0.2)
    res = answers[-1]
    assert "joint_1_s" in res.message and "old (more than ~joint_states_timeout 1 s)" in res.message, res.message
    assert "is the control server running?" in res.message
    # another publisher's message without joint_4_r: that joint is named
    pub = rospy.Publisher(f"{NS}/joint_states", JointState, queue_size=10)
    try:
        part = [j for j in ARM if j != "joint_4_r"]
        msg = JointState(name=part, position=[stood[j] for j in part])

        def refused_for_joint_4():
            pub.publish(msg)
            res = plan(text, origin_msg(origin), 30.0)
            return res.error_code.val == MoveItErrorCodes.START_STATE_INVALID and \
                "joint_4_r" in res.message and "joint_1_s" not in res.message.split("(it names")[0]
        assert wait_until(refused_for_joint_4, 30, step=0.1)
        # a whole state from this other publisher: planned from it
        full = JointState(name=ARM + FINGERS, position=[stood[j] + (0.05 if j == "joint_1_s" else 0.0)
                                                        for j in ARM + FINGERS])
        good = []

        def planned():
            pub.publish(full)
            good.append(plan(text, origin_msg(origin), 30.0))
            return good[-1].error_code.val == MoveItErrorCodes.SUCCESS
        assert wait_until(planned, 30, step=0.1), good[-1].message
        assert all(first_point(good[-1].trajectory)[j] == pytest.approx(p, abs=1e-9)
                   for j, p in zip(full.name, full.position))
    finally:
        pub.unregister()
    # ~start_state:=scene: the scene's robot state (the SRDF home here), read per request
    rospy.set_param(f"{NS}/task_planner_node/start_state", "scene")
    try:
        res = plan(text, origin_msg(origin), 30.0)
        assert res.error_code.val == MoveItErrorCodes.SUCCESS, res.message
        assert "from the cell's default start (the SRDF's home): ~start_state is 'scene'" in res.message
        home = cell_home()
        assert all(first_point(res.trajectory)[j] == pytest.approx(home[j], abs=1e-9) for j in ARM)
        rospy.set_param(f"{NS}/task_planner_node/start_state", "wherever")
        res = plan(text, origin_msg(origin), 30.0)
        assert res.error_code.val == MoveItErrorCodes.START_STATE_INVALID and "'wherever'" in res.message
    finally:
        rospy.delete_param(f"{NS}/task_planner_node/start_state")
    assert math.isfinite(res.planning_seconds)
