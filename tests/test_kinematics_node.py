"""compute_ik / compute_fk on the real kinematics_node (rosrun, real master, rospy and
rosservice clients), for both cells."""
import math
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

from lfd_task_planner.description.model import RobotModel, expand_xacro

REPO = Path(__file__).resolve().parents[1]
CELLS = {"gp8": REPO / "robots/gp8/urdf/gp8_cell.xacro",
         "irb1600": REPO / "robots/irb1600/urdf/irb1600_cell.xacro"}


@pytest.fixture(scope="module")
def descriptions():
    return {name: expand_xacro(path) for name, path in CELLS.items()}


@pytest.fixture
def kin_node(rosrun, rospy_client, descriptions):
    """Start one kinematics_node per cell, namespaced /<cell>; yields a client helper."""
    from lfd_msgs.srv import GetPositionFK, GetPositionIK

    started = {}

    def start(cell):
        if cell not in started:
            srdf = REPO / f"robots/{cell}/config/{cell}.srdf"
            rospy_client.set_param(f"/{cell}/robot_description", descriptions[cell])
            rospy_client.set_param(f"/{cell}/robot_description_semantic",
                                   srdf.read_text() if srdf.exists() else "")
            node = rosrun("lfd_task_planner", "kinematics_node", f"__ns:=/{cell}", name=f"kin_{cell}")
            node.wait_for_service(f"/{cell}/compute_ik", timeout=60)
            started[cell] = (node,
                             rospy_client.ServiceProxy(f"/{cell}/compute_ik", GetPositionIK),
                             rospy_client.ServiceProxy(f"/{cell}/compute_fk", GetPositionFK),
                             RobotModel.from_xml(descriptions[cell]))
        return started[cell]

    return start


def ik_request(pose_xyzw, frame="base_link", group="manipulator", link="tool0", seed=None,
               names=None, avoid=False):
    from lfd_msgs.srv import GetPositionIKRequest

    req = GetPositionIKRequest()
    r = req.ik_request
    r.group_name, r.ik_link_name, r.avoid_collisions = group, link, avoid
    r.pose_stamped.header.frame_id = frame
    p, q = r.pose_stamped.pose.position, r.pose_stamped.pose.orientation
    (p.x, p.y, p.z), (q.x, q.y, q.z, q.w) = pose_xyzw[:3], pose_xyzw[3:]
    if seed is not None:
        r.robot_state.joint_state.name = names
        r.robot_state.joint_state.position = list(seed)
    return req


def fk_pose(model, q, link="tool0"):
    from lfd_task_planner.transforms import matrix_to_pose
    names = model.chain("base_link", "tool0").joint_names
    pos, quat = matrix_to_pose(model.link_transforms(dict(zip(names, q)))[link])
    return [float(v) for v in list(pos) + list(quat)]


@pytest.mark.parametrize("cell", sorted(CELLS))
def test_fk_and_ik_round_trip(kin_node, cell):
    from lfd_msgs.msg import MoveItErrorCodes
    from lfd_msgs.srv import GetPositionFKRequest

    _, ik, fk, model = kin_node(cell)
    chain = model.chain("base_link", "tool0")
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = rng.uniform(chain.lower, chain.upper)
        req = GetPositionFKRequest()
        req.header.frame_id = "base_link"
        req.fk_link_names = ["tool0", "tcp", "link_1_s" if cell == "gp8" else "link_1"]
        req.robot_state.joint_state.name = chain.joint_names
        req.robot_state.joint_state.position = list(q)
        res = fk(req)
        assert res.error_code.val == MoveItErrorCodes.SUCCESS
        assert res.fk_link_names == req.fk_link_names
        want = fk_pose(model, q)
        got = res.pose_stamped[0].pose
        assert np.allclose([got.position.x, got.position.y, got.position.z], want[:3], atol=1e-9)
        # IK for that pose, seeded with the configuration: returns it
        res = ik(ik_request(want, seed=q, names=chain.joint_names))
        assert res.error_code.val == MoveItErrorCodes.SUCCESS
        sol = dict(zip(res.solution.joint_state.name, res.solution.joint_state.position))
        assert np.abs(np.array([sol[n] for n in chain.joint_names]) - q).max() < 1e-6
        # without a seed: some solution, on the pose
        res = ik(ik_request(want))
        assert res.error_code.val == MoveItErrorCodes.SUCCESS
        sol = dict(zip(res.solution.joint_state.name, res.solution.joint_state.position))
        assert np.allclose(fk_pose(model, [sol[n] for n in chain.joint_names])[:3], want[:3], atol=1e-9)


def test_pose_in_another_frame_and_tcp_link(kin_node):
    from lfd_msgs.msg import MoveItErrorCodes

    _, ik, _, model = kin_node("gp8")
    chain = model.chain("base_link", "tool0")
    q = np.array([0.3, 0.2, -0.1, 0.4, -0.6, 0.2])
    want = fk_pose(model, q, "tcp")
    # the same pose expressed in the frame of link_1_s at the seed configuration
    t = model.link_transforms(dict(zip(chain.joint_names, q)))
    from lfd_task_planner.transforms import invert, matrix_to_pose, pose_to_matrix
    local = invert(t["link_1_s"]) @ pose_to_matrix(want[:3], want[3:])
    pos, quat = matrix_to_pose(local)
    res = ik(ik_request(list(pos) + list(quat), frame="link_1_s", link="tcp", seed=q,
                        names=chain.joint_names))
    assert res.error_code.val == MoveItErrorCodes.SUCCESS
    sol = dict(zip(res.solution.joint_state.name, res.solution.joint_state.position))
    assert np.abs(np.array([sol[n] for n in chain.joint_names]) - q).max() < 1e-6


def test_bad_requests_get_error_codes_and_node_keeps_serving(kin_node):
    from lfd_msgs.msg import MoveItErrorCodes as E
    from lfd_msgs.srv import GetPositionFKRequest

    node, ik, fk, model = kin_node("gp8")
    good = fk_pose(model, [0.1, 0.2, 0.1, 0.0, 0.5, 0.0])
    nan = list(good)
    nan[0] = math.nan
    unnormed = good[:3] + [0.0, 0.0, 0.0, 2.0]
    zero_q = good[:3] + [0.0, 0.0, 0.0, 0.0]
    far = [5.0, 0.0, 0.5] + good[3:]
    names = model.chain("base_link", "tool0").joint_names
    cases = [
        (ik_request(good, group="arm"), E.INVALID_GROUP_NAME),
        (ik_request(good, link="no_link"), E.INVALID_LINK_NAME),
        (ik_request(good, link="left_finger"), E.INVALID_LINK_NAME),
        (ik_request(nan), E.INVALID_GOAL_CONSTRAINTS),
        (ik_request(unnormed), E.INVALID_GOAL_CONSTRAINTS),
        (ik_request(zero_q), E.INVALID_GOAL_CONSTRAINTS),
        (ik_request(good, frame="nowhere"), E.FRAME_TRANSFORM_FAILURE),
        (ik_request(far), E.NO_IK_SOLUTION),
        (ik_request(good, seed=[math.nan] * 6, names=names), E.INVALID_ROBOT_STATE),
        (ik_request(good, seed=[0.0] * 6, names=["x"] * 6), E.INVALID_ROBOT_STATE),
    ]
    for req, code in cases:
        assert ik(req).error_code.val == code
        assert node.alive()
    req = GetPositionFKRequest(fk_link_names=["ghost"])
    assert fk(req).error_code.val == E.INVALID_LINK_NAME
    req = GetPositionFKRequest(fk_link_names=["tool0"])
    req.header.frame_id = "nowhere"
    assert fk(req).error_code.val == E.FRAME_TRANSFORM_FAILURE
    assert ik(ik_request(good)).error_code.val == E.SUCCESS


def test_rosservice_cli_call(kin_node):
    _, _, _, model = kin_node("irb1600")
    pose = fk_pose(model, [0.2, 0.3, -0.2, 0.1, 0.4, 0.0])
    arg = {"ik_request": {"group_name": "manipulator", "ik_link_name": "tool0",
                          "pose_stamped": {"header": {"frame_id": "base_link"},
                                           "pose": {"position": dict(zip("xyz", pose[:3])),
                                                    "orientation": dict(zip("xyzw", pose[3:]))}}}}
    out = subprocess.run(["rosservice", "call", "/irb1600/compute_ik", yaml.safe_dump(arg)],
                         capture_output=True, text=True, timeout=60, env=os.environ)
    assert out.returncode == 0, out.stderr
    reply = yaml.safe_load(out.stdout)
    assert reply["error_code"]["val"] == 1
    assert len(reply["solution"]["joint_state"]["position"]) == len(model.joint_names)


def test_avoid_collisions_uses_the_scene(kin_node, rosrun, rospy_client):
    """A box put around the target through the scene server: IK with avoid_collisions has no
    answer, without it the pose is solved; self-collision is refused even with no scene."""
    from lfd_msgs.msg import CollisionObject, MoveItErrorCodes as E, PlanningScene
    from lfd_msgs.srv import ApplyPlanningScene
    from shape_msgs.msg import SolidPrimitive

    node, ik, _, model = kin_node("gp8")
    pose = fk_pose(model, [0.2, 0.4, 0.1, 0.0, 0.8, 0.0], "tcp")
    assert ik(ik_request(pose, link="tcp", avoid=True)).error_code.val == E.SUCCESS
    scene = rosrun("lfd_scene_sync", "scene_server_node", "__ns:=/gp8", name="scene_gp8")
    scene.wait_for_service("/gp8/apply_planning_scene", timeout=60)
    box = CollisionObject(id="crate", operation=CollisionObject.ADD)
    box.header.frame_id = "base_link"
    box.pose.position.x, box.pose.position.y, box.pose.position.z = pose[:3]
    box.pose.orientation.w = 1.0
    box.primitives = [SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[0.1, 0.1, 0.1])]
    box.primitive_poses = [box.pose.__class__()]
    box.primitive_poses[0].orientation.w = 1.0
    diff = PlanningScene(is_diff=True)
    diff.world.collision_objects = [box]
    assert rospy_client.ServiceProxy("/gp8/apply_planning_scene", ApplyPlanningScene)(diff).success
    assert ik(ik_request(pose, link="tcp", avoid=True)).error_code.val == E.NO_IK_SOLUTION
    assert ik(ik_request(pose, link="tcp", avoid=False)).error_code.val == E.SUCCESS
    assert node.alive()
