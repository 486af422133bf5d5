"""The planning scene of one robot and the atomic application of scene diffs, with
MoveIt's semantics for collision objects, attached objects, colours and the joint state.

A request is applied to copies of the scene's tables and swapped in only when every part
of it is valid, so a bad request leaves the scene as it was. Objects are immutable: an
unchanged object keeps its identity across requests, which lets callers cache whatever
they derive from it (messages, markers).
"""
import math
from dataclasses import dataclass, field, replace

from .geometry import IDENTITY, Pose, SceneError, matrix_to_pose
from .shapes import ordered

# moveit_msgs/CollisionObject operations
ADD, REMOVE, APPEND, MOVE = 0, 1, 2, 3
OPERATION_NAMES = {ADD: "ADD", REMOVE: "REMOVE", APPEND: "APPEND", MOVE: "MOVE"}


@dataclass(frozen=True)
class SceneObject:
    """A collision object: its frame's pose (in the planning frame for world objects, in
    the link frame for attached ones) and shapes with poses relative to that frame."""
    id: str
    pose: Pose = IDENTITY
    shapes: tuple = ()          # ((Primitive | Mesh | Plane, Pose), ...)
    subframes: tuple = ()       # ((name, Pose), ...) relative to the object frame
    type: tuple = ("", "")      # object_recognition_msgs/ObjectType (key, db)


@dataclass(frozen=True)
class AttachedObject:
    link: str
    object: SceneObject         # pose relative to `link`
    touch_links: tuple = ()
    detach_posture: object = None   # opaque (trajectory_msgs/JointTrajectory on the wire)
    weight: float = 0.0


@dataclass(frozen=True)
class CollisionMatrix:
    """Allowed collision matrix as MoveIt sends it: names, symmetric allowed flags, and
    default entries."""
    names: tuple = ()
    allowed: tuple = ()         # rows of bools, len(names) x len(names)
    default_names: tuple = ()
    default_allowed: tuple = ()

    @classmethod
    def from_pairs(cls, names, pairs):
        names = tuple(sorted(names))
        index = {n: i for i, n in enumerate(names)}
        rows = [[False] * len(names) for _ in names]
        for a, b in pairs:
            if a in index and b in index:
                rows[index[a]][index[b]] = rows[index[b]][index[a]] = True
        return cls(names, tuple(tuple(r) for r in rows))


# ---- requests -----------------------------------------------------------------------
@dataclass
class ObjectOp:
    """One requested collision-object operation, checked for well-formed values but not
    yet for frames and ids; pose and shape poses are relative to `frame`."""
    operation: int
    id: str
    frame: str = ""
    pose: Pose = IDENTITY
    shapes: tuple = ()
    subframes: tuple = ()
    type: tuple = ("", "")
    label: str = ""             # how errors name it, e.g. "collision_objects[2] 'red_box'"


@dataclass
class AttachOp:
    link: str
    object: ObjectOp
    touch_links: tuple = ()
    detach_posture: object = None
    weight: float = 0.0
    label: str = ""


@dataclass
class SceneDiff:
    """A scene update: is_diff False replaces the whole scene."""
    is_diff: bool = True
    name: str = ""
    robot_model_name: str = ""
    joints: list = field(default_factory=list)      # [(name, value, label)]
    attached: list = field(default_factory=list)    # [AttachOp]
    colors: list = field(default_factory=list)      # [(id, (r, g, b, a), label)]
    objects: list = field(default_factory=list)     # [ObjectOp]
    acm: CollisionMatrix = None


@dataclass
class Change:
    """What a request did, in order, with every pose in the planning frame (world) or
    the link frame (attached): enough to publish it as a diff that reproduces it."""
    full: bool = False
    name: str = None                                  # new name, or None
    joints: dict = field(default_factory=dict)        # name -> value
    attached_ops: list = field(default_factory=list)  # ("attach", AttachedObject) | ("detach", id)
    colors: dict = field(default_factory=dict)        # id -> rgba
    world_ops: list = field(default_factory=list)     # ("put", SceneObject) | ("move", id, Pose) | ("remove", id)
    acm: bool = False
    touched: set = field(default_factory=set)         # ids whose display changed
    warnings: list = field(default_factory=list)

    @property
    def empty(self):
        return not (self.full or self.name is not None or self.joints or self.attached_ops
                    or self.colors or self.world_ops or self.acm)


# ---- robot frames -------------------------------------------------------------------
class RobotFrames:
    """The frames a scene knows: the links of the robot model (root = planning frame),
    their poses at a joint state (cached for the last state)."""

    def __init__(self, model):
        self.model = model
        self.name = model.name
        self.root = model.root
        self.links = frozenset(model.links)
        self.joint_names = tuple(model.joint_names)
        self._cached = (None, None)     # (joint values, poses), swapped as one (threads)

    def link_poses(self, joints):
        key = tuple(joints.get(n, 0.0) for n in self.joint_names)
        cached_key, poses = self._cached
        if key != cached_key:
            transforms = self.model.link_transforms(dict(zip(self.joint_names, key)))
            poses = {link: matrix_to_pose(t) for link, t in transforms.items()}
            self._cached = (key, poses)
        return poses


# ---- the scene ----------------------------------------------------------------------
class _Tables:
    """Working copies of the scene's tables while a request is applied."""

    def __init__(self, world, attached, colors, joints):
        self.world, self.attached, self.colors, self.joints = world, attached, colors, joints


class PlanningScene:
    """The authoritative scene: world objects, attached objects, colours, joint state,
    allowed collision matrix, and the scene's name."""

    def __init__(self, robot, name="", acm=None, default_joints=None):
        """default_joints: joint -> value the robot starts at and a non-diff scene resets
        unnamed joints to (the cell's default start,
        lfd_task_planner.description.cell.default_start); joints not in it are 0."""
        self.robot = robot
        self.name = name
        self.planning_frame = robot.root
        self.default_acm = acm if acm is not None else CollisionMatrix()
        self.acm = self.default_acm
        self.world = {}          # id -> SceneObject (pose in the planning frame)
        self.attached = {}       # id -> AttachedObject
        self.colors = {}         # id -> (r, g, b, a)
        defaults = default_joints or {}
        self.default_joints = {n: float(defaults.get(n, 0.0)) for n in robot.joint_names}
        self.joints = dict(self.default_joints)
        self.version = 0

    # -- reading ------------------------------------------------------------------------
    def frame_pose(self, frame, joints=None):
        """Pose of a known frame in the planning frame, or None."""
        if frame in ("", self.planning_frame):
            return IDENTITY
        if frame in self.robot.links:
            return self.robot.link_poses(self.joints if joints is None else joints)[frame]
        return None

    def attached_world_pose(self, attached):
        return self.frame_pose(attached.link) * attached.object.pose

    def state(self):
        """Comparable snapshot of the content (for tests and round trips)."""
        return (self.name, dict(self.world), dict(self.attached), dict(self.colors),
                dict(self.joints), self.acm)

    # -- applying -----------------------------------------------------------------------
    def apply(self, diff):
        """Apply a SceneDiff whole or not at all; returns the Change, raises SceneError
        (naming the object and field) and leaves the scene unchanged on any bad part."""
        change = Change(full=not diff.is_diff)
        if diff.is_diff:
            t = _Tables(dict(self.world), dict(self.attached), dict(self.colors), dict(self.joints))
        else:
            t = _Tables({}, {}, {}, dict(self.default_joints))
        if diff.robot_model_name and diff.robot_model_name != self.robot.name:
            change.warnings.append(f"robot_model_name '{diff.robot_model_name}' is not the "
                                   f"loaded robot '{self.robot.name}'; ignored")
        # MoveIt's order: robot state (joints, then attached objects), ACM, colours, world
        for name, value, label in diff.joints:
            if name not in t.joints:
                raise SceneError(f"{label} '{name}' is not a joint of robot '{self.robot.name}'")
            if not math.isfinite(value):
                raise SceneError(f"{label} '{name}' position is {value}")
            t.joints[name] = value
            change.joints[name] = value
        if change.joints:
            change.touched.update(t.attached)
        for op in diff.attached:
            self._apply_attached(op, t, change)
        acm = diff.acm
        if acm is not None and (acm.names or not diff.is_diff):
            change.acm = True
        for oid, rgba, label in diff.colors:
            if not oid:
                raise SceneError(f"{label}: id is empty")
            for c, v in zip("rgba", rgba):
                if not (math.isfinite(v) and 0.0 <= v <= 1.0):
                    raise SceneError(f"{label} '{oid}': color.{c} is {v} (must be in 0..1)")
            t.colors[oid] = rgba
            change.colors[oid] = rgba
            change.touched.add(oid)
        for op in diff.objects:
            self._apply_object(op, t, change)
        # commit
        if not diff.is_diff:
            change.touched.update(self.world, self.attached, self.colors)
            self.acm = acm if acm is not None and acm.names else self.default_acm
            change.acm = True
            self.name = diff.name
            change.name = diff.name
        else:
            if change.acm:
                self.acm = acm
            if diff.name and diff.name != self.name:
                self.name = change.name = diff.name
        self.world, self.attached, self.colors, self.joints = t.world, t.attached, t.colors, t.joints
        if not change.empty:
            self.version += 1
        return change

    def _frame(self, op, t, field="header.frame_id"):
        pose = self.frame_pose(op.frame, t.joints)
        if pose is None:
            raise SceneError(f"{op.label}: {field} '{op.frame}' is an unknown frame "
                             f"(use a link of robot '{self.robot.name}'; '' is '{self.planning_frame}')")
        return pose

    def _apply_object(self, op, t, change):
        oid, name = op.id, OPERATION_NAMES.get(op.operation)
        if name is None:
            raise SceneError(f"{op.label}: unknown operation {op.operation} "
                             f"(ADD=0, REMOVE=1, APPEND=2, MOVE=3)")
        if not oid and op.operation != REMOVE:
            raise SceneError(f"{op.label}: {name} needs an id")
        if oid in t.attached:
            raise SceneError(f"{op.label}: {name} of '{oid}', which is attached to link "
                             f"'{t.attached[oid].link}' (detach it first)")
        if op.operation == REMOVE:
            if not oid:
                for other in list(t.world):
                    self._remove(other, t, change)
            elif oid not in t.world:
                raise SceneError(f"{op.label}: REMOVE of unknown object '{oid}'")
            else:
                self._remove(oid, t, change)
            return
        if op.operation == MOVE:
            if oid not in t.world:
                raise SceneError(f"{op.label}: MOVE of unknown object '{oid}'")
            pose = _compose(self._frame(op, t), op.pose)
            t.world[oid] = replace(t.world[oid], pose=pose)
            change.world_ops.append(("move", oid, pose))
            change.touched.add(oid)
            return
        if not op.shapes:
            raise SceneError(f"{op.label}: {name} needs at least one shape "
                             f"(primitives, meshes or planes)")
        pose = _compose(self._frame(op, t), op.pose)
        old = t.world.get(oid)
        if op.operation == APPEND and old is not None:
            obj = _appended(old, pose, op)
        else:
            obj = SceneObject(oid, pose, op.shapes, op.subframes, op.type)
        t.world[oid] = obj
        change.world_ops.append(("put", obj))
        change.touched.add(oid)

    @staticmethod
    def _remove(oid, t, change):
        del t.world[oid]
        t.colors.pop(oid, None)
        change.world_ops.append(("remove", oid))
        change.touched.add(oid)

    def _apply_attached(self, op, t, change):
        o = op.object
        links = self.robot.links
        if o.operation in (ADD, APPEND):
            if op.link not in links:
                raise SceneError(f"{op.label}: link_name '{op.link}' is not a link of robot "
                                 f"'{self.robot.name}'")
            for i, tl in enumerate(op.touch_links):
                if tl not in links and tl not in t.attached and tl != o.id:
                    raise SceneError(f"{op.label}: touch_links[{i}] '{tl}' is not a link of robot "
                                     f"'{self.robot.name}'")
            if not o.id:
                raise SceneError(f"{op.label}: object.id is empty")
            link_inv = self.frame_pose(op.link, t.joints).inverse()
            old = t.attached.get(o.id)
            if not o.shapes:
                if o.operation == APPEND and old is not None:
                    obj = old.object            # only touch links / posture change
                elif o.operation == ADD and o.id in t.world:
                    w = t.world.pop(o.id)
                    obj = replace(w, pose=link_inv * w.pose)
                else:
                    raise SceneError(f"{op.label}: attach of '{o.id}' gives no geometry and the "
                                     f"world has no object '{o.id}'")
            else:
                if o.frame == op.link:      # already relative to the link: keep it exact
                    pose = o.pose
                else:
                    pose = link_inv * _compose(self._frame(o, t, "object.header.frame_id"), o.pose)
                if o.id in t.world:
                    del t.world[o.id]           # the attached geometry replaces it (MoveIt)
                if o.operation == APPEND and old is not None:
                    obj = _appended(old.object, pose, o)
                else:
                    obj = SceneObject(o.id, pose, o.shapes, o.subframes, o.type)
            touch = tuple(op.touch_links)
            posture, weight = op.detach_posture, op.weight
            if o.operation == APPEND and old is not None:
                touch = tuple(old.touch_links) + tuple(x for x in touch if x not in old.touch_links)
                if posture is None:
                    posture = old.detach_posture
            att = AttachedObject(op.link, obj, touch, posture, weight)
            t.attached[o.id] = att
            change.attached_ops.append(("attach", att))
            change.touched.add(o.id)
            return
        if o.operation == REMOVE:
            if op.link and op.link not in links:
                raise SceneError(f"{op.label}: link_name '{op.link}' is not a link of robot "
                                 f"'{self.robot.name}'")
            if o.id:
                att = t.attached.get(o.id)
                if att is None:
                    raise SceneError(f"{op.label}: detach of '{o.id}', which is not attached")
                if op.link and att.link != op.link:
                    raise SceneError(f"{op.label}: detach of '{o.id}' from link '{op.link}', but it "
                                     f"is attached to '{att.link}'")
                ids = [o.id]
            else:
                ids = [i for i, a in t.attached.items() if not op.link or a.link == op.link]
            for oid in ids:
                att = t.attached.pop(oid)
                if oid in t.world:
                    change.warnings.append(f"detached '{oid}' dropped: the world already has an "
                                           f"object '{oid}'")
                else:
                    pose = self.frame_pose(att.link, t.joints) * att.object.pose
                    t.world[oid] = replace(att.object, pose=pose)
                change.attached_ops.append(("detach", oid))
                change.touched.add(oid)
            return
        raise SceneError(f"{op.label}: operation {OPERATION_NAMES.get(o.operation, o.operation)} "
                         f"is not supported for attached objects (ADD, APPEND or REMOVE)")


def _compose(base, pose):
    return pose if base is IDENTITY else base * pose


def _appended(old, pose, op):
    """`old` with op's shapes (given relative to `pose`, same frame as old.pose) added."""
    rel = old.pose.inverse() * pose
    shapes = ordered(old.shapes + tuple((s, rel * p) for s, p in op.shapes))
    subframes = dict(old.subframes)
    subframes.update((n, rel * p) for n, p in op.subframes)
    return SceneObject(old.id, old.pose, shapes, tuple(subframes.items()),
                       op.type if any(op.type) else old.type)
