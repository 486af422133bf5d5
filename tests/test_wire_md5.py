"""Wire-compatibility tests for the lfd_msgs package.

lfd_msgs re-defines, under its own package name, message and service types
that must be wire-identical (same field layout, same md5sum) to moveit_msgs
0.11.4, industrial_msgs, octomap_msgs, object_recognition_msgs and
control_msgs.  ROS 1 peers refuse a connection when the md5sum differs, so the
expected values are pinned here and cross-checked against the shared
reference document when it is available.

The tests import the generated Python classes directly; run them with a
workspace that built lfd_msgs sourced (devel/setup.bash).  No ROS master is
needed.
"""

import importlib
import io
import re
import struct
from pathlib import Path

import pytest

REFERENCE = (
    Path(__file__).resolve().parents[1].parent
    / "shared"
    / "reference"
    / "ros_wire_types.md"
)

EMPTY_MD5 = "d41d8cd98f00b204e9800998ecf8427e"

# Original package of every wire-identical type that lfd_msgs defines.
ORIGIN = {
    "CollisionObject": "moveit_msgs",
    "AttachedCollisionObject": "moveit_msgs",
    "PlanningScene": "moveit_msgs",
    "PlanningSceneWorld": "moveit_msgs",
    "PlanningSceneComponents": "moveit_msgs",
    "RobotState": "moveit_msgs",
    "RobotTrajectory": "moveit_msgs",
    "DisplayTrajectory": "moveit_msgs",
    "MoveItErrorCodes": "moveit_msgs",
    "PositionIKRequest": "moveit_msgs",
    "ObjectColor": "moveit_msgs",
    "AllowedCollisionMatrix": "moveit_msgs",
    "AllowedCollisionEntry": "moveit_msgs",
    "LinkPadding": "moveit_msgs",
    "LinkScale": "moveit_msgs",
    "Constraints": "moveit_msgs",
    "JointConstraint": "moveit_msgs",
    "PositionConstraint": "moveit_msgs",
    "OrientationConstraint": "moveit_msgs",
    "VisibilityConstraint": "moveit_msgs",
    "BoundingVolume": "moveit_msgs",
    "ObjectType": "object_recognition_msgs",
    "Octomap": "octomap_msgs",
    "OctomapWithPose": "octomap_msgs",
    "RobotStatus": "industrial_msgs",
    "RobotMode": "industrial_msgs",
    "TriState": "industrial_msgs",
    "ServiceReturnCode": "industrial_msgs",
    "DebugLevel": "industrial_msgs",
    "DeviceInfo": "industrial_msgs",
    "FollowJointTrajectoryFeedback": "control_msgs",
}

# Original type name -> expected md5sum (message summary table plus the
# "Nested types not provided by Debian" section of the reference).
MSG_MD5 = {
    "moveit_msgs/CollisionObject": "dbba710596087da521c07564160dfccb",
    "moveit_msgs/AttachedCollisionObject": "30199ef516f64c8bc1edb1084ce4584e",
    "moveit_msgs/PlanningScene": "acfc50bcfd6c7b978066bfa7c786002c",
    "moveit_msgs/PlanningSceneWorld": "79457311445f53d410ab4e3781de8447",
    "moveit_msgs/PlanningSceneComponents": "bc993e784476960b918b6e7ad5bb58ce",
    "moveit_msgs/RobotState": "968156f4aa4cb4018f1f2293eebcea8f",
    "moveit_msgs/RobotTrajectory": "dfa9556423d709a3729bcef664bddf67",
    "moveit_msgs/MoveItErrorCodes": "d6cfe51b76ea17850d7116c666a7d0f1",
    "moveit_msgs/PositionIKRequest": "cb7c3615ee4d29d023dfdc5950af0504",
    "moveit_msgs/ObjectColor": "ec3bd6f103430e64b2ae706a67d8488e",
    "moveit_msgs/AllowedCollisionMatrix": "aedce13587eef0d79165a075659c1879",
    "moveit_msgs/AllowedCollisionEntry": "90d1ae1850840724bb043562fe3285fc",
    "moveit_msgs/LinkPadding": "b3ea75670df55c696fedee97774d5947",
    "moveit_msgs/LinkScale": "19faf226446bfb2f645a4da6f2a56166",
    "moveit_msgs/DisplayTrajectory": "41936b74e168ba754279ae683ce3f121",
    "moveit_msgs/Constraints": "cfd22a10c51e0dc2b28d98772d2b55d5",
    "moveit_msgs/JointConstraint": "c02a15146bec0ce13564807805b008f0",
    "industrial_msgs/RobotStatus": "b733cb45a38101840b75c4c0d6093d19",
    "industrial_msgs/RobotMode": "24ac279e988b6b3db836e437e6ed1ba0",
    "industrial_msgs/TriState": "deb03829f3c2d0f1b647fa38d7087952",
    "industrial_msgs/ServiceReturnCode": "85a4e241266be66b1e1426b03083a412",
    "industrial_msgs/DebugLevel": "5bfde194fd95d83abdb02a03ee48fbe7",
    "trajectory_msgs/JointTrajectory": "65b4f94a94d1ed67169da35a02f33d3f",
    "sensor_msgs/JointState": "3066dcd76a6cfaef579bd0f34173e9fd",
    "control_msgs/FollowJointTrajectoryFeedback": "10817c60c2486ef6b33e97dcd87f4474",
    # Nested types not provided by Debian's ROS packages.
    "moveit_msgs/BoundingVolume": "22db94010f39e9198032cb4a1aeda26e",
    "moveit_msgs/PositionConstraint": "c83edf208d87d3aa3169f47775a58e6a",
    "moveit_msgs/OrientationConstraint": "183479d9281e5b4f23dc584f711d8a64",
    "moveit_msgs/VisibilityConstraint": "62cda903bfe31ff2e5fcdc3810d577ad",
    "octomap_msgs/Octomap": "9a45536b45c5e409cd49f04bb2d9999f",
    "octomap_msgs/OctomapWithPose": "20b380aca6a508a657e95526cddaf618",
    "object_recognition_msgs/ObjectType": "ac757ec5be1998b0167e7efcda79e3cf",
    "industrial_msgs/DeviceInfo": "373ed7fa0fac92d443be9cd5198e80f0",
}

# Original service name -> (srv md5, request md5, response md5).
SRV_MD5 = {
    "moveit_msgs/ApplyPlanningScene": (
        "d4d1599e0b6f71a6a8a10cb34780619c",
        "532b54e7c502b73178625025da63b084",
        "358e233cde0c8a8bcfea4ce193f8fc15",
    ),
    "moveit_msgs/GetPlanningScene": (
        "65cf69d3e7a0342e16374024d4eeef65",
        "d81da6c0e5e015646a4efe344f33d7dc",
        "532b54e7c502b73178625025da63b084",
    ),
    "moveit_msgs/GetPositionIK": (
        "efb729a4de517c3ff2c8a1e540017b30",
        "8388b54598336654bca82763f918a740",
        "e86518bd3328ca4065f167ad5ce72802",
    ),
    "moveit_msgs/GetPositionFK": (
        "640cee2210976d68ab32b7aac3c1858e",
        "0cc2c8039d5792659dd3a5a92f64c5bb",
        "b5b55b32842bebce6b38ffd6b7885acb",
    ),
    "industrial_msgs/CmdJointTrajectory": (
        "94fdf82abbbb1071bc31be1a2aea4fcd",
        "2a0eff76c870e8595636c2a562ca298e",
        "50b1f38f75f5677e5692f3b3e7e1ea48",
    ),
    "industrial_msgs/StopMotion": (
        "50b1f38f75f5677e5692f3b3e7e1ea48",
        EMPTY_MD5,
        "50b1f38f75f5677e5692f3b3e7e1ea48",
    ),
    "industrial_msgs/GetRobotInfo": (
        "5db3230b3e61c85a320b999ffd7f3b3f",
        EMPTY_MD5,
        "5db3230b3e61c85a320b999ffd7f3b3f",
    ),
    "industrial_msgs/SetDrivePower": (
        "89dc29b38aedf0d168daa33da97de48a",
        "ad0065fa1febb42851b8c0a0493a1234",
        "50b1f38f75f5677e5692f3b3e7e1ea48",
    ),
}

# Packages that Debian ships; their types are used directly, not redefined.
DEBIAN_PACKAGES = {
    "std_msgs",
    "geometry_msgs",
    "sensor_msgs",
    "shape_msgs",
    "trajectory_msgs",
}


def _load(module, name):
    return getattr(importlib.import_module(module), name)


def msg_class(original):
    """Class that carries the wire identity of the original type name."""
    pkg, name = original.split("/")
    if pkg in DEBIAN_PACKAGES:
        return _load(pkg + ".msg", name)
    assert ORIGIN.get(name) == pkg, original
    return _load("lfd_msgs.msg", name)


def srv_classes(original):
    """(service, request, response) classes for the original service name."""
    _, name = original.split("/")
    mod = importlib.import_module("lfd_msgs.srv")
    return (
        getattr(mod, name),
        getattr(mod, name + "Request"),
        getattr(mod, name + "Response"),
    )


def to_original(slot_type):
    """Map an lfd_msgs slot type back to the name of the type it mirrors."""
    base = slot_type[:-2] if slot_type.endswith("[]") else slot_type
    suffix = slot_type[len(base):]
    if base.startswith("lfd_msgs/"):
        name = base.split("/", 1)[1]
        base = ORIGIN[name] + "/" + name
    return base + suffix


def roundtrip(msg):
    buf = io.BytesIO()
    msg.serialize(buf)
    data = buf.getvalue()
    copy = type(msg)()
    copy.deserialize(data)
    return data, copy


# --------------------------------------------------------------------------
# md5sums
# --------------------------------------------------------------------------


@pytest.mark.parametrize("original", sorted(MSG_MD5))
def test_message_md5(original):
    cls = msg_class(original)
    assert cls._md5sum == MSG_MD5[original]


@pytest.mark.parametrize("original", sorted(SRV_MD5))
def test_service_md5(original):
    srv, req, resp = srv_classes(original)
    srv_md5, req_md5, resp_md5 = SRV_MD5[original]
    assert srv._md5sum == srv_md5
    assert req._md5sum == req_md5
    assert resp._md5sum == resp_md5
    assert srv._request_class is req
    assert srv._response_class is resp


@pytest.mark.parametrize("original", sorted(SRV_MD5))
def test_service_type_names(original):
    srv, req, resp = srv_classes(original)
    name = original.split("/")[1]
    assert srv._type == "lfd_msgs/" + name
    assert req._type == "lfd_msgs/" + name + "Request"
    assert resp._type == "lfd_msgs/" + name + "Response"


def test_every_lfd_wire_type_is_pinned():
    """Every redefined type has an md5 entry, so none goes unchecked."""
    pinned = {k.split("/")[1] for k in MSG_MD5}
    assert set(ORIGIN) <= pinned


# --------------------------------------------------------------------------
# Agreement with the shared reference document
# --------------------------------------------------------------------------


def _summary_rows(text):
    """Rows of the tables in the reference's "## Summary" section."""
    section = re.search(r"^## Summary\s*$(.*?)(?=^## )", text, re.M | re.S)
    assert section, "no '## Summary' section in the reference"
    msgs, srvs = {}, {}
    for line in section.group(1).splitlines():
        line = line.strip()
        if not line.startswith("|"):
            continue
        cells = [c.strip().strip("`") for c in line.strip("|").split("|")]
        if not re.fullmatch(r"[0-9a-f]{32}", cells[-1]):
            continue  # header or separator row
        if len(cells) == 2:
            msgs[cells[0]] = cells[1]
        elif len(cells) == 4:
            srvs[cells[0]] = tuple(cells[1:])
    return msgs, srvs


def _reference_text():
    if not REFERENCE.is_file():
        pytest.skip("../shared is absent")
    return REFERENCE.read_text(encoding="utf-8")


def test_embedded_table_agrees_with_reference():
    msgs, srvs = _summary_rows(_reference_text())
    assert msgs, "message summary table not parsed"
    assert srvs, "service summary table not parsed"
    for name, md5 in msgs.items():
        assert MSG_MD5.get(name) == md5, name
    for name, md5s in srvs.items():
        assert SRV_MD5.get(name) == md5s, name


def test_nested_types_agree_with_reference():
    """The per-type headings of the nested section carry the same md5s."""
    text = _reference_text()
    section = re.search(
        r"^## Nested types not provided by Debian.*?$(.*?)(?=^## |\Z)",
        text,
        re.M | re.S,
    )
    if section is None:
        pytest.skip("reference has no nested-types section")
    found = re.findall(r"^### (\S+) `([0-9a-f]{32})`", section.group(1), re.M)
    assert found
    for name, md5 in found:
        assert MSG_MD5.get(name) == md5, name


# --------------------------------------------------------------------------
# Field-by-field layouts
# --------------------------------------------------------------------------

LAYOUTS = {
    "CollisionObject": """
        std_msgs/Header header
        geometry_msgs/Pose pose
        string id
        object_recognition_msgs/ObjectType type
        shape_msgs/SolidPrimitive[] primitives
        geometry_msgs/Pose[] primitive_poses
        shape_msgs/Mesh[] meshes
        geometry_msgs/Pose[] mesh_poses
        shape_msgs/Plane[] planes
        geometry_msgs/Pose[] plane_poses
        string[] subframe_names
        geometry_msgs/Pose[] subframe_poses
        byte operation
    """,
    "PlanningScene": """
        string name
        moveit_msgs/RobotState robot_state
        string robot_model_name
        geometry_msgs/TransformStamped[] fixed_frame_transforms
        moveit_msgs/AllowedCollisionMatrix allowed_collision_matrix
        moveit_msgs/LinkPadding[] link_padding
        moveit_msgs/LinkScale[] link_scale
        moveit_msgs/ObjectColor[] object_colors
        moveit_msgs/PlanningSceneWorld world
        bool is_diff
    """,
    "RobotState": """
        sensor_msgs/JointState joint_state
        sensor_msgs/MultiDOFJointState multi_dof_joint_state
        moveit_msgs/AttachedCollisionObject[] attached_collision_objects
        bool is_diff
    """,
    "PositionIKRequest": """
        string group_name
        moveit_msgs/RobotState robot_state
        moveit_msgs/Constraints constraints
        bool avoid_collisions
        string ik_link_name
        geometry_msgs/PoseStamped pose_stamped
        string[] ik_link_names
        geometry_msgs/PoseStamped[] pose_stamped_vector
        duration timeout
    """,
    "RobotStatus": """
        std_msgs/Header header
        industrial_msgs/RobotMode mode
        industrial_msgs/TriState e_stopped
        industrial_msgs/TriState drives_powered
        industrial_msgs/TriState motion_possible
        industrial_msgs/TriState in_motion
        industrial_msgs/TriState in_error
        int32 error_code
    """,
}


def _parse_layout(block):
    fields = [line.split() for line in block.strip().splitlines()]
    return [f[1] for f in fields], [f[0] for f in fields]


@pytest.mark.parametrize("name", sorted(LAYOUTS))
def test_layout_field_by_field(name):
    cls = _load("lfd_msgs.msg", name)
    names, types = _parse_layout(LAYOUTS[name])
    assert list(cls.__slots__) == names
    assert [to_original(t) for t in cls._slot_types] == types


def test_collision_object_constants():
    from lfd_msgs.msg import CollisionObject

    assert (CollisionObject.ADD, CollisionObject.REMOVE) == (0, 1)
    assert (CollisionObject.APPEND, CollisionObject.MOVE) == (2, 3)


def test_moveit_error_code_constants():
    from lfd_msgs.msg import MoveItErrorCodes as E

    assert E.SUCCESS == 1
    assert E.FAILURE == 99999
    assert E.PLANNING_FAILED == -1
    assert E.START_STATE_INVALID == -26
    assert E.ABORT == -30
    assert E.NO_IK_SOLUTION == -31


# --------------------------------------------------------------------------
# Our own task planning interface
# --------------------------------------------------------------------------

REQUEST_FIELDS = [
    ("task_description", "string"),
    ("task_origin", "geometry_msgs/Pose"),
    ("planning_time", "float64"),
]
RESPONSE_FIELDS = [
    ("trajectory", "trajectory_msgs/JointTrajectory"),
    ("error_code", "lfd_msgs/MoveItErrorCodes"),
    ("message", "string"),
    ("failed_keyframe", "int32"),
    ("segments", "lfd_msgs/TrajectorySegment[]"),
    ("planning_seconds", "float64"),
]
FEEDBACK_FIELDS = [
    ("keyframe_index", "int32"),
    ("keyframe_count", "int32"),
    ("stage", "string"),
    ("message", "string"),
]
SEGMENT_FIELDS = [
    ("keyframe_index", "int32"),
    ("keyframe_type", "string"),
    ("object_id", "string"),
    ("stage", "string"),
    ("first_point", "uint32"),
    ("last_point", "uint32"),
]


def _fields(cls):
    return list(zip(cls.__slots__, cls._slot_types))


def test_trajectory_segment_fields():
    from lfd_msgs.msg import TrajectorySegment

    assert _fields(TrajectorySegment) == SEGMENT_FIELDS


def test_task_planning_service_fields():
    from lfd_msgs.srv import (
        TaskPlanning,
        TaskPlanningRequest,
        TaskPlanningResponse,
    )

    assert TaskPlanning._type == "lfd_msgs/TaskPlanning"
    assert TaskPlanning._request_class is TaskPlanningRequest
    assert TaskPlanning._response_class is TaskPlanningResponse
    assert _fields(TaskPlanningRequest) == REQUEST_FIELDS
    assert _fields(TaskPlanningResponse) == RESPONSE_FIELDS


def test_plan_task_action_fields():
    from lfd_msgs.msg import (
        PlanTaskAction,
        PlanTaskActionFeedback,
        PlanTaskActionGoal,
        PlanTaskActionResult,
        PlanTaskFeedback,
        PlanTaskGoal,
        PlanTaskResult,
    )

    assert _fields(PlanTaskGoal) == REQUEST_FIELDS
    assert _fields(PlanTaskResult) == RESPONSE_FIELDS
    assert _fields(PlanTaskFeedback) == FEEDBACK_FIELDS
    assert list(PlanTaskAction.__slots__) == [
        "action_goal",
        "action_result",
        "action_feedback",
    ]
    assert _fields(PlanTaskActionGoal)[1:] == [
        ("goal_id", "actionlib_msgs/GoalID"),
        ("goal", "lfd_msgs/PlanTaskGoal"),
    ]
    assert _fields(PlanTaskActionResult)[1:] == [
        ("status", "actionlib_msgs/GoalStatus"),
        ("result", "lfd_msgs/PlanTaskResult"),
    ]
    assert _fields(PlanTaskActionFeedback)[1:] == [
        ("status", "actionlib_msgs/GoalStatus"),
        ("feedback", "lfd_msgs/PlanTaskFeedback"),
    ]


def _sample_response_fields(target):
    from lfd_msgs.msg import MoveItErrorCodes, TrajectorySegment
    from trajectory_msgs.msg import JointTrajectoryPoint
    import genpy

    target.trajectory.header.frame_id = "base_link"
    target.trajectory.joint_names = ["j1", "j2"]
    target.trajectory.points = [
        JointTrajectoryPoint(
            positions=[0.0, 0.1],
            time_from_start=genpy.Duration(0),
        ),
        JointTrajectoryPoint(
            positions=[0.2, 0.3],
            velocities=[0.01, 0.02],
            time_from_start=genpy.Duration(1, 500000000),
        ),
    ]
    target.error_code = MoveItErrorCodes(val=MoveItErrorCodes.SUCCESS)
    target.message = "planned 2 keyframes"
    target.failed_keyframe = -1
    target.segments = [
        TrajectorySegment(0, "pick", "cube", "approach", 0, 0),
        TrajectorySegment(1, "place", "cube", "release", 1, 1),
    ]
    target.planning_seconds = 0.75
    return target


def _sample_request_fields(target):
    target.task_description = "keyframes:\n  - type: pick\n    object: cube\n"
    target.task_origin.position.x = 0.4
    target.task_origin.orientation.w = 1.0
    target.planning_time = 5.0
    return target


def test_task_planning_roundtrip():
    from lfd_msgs.srv import TaskPlanningRequest, TaskPlanningResponse

    req = _sample_request_fields(TaskPlanningRequest())
    _, copy = roundtrip(req)
    assert copy == req

    resp = _sample_response_fields(TaskPlanningResponse())
    _, copy = roundtrip(resp)
    assert copy == resp
    assert copy.segments[1].keyframe_type == "place"
    assert copy.failed_keyframe == -1


def test_plan_task_action_roundtrip():
    from lfd_msgs.msg import (
        PlanTaskAction,
        PlanTaskFeedback,
        PlanTaskGoal,
        PlanTaskResult,
    )

    goal = _sample_request_fields(PlanTaskGoal())
    result = _sample_response_fields(PlanTaskResult())
    feedback = PlanTaskFeedback(2, 5, "transport", "keyframe 2 of 5")
    for msg in (goal, result, feedback):
        _, copy = roundtrip(msg)
        assert copy == msg

    action = PlanTaskAction()
    action.action_goal.goal = goal
    action.action_goal.goal_id.id = "goal-1"
    action.action_result.result = result
    action.action_result.status.status = 3
    action.action_feedback.feedback = feedback
    _, copy = roundtrip(action)
    assert copy == action
    assert copy.action_goal.goal.task_description == goal.task_description


def test_request_and_goal_share_wire_form():
    """Goal and request have the same fields, so the same bytes."""
    from lfd_msgs.msg import PlanTaskGoal, PlanTaskResult
    from lfd_msgs.srv import TaskPlanningRequest, TaskPlanningResponse

    req_bytes, _ = roundtrip(_sample_request_fields(TaskPlanningRequest()))
    goal_bytes, _ = roundtrip(_sample_request_fields(PlanTaskGoal()))
    assert req_bytes == goal_bytes
    resp_bytes, _ = roundtrip(_sample_response_fields(TaskPlanningResponse()))
    res_bytes, _ = roundtrip(_sample_response_fields(PlanTaskResult()))
    assert resp_bytes == res_bytes


# --------------------------------------------------------------------------
# Byte-level serialisation of a populated CollisionObject
# --------------------------------------------------------------------------


def _pack_string(s):
    data = s.encode("utf-8")
    return struct.pack("<I", len(data)) + data


def _pack_pose(p):
    return struct.pack("<7d", *p)


def test_collision_object_bytes_match_layout():
    import genpy
    from geometry_msgs.msg import Pose
    from lfd_msgs.msg import CollisionObject
    from shape_msgs.msg import SolidPrimitive

    def pose(values):
        msg = Pose()
        (
            msg.position.x,
            msg.position.y,
            msg.position.z,
            msg.orientation.x,
            msg.orientation.y,
            msg.orientation.z,
            msg.orientation.w,
        ) = values
        return msg

    obj_pose = (0.5, -0.25, 0.75, 0.0, 0.0, 0.0, 1.0)
    box_pose = (0.0, 0.0, 0.05, 0.0, 0.0, 0.7071067811865476, 0.7071067811865476)
    dims = [0.1, 0.2, 0.3]

    obj = CollisionObject()
    obj.header.seq = 7
    obj.header.stamp = genpy.Time(12, 34)
    obj.header.frame_id = "world"
    obj.pose = pose(obj_pose)
    obj.id = "box_1"
    obj.type.key = "k"
    obj.type.db = ""
    obj.primitives = [SolidPrimitive(type=SolidPrimitive.BOX, dimensions=dims)]
    obj.primitive_poses = [pose(box_pose)]
    obj.subframe_names = ["tip"]
    obj.subframe_poses = [pose(obj_pose)]
    obj.operation = CollisionObject.ADD

    data, copy = roundtrip(obj)

    # Hand-built from the layout, little-endian, field order as declared.
    head = (
        struct.pack("<3I", 7, 12, 34)  # header seq, stamp.secs, stamp.nsecs
        + _pack_string("world")  # header.frame_id
        + _pack_pose(obj_pose)  # pose
        + _pack_string("box_1")  # id
        + _pack_string("k")  # type.key
        + _pack_string("")  # type.db
    )
    expected = (
        head
        + struct.pack("<I", 1)  # primitives: one element
        + struct.pack("<B", SolidPrimitive.BOX)
        + struct.pack("<I3d", 3, *dims)
        + struct.pack("<I", 1)  # primitive_poses
        + _pack_pose(box_pose)
        + struct.pack("<I", 0)  # meshes
        + struct.pack("<I", 0)  # mesh_poses
        + struct.pack("<I", 0)  # planes
        + struct.pack("<I", 0)  # plane_poses
        + struct.pack("<I", 1)  # subframe_names
        + _pack_string("tip")
        + struct.pack("<I", 1)  # subframe_poses
        + _pack_pose(obj_pose)
        + struct.pack("<b", CollisionObject.ADD)  # operation (byte)
    )

    assert data[: len(head)] == head
    assert len(data) == len(expected)
    assert data == expected

    assert copy == obj
    assert copy.header.frame_id == "world"
    assert copy.primitives[0].type == SolidPrimitive.BOX
    assert list(copy.primitives[0].dimensions) == dims
    assert copy.operation == CollisionObject.ADD
