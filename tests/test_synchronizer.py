"""The recorder-side synchronizer: Unity -> ROS conversion (exact, distance- and
rotation-preserving, round trips), the collider mapping of thesis table 2, selective and
incremental syncing (pure core with a fake transport), and the same against the running
scene server over rospy."""
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lfd_scene_sync import unity
from lfd_scene_sync.geometry import IDENTITY, Pose, make_pose, rotate
from lfd_scene_sync.scene import SceneObject
from lfd_scene_sync.shapes import BOX, CYLINDER, SPHERE, Mesh, Plane, Primitive, make_primitive
from lfd_scene_sync.synchronizer import SceneSynchronizer, request_size, service_transport
from lfd_scene_sync.unity import (BoxCollider, CapsuleCollider, MeshCollider, SphereCollider,
                                  UnityObject, UnityTransform)

REPO = Path(__file__).resolve().parents[1]
RNG = np.random.default_rng(7)


def rand_q():
    return tuple(Rotation.random(random_state=RNG).as_quat())


# ---- frame conversion ----------------------------------------------------------------
def test_conversion_is_the_documented_map():
    assert unity.position_to_ros((1.0, 2.0, 3.0)) == (3.0, -1.0, 2.0)
    assert unity.quaternion_to_ros((0.1, 0.2, 0.3, 0.9)) == (-0.3, 0.1, -0.2, 0.9)
    assert unity.size_to_ros((0.1, 0.2, 0.3)) == (0.3, 0.1, 0.2)
    # Unity +90 deg about up (Y) turns forward to the right: in ROS -90 deg about z
    s = math.sqrt(0.5)
    q = unity.quaternion_to_ros((0.0, s, 0.0, s))
    assert np.allclose(rotate(q, (1.0, 0.0, 0.0)), (0.0, -1.0, 0.0))


def test_conversion_agrees_with_the_task_planner():
    from lfd_task_planner import unity as tp
    for _ in range(20):
        p, q = tuple(RNG.normal(size=3)), rand_q()
        assert np.array_equal(unity.position_to_ros(p), tp.unity_to_ros_position(p))
        assert np.array_equal(unity.quaternion_to_ros(q), tp.unity_to_ros_quaternion(q))


def test_conversion_round_trips_exactly():
    for _ in range(50):
        p, q = tuple(RNG.normal(size=3)), rand_q()
        assert unity.position_to_unity(unity.position_to_ros(p)) == p
        assert unity.quaternion_to_unity(unity.quaternion_to_ros(q)) == q
        assert unity.position_to_ros(unity.position_to_unity(p)) == p
        assert unity.quaternion_to_ros(unity.quaternion_to_unity(q)) == q


def test_conversion_preserves_distances_and_flips_handedness():
    m = np.array([unity.position_to_ros(e) for e in np.eye(3)]).T     # the linear map
    assert np.allclose(m.T @ m, np.eye(3)) and np.linalg.det(m) == pytest.approx(-1.0)
    for _ in range(20):
        a, b = RNG.normal(size=3), RNG.normal(size=3)
        assert np.linalg.norm(np.subtract(unity.position_to_ros(a), unity.position_to_ros(b))) == \
            pytest.approx(np.linalg.norm(a - b))


def test_rotating_then_converting_equals_converting_then_rotating():
    """A Unity rotation applied to a Unity vector, converted, is the converted rotation
    applied to the converted vector; compositions and whole poses convert alike."""
    for _ in range(50):
        q1, q2, v = rand_q(), rand_q(), tuple(RNG.normal(size=3))
        lhs = unity.position_to_ros(rotate(q1, v))
        rhs = rotate(unity.quaternion_to_ros(q1), unity.position_to_ros(v))
        assert np.allclose(lhs, rhs)
        a = Pose(tuple(RNG.normal(size=3)), q1)
        b = Pose(tuple(RNG.normal(size=3)), q2)
        ab = a * b                                                      # composed in Unity
        ros = unity.pose_to_ros(*a) * unity.pose_to_ros(*b)             # composed in ROS
        conv = unity.pose_to_ros(*ab)
        assert np.allclose(ros.position, conv.position)
        assert abs(abs(np.dot(ros.orientation, conv.orientation)) - 1.0) < 1e-12


def test_recorded_yellow_turn_is_a_turn_about_ros_z():
    q = unity.quaternion_to_ros((0.0007, 0.5797, -0.0007, 0.8149))
    axis = Rotation.from_quat(q).as_rotvec()
    assert abs(axis[2]) > 0.999 * np.linalg.norm(axis) and axis[2] < 0     # about -z
    assert np.degrees(np.linalg.norm(axis)) == pytest.approx(70.9, abs=0.1)


# ---- collider mapping (thesis table 2) -----------------------------------------------
def shapes_of(*colliders):
    return UnityObject("o", colliders=list(colliders)).shapes()


def test_box_collider():
    t = UnityTransform(position=(1.0, 2.0, 3.0), scale=(2.0, 1.0, 1.0))
    ((shape, pose),) = shapes_of(BoxCollider(center=(0.5, 0.0, 0.0), size=(0.1, 0.2, 0.3), transform=t))
    assert shape == Primitive(BOX, (0.3, 0.2, 0.2))            # (z, x * 2, y)
    assert np.allclose(pose.position, unity.position_to_ros((2.0, 2.0, 3.0)))


def test_sphere_collider():
    ((shape, _),) = shapes_of(SphereCollider(radius=0.5, transform=UnityTransform(scale=(1.0, 3.0, 2.0))))
    assert shape == Primitive(SPHERE, (1.5,))


def test_unity_cylinder_is_a_ros_cylinder_along_z():
    t = UnityTransform(rotation=(0.0, 0.0, 0.0, 1.0), scale=(0.1, 0.25, 0.1))
    ((shape, pose),) = shapes_of(MeshCollider(mesh_name="Cylinder", transform=t))
    assert shape == Primitive(CYLINDER, (0.5, 0.05))           # height 2 * 0.25, radius 0.5 * 0.1
    assert pose.orientation == (0.0, 0.0, 0.0, 1.0)            # Unity Y (its axis) is ROS z


def test_unity_plane_is_a_plane_with_up_normal():
    ((shape, _),) = shapes_of(MeshCollider(mesh_name="Plane"))
    assert shape == Plane((0.0, 0.0, 1.0, 0.0))


@pytest.mark.parametrize("direction,ros_axis", [(0, 1), (1, 2), (2, 0)])
def test_capsule_collider_is_a_trimesh_capsule(direction, ros_axis):
    ((shape, _),) = shapes_of(CapsuleCollider(radius=0.05, height=0.3, direction=direction))
    assert isinstance(shape, Mesh)
    v = np.array(shape.vertices)
    extent = v.max(axis=0) - v.min(axis=0)
    assert extent[ros_axis] == pytest.approx(0.3)              # total height along the axis
    assert np.delete(extent, ros_axis) == pytest.approx([0.1, 0.1], abs=0.002)
    import trimesh
    assert trimesh.Trimesh(v, shape.triangles).volume > 0     # outward (counter-clockwise) faces


def test_generic_mesh_converts_vertices_and_reverses_winding():
    import trimesh
    ros = trimesh.creation.box(extents=(0.1, 0.2, 0.3))
    ros.apply_translation((0.5, 0.0, 0.0))
    # the same solid as Unity holds it: vertices in Unity's frame, Unity's clockwise winding
    verts = [unity.position_to_unity(p) for p in ros.vertices]
    tris = [(a, c, b) for a, b, c in ros.faces.tolist()]
    assert trimesh.Trimesh(verts, tris, process=False).volume == pytest.approx(0.006)
    ((shape, _),) = shapes_of(MeshCollider(vertices=tuple(verts), triangles=tuple(tris)))
    assert np.allclose(shape.vertices, ros.vertices)
    assert [list(t) for t in shape.triangles] == ros.faces.tolist()
    assert trimesh.Trimesh(shape.vertices, shape.triangles, process=False).volume == pytest.approx(0.006)


def test_unity_object_pose_and_child_collider():
    q = (0.0, math.sin(0.3), 0.0, math.cos(0.3))
    child = UnityTransform(position=(0.0, 0.1, 0.0), rotation=q)
    obj = UnityObject("cup", position=(0.2, 0.3, 0.4), rotation=q,
                      colliders=[BoxCollider(size=(0.1, 0.1, 0.1), transform=child)]).scene_object()
    assert obj.pose.position == (0.4, -0.2, 0.3)
    assert np.allclose(obj.pose.orientation, unity.quaternion_to_ros(q))
    (_, rel), = obj.shapes
    assert np.allclose(rel.position, (0.0, 0.0, 0.1))
    assert np.allclose(rel.orientation, unity.quaternion_to_ros(q))


# ---- synchronizer with a fake transport ----------------------------------------------
class Transport:
    def __init__(self):
        self.requests, self.ok = [], True

    def __call__(self, req):
        self.requests.append(req)
        return self.ok

    def ops(self, i=-1):
        s = self.requests[i].scene
        return [(o.id, o.operation, bool(o.primitives or o.meshes or o.planes)) for o in s.world.collision_objects]


def boxes(n):
    return [UnityObject(f"box{i}", position=(0.1 * i, 0.05, 0.4), rotation=(0.0, 0.0, 0.0, 1.0),
                        colliders=[BoxCollider(size=(0.04, 0.05, 0.06))], color=(1.0, 0.0, 0.0, 1.0))
            for i in range(n)]


def test_first_sync_uploads_then_only_changes():
    t = Transport()
    sync = SceneSynchronizer(t)
    objs = boxes(3)
    for o in objs:
        sync.register(o)
    sync.register(SceneObject("static", make_pose((1, 0, 0), (0, 0, 0, 1)), ((make_primitive(BOX, (1, 1, 1)), IDENTITY),)))
    r = sync.sync()
    assert r.sent and r.success and sorted(r.added) == ["box0", "box1", "box2", "static"]
    assert t.ops() == [("box0", 0, True), ("box1", 0, True), ("box2", 0, True), ("static", 0, True)]
    assert [c.id for c in t.requests[-1].scene.object_colors] == ["box0", "box1", "box2"]
    assert t.requests[-1].scene.world.collision_objects[0].header.frame_id == "base_link"
    # nothing changed: no call at all
    r = sync.sync()
    assert not r.sent and len(t.requests) == 1
    # a move: MOVE only, no geometry
    objs[1].position = (0.5, 0.5, 0.5)
    r = sync.sync()
    assert t.ops() == [("box1", 3, False)] and r.moved == ["box1"]
    assert not t.requests[-1].scene.object_colors
    # new geometry: ADD with geometry
    objs[2].colliders = [BoxCollider(size=(0.1, 0.1, 0.1))]
    sync.sync()
    assert t.ops() == [("box2", 0, True)]
    # a colour change alone: only the colour
    objs[0].color = (0.0, 1.0, 0.0, 1.0)
    sync.sync()
    assert t.ops() == [] and [c.id for c in t.requests[-1].scene.object_colors] == ["box0"]
    # removal: REMOVE
    sync.unregister("box0")
    sync.sync()
    assert t.ops() == [("box0", 1, False)]
    assert not sync.sync().sent


def test_selective_only_registered_objects():
    t = Transport()
    sync = SceneSynchronizer(t)
    objs = boxes(5)
    sync.register(objs[1])
    sync.register(lambda: objs[3])              # a callable source
    sync.sync()
    assert [o[0] for o in t.ops()] == ["box1", "box3"]
    objs[0].position = objs[4].position = (1.0, 1.0, 1.0)
    assert not sync.sync().sent


def test_failed_apply_is_retried():
    t = Transport()
    sync = SceneSynchronizer(t)
    objs = boxes(2)
    for o in objs:
        sync.register(o)
    t.ok = False
    r = sync.sync()
    assert r.sent and not r.success
    t.ok = True
    assert sorted(sync.sync().added) == ["box0", "box1"]       # the whole upload again
    objs[0].position = (0.3, 0.3, 0.3)
    t.ok = False
    assert sync.sync().moved == ["box0"]

    def broken(_req):
        raise OSError("connection lost")
    sync.send = broken
    assert sync.sync().success is False
    sync.send = t
    t.ok = True
    assert sync.sync().moved == ["box0"] and not sync.sync().sent


def test_a_move_of_one_in_100_is_under_5_percent_of_the_upload():
    t = Transport()
    sync = SceneSynchronizer(t)
    objs = boxes(100)
    for o in objs:
        sync.register(o)
    first = sync.sync()
    objs[42].position = (0.7, 0.1, 0.2)
    second = sync.sync()
    assert first.bytes == request_size(t.requests[0]) and second.bytes == request_size(t.requests[1])
    assert second.bytes < 0.05 * first.bytes, (first.bytes, second.bytes)


# ---- against the running server ------------------------------------------------------
@pytest.fixture(scope="module")
def scene_server(ros_master, rospy_client):
    from lfd_demo.processes import Node
    from lfd_task_planner.description.model import expand_xacro
    ns = "/synccell"
    rospy_client.set_param(f"{ns}/robot_description", expand_xacro(REPO / "robots/gp8/urdf/gp8_cell.xacro"))
    node = Node(ros_master, "lfd_scene_sync", "scene_server_node", [f"__ns:={ns}"], name="sync_server").start()
    try:
        node.wait_for_service(f"{ns}/apply_planning_scene", timeout=60)
        yield ns, node
    finally:
        node.stop()


def server_scene(rospy, ns):
    from lfd_msgs.msg import PlanningSceneComponents
    from lfd_msgs.srv import GetPlanningScene
    from lfd_scene_sync.messages import ALL_COMPONENTS
    return rospy.ServiceProxy(f"{ns}/get_planning_scene", GetPlanningScene)(
        PlanningSceneComponents(components=ALL_COMPONENTS)).scene


def test_synchronizer_against_the_node(scene_server, rospy_client):
    ns, node = scene_server
    sent = []
    transport = service_transport(f"{ns}/apply_planning_scene")

    def send(req):
        sent.append(req)
        return transport(req)

    sync = SceneSynchronizer(send)
    objs = boxes(100)
    capsule = UnityObject("capsule", position=(0.3, 0.2, 0.1),
                          colliders=[CapsuleCollider(radius=0.02, height=0.1)])
    for o in objs + [capsule]:
        sync.register(o)
    first = sync.sync()
    assert first.success and len(first.added) == 101
    scene = server_scene(rospy_client, ns)
    got = {o.id: o for o in scene.world.collision_objects}
    assert set(got) == {o.id for o in objs} | {"capsule"}
    # Unity conversion: Unity (0.1 * i, 0.05, 0.4) -> ROS (0.4, -0.1 * i, 0.05); size (z, x, y)
    b7 = got["box7"]
    assert (b7.pose.position.x, b7.pose.position.y, b7.pose.position.z) == pytest.approx((0.4, -0.7, 0.05))
    assert b7.primitives[0].dimensions == pytest.approx((0.06, 0.04, 0.05))
    assert got["capsule"].meshes and not got["capsule"].primitives
    assert {c.id for c in scene.object_colors} == {o.id for o in objs}
    # second sync sends nothing
    assert not sync.sync().sent and len(sent) == 1
    # one moves: MOVE only, under 5 % of the first request
    objs[42].position = (0.7, 0.1, 0.2)
    second = sync.sync()
    assert second.success and second.moved == ["box42"] and not second.added
    assert [o.operation for o in sent[-1].scene.world.collision_objects] == [3]
    assert second.bytes < 0.05 * first.bytes
    p = {o.id: o for o in server_scene(rospy_client, ns).world.collision_objects}["box42"].pose.position
    assert (p.x, p.y, p.z) == pytest.approx((0.2, -0.7, 0.1))
    # new geometry: ADD
    objs[3].colliders = [SphereCollider(radius=0.03)]
    r = sync.sync()
    assert r.added == ["box3"] and sent[-1].scene.world.collision_objects[0].operation == 0
    s3 = {o.id: o for o in server_scene(rospy_client, ns).world.collision_objects}["box3"]
    assert s3.primitives[0].type == SPHERE and s3.primitives[0].dimensions == (0.03,)
    # removal: REMOVE
    sync.unregister("box5")
    r = sync.sync()
    assert r.removed == ["box5"] and sent[-1].scene.world.collision_objects[0].operation == 1
    assert "box5" not in {o.id for o in server_scene(rospy_client, ns).world.collision_objects}
    # a rejected request (the server lost an object behind the synchronizer's back) is kept
    from lfd_msgs.msg import CollisionObject
    from lfd_msgs.srv import ApplyPlanningSceneRequest
    req = ApplyPlanningSceneRequest()
    req.scene.is_diff = True
    req.scene.world.collision_objects = [CollisionObject(id="box9", operation=CollisionObject.REMOVE)]
    assert transport(req)
    objs[9].position = (0.0, 0.0, 1.0)
    assert sync.sync().success is False and sync.sync().moved == ["box9"]     # retried
    sync.reset()                                                              # re-upload
    r = sync.sync()
    assert r.success and len(r.added) == 100
    assert node.alive()
