"""The planning scene follows execution, through the real nodes (rosrun, one GP8 cell in
/sfollow for the module: scene server with the use-case workcell, task planner, control
server with the simulated robot, scene_follower_node):

- a plan that is not executed changes nothing, and an executing trajectory that is not the
  last plan is ignored (and said so);
- the use case planned and executed: every box ends in the scene server where the MTDF put
  it (within 1 mm), nothing stays attached, the scene's robot state is where the robot
  stands; planned_task carries the attach/detach events with the planned place poses;
- stopped mid-transport (stop_motion): the box in the hand stays attached to the gripper
  link, the others stay where they were, and the next plan is refused because the robot
  holds it.
"""
from pathlib import Path

import numpy as np
import pytest
import yaml

from polling import wait_until

REPO = Path(__file__).resolve().parents[1]
SCENE = REPO / "src/lfd_scene_sync/scenes/usecase_workcell.yaml"
TASK = (REPO / "tests/data/usecase_task.mtdf.yaml").read_text()
NS = "/sfollow"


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
    nodes = {
        "scene": Node(ros_master, "lfd_scene_sync", "scene_server_node", [ns, f"_scene_file:={SCENE}"],
                      name="sf_scene"),
        "planner": Node(ros_master, "lfd_task_planner", "task_planner_node", [ns, f"_grasp_data:={grasp}"],
                        name="sf_planner"),
        "control": Node(ros_master, "lfd_robot_control", "control_server_node", [ns], name="sf_control"),
        "follower": Node(ros_master, "lfd_scene_sync", "scene_follower_node", [ns], name="sf_follower"),
    }
    try:
        for n in nodes.values():
            n.start()
        nodes["scene"].wait_for_service(f"{NS}/get_planning_scene", timeout=60)
        nodes["control"].wait_for_service(f"{NS}/joint_path_command", timeout=60)
        nodes["follower"].wait_for_service(f"{NS}/scene_follower_node/ready", timeout=60)
        nodes["planner"].wait_for_service(f"{NS}/compute_motion_plan_from_task", timeout=180)
        yield {"nodes": nodes, "rospy": rospy_client}
    except BaseException:
        for n in nodes.values():
            print(f"--- {n.name} ---\n{n.log_text(20000)}")
        raise
    finally:
        for n in reversed(list(nodes.values())):
            n.stop()


class Log:
    """The follower's log, counted from now on."""

    def __init__(self, node):
        self.node = node
        self.start = len(self.text(all_of_it=True))

    def text(self, all_of_it=False):
        t = self.node.log_text(tail=10 ** 7)
        return t if all_of_it else t[self.start:]

    def wait(self, needle, count=1, timeout=60.0):
        ok = wait_until(lambda: self.text().count(needle) >= count or not self.node.alive(), timeout, step=0.05)
        assert ok and self.node.alive(), f"follower log has no {needle!r} (x{count}):\n{self.text()[-6000:]}"


def scene(rospy):
    """(world: id -> (4x4, msg), attached: id -> msg, joints: name -> value) of the scene server."""
    from lfd_msgs.msg import PlanningSceneComponents as C
    from lfd_msgs.srv import GetPlanningScene
    from lfd_task_planner.task.scene_messages import pose_matrix
    s = rospy.ServiceProxy(f"{NS}/get_planning_scene", GetPlanningScene)(
        components=C(components=C.WORLD_OBJECT_GEOMETRY | C.ROBOT_STATE | C.ROBOT_STATE_ATTACHED_OBJECTS)).scene
    world = {o.id: pose_matrix(o.pose) for o in s.world.collision_objects}
    attached = {a.object.id: a for a in s.robot_state.attached_collision_objects}
    return world, attached, dict(zip(s.robot_state.joint_state.name, s.robot_state.joint_state.position))


def reload_scene(rospy):
    from lfd_msgs.srv import SceneFile
    res = rospy.ServiceProxy(f"{NS}/scene_server_node/load_scene", SceneFile)("")
    assert res.success, res.message
    world, attached, _ = scene(rospy)
    assert not attached and {"table", "blue_box", "yellow_box", "red_box", "green_box"} <= set(world)
    return world


def task_text(first, last):
    """The use case's keyframes first .. last - 1 as a task of their own."""
    data = yaml.safe_load(TASK)
    kfs = data["keyframes"][first:last]
    return yaml.safe_dump({**data, "object_descriptors": sorted({k["object_descriptor"] for k in kfs}),
                           "keyframes": kfs})


def plan(rospy, log, text=TASK):
    """Plan on the service from where the robot stands; returns the response once the
    follower has the plan."""
    from geometry_msgs.msg import Pose
    from lfd_demo import usecase
    from lfd_msgs.srv import TaskPlanning
    from lfd_task_planner.transforms import matrix_to_pose
    _, origin = usecase.workcell()
    (x, y, z), (qx, qy, qz, qw) = matrix_to_pose(origin)
    o = Pose()
    o.position.x, o.position.y, o.position.z = x, y, z
    o.orientation.x, o.orientation.y, o.orientation.z, o.orientation.w = qx, qy, qz, qw
    before = log.text().count("planned_task: plan of")
    res = rospy.ServiceProxy(f"{NS}/compute_motion_plan_from_task", TaskPlanning)(text, o, 30.0)
    assert res.error_code.val == 1, res.message
    log.wait("planned_task: plan of", before + 1)
    return res


def execute(rospy, traj):
    from lfd_msgs.srv import CmdJointTrajectory
    assert rospy.ServiceProxy(f"{NS}/joint_path_command", CmdJointTrajectory)(traj).code.val == 1


def stop(rospy):
    from lfd_msgs.srv import StopMotion
    assert rospy.ServiceProxy(f"{NS}/stop_motion", StopMotion)().code.val == 1


def nudge(rospy, joint, delta):
    """Move one joint by delta with a trajectory of its own; returns once the robot stands there."""
    from lfd_msgs.msg import FollowJointTrajectoryFeedback
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
    q = joint_states(rospy)
    names = list(q)
    target = dict(q, **{joint: q[joint] + delta})
    traj = JointTrajectory(joint_names=names)
    traj.points = [JointTrajectoryPoint(positions=[q[j] for j in names], time_from_start=rospy.Duration(0.0)),
                   JointTrajectoryPoint(positions=[target[j] for j in names], time_from_start=rospy.Duration(0.3))]
    execute(rospy, traj)

    def there():
        fb = rospy.wait_for_message(f"{NS}/feedback_states", FollowJointTrajectoryFeedback, timeout=5)
        return fb.desired.time_from_start.to_sec() == 0.0 and abs(
            fb.actual.positions[fb.joint_names.index(joint)] - target[joint]) < 1e-9
    assert wait_until(there, 10)


def joint_states(rospy):
    from sensor_msgs.msg import JointState
    m = rospy.wait_for_message(f"{NS}/joint_states", JointState, timeout=10)
    return dict(zip(m.name, m.position))


def place_targets():
    """object -> 4x4 where the MTDF puts it (the task origin of the scene file)."""
    from lfd_demo import usecase
    from lfd_task_planner import mtdf
    from lfd_task_planner.transforms import pose_to_matrix
    _, origin = usecase.workcell()
    return {kf.object: origin @ pose_to_matrix(kf.position, kf.orientation)
            for kf in mtdf.parse(TASK).keyframes[1::2]}


def rotation_angle(a, b):
    c = (np.trace(a[:3, :3].T @ b[:3, :3]) - 1.0) / 2.0
    return float(np.arccos(np.clip(c, -1.0, 1.0)))


def test_a_plan_not_executed_changes_nothing_and_a_trajectory_not_the_last_plan_is_ignored(cell):
    from lfd_msgs.msg import PlannedSceneEvent, PlannedTask
    from trajectory_msgs.msg import JointTrajectoryPoint
    rospy = cell["rospy"]
    log = Log(cell["nodes"]["follower"])
    initial = reload_scene(rospy)
    # a bad plan on planned_task is named (field and where) and the node keeps serving
    bad = PlannedTask()
    bad.trajectory.joint_names = ["joint_1_s"]
    bad.trajectory.points = [JointTrajectoryPoint(positions=[0.0], time_from_start=rospy.Duration(t)) for t in (0, 1)]
    bad.events = [PlannedSceneEvent(type=PlannedSceneEvent.ATTACH, object_id="blue_box", link_name="link_6_t", point=9)]
    pub = rospy.Publisher(f"{NS}/planned_task", PlannedTask, queue_size=1)
    try:
        assert wait_until(lambda: pub.get_num_connections() > 0, 10)
        pub.publish(bad)
        log.wait("planned_task: events[0] 'blue_box': point 9 is not a point of the trajectory (0 .. 1)")
    finally:
        pub.unregister()
    full = plan(rospy, log)                      # planned, not executed
    blue = plan(rospy, log, task_text(0, 2))        # the last plan: the blue box only
    assert len(blue.trajectory.points) != len(full.trajectory.points)
    world, attached, _ = scene(rospy)
    assert not attached and set(world) == set(initial)
    assert all(np.array_equal(world[k], initial[k]) for k in initial)
    # the full plan is executed: not the last plan, so not followed
    execute(rospy, full.trajectory)
    log.wait("ignored: it is not the last plan")
    stop(rospy)
    assert wait_until(lambda: rospy.wait_for_message(f"{NS}/feedback_states", __import__(
        "lfd_msgs.msg", fromlist=["FollowJointTrajectoryFeedback"]).FollowJointTrajectoryFeedback,
        timeout=5).desired.time_from_start.to_sec() == 0.0, 10)
    world, attached, _ = scene(rospy)
    assert not attached and all(np.array_equal(world[k], initial[k]) for k in initial)
    assert "attached" not in log.text().replace("stays attached", "")


def test_the_use_case_executed_puts_every_box_where_the_mtdf_put_it(cell):
    from lfd_msgs.msg import PlannedSceneEvent, PlannedTask
    from lfd_task_planner.task.scene_messages import pose_matrix
    rospy = cell["rospy"]
    log = Log(cell["nodes"]["follower"])
    initial = reload_scene(rospy)
    res = plan(rospy, log)
    # planned_task (latched): this plan with its events and the planned place poses
    msg = rospy.wait_for_message(f"{NS}/planned_task", PlannedTask, timeout=10)
    assert msg.trajectory.points[-1].positions == res.trajectory.points[-1].positions
    assert len(msg.segments) == len(res.segments) and msg.header.frame_id == "base_link"
    kinds = [(e.type, e.object_id) for e in msg.events]
    targets = place_targets()
    assert [k for k in kinds if k[0] == PlannedSceneEvent.DETACH][-4:] == \
        [(PlannedSceneEvent.DETACH, o) for o in ("blue_box", "yellow_box", "red_box", "green_box")]
    for e in msg.events:
        seg = next(s for s in res.segments if s.first_point <= e.point <= s.last_point)
        assert e.stage == seg.stage and e.stage.endswith("close" if e.type == PlannedSceneEvent.ATTACH else "release")
        assert e.time_from_start == res.trajectory.points[e.point].time_from_start and e.touch_links
        if e.type == PlannedSceneEvent.ATTACH and e.stage == "close":
            assert np.linalg.norm(pose_matrix(e.object_pose)[:3, 3] - initial[e.object_id][:3, 3]) < 1e-9
    last_place = {e.object_id: pose_matrix(e.object_pose) for e in msg.events if e.type == PlannedSceneEvent.DETACH}
    for oid, target in targets.items():
        assert np.linalg.norm(last_place[oid][:3, 3] - target[:3, 3]) < 1e-3, oid
    # the robot nudged away from the plan's start (a trajectory that is not the plan: ignored),
    # so that the control server approaches the first point and shifts the plan's times
    nudge(rospy, "joint_1_s", 0.004)
    log.wait("ignored: it is not the last plan (2 points, the plan has")
    # executed: the scene follows
    execute(rospy, res.trajectory)
    log.wait("following the execution of the last plan")
    shift = float(log.text().split("following the execution of the last plan (")[-1].split(", ")[1].split(" s")[0])
    assert shift > 0, "the approach did not shift the times"
    log.wait("attached blue_box to")
    log.wait("execution completed", timeout=60)
    log.wait("scene robot state: where the robot stands")
    text = log.text()
    assert text.count("attached ") == sum(1 for k in kinds if k[0] == PlannedSceneEvent.ATTACH)
    assert text.count("detached ") == sum(1 for k in kinds if k[0] == PlannedSceneEvent.DETACH)
    assert "as measured" not in text and "refused" not in text, text
    world, attached, joints = scene(rospy)
    assert not attached, f"still attached: {list(attached)}"
    for oid, target in targets.items():
        err = np.linalg.norm(world[oid][:3, 3] - target[:3, 3])
        assert err < 1e-3, f"{oid} is {err * 1000:.2f} mm from where the MTDF put it"
        assert rotation_angle(world[oid], target) < 1e-3, oid
    assert np.array_equal(world["table"], initial["table"])
    stands = joint_states(rospy)
    assert all(abs(joints[j] - v) < 1e-9 for j, v in stands.items()), (joints, stands)


def test_a_stop_mid_transport_leaves_the_box_attached_and_the_others_where_they_were(cell):
    from lfd_msgs.msg import FollowJointTrajectoryFeedback
    from lfd_msgs.srv import TaskPlanning
    from trajectory_msgs.msg import JointTrajectory
    rospy = cell["rospy"]
    log = Log(cell["nodes"]["follower"])
    initial = reload_scene(rospy)
    res = plan(rospy, log)
    points = res.trajectory.points
    transport = next(s for s in res.segments if s.stage == "transport" and s.object_id == "blue_box")
    release = next(s for s in res.segments if s.stage == "release" and s.object_id == "blue_box")
    t_transport = points[transport.first_point].time_from_start.to_sec()
    t_release = points[release.last_point].time_from_start.to_sec()
    execute(rospy, res.trajectory)
    log.wait("following the execution of the last plan")
    running = rospy.wait_for_message(f"{NS}/executing", JointTrajectory, timeout=10)
    shift = running.points[0].time_from_start.to_sec() - points[0].time_from_start.to_sec()
    log.wait("attached blue_box to")
    # stopped as soon as the transport begins (the most time before the release on a busy machine)
    assert wait_until(lambda: rospy.wait_for_message(f"{NS}/feedback_states", FollowJointTrajectoryFeedback,
                                                     timeout=5).desired.time_from_start.to_sec()
                      >= t_transport + shift, 60)
    stop(rospy)
    log.wait("execution stopped")
    stopped_at = float(log.text().split("execution stopped at ")[-1].split(" s")[0])
    assert t_transport + shift <= stopped_at < t_release + shift, \
        f"the stop came at {stopped_at:.2f} s, not within the transport ({t_transport + shift:.2f} .. {t_release + shift:.2f} s)"
    log.wait("scene robot state: where the robot stands")
    assert "blue_box stays attached" in log.text()
    world, attached, joints = scene(rospy)
    assert set(attached) == {"blue_box"} and "blue_box" not in world
    held = attached["blue_box"]
    from lfd_msgs.msg import PlannedTask
    from lfd_task_planner.task.scene_messages import pose_matrix
    planned = rospy.wait_for_message(f"{NS}/planned_task", PlannedTask, timeout=10)
    grasp = next(e for e in planned.events if e.object_id == "blue_box")
    assert held.link_name == grasp.link_name and set(held.touch_links) == set(grasp.touch_links)
    assert np.allclose(pose_matrix(held.object.pose), pose_matrix(grasp.link_to_object), atol=1e-6)
    for oid in ("yellow_box", "red_box", "green_box", "table"):
        assert np.array_equal(world[oid], initial[oid]), oid
    stands = joint_states(rospy)
    assert all(abs(joints[j] - v) < 1e-9 for j, v in stands.items())
    # the next plan sees it: the robot holds the blue box (a task of the yellow box)
    from geometry_msgs.msg import Pose
    o = Pose()
    o.orientation.w = 1.0
    again = rospy.ServiceProxy(f"{NS}/compute_motion_plan_from_task", TaskPlanning)(task_text(2, 4), o, 10.0)
    assert again.error_code.val != 1 and "the robot holds blue_box" in again.message, again.message
