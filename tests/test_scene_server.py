"""scene_server_node over rospy (real master, node started with rosrun): every scene
operation, the component mask, atomic rejection of bad input, the diff and marker topics,
and scene files through ~scene_file and the load/save services."""
import math
import threading
import time
from pathlib import Path

import pytest

from lfd_demo.processes import Node
from lfd_task_planner.description.model import expand_xacro

REPO = Path(__file__).resolve().parents[1]
NS = "/gp8"
WORKCELL_URI = "package://lfd_scene_sync/scenes/usecase_workcell.yaml"


# ---- message helpers -----------------------------------------------------------------
def pose_msg(x=0.0, y=0.0, z=0.0, q=(0.0, 0.0, 0.0, 1.0)):
    from geometry_msgs.msg import Pose
    p = Pose()
    p.position.x, p.position.y, p.position.z = x, y, z
    p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w = q
    return p


def box_object(oid, x=0.5, y=0.0, z=0.1, dims=(0.05, 0.05, 0.05), frame="base_link", op=0,
               shape_pose=None):
    from lfd_msgs.msg import CollisionObject
    from shape_msgs.msg import SolidPrimitive
    co = CollisionObject(id=oid, operation=op)
    co.header.frame_id = frame
    co.pose = pose_msg(x, y, z)
    co.primitives = [SolidPrimitive(type=SolidPrimitive.BOX, dimensions=list(dims))]
    co.primitive_poses = [shape_pose or pose_msg()]
    return co


def op_object(oid, op, pose=None, frame="base_link"):
    from lfd_msgs.msg import CollisionObject
    co = CollisionObject(id=oid, operation=op)
    co.header.frame_id = frame
    if pose is not None:
        co.pose = pose
    return co


def diff(objects=(), attached=(), colors=(), joints=None, is_diff=True, name=""):
    from lfd_msgs.msg import PlanningScene
    from lfd_msgs.srv import ApplyPlanningSceneRequest
    s = PlanningScene(is_diff=is_diff, name=name)
    s.world.collision_objects = list(objects)
    s.robot_state.is_diff = True
    s.robot_state.attached_collision_objects = list(attached)
    s.object_colors = list(colors)
    if joints:
        s.robot_state.joint_state.name = list(joints)
        s.robot_state.joint_state.position = list(joints.values())
    return ApplyPlanningSceneRequest(scene=s)


def color(oid, r, g, b, a=1.0):
    from lfd_msgs.msg import ObjectColor
    from std_msgs.msg import ColorRGBA
    return ObjectColor(id=oid, color=ColorRGBA(r, g, b, a))


def attach(oid, link="tcp", touch=(), obj=None, op=0):
    from lfd_msgs.msg import AttachedCollisionObject
    a = AttachedCollisionObject(link_name=link, touch_links=list(touch))
    if obj is not None:
        a.object = obj
    a.object.id, a.object.operation = oid, op
    return a


class Server:
    """Client of one running scene server."""

    def __init__(self, rospy, node, ns=NS):
        from lfd_msgs.srv import ApplyPlanningScene, GetPlanningScene, SceneFile
        self.rospy, self.node, self.ns = rospy, node, ns
        self.apply_srv = rospy.ServiceProxy(f"{ns}/apply_planning_scene", ApplyPlanningScene)
        self.get_srv = rospy.ServiceProxy(f"{ns}/get_planning_scene", GetPlanningScene)
        self.load = rospy.ServiceProxy(f"{ns}/scene_server_node/load_scene", SceneFile)
        self.save = rospy.ServiceProxy(f"{ns}/scene_server_node/save_scene", SceneFile)

    def apply(self, req):
        return self.apply_srv(req).success

    def get(self, components=None):
        from lfd_msgs.msg import PlanningSceneComponents as C
        from lfd_scene_sync.messages import ALL_COMPONENTS
        return self.get_srv(C(components=ALL_COMPONENTS if components is None else components)).scene

    def objects(self):
        return {o.id: o for o in self.get().world.collision_objects}

    def reset(self):
        assert self.apply(diff(is_diff=False, name="test"))


def start_server(ros_master, rospy, name, ns=NS, params=None, cell="gp8"):
    rospy.set_param(f"{ns}/robot_description", expand_xacro(REPO / f"robots/{cell}/urdf/{cell}_cell.xacro"))
    srdf = REPO / f"robots/{cell}/config/{cell}.srdf"
    rospy.set_param(f"{ns}/robot_description_semantic", srdf.read_text() if srdf.exists() else "")
    for k, v in (params or {}).items():
        rospy.set_param(f"{ns}/{name}/{k}", v)
    node = Node(ros_master, "lfd_scene_sync", "scene_server_node", [f"__ns:={ns}", f"__name:={name}"],
                name=name).start()
    return node


@pytest.fixture(scope="module")
def server(ros_master, rospy_client):
    node = start_server(ros_master, rospy_client, "scene_server_node")
    try:
        node.wait_for_service(f"{NS}/apply_planning_scene", timeout=60)
        yield Server(rospy_client, node)
    finally:
        node.stop()
        for k in ("robot_description", "robot_description_semantic"):
            if rospy_client.has_param(f"{NS}/{k}"):
                rospy_client.delete_param(f"{NS}/{k}")


@pytest.fixture
def srv(server):
    server.reset()
    yield server
    assert server.node.alive(), server.node.log_text()


def wait_for(pred, timeout=5.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if pred():
            return True
        time.sleep(0.01)
    return pred()


# ---- operations ----------------------------------------------------------------------
def test_add_and_add_replacing(srv):
    assert srv.apply(diff([box_object("a", 0.5), box_object("b", 0.6)])) is True
    objs = srv.objects()
    assert set(objs) == {"a", "b"} and objs["a"].header.frame_id == "base_link"
    assert objs["a"].primitives[0].dimensions == (0.05, 0.05, 0.05)
    assert srv.apply(diff([box_object("a", 0.4, dims=(0.1, 0.2, 0.3))]))
    a = srv.objects()["a"]
    assert a.primitives[0].dimensions == (0.1, 0.2, 0.3) and a.pose.position.x == 0.4
    assert len(a.primitives) == 1


def test_remove_one_and_all(srv):
    from lfd_msgs.msg import CollisionObject as CO
    srv.apply(diff([box_object(i) for i in "abc"]))
    assert srv.apply(diff([op_object("b", CO.REMOVE)]))
    assert set(srv.objects()) == {"a", "c"}
    assert srv.apply(diff([op_object("", CO.REMOVE)]))
    assert srv.objects() == {}


def test_append_and_move(srv):
    from lfd_msgs.msg import CollisionObject as CO
    srv.apply(diff([box_object("a", 0.5, 0.0, 0.1)]))
    assert srv.apply(diff([box_object("a", 0.5, 0.0, 0.3, op=CO.APPEND)]))
    a = srv.objects()["a"]
    assert len(a.primitives) == 2 and a.pose.position.z == pytest.approx(0.1)
    assert a.primitive_poses[1].position.z == pytest.approx(0.2)
    assert srv.apply(diff([box_object("new", op=CO.APPEND)]))         # creates it
    assert "new" in srv.objects()
    assert srv.apply(diff([op_object("a", CO.MOVE, pose_msg(0.3, 0.2, 0.5))]))
    a = srv.objects()["a"]
    assert (a.pose.position.x, a.pose.position.y, a.pose.position.z) == (0.3, 0.2, 0.5)
    assert a.primitive_poses[1].position.z == pytest.approx(0.2)      # shapes keep their relative poses


def test_object_in_a_link_frame_and_empty_frame(srv):
    srv.apply(diff(joints={"joint_1_s": 0.5}))
    assert srv.apply(diff([box_object("t", 0, 0, 0.05, frame="tcp"), box_object("e", 0.3, frame="")]))
    objs = srv.objects()
    assert objs["t"].header.frame_id == "base_link" and objs["e"].header.frame_id == "base_link"
    p = objs["t"].pose.position
    assert math.atan2(p.y, p.x) == pytest.approx(0.5, abs=1e-6)


def test_attach_with_touch_links_and_detach_back_to_world(srv):
    from lfd_msgs.msg import CollisionObject as CO
    from lfd_msgs.msg import PlanningSceneComponents as C
    srv.apply(diff([box_object("part", 0.45, 0.1, 0.2)], colors=[color("part", 1, 0, 0)],
                   joints={"joint_1_s": 0.2}))
    world_before = srv.objects()["part"].pose.position
    assert srv.apply(diff(attached=[attach("part", "tcp", ("left_finger", "right_finger"))]))
    s = srv.get()
    assert "part" not in {o.id for o in s.world.collision_objects}
    (a,) = s.robot_state.attached_collision_objects
    assert a.link_name == "tcp" and list(a.touch_links) == ["left_finger", "right_finger"]
    assert a.object.header.frame_id == "tcp" and len(a.object.primitives) == 1
    # with ROBOT_STATE only, the attached objects are not listed
    assert not srv.get(C.ROBOT_STATE).robot_state.attached_collision_objects
    # detach with no joint motion: back where it was
    assert srv.apply(diff(attached=[attach("part", op=CO.REMOVE)]))
    s = srv.get()
    assert not s.robot_state.attached_collision_objects
    p = {o.id: o for o in s.world.collision_objects}["part"].pose.position
    assert (p.x, p.y, p.z) == pytest.approx((world_before.x, world_before.y, world_before.z), abs=1e-9)
    assert {c.id for c in s.object_colors} == {"part"}


def test_attached_object_follows_the_link_and_detaches_where_it_is(srv):
    from lfd_msgs.msg import CollisionObject as CO
    srv.apply(diff([box_object("part", 0.45, 0.0, 0.2)]))
    srv.apply(diff(attached=[attach("part")]))
    srv.apply(diff(joints={"joint_1_s": math.pi / 2}))          # turn the base by 90 degrees
    srv.apply(diff(attached=[attach("part", op=CO.REMOVE)]))
    p = srv.objects()["part"].pose.position
    assert (p.x, p.y, p.z) == pytest.approx((0.0, 0.45, 0.2), abs=1e-9)


def test_attach_with_geometry(srv):
    obj = box_object("tool", 0, 0, 0.02, frame="tcp")
    assert srv.apply(diff(attached=[attach("tool", "tcp", ("left_finger",), obj=obj)]))
    (a,) = srv.get().robot_state.attached_collision_objects
    assert a.object.pose.position.z == pytest.approx(0.02)


def test_colors(srv):
    srv.apply(diff([box_object("a"), box_object("b")]))
    assert srv.apply(diff(colors=[color("a", 0.1, 0.2, 0.3, 0.5)]))
    assert srv.apply(diff(colors=[color("b", 1, 1, 0)]))
    cols = {c.id: c.color for c in srv.get().object_colors}
    assert (cols["a"].r, cols["a"].g, cols["a"].b, cols["a"].a) == pytest.approx((0.1, 0.2, 0.3, 0.5))
    assert set(cols) == {"a", "b"}


def test_joint_state_partial_updates(srv):
    assert srv.apply(diff(joints={"joint_2_l": 0.3, "joint_1_s": -0.2}))
    assert srv.apply(diff(joints={"joint_2_l": 0.4}))
    js = srv.get().robot_state.joint_state
    state = dict(zip(js.name, js.position))
    assert state["joint_1_s"] == -0.2 and state["joint_2_l"] == 0.4 and state["joint_3_u"] == 0.0
    assert len(js.name) == 8


def test_non_diff_replaces_everything(srv):
    srv.apply(diff([box_object("old")], colors=[color("old", 1, 0, 0)], joints={"joint_1_s": 1.0},
                   attached=[attach("held", obj=box_object("held", 0, 0, 0, frame="tcp"))]))
    assert srv.apply(diff([box_object("new")], is_diff=False, name="fresh"))
    s = srv.get()
    assert s.is_diff is False and s.name == "fresh"
    assert [o.id for o in s.world.collision_objects] == ["new"]
    assert not s.object_colors and not s.robot_state.attached_collision_objects
    assert dict(zip(s.robot_state.joint_state.name, s.robot_state.joint_state.position))["joint_1_s"] == 0.0


def test_small_quaternion_error_is_normalised(srv):
    assert srv.apply(diff([box_object("n", shape_pose=pose_msg(q=(0, 0, 0, 1.0004)))]))
    assert srv.objects()["n"].primitive_poses[0].orientation.w == pytest.approx(1.0, abs=1e-15)


# ---- the component mask --------------------------------------------------------------
def _parts(s):
    """Which parts of a returned scene are filled."""
    objs = s.world.collision_objects
    return {
        "SCENE_SETTINGS": bool(s.name or s.robot_model_name),
        "ROBOT_STATE": bool(s.robot_state.joint_state.name),
        "ROBOT_STATE_ATTACHED_OBJECTS": bool(s.robot_state.attached_collision_objects),
        "WORLD_OBJECT_NAMES": bool(objs),
        "WORLD_OBJECT_GEOMETRY": bool(objs and objs[0].primitives),
        "TRANSFORMS": bool(s.fixed_frame_transforms),
        "ALLOWED_COLLISION_MATRIX": bool(s.allowed_collision_matrix.entry_names),
        "LINK_PADDING_AND_SCALING": bool(s.link_padding and s.link_scale),
        "OBJECT_COLORS": bool(s.object_colors),
        "OCTOMAP": bool(s.world.octomap.header.frame_id),
    }


IMPLIES = {"ROBOT_STATE_ATTACHED_OBJECTS": {"ROBOT_STATE"}, "WORLD_OBJECT_GEOMETRY": {"WORLD_OBJECT_NAMES"}}


COMPONENT_BITS = ["SCENE_SETTINGS", "ROBOT_STATE", "ROBOT_STATE_ATTACHED_OBJECTS", "WORLD_OBJECT_NAMES",
                  "WORLD_OBJECT_GEOMETRY", "TRANSFORMS", "ALLOWED_COLLISION_MATRIX",
                  "LINK_PADDING_AND_SCALING", "OBJECT_COLORS", "OCTOMAP"]


@pytest.mark.parametrize("bit", COMPONENT_BITS)
def test_component_mask(srv, bit):
    from lfd_msgs.msg import PlanningSceneComponents as C
    srv.apply(diff([box_object("a")], colors=[color("a", 1, 0, 0)],
                   attached=[attach("held", obj=box_object("held", 0, 0, 0, frame="tcp"))]))
    if bit == "ALLOWED_COLLISION_MATRIX" and not (REPO / "robots/gp8/config/gp8.srdf").exists():
        pytest.skip("no SRDF for the GP8 cell: the allowed collision matrix is empty")
    s = srv.get(getattr(C, bit))
    assert s.is_diff is False
    filled = {k for k, v in _parts(s).items() if v}
    assert filled == {bit} | IMPLIES.get(bit, set())
    if bit == "WORLD_OBJECT_NAMES":
        (o,) = s.world.collision_objects
        assert o.id == "a" and not o.primitives and not o.meshes
    if bit == "SCENE_SETTINGS":
        assert s.name == "test" and s.robot_model_name == "gp8_cell"
    if bit == "TRANSFORMS":
        assert s.fixed_frame_transforms[0].header.frame_id == "base_link"
        assert s.fixed_frame_transforms[0].child_frame_id == "base_link"
    if bit == "ALLOWED_COLLISION_MATRIX":
        acm = s.allowed_collision_matrix
        i, j = acm.entry_names.index("base_link"), acm.entry_names.index("link_1_s")
        assert acm.entry_values[i].enabled[j] is True          # adjacent links, from the SRDF
    assert not srv.get(0).world.collision_objects and not srv.get(0).name


# ---- atomic rejection ----------------------------------------------------------------
def _bad_cases():
    from lfd_msgs.msg import CollisionObject as CO
    from shape_msgs.msg import Mesh, MeshTriangle
    from geometry_msgs.msg import Point

    def mesh_obj():
        co = box_object("m")
        co.primitives, co.primitive_poses = [], []
        co.meshes = [Mesh(triangles=[MeshTriangle(vertex_indices=[0, 1, 5])],
                          vertices=[Point(0, 0, 0), Point(1, 0, 0), Point(0, 1, 0)])]
        co.mesh_poses = [pose_msg()]
        return co

    def nan_obj():
        return box_object("n", x=math.nan)

    return {
        "unknown frame": (lambda: diff([box_object("ok"), box_object("f", frame="moon")]),
                          "collision_objects[1] 'f': header.frame_id 'moon' is an unknown frame"),
        "move unknown id": (lambda: diff([box_object("ok"), op_object("ghost", CO.MOVE, pose_msg())]),
                            "collision_objects[1] 'ghost': MOVE of unknown object 'ghost'"),
        "remove unknown id": (lambda: diff([box_object("ok"), op_object("ghost", CO.REMOVE)]),
                              "collision_objects[1] 'ghost': REMOVE of unknown object 'ghost'"),
        "wrong dimension count": (lambda: diff([box_object("ok"), box_object("ok2"),
                                                box_object("red_box", dims=(0.1, 0.2))]),
                                  "collision_objects[2] 'red_box': primitives[0] BOX needs 3 dimensions, got 2"),
        "negative dimension": (lambda: diff([box_object("neg", dims=(0.1, -0.2, 0.1))]),
                               "collision_objects[0] 'neg': primitives[0] BOX y is negative"),
        "mesh index out of range": (lambda: diff([box_object("ok"), mesh_obj()]),
                                    "collision_objects[1] 'm': meshes[0] triangles[0] index 5 is out of range"),
        "nan": (lambda: diff([nan_obj()]), "collision_objects[0] 'n': pose.position has a non-finite value"),
        "zero quaternion": (lambda: diff([box_object("z", shape_pose=pose_msg(q=(0, 0, 0, 0)))]),
                            "collision_objects[0] 'z': primitive_poses[0].orientation is a zero quaternion"),
        "non-unit quaternion": (lambda: diff([box_object("u", shape_pose=pose_msg(q=(0, 0, 0.1, 1.2)))]),
                                "collision_objects[0] 'u': primitive_poses[0].orientation is not a unit quaternion"),
        "attach to unknown link": (lambda: diff([box_object("ok")], attached=[attach("ok", "hand")]),
                                   "robot_state.attached_collision_objects[0] 'ok': link_name 'hand' is not a link"),
        "unknown joint": (lambda: diff([box_object("ok")], joints={"joint_1_s": 0.1, "elbow": 0.2}),
                          "robot_state.joint_state.name[1] 'elbow' is not a joint"),
    }


BAD_NAMES = ["unknown frame", "move unknown id", "remove unknown id", "wrong dimension count",
             "negative dimension", "mesh index out of range", "nan", "zero quaternion",
             "non-unit quaternion", "attach to unknown link", "unknown joint"]


@pytest.mark.parametrize("case", BAD_NAMES)
def test_bad_request_is_rejected_whole(srv, case):
    make, reason = _bad_cases()[case]
    srv.apply(diff([box_object("keep", 0.3)], colors=[color("keep", 0, 1, 0)], joints={"joint_1_s": 0.1}))
    before = srv.get()
    assert srv.apply(make()) is False
    assert srv.get() == before                      # nothing of the request was applied
    assert wait_for(lambda: reason in srv.node.log_text(20000)), srv.node.log_text()
    assert srv.node.alive()
    assert srv.apply(diff([box_object("after")]))   # still serving
    assert "after" in srv.objects()


# ---- topics --------------------------------------------------------------------------
class Collector:
    def __init__(self, rospy, topic, cls):
        self.items, self.cond = [], threading.Condition()
        self.sub = rospy.Subscriber(topic, cls, self._cb)

    def _cb(self, msg):
        with self.cond:
            self.items.append(msg)
            self.cond.notify_all()

    def wait(self, pred, timeout=5.0, after=0):
        """The latest message matching pred among those from index `after` on."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                hit = [m for m in self.items[after:] if pred(m)]
                if hit:
                    return hit[-1]
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(f"no matching message in {len(self.items)}")
                self.cond.wait(left)

    def close(self):
        self.sub.unregister()


def test_diff_topic_sees_each_change(srv, rospy_client):
    from lfd_msgs.msg import CollisionObject as CO
    from lfd_msgs.msg import PlanningScene
    c = Collector(rospy_client, f"{NS}/monitored_planning_scene", PlanningScene)
    try:
        c.wait(lambda m: True)                      # the latched last message
        srv.apply(diff([box_object("d1")]))
        m = c.wait(lambda m: m.is_diff and [o.id for o in m.world.collision_objects] == ["d1"])
        assert m.world.collision_objects[0].operation == CO.ADD and m.world.collision_objects[0].primitives
        srv.apply(diff([op_object("d1", CO.MOVE, pose_msg(0.2, 0.1, 0.3))]))
        m = c.wait(lambda m: m.is_diff and m.world.collision_objects
                   and m.world.collision_objects[0].operation == CO.MOVE)
        assert m.world.collision_objects[0].pose.position.y == 0.1 and not m.world.collision_objects[0].primitives
        srv.apply(diff(colors=[color("d1", 0, 0, 1)]))
        c.wait(lambda m: m.is_diff and [x.id for x in m.object_colors] == ["d1"])
        srv.apply(diff(joints={"joint_3_u": 0.25}))
        m = c.wait(lambda m: m.is_diff and list(m.robot_state.joint_state.name) == ["joint_3_u"])
        assert m.robot_state.joint_state.position == (0.25,)
        srv.apply(diff(attached=[attach("d1", touch=("left_finger",))]))
        m = c.wait(lambda m: m.is_diff and m.robot_state.attached_collision_objects)
        assert m.robot_state.attached_collision_objects[0].object.primitives
        srv.apply(diff(attached=[attach("d1", op=CO.REMOVE)]))
        c.wait(lambda m: m.is_diff and m.robot_state.attached_collision_objects
               and m.robot_state.attached_collision_objects[0].object.operation == CO.REMOVE)
        srv.apply(diff([op_object("d1", CO.REMOVE)]))
        c.wait(lambda m: m.is_diff and m.world.collision_objects
               and m.world.collision_objects[0].operation == CO.REMOVE)
        n = len(c.items)
        assert srv.apply(diff([op_object("nothing", CO.MOVE, pose_msg())])) is False   # no diff
        srv.reset()                                 # a replacement is published whole
        # (the latched message at the start matches too: only what came after the last diff counts)
        c.wait(lambda m: not m.is_diff and m.name == "test" and not m.world.collision_objects, after=n)
        assert len(c.items) == n + 1 and not c.items[n].is_diff
    finally:
        c.close()


def test_diff_is_published_before_the_reply(srv, rospy_client):
    """A subscriber that is connected sees the diff no later than the caller gets the reply."""
    from lfd_msgs.msg import PlanningScene
    c = Collector(rospy_client, f"{NS}/monitored_planning_scene", PlanningScene)
    try:
        c.wait(lambda m: True)
        for i in range(10):
            srv.apply(diff([box_object(f"o{i}")]))
            c.wait(lambda m, i=i: [o.id for o in m.world.collision_objects] == [f"o{i}"], timeout=1.0)
    finally:
        c.close()


def test_markers_topic(srv, rospy_client):
    from lfd_msgs.msg import CollisionObject as CO
    from visualization_msgs.msg import Marker, MarkerArray
    c = Collector(rospy_client, f"{NS}/planning_scene_markers", MarkerArray)
    try:
        srv.apply(diff([box_object("vis", 0.4, dims=(0.1, 0.2, 0.3))], colors=[color("vis", 0.9, 0.1, 0.1)]))
        arr = c.wait(lambda a: any(m.ns == "vis" and m.action == Marker.ADD and m.color.r > 0.8
                                   for m in a.markers))
        (m,) = [m for m in arr.markers if m.ns == "vis"]
        assert m.type == Marker.CUBE and (m.scale.x, m.scale.y, m.scale.z) == pytest.approx((0.1, 0.2, 0.3))
        assert m.header.frame_id == "base_link" and m.pose.position.x == pytest.approx(0.4)
        srv.apply(diff([op_object("vis", CO.REMOVE)]))
        c.wait(lambda a: any(m.ns == "vis" and m.action == Marker.DELETE for m in a.markers))
    finally:
        c.close()


# ---- scene files ---------------------------------------------------------------------
def test_scene_file_parameter_save_and_load(ros_master, rospy_client, tmp_path):
    from lfd_msgs.msg import PlanningScene
    from lfd_msgs.msg import PlanningSceneComponents as C
    ns = "/filecell"
    node = start_server(ros_master, rospy_client, "scene_server_node", ns,
                        {"scene_file": WORKCELL_URI})
    try:
        node.wait_for_service(f"{ns}/apply_planning_scene", timeout=60)
        srv = Server(rospy_client, node, ns)
        # the start-up scene is published whole and latched
        c = Collector(rospy_client, f"{ns}/monitored_planning_scene", PlanningScene)
        first = c.wait(lambda m: True)
        c.close()
        assert first.is_diff is False and first.name == "usecase_workcell"
        assert {o.id for o in first.world.collision_objects} == {"table", "red_box", "green_box",
                                                                "blue_box", "yellow_box"}
        loaded = srv.get()
        assert {c.id for c in loaded.object_colors} == {"table", "red_box", "green_box", "blue_box", "yellow_box"}
        # save, change, load the saved file: the saved scene comes back
        saved = tmp_path / "saved.yaml"
        r = srv.save(str(saved))
        assert r.success, r.message
        assert "task_origin:" in saved.read_text()
        srv.apply(diff([box_object("extra")], joints={"joint_1_s": 0.3}))
        assert "extra" in srv.objects()
        r = srv.load(str(saved))
        assert r.success, r.message
        assert srv.get() == loaded
        # saving again gives the same file
        again = tmp_path / "again.yaml"
        assert srv.save(str(again)).success
        assert again.read_text() == saved.read_text()
        # an empty path reloads ~scene_file
        srv.apply(diff([box_object("extra")]))
        assert srv.load("").success and srv.get() == loaded
        # a file with a syntax error: rejected, names the line, scene unchanged
        bad = tmp_path / "bad.yaml"
        bad.write_text("name: bad\nobjects:\n- id: a\n  shapes:\n  - box: [0.1, 0.1, 0.1\n- id: b\n")
        r = srv.load(str(bad))
        assert r.success is False and f"{bad}:6:" in r.message and "YAML syntax error" in r.message
        # a file with a bad object: names file, line, object and field
        bad.write_text("objects:\n- id: a\n  shapes:\n  - box: [0.1, 0.1, 0.1]\n"
                       "- id: b\n  frame: moon\n  shapes:\n  - sphere: [0.1]\n")
        r = srv.load(str(bad))
        assert r.success is False
        assert r.message == (f"{bad}:5: objects[1] 'b': header.frame_id 'moon' is an unknown frame "
                             "(use a link of robot 'gp8_cell'; '' is 'base_link')")
        assert srv.get() == loaded and node.alive()
        assert srv.load(str(tmp_path / "missing.yaml")).success is False
        assert srv.get(C.SCENE_SETTINGS).name == "usecase_workcell"
    finally:
        node.stop()


def test_bad_scene_file_parameter_stops_the_node_with_the_reason(ros_master, rospy_client, tmp_path):
    bad = tmp_path / "broken.yaml"
    bad.write_text("objects:\n- id: a\n  shapes:\n  - box: [0.1, 0.1]\n")
    node = start_server(ros_master, rospy_client, "scene_server_node", "/badfile", {"scene_file": str(bad)})
    try:
        assert wait_for(lambda: not node.alive(), 60)
        assert f"{bad}:2: objects[0] 'a': shapes[0] BOX needs 3 dimensions, got 2" in node.log_text()
    finally:
        node.stop()


def test_two_robots_two_servers(ros_master, rospy_client, server):
    """One node per robot, namespaced: the IRB 1600 scene is separate from the GP8 one."""
    node = start_server(ros_master, rospy_client, "scene_server_node", "/irb1600", cell="irb1600")
    try:
        node.wait_for_service("/irb1600/apply_planning_scene", timeout=60)
        irb = Server(rospy_client, node, "/irb1600")
        assert irb.apply(diff(joints={"joint_1": 0.1}))
        assert irb.apply(diff(joints={"joint_1_s": 0.1})) is False
        assert irb.get().robot_model_name != server.get().robot_model_name
    finally:
        node.stop()


def test_rosservice_call_from_the_command_line(srv):
    import os
    import subprocess
    out = subprocess.run(["rosservice", "call", f"{NS}/get_planning_scene", "{components: {components: 1}}"],
                         capture_output=True, text=True, timeout=30, env=os.environ)
    assert out.returncode == 0, out.stderr
    assert "robot_model_name: \"gp8_cell\"" in out.stdout
