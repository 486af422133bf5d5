"""Conversion between lfd_msgs planning-scene messages (wire-identical to moveit_msgs) and
the scene core: incoming messages become checked SceneDiffs whose errors name the field;
the scene, its Changes and synchronizer diffs become messages.

Messages of unchanged objects are cached by object identity, and a moved object reuses
its geometry lists, so answering get_planning_scene or publishing a MOVE diff does not
rebuild the whole scene.
"""
from geometry_msgs.msg import Point, Pose as PoseMsg, TransformStamped
from lfd_msgs.msg import (AllowedCollisionEntry, AllowedCollisionMatrix, AttachedCollisionObject,
                          CollisionObject, LinkPadding, LinkScale, ObjectColor, ObjectType,
                          PlanningScene as PlanningSceneMsg, PlanningSceneComponents as PSC)
from shape_msgs.msg import Mesh as MeshMsg, MeshTriangle, Plane as PlaneMsg, SolidPrimitive
from std_msgs.msg import ColorRGBA

from .geometry import IDENTITY, SceneError, make_pose
from .scene import ADD, MOVE, REMOVE, AttachOp, CollisionMatrix, ObjectOp, SceneDiff, SceneObject
from .shapes import Mesh, Primitive, make_mesh, make_plane, make_primitive

ALL_COMPONENTS = (PSC.SCENE_SETTINGS | PSC.ROBOT_STATE | PSC.ROBOT_STATE_ATTACHED_OBJECTS
                  | PSC.WORLD_OBJECT_NAMES | PSC.WORLD_OBJECT_GEOMETRY | PSC.OCTOMAP
                  | PSC.TRANSFORMS | PSC.ALLOWED_COLLISION_MATRIX
                  | PSC.LINK_PADDING_AND_SCALING | PSC.OBJECT_COLORS)


# ---- messages -> core -----------------------------------------------------------------
def pose_from_msg(p, field):
    o, q = p.position, p.orientation
    return make_pose((o.x, o.y, o.z), (q.x, q.y, q.z, q.w), field)


def _object_pose_from_msg(p, field):
    """CollisionObject.pose: an all-zero pose is an unset field (clients that predate it,
    and genpy's default) and means identity, as in MoveIt."""
    o, q = p.position, p.orientation
    if not (o.x or o.y or o.z or q.x or q.y or q.z or q.w):
        return IDENTITY
    return pose_from_msg(p, field)


def object_op_from_msg(co, label, prefix=""):
    """ObjectOp of a CollisionObject; geometry is read (and checked) for ADD and APPEND."""
    try:
        op = ObjectOp(int(co.operation), co.id, co.header.frame_id, label=label)
        if op.operation == REMOVE:
            return op
        op.pose = _object_pose_from_msg(co.pose, prefix + "pose")
        if op.operation == MOVE:
            return op
        shapes = []
        for kind, items, poses in (("primitives", co.primitives, co.primitive_poses),
                                   ("meshes", co.meshes, co.mesh_poses),
                                   ("planes", co.planes, co.plane_poses)):
            if len(items) != len(poses):
                raise SceneError(f"{prefix}{kind} has {len(items)} entries but "
                                 f"{kind[:-1] if kind != 'meshes' else 'mesh'}_poses has {len(poses)}")
            for i, (item, pose) in enumerate(zip(items, poses)):
                f = f"{prefix}{kind}[{i}]"
                if kind == "primitives":
                    shape = make_primitive(item.type, item.dimensions, f)
                elif kind == "meshes":
                    shape = make_mesh([(v.x, v.y, v.z) for v in item.vertices],
                                      [t.vertex_indices for t in item.triangles], f)
                else:
                    shape = make_plane(item.coef, f)
                shapes.append((shape, pose_from_msg(pose, f"{prefix}{kind[:-1] if kind != 'meshes' else 'mesh'}_poses[{i}]")))
        op.shapes = tuple(shapes)
        if len(co.subframe_names) != len(co.subframe_poses):
            raise SceneError(f"{prefix}subframe_names has {len(co.subframe_names)} entries but "
                             f"subframe_poses has {len(co.subframe_poses)}")
        op.subframes = tuple((n, pose_from_msg(p, f"{prefix}subframe_poses[{i}]"))
                             for i, (n, p) in enumerate(zip(co.subframe_names, co.subframe_poses)))
        op.type = (co.type.key, co.type.db)
        return op
    except SceneError as exc:
        raise exc.prefixed(label) from None


def acm_from_msg(m, field="allowed_collision_matrix"):
    n = len(m.entry_names)
    if len(m.entry_values) != n:
        raise SceneError(f"{field}: {n} entry_names but {len(m.entry_values)} entry_values")
    for i, row in enumerate(m.entry_values):
        if len(row.enabled) != n:
            raise SceneError(f"{field}.entry_values[{i}] has {len(row.enabled)} flags, needs {n}")
    if len(m.default_entry_names) != len(m.default_entry_values):
        raise SceneError(f"{field}: {len(m.default_entry_names)} default_entry_names but "
                         f"{len(m.default_entry_values)} default_entry_values")
    return CollisionMatrix(tuple(m.entry_names), tuple(tuple(bool(v) for v in r.enabled) for r in m.entry_values),
                           tuple(m.default_entry_names), tuple(bool(v) for v in m.default_entry_values))


def scene_diff_from_msg(msg):
    """SceneDiff of a lfd_msgs/PlanningScene; raises SceneError naming the field."""
    d = SceneDiff(is_diff=bool(msg.is_diff), name=msg.name, robot_model_name=msg.robot_model_name)
    rs = msg.robot_state
    js = rs.joint_state
    if js.name and len(js.position) != len(js.name):
        raise SceneError(f"robot_state.joint_state: {len(js.name)} names but "
                         f"{len(js.position)} positions")
    d.joints = [(n, float(v), f"robot_state.joint_state.name[{i}]")
                for i, (n, v) in enumerate(zip(js.name, js.position))]
    if rs.multi_dof_joint_state.joint_names:
        raise SceneError("robot_state.multi_dof_joint_state: the robot has no multi-DOF joints "
                         f"('{rs.multi_dof_joint_state.joint_names[0]}')")
    for i, a in enumerate(rs.attached_collision_objects):
        label = f"robot_state.attached_collision_objects[{i}] '{a.object.id}'"
        d.attached.append(AttachOp(a.link_name, object_op_from_msg(a.object, label, "object."),
                                   tuple(a.touch_links),
                                   a.detach_posture if a.detach_posture.joint_names else None,
                                   float(a.weight), label))
    if msg.allowed_collision_matrix.entry_names or msg.allowed_collision_matrix.default_entry_names:
        d.acm = acm_from_msg(msg.allowed_collision_matrix)
    for i, c in enumerate(msg.object_colors):
        d.colors.append((c.id, (float(c.color.r), float(c.color.g), float(c.color.b), float(c.color.a)),
                         f"object_colors[{i}]"))
    for i, co in enumerate(msg.world.collision_objects):
        d.objects.append(object_op_from_msg(co, f"collision_objects[{i}] '{co.id}'"))
    return d


# ---- core -> messages -----------------------------------------------------------------
def pose_to_msg(pose):
    m = PoseMsg()
    m.position.x, m.position.y, m.position.z = pose.position
    q = m.orientation
    q.x, q.y, q.z, q.w = pose.orientation
    return m


def shape_to_msg(shape):
    if isinstance(shape, Primitive):
        return SolidPrimitive(type=shape.type, dimensions=list(shape.dimensions))
    if isinstance(shape, Mesh):
        return MeshMsg(triangles=[MeshTriangle(vertex_indices=list(t)) for t in shape.triangles],
                       vertices=[Point(*v) for v in shape.vertices])
    return PlaneMsg(coef=list(shape.coef))


def object_to_msg(obj, frame, operation=ADD, geometry_from=None):
    """CollisionObject of a SceneObject (pose relative to `frame`); `geometry_from` is a
    message of the same geometry whose lists are shared instead of rebuilt."""
    co = CollisionObject(id=obj.id, operation=operation)
    co.header.frame_id = frame
    co.pose = pose_to_msg(obj.pose)
    if geometry_from is not None:
        g = geometry_from
        co.type, co.primitives, co.primitive_poses = g.type, g.primitives, g.primitive_poses
        co.meshes, co.mesh_poses, co.planes, co.plane_poses = g.meshes, g.mesh_poses, g.planes, g.plane_poses
        co.subframe_names, co.subframe_poses = g.subframe_names, g.subframe_poses
        return co
    co.type = ObjectType(key=obj.type[0], db=obj.type[1])
    for shape, pose in obj.shapes:
        if isinstance(shape, Primitive):
            co.primitives.append(shape_to_msg(shape))
            co.primitive_poses.append(pose_to_msg(pose))
        elif isinstance(shape, Mesh):
            co.meshes.append(shape_to_msg(shape))
            co.mesh_poses.append(pose_to_msg(pose))
        else:
            co.planes.append(shape_to_msg(shape))
            co.plane_poses.append(pose_to_msg(pose))
    co.subframe_names = [n for n, _ in obj.subframes]
    co.subframe_poses = [pose_to_msg(p) for _, p in obj.subframes]
    return co


def color_msg(oid, rgba):
    return ObjectColor(id=oid, color=ColorRGBA(*rgba))


class MessageCache:
    """CollisionObject messages by object identity; a moved object (same geometry tuple,
    new pose) gets a new message that shares the cached geometry lists."""

    def __init__(self):
        self._objects = {}      # id -> (SceneObject, CollisionObject)

    def object(self, obj, frame):
        hit = self._objects.get(obj.id)
        if hit is not None:
            cached, msg = hit
            if cached is obj and msg.header.frame_id == frame:
                return msg
            if (cached.shapes is obj.shapes and cached.subframes is obj.subframes
                    and cached.type == obj.type):
                msg = object_to_msg(obj, frame, geometry_from=msg)
                self._objects[obj.id] = (obj, msg)
                return msg
        msg = object_to_msg(obj, frame)
        self._objects[obj.id] = (obj, msg)
        return msg

    def attached(self, att):
        a = AttachedCollisionObject(link_name=att.link, touch_links=list(att.touch_links),
                                    weight=att.weight)
        a.object = self.object(att.object, att.link)
        if att.detach_posture is not None:
            a.detach_posture = att.detach_posture
        return a

    def forget(self, ids):
        for i in ids:
            self._objects.pop(i, None)

    def retain(self, ids):
        """Drop every entry whose id is not in `ids` (after a whole-scene replacement)."""
        self._objects = {i: v for i, v in self._objects.items() if i in ids}


def scene_to_msg(scene, components=ALL_COMPONENTS, cache=None):
    """The scene (is_diff False) with the parts the PlanningSceneComponents bitmask asks
    for, with MoveIt's meaning of each bit."""
    cache = cache or MessageCache()
    m = PlanningSceneMsg(is_diff=False)
    frame = scene.planning_frame
    if components & PSC.SCENE_SETTINGS:
        m.name = scene.name
        m.robot_model_name = scene.robot.name
    if components & (PSC.ROBOT_STATE | PSC.ROBOT_STATE_ATTACHED_OBJECTS):
        m.robot_state.joint_state.name = list(scene.joints)
        m.robot_state.joint_state.position = list(scene.joints.values())
        if components & PSC.ROBOT_STATE_ATTACHED_OBJECTS:
            m.robot_state.attached_collision_objects = [cache.attached(a) for a in scene.attached.values()]
    if components & PSC.TRANSFORMS:
        t = TransformStamped()
        t.header.frame_id = t.child_frame_id = frame
        t.transform.rotation.w = 1.0
        m.fixed_frame_transforms = [t]
    if components & PSC.ALLOWED_COLLISION_MATRIX:
        m.allowed_collision_matrix = acm_to_msg(scene.acm)
    if components & PSC.LINK_PADDING_AND_SCALING:
        links = sorted(l.name for l in scene.robot.model.links.values() if l.collisions)
        m.link_padding = [LinkPadding(link_name=l, padding=0.0) for l in links]
        m.link_scale = [LinkScale(link_name=l, scale=1.0) for l in links]
    if components & PSC.OBJECT_COLORS:
        m.object_colors = [color_msg(i, c) for i, c in scene.colors.items()]
    if components & PSC.WORLD_OBJECT_GEOMETRY:
        m.world.collision_objects = [cache.object(o, frame) for o in scene.world.values()]
    elif components & PSC.WORLD_OBJECT_NAMES:
        m.world.collision_objects = [CollisionObject(id=o.id, type=ObjectType(*o.type))
                                     for o in scene.world.values()]
    if components & PSC.OCTOMAP:
        m.world.octomap.header.frame_id = frame
        m.world.octomap.origin.orientation.w = 1.0
    return m


def acm_to_msg(acm):
    return AllowedCollisionMatrix(
        entry_names=list(acm.names),
        entry_values=[AllowedCollisionEntry(enabled=list(r)) for r in acm.allowed],
        default_entry_names=list(acm.default_names),
        default_entry_values=list(acm.default_allowed))


def change_to_msg(change, scene, cache):
    """The diff (is_diff True) that reproduces `change` on a copy of the scene as it was;
    for a full replacement, the whole new scene (is_diff False)."""
    if change.full:
        return scene_to_msg(scene, ALL_COMPONENTS, cache)
    m = PlanningSceneMsg(is_diff=True)
    m.robot_state.is_diff = True
    frame = scene.planning_frame
    if change.name is not None:
        m.name = change.name
    if change.joints:
        m.robot_state.joint_state.name = list(change.joints)
        m.robot_state.joint_state.position = list(change.joints.values())
    for kind, *args in change.attached_ops:
        if kind == "attach":
            m.robot_state.attached_collision_objects.append(cache.attached(args[0]))
        else:
            a = AttachedCollisionObject()
            a.object.id, a.object.operation = args[0], REMOVE
            m.robot_state.attached_collision_objects.append(a)
    if change.acm:
        m.allowed_collision_matrix = acm_to_msg(scene.acm)
    m.object_colors = [color_msg(i, c) for i, c in change.colors.items()]
    objects = m.world.collision_objects
    # an attach with geometry removes the world object of that id itself (MoveIt too)
    attached_now = {op[1].object.id for op in change.attached_ops if op[0] == "attach"}
    for kind, *args in change.world_ops:
        if kind == "put":
            objects.append(cache.object(args[0], frame))
        elif kind == "move":
            co = CollisionObject(id=args[0], operation=MOVE)
            co.header.frame_id = frame
            co.pose = pose_to_msg(args[1])
            objects.append(co)
        else:
            if args[0] in attached_now:
                continue
            objects.append(CollisionObject(id=args[0], operation=REMOVE))
    return m


# ---- synchronizer diffs -> request ----------------------------------------------------
def scene_diff_to_msg(diff, frame=""):
    """PlanningScene message of a SceneDiff made of world ObjectOps and colours (what the
    synchronizer sends); ADD carries geometry, MOVE the pose, REMOVE the id only."""
    m = PlanningSceneMsg(is_diff=diff.is_diff, name=diff.name)
    m.robot_state.is_diff = True
    for op in diff.objects:
        if op.operation == REMOVE:
            co = CollisionObject(id=op.id, operation=REMOVE)
        elif op.operation == MOVE:
            co = CollisionObject(id=op.id, operation=MOVE)
            co.pose = pose_to_msg(op.pose)
        else:
            co = object_to_msg(SceneObject(op.id, op.pose, op.shapes, op.subframes, op.type),
                               op.frame or frame, operation=op.operation)
        if op.operation != REMOVE:
            co.header.frame_id = op.frame or frame
        m.world.collision_objects.append(co)
    m.object_colors = [color_msg(i, c) for i, c, _ in diff.colors]
    return m
