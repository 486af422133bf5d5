"""The real task_planner_node (rosrun) against the real scene server: the use case for both
cells through the service, every kind of bad request, an obstacle added through
apply_planning_scene, and the action with feedback and cancel."""
import time
from pathlib import Path

import pytest

from lfd_demo import usecase
from lfd_task_planner.description.model import expand_xacro
from polling import wait_for, wait_until
import numpy as np

REPO = Path(__file__).resolve().parents[1]
TASK_TEXT = (REPO / "tests/data/usecase_task.mtdf.yaml").read_text()
WORKCELL = "package://lfd_scene_sync/scenes/usecase_workcell.yaml"


@pytest.fixture(scope="module")
def descriptions():
    out = {}
    for cell in usecase.CELLS:
        xacro, srdf, grasp = usecase.cell_paths(cell)
        out[cell] = (expand_xacro(xacro), srdf.read_text(), str(grasp))
    return out


@pytest.fixture
def cell_nodes(rosrun, rospy_client, descriptions):
    from lfd_msgs.srv import ApplyPlanningScene, TaskPlanning

    def start(cell):
        urdf, srdf, grasp = descriptions[cell]
        rospy_client.set_param(f"/{cell}/robot_description", urdf)
        rospy_client.set_param(f"/{cell}/robot_description_semantic", srdf)
        scene = rosrun("lfd_scene_sync", "scene_server_node", f"__ns:=/{cell}", f"_scene_file:={WORKCELL}",
                       name=f"scene_{cell}")
        planner = rosrun("lfd_task_planner", "task_planner_node", f"__ns:=/{cell}", f"_grasp_data:={grasp}",
                         name=f"planner_{cell}")
        scene.wait_for_service(f"/{cell}/get_planning_scene", timeout=60)
        planner.wait_for_service(f"/{cell}/compute_motion_plan_from_task", timeout=120)
        return (planner, rospy_client.ServiceProxy(f"/{cell}/compute_motion_plan_from_task", TaskPlanning),
                rospy_client.ServiceProxy(f"/{cell}/apply_planning_scene", ApplyPlanningScene))

    return start


def origin_msg(position=(0.309, 0.534, -0.001)):
    from geometry_msgs.msg import Pose
    p = Pose()
    p.position.x, p.position.y, p.position.z = position
    p.orientation.w = 1.0
    return p


@pytest.mark.parametrize("cell", usecase.CELLS)
def test_use_case_through_the_service(cell_nodes, cell, descriptions):
    from lfd_msgs.msg import MoveItErrorCodes

    _, plan, _ = cell_nodes(cell)
    res = plan(TASK_TEXT, origin_msg(), 30.0)
    assert res.error_code.val == MoveItErrorCodes.SUCCESS, res.message
    traj = res.trajectory
    assert traj.joint_names[-2:] == ["joint_left_finger", "joint_right_finger"]
    times = [p.time_from_start.to_sec() for p in traj.points]
    assert all(b > a for a, b in zip(times, times[1:]))
    for p in traj.points[::50]:
        assert len(p.positions) == len(p.velocities) == len(p.accelerations) == len(traj.joint_names)
    assert {s.keyframe_index for s in res.segments} == set(range(8))
    assert res.segments[-1].last_point == len(traj.points) - 1
    assert res.failed_keyframe == -1 and 0 < res.planning_seconds < 30
    # no control server in the namespace: the plan starts at the SRDF's home, and says so
    assert (f"from the cell's default start (the SRDF's home): no /{cell}/joint_states received"
            in res.message), res.message
    from lfd_task_planner.description import cell as cell_mod
    urdf, srdf, _ = descriptions[cell]
    home = cell_mod.default_start(cell_mod.load_robot(urdf, srdf))
    assert all(abs(v - home[j]) < 1e-9 for j, v in zip(traj.joint_names, traj.points[0].positions))


def test_bad_requests_answer_with_keyframe_and_node_keeps_serving(cell_nodes, shared_dir):
    from lfd_msgs.msg import MoveItErrorCodes as E

    node, plan, _ = cell_nodes("gp8")
    printed = (shared_dir / "usecase/appendix_c_as_printed.mtdf.yaml").read_text()
    cases = [
        (printed, E.INVALID_GOAL_CONSTRAINTS, "line 8, column 94", -1),
        (printed.replace("] orientation", "], orientation"), E.INVALID_GOAL_CONSTRAINTS,
         "keyframe 1 (line 8): place_pose.orientation", 1),
        (TASK_TEXT.replace("- yellow_box", "- purple_box"), E.INVALID_OBJECT_NAME, "'purple_box'", -1),
        (TASK_TEXT.replace("type: place, object_descriptor: red_box", "type: drop, object_descriptor: red_box"),
         E.INVALID_GOAL_CONSTRAINTS, "keyframe 5", 5),
        ("keyframes: [", E.INVALID_GOAL_CONSTRAINTS, "not valid YAML", -1),
    ]
    for text, code, needle, keyframe in cases:
        res = plan(text, origin_msg(), 5.0)
        assert res.error_code.val == code, res.message
        assert needle in res.message, res.message
        assert res.failed_keyframe == keyframe, res.message
        assert not res.trajectory.points
        assert node.alive()
    # the task origin far away: the first place would leave the box in the air off the table
    res = plan(TASK_TEXT, origin_msg((3.0, 0.0, 0.0)), 5.0)
    assert res.error_code.val == E.INVALID_GOAL_CONSTRAINTS and res.failed_keyframe == 1
    assert res.message.startswith("keyframe 1 (place 'blue_box'): the place leaves 'blue_box' resting on nothing")
    assert not res.trajectory.points
    # and a good one still plans
    assert plan(TASK_TEXT, origin_msg(), 30.0).error_code.val == E.SUCCESS


def test_every_request_field_is_checked_and_always_answered(cell_nodes, rospy_client):
    """Hostile values in every field of the service and the action: each answered with a
    MoveIt code and a message naming the field; the node keeps serving."""
    import actionlib
    from actionlib_msgs.msg import GoalStatus
    from lfd_msgs.msg import MoveItErrorCodes as E, PlanTaskAction, PlanTaskGoal

    node, plan, _ = cell_nodes("gp8")
    inf, nan = float("inf"), float("nan")

    def origin(**kw):
        o = origin_msg()
        for k, v in kw.items():
            part, axis = k.split("_")
            setattr(getattr(o, part), axis, v)
        return o

    surrogate = TASK_TEXT.replace("- yellow_box", '- "yellow\\ud800box"')
    cases = [
        (TASK_TEXT, origin(position_x=inf), 5.0, "task_origin.position.x: inf"),
        (TASK_TEXT, origin(orientation_w=nan), 5.0, "task_origin.orientation.w: nan"),
        (TASK_TEXT, origin(orientation_w=0.0), 5.0, "norm 0.0000"),
        (TASK_TEXT, origin(orientation_w=2.0), 5.0, "norm 2.0000"),
        (TASK_TEXT, origin_msg(), nan, "planning_time: nan"),
        (TASK_TEXT, origin_msg(), inf, "planning_time: inf"),
        (TASK_TEXT, origin_msg(), -1.0, "planning_time: -1.0"),
        (surrogate, origin_msg(), 5.0, ""),
    ]
    for text, o, budget, needle in cases:
        res = plan(text, o, budget)
        assert res.error_code.val not in (0, E.SUCCESS), res.message
        assert needle in res.message and len(res.message) <= 2000, res.message
        assert node.alive()
    client = actionlib.SimpleActionClient("/gp8/plan_task", PlanTaskAction)
    assert client.wait_for_server(rospy_client.Duration(30))
    client.send_goal(PlanTaskGoal(TASK_TEXT, origin(position_y=-inf), 5.0))
    assert client.wait_for_result(rospy_client.Duration(30))
    assert client.get_state() == GoalStatus.ABORTED
    result = client.get_result()
    assert result.error_code.val == E.INVALID_GOAL_CONSTRAINTS and "task_origin.position.y" in result.message
    assert plan(TASK_TEXT, origin_msg(), 30.0).error_code.val == E.SUCCESS


def test_obstacle_added_to_the_scene_blocks_the_place(cell_nodes):
    from lfd_msgs.msg import CollisionObject, MoveItErrorCodes, PlanningScene
    from shape_msgs.msg import SolidPrimitive

    _, plan, apply = cell_nodes("irb1600")
    crate = CollisionObject(id="crate", operation=CollisionObject.ADD)
    crate.header.frame_id = "base_link"
    crate.pose.position.x, crate.pose.position.y, crate.pose.position.z = 0.63, 0.0, 0.06
    crate.pose.orientation.w = 1.0
    crate.primitives = [SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[0.12, 0.12, 0.12])]
    pose = crate.pose.__class__()
    pose.orientation.w = 1.0
    crate.primitive_poses = [pose]
    scene = PlanningScene(is_diff=True)
    scene.world.collision_objects = [crate]
    assert apply(scene).success
    res = plan(TASK_TEXT, origin_msg(), 10.0)        # planned right after the apply returned
    assert res.error_code.val != MoveItErrorCodes.SUCCESS and res.failed_keyframe == 1, res.message
    assert not res.trajectory.points


def test_action_feedback_and_cancel(cell_nodes, rospy_client):
    import actionlib
    from actionlib_msgs.msg import GoalStatus
    from lfd_msgs.msg import MoveItErrorCodes, PlanTaskAction, PlanTaskGoal

    cell_nodes("gp8")
    client = actionlib.SimpleActionClient("/gp8/plan_task", PlanTaskAction)
    assert client.wait_for_server(rospy_client.Duration(30))
    feedback = []
    client.send_goal(PlanTaskGoal(TASK_TEXT, origin_msg(), 30.0), feedback_cb=feedback.append)
    assert client.wait_for_result(rospy_client.Duration(60))
    assert client.get_state() == GoalStatus.SUCCEEDED
    assert client.get_result().error_code.val == MoveItErrorCodes.SUCCESS
    assert {f.keyframe_index for f in feedback} == set(range(8)) and feedback[0].keyframe_count == 8
    # a long request (the blue box moved back and forth 60 times), cancelled once it runs
    feedback.clear()
    client.send_goal(PlanTaskGoal(long_task(60), origin_msg(), 120.0), feedback_cb=feedback.append)
    deadline = time.monotonic() + 30
    while not feedback and time.monotonic() < deadline:
        time.sleep(0.01)
    assert feedback, "the planner reports progress"
    t0 = time.monotonic()
    client.cancel_goal()
    assert client.wait_for_result(rospy_client.Duration(30))
    assert time.monotonic() - t0 < 2.0
    assert client.get_state() == GoalStatus.PREEMPTED
    result = client.get_result()
    assert result.error_code.val == MoveItErrorCodes.PREEMPTED and not result.trajectory.points
    assert "cancelled" in result.message


def long_task(rounds):
    """Blue box from its spot to the stack spot and back, `rounds` times (positions relative
    to the use-case task origin, ROS frame)."""
    spots = ("[0.321, -0.534, 0.0237]", "[0.141, -0.234, 0.0237]")
    lines = ["frame: ros", "object_descriptors: [blue_box]", "keyframes:"]
    for i in range(2 * rounds):
        lines.append("- {type: pick, object_descriptor: blue_box}")
        lines.append("- {type: place, object_descriptor: blue_box, place_pose: {position: %s, "
                     "orientation: [0, 0, 0, 1]}}" % spots[i % 2])
    return "\n".join(lines) + "\n"


def test_a_scene_server_stopped_by_its_scene_file_is_named(rosrun, rospy_client, descriptions, tmp_path):
    """The scene server refuses a bad scene file and stops; the planner then answers with
    the scene server's own reason, not only 'service unavailable'."""
    from lfd_msgs.msg import MoveItErrorCodes
    from lfd_msgs.srv import TaskPlanning
    urdf, srdf, grasp = descriptions["gp8"]
    rospy_client.set_param("/badscene/robot_description", urdf)
    rospy_client.set_param("/badscene/robot_description_semantic", srdf)
    bad = tmp_path / "bad_scene.yaml"
    bad.write_text("objects:\n- id: box\n  shapes:\n  - {type: box, dimensions: [0.1, 0.1]}\n")
    scene = rosrun("lfd_scene_sync", "scene_server_node", "__ns:=/badscene", f"_scene_file:={bad}", name="bad_scene")
    planner = rosrun("lfd_task_planner", "task_planner_node", "__ns:=/badscene", f"_grasp_data:={grasp}",
                     name="planner_badscene")
    planner.wait_for_service("/badscene/compute_motion_plan_from_task", timeout=120)
    assert wait_for(lambda: not scene.alive(), 30)
    res = rospy_client.ServiceProxy("/badscene/compute_motion_plan_from_task", TaskPlanning)(
        TASK_TEXT, origin_msg(), 5.0)
    assert res.error_code.val == MoveItErrorCodes.COMMUNICATION_FAILURE
    assert res.message.startswith("the planner has no planning scene: ") and "bad_scene.yaml" in res.message, \
        res.message


def test_the_cells_joint_limits_time_the_plan(cell_nodes, rospy_client, rosrun, descriptions):
    """robot_description_planning (the cell's joint_limits.yaml, MoveIt's place for it) sets each
    joint's acceleration: every arm joint of the plan stays within it; a bad entry stops the
    node naming the key."""
    import yaml
    from lfd_msgs.msg import MoveItErrorCodes
    limits = yaml.safe_load((REPO / "robots/gp8/config/joint_limits.yaml").read_text())
    rospy_client.set_param("/gp8/robot_description_planning", limits)
    try:
        planner, plan, _ = cell_nodes("gp8")
        j1 = limits["joint_limits"]["joint_1_s"]
        assert (f"joint limits from /gp8/robot_description_planning: 6 joints (joint_1_s {j1['max_velocity']:g} "
                f"rad/s, {j1['max_acceleration']:g} rad/s^2;") in planner.log_text(), planner.log_text()
        res = plan(TASK_TEXT, origin_msg(), 30.0)
        assert res.error_code.val == MoveItErrorCodes.SUCCESS, res.message
        names = res.trajectory.joint_names
        acc = np.array([p.accelerations for p in res.trajectory.points])
        for j, name in enumerate(names):
            entry = limits["joint_limits"].get(name)
            if entry and entry.get("has_acceleration_limits"):
                assert np.max(np.abs(acc[:, j])) <= entry["max_acceleration"] * (1 + 1e-6), name
        bad = {"joint_limits": {"joint_1_s": {"has_acceleration_limits": True}}}
        rospy_client.set_param("/gp8_badlimits/robot_description_planning", bad)
        urdf, srdf, grasp = descriptions["gp8"]
        rospy_client.set_param("/gp8_badlimits/robot_description", urdf)
        rospy_client.set_param("/gp8_badlimits/robot_description_semantic", srdf)
        node = rosrun("lfd_task_planner", "task_planner_node", "__ns:=/gp8_badlimits", f"_grasp_data:={grasp}",
                      name="planner_badlimits")
        assert wait_until(lambda: not node.alive(), 60), "the node should stop on a bad joint_limits entry"
        assert "joint_limits.joint_1_s.max_acceleration: missing" in node.log_text()
    finally:
        rospy_client.delete_param("/gp8/robot_description_planning")
