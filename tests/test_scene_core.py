"""The ROS-free scene core (no master): operations with MoveIt semantics, atomic rejection,
diff messages that reproduce a change, markers, scene files, and the use-case workcell
(sizes derived from the recording, reachable by both robots)."""
import math
import re
from pathlib import Path

import numpy as np
import pytest

from lfd_scene_sync import scene_file
from lfd_scene_sync.geometry import IDENTITY, Pose, SceneError, make_pose
from lfd_scene_sync.scene import (ADD, APPEND, MOVE, REMOVE, AttachOp, ObjectOp, PlanningScene,
                                  RobotFrames, SceneDiff)
from lfd_scene_sync.shapes import BOX, CYLINDER, SPHERE, Primitive, make_mesh, make_primitive
from lfd_task_planner.description.model import RobotModel, expand_xacro

REPO = Path(__file__).resolve().parents[1]
CELLS = {"gp8": REPO / "robots/gp8/urdf/gp8_cell.xacro",
         "irb1600": REPO / "robots/irb1600/urdf/irb1600_cell.xacro"}
WORKCELL = REPO / "src/lfd_scene_sync/scenes/usecase_workcell.yaml"


@pytest.fixture(scope="module")
def models():
    return {c: RobotModel.from_xml(expand_xacro(p)) for c, p in CELLS.items()}


@pytest.fixture
def scene(models):
    return PlanningScene(RobotFrames(models["gp8"]), name="test")


def box(x=0.1, y=0.1, z=0.1):
    return make_primitive(BOX, (x, y, z))


def pose(x=0.0, y=0.0, z=0.0, q=(0.0, 0.0, 0.0, 1.0)):
    return make_pose((x, y, z), q)


def add(oid, p=IDENTITY, frame="base_link", shapes=None, op=ADD):
    return ObjectOp(op, oid, frame, p, tuple(shapes or ((box(), IDENTITY),)), label=f"'{oid}'")


def close(a, b, tol=1e-9):
    return (np.allclose(a.position, b.position, atol=tol)
            and min(np.abs(np.subtract(a.orientation, b.orientation)).max(),
                    np.abs(np.add(a.orientation, b.orientation)).max()) < tol)


# ---- poses ---------------------------------------------------------------------------
def test_pose_algebra_matches_matrices():
    from lfd_scene_sync.geometry import pose_to_matrix
    from scipy.spatial.transform import Rotation
    rng = np.random.default_rng(3)
    for _ in range(20):
        a = Pose(tuple(rng.normal(size=3)), tuple(Rotation.random(random_state=rng).as_quat()))
        b = Pose(tuple(rng.normal(size=3)), tuple(Rotation.random(random_state=rng).as_quat()))
        assert np.allclose(pose_to_matrix(a * b), pose_to_matrix(a) @ pose_to_matrix(b))
        assert close(a * a.inverse(), IDENTITY)


def test_quaternion_checks():
    assert make_pose((0, 0, 0), (0, 0, 0, 1.0005)).orientation[3] == pytest.approx(1.0)
    with pytest.raises(SceneError, match="zero quaternion"):
        make_pose((0, 0, 0), (0, 0, 0, 0))
    with pytest.raises(SceneError, match="not a unit quaternion"):
        make_pose((0, 0, 0), (0, 0, 0, 1.01))
    with pytest.raises(SceneError, match="non-finite"):
        make_pose((math.nan, 0, 0), (0, 0, 0, 1))


# ---- operations ---------------------------------------------------------------------
def test_add_replace_move_append_remove(scene):
    scene.apply(SceneDiff(objects=[add("a", pose(0.5)), add("b", pose(0.6))]))
    assert list(scene.world) == ["a", "b"]
    # ADD replaces
    scene.apply(SceneDiff(objects=[add("a", pose(0.7), shapes=[(make_primitive(SPHERE, (0.05,)), IDENTITY)])]))
    assert scene.world["a"].shapes[0][0] == Primitive(SPHERE, (0.05,))
    assert scene.world["a"].pose.position == (0.7, 0.0, 0.0)
    # MOVE keeps the geometry (same tuple) and the relative shape poses
    shapes = scene.world["b"].shapes
    scene.apply(SceneDiff(objects=[ObjectOp(MOVE, "b", "", pose(0.1, 0.2, 0.3), label="b")]))
    assert scene.world["b"].shapes is shapes and scene.world["b"].pose.position == (0.1, 0.2, 0.3)
    # APPEND adds a shape given in the frame, stored relative to the object frame
    scene.apply(SceneDiff(objects=[add("b", pose(0.1, 0.2, 0.5), op=APPEND)]))
    assert len(scene.world["b"].shapes) == 2
    assert np.allclose(scene.world["b"].shapes[1][1].position, (0.0, 0.0, 0.2))
    # APPEND creates a missing object
    scene.apply(SceneDiff(objects=[add("c", op=APPEND)]))
    assert "c" in scene.world
    # REMOVE one, then all
    scene.apply(SceneDiff(objects=[ObjectOp(REMOVE, "a", label="a")]))
    assert list(scene.world) == ["b", "c"]
    scene.apply(SceneDiff(objects=[ObjectOp(REMOVE, "", label="all")]))
    assert scene.world == {}


def test_objects_in_link_frames_are_stored_in_the_planning_frame(scene, models):
    q = {"joint_1_s": 0.4, "joint_2_l": 0.2}
    scene.apply(SceneDiff(joints=[(n, v, "j") for n, v in q.items()]))
    scene.apply(SceneDiff(objects=[add("t", pose(0, 0, 0.05), frame="tcp")]))
    t = models["gp8"].link_transforms(q)["tcp"]
    assert np.allclose(scene.world["t"].pose.position, (t @ [0, 0, 0.05, 1])[:3])


def test_attach_by_id_keeps_world_pose_and_detach_puts_it_back(scene):
    scene.apply(SceneDiff(joints=[("joint_1_s", 0.3, "j"), ("joint_5_b", -0.5, "j")]))
    scene.apply(SceneDiff(objects=[add("box", pose(0.5, 0.1, 0.2))],
                          colors=[("box", (1.0, 0.0, 0.0, 1.0), "c")]))
    before = scene.world["box"].pose
    att = AttachOp("tcp", ObjectOp(ADD, "box", label="box"), ("left_finger", "right_finger"), label="box")
    scene.apply(SceneDiff(attached=[att]))
    assert "box" not in scene.world and scene.attached["box"].touch_links == ("left_finger", "right_finger")
    assert close(scene.attached_world_pose(scene.attached["box"]), before)
    assert scene.colors["box"] == (1.0, 0.0, 0.0, 1.0)
    # the robot moves; the attached object moves with the tcp
    scene.apply(SceneDiff(joints=[("joint_1_s", -0.2, "j")]))
    moved = scene.attached_world_pose(scene.attached["box"])
    assert not close(moved, before)
    scene.apply(SceneDiff(attached=[AttachOp("", ObjectOp(REMOVE, "box", label="box"), label="box")]))
    assert "box" in scene.world and not scene.attached
    assert close(scene.world["box"].pose, moved)


def test_attach_with_geometry_replaces_world_object(scene):
    scene.apply(SceneDiff(objects=[add("tool", pose(0.4))]))
    att = AttachOp("tcp", add("tool", pose(0, 0, 0.02), frame="tcp"), label="tool")
    scene.apply(SceneDiff(attached=[att]))
    assert "tool" not in scene.world
    assert np.allclose(scene.attached["tool"].object.pose.position, (0, 0, 0.02))


def test_non_diff_replaces_everything(scene):
    scene.apply(SceneDiff(objects=[add("a")], joints=[("joint_1_s", 1.0, "j")],
                          colors=[("a", (0, 0, 1, 1), "c")]))
    ch = scene.apply(SceneDiff(is_diff=False, name="fresh", objects=[add("b")]))
    assert ch.full and scene.name == "fresh" and list(scene.world) == ["b"]
    assert scene.colors == {} and scene.joints["joint_1_s"] == 0.0


BAD = {
    "unknown frame": SceneDiff(objects=[add("ok"), add("x", frame="nowhere")]),
    "move unknown": SceneDiff(objects=[add("ok"), ObjectOp(MOVE, "ghost", label="'ghost'")]),
    "remove unknown": SceneDiff(objects=[add("ok"), ObjectOp(REMOVE, "ghost", label="'ghost'")]),
    "attach unknown link": SceneDiff(objects=[add("ok")], attached=[
        AttachOp("no_link", add("y"), label="y")]),
    "unknown joint": SceneDiff(objects=[add("ok")], joints=[("joint_x", 0.1, "joint_state")]),
    "no shapes": SceneDiff(objects=[add("ok"), ObjectOp(ADD, "empty", label="'empty'")]),
    "bad colour": SceneDiff(objects=[add("ok")], colors=[("ok", (2.0, 0, 0, 1), "object_colors[0]")]),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_request_leaves_scene_unchanged(scene, case):
    scene.apply(SceneDiff(objects=[add("keep", pose(0.3))], colors=[("keep", (0, 1, 0, 1), "c")]))
    state, version = scene.state(), scene.version
    with pytest.raises(SceneError):
        scene.apply(BAD[case])
    assert scene.state() == state and scene.version == version


def test_shape_validation_messages():
    with pytest.raises(SceneError, match=r"primitives\[0\] BOX needs 3 dimensions, got 2"):
        make_primitive(BOX, (0.1, 0.2), "primitives[0]")
    with pytest.raises(SceneError, match="CYLINDER radius is negative"):
        make_primitive(CYLINDER, (0.1, -0.2), "primitives[0]")
    with pytest.raises(SceneError, match=r"triangles\[0\] index 3 is out of range"):
        make_mesh([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [(0, 1, 3)])


# ---- diff messages reproduce the change ----------------------------------------------
def test_published_diffs_replayed_give_the_same_scene(models):
    from lfd_scene_sync.messages import MessageCache, change_to_msg, scene_diff_from_msg, scene_to_msg
    robot = RobotFrames(models["gp8"])
    server, mirror = PlanningScene(robot, "s"), PlanningScene(robot, "s")
    cache = MessageCache()
    mirror.apply(scene_diff_from_msg(scene_to_msg(server, cache=cache)))
    steps = [
        SceneDiff(objects=[add("a", pose(0.5)), add("b", pose(0.6), frame="link_2_l")]),
        SceneDiff(objects=[ObjectOp(MOVE, "a", "", pose(0.4, 0.1), label="a"), add("b", pose(0.1), op=APPEND)],
                  colors=[("a", (1, 0, 0, 1), "c")]),
        SceneDiff(joints=[("joint_1_s", 0.5, "j")]),
        SceneDiff(attached=[AttachOp("tcp", ObjectOp(ADD, "a", label="a"), ("left_finger",), label="a")]),
        SceneDiff(joints=[("joint_1_s", -0.5, "j")]),
        SceneDiff(attached=[AttachOp("", ObjectOp(REMOVE, "a", label="a"), label="a")]),
        SceneDiff(objects=[ObjectOp(REMOVE, "b", label="b"), add("b", pose(0.2))]),
        SceneDiff(objects=[ObjectOp(REMOVE, "", label="all")]),
    ]
    for step in steps:
        msg = change_to_msg(server.apply(step), server, cache)
        assert msg.is_diff
        mirror.apply(scene_diff_from_msg(msg))
        s, m = server.state(), mirror.state()
        assert s[0] == m[0] and s[3] == m[3] and s[4] == m[4]
        assert set(s[1]) == set(m[1]) and set(s[2]) == set(m[2])
        for oid in s[1]:
            assert close(s[1][oid].pose, m[1][oid].pose) and s[1][oid].shapes == m[1][oid].shapes
        for oid in s[2]:
            assert close(s[2][oid].object.pose, m[2][oid].object.pose)


def test_markers_for_shapes_and_deletions(scene):
    from visualization_msgs.msg import Marker
    from lfd_scene_sync.markers import MarkerBuilder
    mb = MarkerBuilder("base_link")
    tri = make_mesh([(0, 0, 0), (1, 0, 0), (0, 1, 0)], [(0, 1, 2)])
    scene.apply(SceneDiff(objects=[add("m", shapes=[(box(), IDENTITY), (tri, IDENTITY)])],
                          colors=[("m", (0.2, 0.4, 0.6, 1.0), "c")]))
    ms = mb.full(scene).markers
    assert ms[0].action == Marker.DELETEALL
    assert [(m.ns, m.id, m.type) for m in ms[1:]] == [("m", 0, Marker.CUBE), ("m", 1, Marker.TRIANGLE_LIST)]
    assert len(ms[2].points) == 3 and ms[1].color.b == pytest.approx(0.6)
    scene.apply(SceneDiff(objects=[add("m")]))              # one shape fewer
    assert [(m.id, m.action) for m in mb.changed(scene, ["m"]).markers] == [(0, Marker.ADD), (1, Marker.DELETE)]
    scene.apply(SceneDiff(objects=[ObjectOp(REMOVE, "m", label="m")]))
    assert [(m.id, m.action) for m in mb.changed(scene, ["m"]).markers] == [(0, Marker.DELETE)]


# ---- scene files ---------------------------------------------------------------------
def test_scene_file_round_trip(scene, tmp_path):
    loaded = scene_file.load(str(WORKCELL))
    scene.apply(loaded.diff)
    assert set(scene.world) == {"table", "red_box", "green_box", "blue_box", "yellow_box"}
    assert loaded.task_origin.position == (0.309, 0.534, -0.001)
    # add what the workcell lacks: a mesh, subframes, an attached object, a joint state
    scene.apply(SceneDiff(joints=[("joint_2_l", 0.25, "j")], objects=[ObjectOp(
        ADD, "wedge", "", pose(0.3, -0.3, 0.1, (0, 0, 0.6, 0.8)),
        ((make_mesh([(0, 0, 0), (0.1, 0, 0), (0, 0.1, 0), (0, 0, 0.1)],
                    [(0, 2, 1), (0, 1, 3), (1, 2, 3), (0, 3, 2)]), pose(0, 0, 0.01)),),
        (("tip", pose(0, 0, 0.1)),), ("wedge", "db"), label="wedge")],
        attached=[AttachOp("tcp", add("probe", pose(0, 0, 0.01), frame="tcp"), ("left_finger",),
                           weight=0.2, label="probe")]))
    first = tmp_path / "a.yaml"
    scene_file.save(scene, str(first), loaded.metadata)
    again = PlanningScene(scene.robot)
    again.apply(scene_file.load(str(first)).diff)
    assert again.state() == scene.state()
    second = tmp_path / "b.yaml"
    scene_file.save(again, str(second), scene_file.load(str(first)).metadata)
    assert second.read_text() == first.read_text()


def test_package_uri(scene):
    loaded = scene_file.load("package://lfd_scene_sync/scenes/usecase_workcell.yaml")
    assert loaded.diff.name == "usecase_workcell"


def test_scene_file_syntax_error_names_the_line():
    text = "name: x\nobjects:\n- id: a\n  shapes: [box: [1, 2, 3]\n"
    with pytest.raises(SceneError, match=r"bad\.yaml:\d+:\d+: YAML syntax error"):
        scene_file.loads(text, "bad.yaml")


def test_scene_file_validation_names_file_line_object_field(scene):
    text = ("name: x\nobjects:\n- id: a\n  shapes:\n  - box: [1, 2, 3]\n"
            "- id: red_box\n  shapes:\n  - box: [0.1, 0.2]\n")
    with pytest.raises(SceneError) as err:
        scene_file.loads(text, "cell.yaml")
    assert str(err.value) == ("cell.yaml:6: objects[1] 'red_box': shapes[0] BOX needs 3 dimensions, "
                              "got 2 (x, y, z)")
    # frames are checked when applied, still naming the file and line
    bad = scene_file.loads("objects:\n- id: a\n  frame: moon\n  shapes:\n  - sphere: 0.1\n", "f.yaml")
    state = scene.state()
    with pytest.raises(SceneError, match=r"f\.yaml:2: objects\[0\] 'a': header.frame_id 'moon' is an unknown frame"):
        scene.apply(bad.diff)
    assert scene.state() == state
    with pytest.raises(SceneError, match="unknown key 'shape'"):
        scene_file.loads("objects:\n- id: a\n  shape: []\n", "k.yaml")


# ---- the use-case workcell -----------------------------------------------------------
# Place poses as recorded (appendix C, Unity frame relative to the task origin); the first
# orientation is not a unit quaternion as printed and is taken as identity.
RECORDED = {
    "blue_box": ((0.534, 0.0237, 0.321), None),
    "yellow_box": ((0.5332, 0.069, 0.3241), (0.0007, 0.5797, -0.0007, 0.8149)),
    "red_box": ((0.5345, 0.0988, 0.3279), (0.0005, 0.9934, 0.0004, 0.1143)),
    "green_box": ((0.5360, 0.1329, 0.3290), (-0.651, -0.275, -0.2767, 0.6511)),
}
STACK = ["blue_box", "yellow_box", "red_box", "green_box"]


def test_recorded_numbers_match_the_shared_file(shared_dir):
    text = (shared_dir / "usecase/appendix_c_as_printed.mtdf.yaml").read_text()
    for oid, (p, q) in RECORDED.items():
        m = re.search(rf"object_descriptor: {oid}, place_pose: \{{ position: \[([^]]*)\] "
                      rf"orientation: \[([^]]*)\]", text)
        assert m, oid
        assert [float(v) for v in m.group(1).split(",")] == list(p)
        if q is not None:
            assert [float(v) for v in m.group(2).split(",")] == list(q)


def _placed(task_origin):
    """Box pose (4x4, base_link) at each recorded place: Unity -> ROS, then the origin."""
    from lfd_scene_sync.geometry import pose_to_matrix
    from lfd_scene_sync.unity import pose_to_ros
    out = {}
    for oid, (p, q) in RECORDED.items():
        q = q or (0.0, 0.0, 0.0, 1.0)
        q = tuple(np.asarray(q) / np.linalg.norm(q))
        out[oid] = pose_to_matrix(task_origin) @ pose_to_matrix(pose_to_ros(p, q))
    return out


@pytest.fixture(scope="module")
def workcell(models):
    loaded = scene_file.load(str(WORKCELL))
    s = PlanningScene(RobotFrames(models["gp8"]))
    s.apply(loaded.diff)
    return s, loaded


def _extent_along(obj, axis):
    """Extent of a one-box object along a world axis (3,) and its body dims."""
    from lfd_scene_sync.geometry import quat_to_matrix
    (shape, rel), = obj.shapes
    r = np.array(quat_to_matrix((obj.pose * rel).orientation))
    return float(np.abs(r.T @ axis) @ shape.dimensions), r, np.array(shape.dimensions)


def test_workcell_layout(workcell):
    s, loaded = workcell
    table = s.world["table"]
    top = table.pose.position[2] + table.shapes[0][0].dimensions[2] / 2
    assert top == pytest.approx(-0.001)
    assert loaded.task_origin.position[2] == pytest.approx(top)
    up = np.array([0.0, 0.0, 1.0])
    footprints = []
    for oid in STACK:
        obj = s.world[oid]
        h, r, dims = _extent_along(obj, up)
        # rests on the table: centre at half height above the top
        assert obj.pose.position[2] == pytest.approx(top + h / 2, abs=1e-9), oid
        # graspable: a horizontal width within the gripper's range
        horizontal = [dims[i] for i in range(3) if abs(r[2, i]) < 1e-6]
        assert any(0.030 <= w <= 0.044 for w in horizontal), (oid, horizontal)
        footprints.append((oid, np.array(obj.pose.position[:2]), 0.5 * np.hypot(*sorted(dims)[1:])))
    stack_xy = _placed(loaded.task_origin)["blue_box"][:2, 3]
    footprints.append(("stack", stack_xy, 0.05))
    for i, (a, pa, ra) in enumerate(footprints):
        for b, pb, rb in footprints[i + 1:]:
            assert np.linalg.norm(pa - pb) > ra + rb, (a, b)      # bounding circles apart


def test_workcell_stack_is_settled(workcell):
    """Each placed box rests on the one below: heights from the recording, extents from
    the file, measured along the vertical of its placed orientation."""
    s, loaded = workcell
    placed = _placed(loaded.task_origin)
    level = loaded.task_origin.position[2]
    for oid in STACK:
        (shape, rel), = s.world[oid].shapes
        t = placed[oid]
        vertical = int(np.argmax(np.abs(t[2, :3])))         # the body axis nearest to up
        assert abs(t[2, vertical]) > 0.999, oid               # turned about the vertical only
        h = shape.dimensions[vertical]
        assert t[2, 3] - h / 2 == pytest.approx(level, abs=1e-6), oid
        if oid == "green_box":
            assert vertical == 0                              # laid on another face
        else:
            assert vertical == 2
        level += h


def _top_down_grasps(t_box, dims, lift):
    """tcp poses over the box centre, z down, fingers (tcp y) across a graspable width."""
    out = []
    for i in range(3):
        axis = t_box[:3, i].copy()
        if abs(axis[2]) > 0.01 or not 0.030 <= dims[i] <= 0.044:
            continue
        axis[2] = 0.0
        axis /= np.linalg.norm(axis)
        for sign in (1.0, -1.0):
            y, z = sign * axis, np.array([0.0, 0.0, -1.0])
            t = np.eye(4)
            t[:3, 0], t[:3, 1], t[:3, 2], t[:3, 3] = np.cross(y, z), y, z, t_box[:3, 3] + [0, 0, lift]
            out.append(t)
    return out


@pytest.mark.parametrize("cell", sorted(CELLS))
def test_workcell_reachable_by_both_robots(workcell, models, cell):
    from lfd_scene_sync.geometry import pose_to_matrix
    from lfd_task_planner.kinematics import ArmKinematics
    s, loaded = workcell
    kin = ArmKinematics(models[cell])
    placed = _placed(loaded.task_origin)
    for oid in STACK:
        obj = s.world[oid]
        (shape, rel), = obj.shapes
        for where, t_box in (("pick", pose_to_matrix(obj.pose * rel)), ("place", placed[oid] @ pose_to_matrix(rel))):
            for lift in (0.0, 0.05):
                grasps = _top_down_grasps(t_box, shape.dimensions, lift)
                assert grasps, (oid, where)
                assert any(kin.ik(g, link="tcp") for g in grasps), (cell, oid, where, lift)
