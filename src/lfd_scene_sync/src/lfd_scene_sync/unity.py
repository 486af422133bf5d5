"""Unity scene objects as planning-scene objects: the exact frame change from Unity
(left-handed: X right, Y up, Z forward) to ROS (right-handed: X forward, Y left, Z up), and
the collider mapping of the thesis's table 2.

ROS (x, y, z) = Unity (z, -x, y); a rotation keeps its angle and maps its axis the same way
with the handedness flip, so quaternion (x, y, z, w) -> (-z, x, -y, w); sizes along an
object's own axes are permuted without sign (size.z, size.x, size.y).

| Unity collider                   | scene shape                                   |
|----------------------------------|-----------------------------------------------|
| BoxCollider                      | BOX                                           |
| SphereCollider                   | SPHERE                                        |
| CapsuleCollider                  | mesh (trimesh.creation.capsule)               |
| MeshCollider of Unity's Cylinder | CYLINDER (2 units tall along Y, radius 0.5)   |
| MeshCollider of Unity's Plane    | plane (normal = the object's Y)               |
| any other MeshCollider           | mesh (per-vertex conversion, winding reversed)|
"""
from dataclasses import dataclass, field

from .geometry import IDENTITY, make_pose, rotate
from .scene import SceneObject
from .shapes import BOX, CYLINDER, SPHERE, make_mesh, make_plane, make_primitive, ordered

CAPSULE_SEGMENTS = (24, 12)     # trimesh count: around the axis, along each cap


# ---- frame conversion (one definition for the whole stack, in lfd_task_planner) --------
from lfd_task_planner.unity import ros_to_unity_position as position_to_unity  # noqa: E402
from lfd_task_planner.unity import ros_to_unity_quaternion as quaternion_to_unity  # noqa: E402
from lfd_task_planner.unity import unity_to_ros_position as position_to_ros  # noqa: E402
from lfd_task_planner.unity import unity_to_ros_quaternion as quaternion_to_ros  # noqa: E402
from lfd_task_planner.unity import unity_to_ros_scale as size_to_ros  # noqa: E402


def pose_to_ros(position, rotation, field="pose"):
    """Checked ROS Pose of a Unity position and rotation (quaternion x, y, z, w)."""
    return make_pose(position_to_ros(position), quaternion_to_ros(rotation), field)


def mesh_to_ros(vertices, triangles, field="mesh"):
    """Unity mesh (vertices, clockwise triangles) -> ROS mesh: each vertex converted,
    each triangle's winding reversed because the frame change flips handedness."""
    return make_mesh([position_to_ros(v) for v in vertices],
                     [(a, c, b) for a, b, c in triangles], field)


# ---- Unity-side description ------------------------------------------------------------
@dataclass(frozen=True)
class UnityTransform:
    """A collider's GameObject relative to the synchronized object: local position and
    rotation (Unity frame) and its scale along its own axes."""
    position: tuple = (0.0, 0.0, 0.0)
    rotation: tuple = (0.0, 0.0, 0.0, 1.0)
    scale: tuple = (1.0, 1.0, 1.0)


@dataclass(frozen=True)
class BoxCollider:
    center: tuple = (0.0, 0.0, 0.0)
    size: tuple = (1.0, 1.0, 1.0)
    transform: UnityTransform = UnityTransform()


@dataclass(frozen=True)
class SphereCollider:
    center: tuple = (0.0, 0.0, 0.0)
    radius: float = 0.5
    transform: UnityTransform = UnityTransform()


@dataclass(frozen=True)
class CapsuleCollider:
    center: tuple = (0.0, 0.0, 0.0)
    radius: float = 0.5
    height: float = 2.0         # total, caps included (Unity)
    direction: int = 1          # axis: 0 = X, 1 = Y, 2 = Z
    transform: UnityTransform = UnityTransform()


@dataclass(frozen=True)
class MeshCollider:
    """A mesh collider; mesh_name 'Cylinder' or 'Plane' is Unity's built-in mesh of that
    name (mapped to a primitive), anything else uses vertices and triangles."""
    vertices: tuple = ()
    triangles: tuple = ()
    mesh_name: str = ""
    transform: UnityTransform = UnityTransform()


def _shape_pose(t, center=(0.0, 0.0, 0.0)):
    """ROS pose, relative to the object, of a collider's frame offset by its (scaled) centre."""
    scaled = tuple(c * s for c, s in zip(center, t.scale))
    q = t.rotation
    off = rotate(q, scaled) if scaled != (0.0, 0.0, 0.0) else scaled
    p = tuple(a + b for a, b in zip(t.position, off))
    return pose_to_ros(p, q)


def collider_shapes(c, index=0):
    """((shape, pose relative to the object), ...) of one Unity collider, in ROS."""
    field = f"colliders[{index}]"
    t = c.transform
    sx, sy, sz = (abs(float(v)) for v in t.scale)
    if isinstance(c, BoxCollider):
        size = (c.size[0] * sx, c.size[1] * sy, c.size[2] * sz)
        return ((make_primitive(BOX, size_to_ros(size), field), _shape_pose(t, c.center)),)
    if isinstance(c, SphereCollider):
        return ((make_primitive(SPHERE, (c.radius * max(sx, sy, sz),), field), _shape_pose(t, c.center)),)
    if isinstance(c, CapsuleCollider):
        return ((capsule_mesh(c.radius, c.height, c.direction, (sx, sy, sz), field), _shape_pose(t, c.center)),)
    if isinstance(c, MeshCollider):
        name = c.mesh_name.split(" ")[0].lower()
        if name == "cylinder":      # Unity's: y in [-1, 1], radius 0.5 -> ROS axis z
            return ((make_primitive(CYLINDER, (2.0 * sy, 0.5 * max(sx, sz)), field), _shape_pose(t)),)
        if name == "plane":         # Unity's: 10 x 10 in XZ, normal +Y -> ROS +z
            return ((make_plane((0.0, 0.0, 1.0, 0.0), field), _shape_pose(t)),)
        verts = [(x * t.scale[0], y * t.scale[1], z * t.scale[2]) for x, y, z in c.vertices]
        return ((mesh_to_ros(verts, c.triangles, field), _shape_pose(t)),)
    raise TypeError(f"{field}: unsupported collider {type(c).__name__}")


def capsule_mesh(radius, height, direction=1, scale=(1.0, 1.0, 1.0), field="capsule"):
    """Unity capsule (radius, total height along axis `direction` of its own frame, scaled
    like Unity does) as a ROS mesh in the collider's frame, made with trimesh."""
    import trimesh
    if direction not in (0, 1, 2):
        raise ValueError(f"{field}: direction must be 0, 1 or 2, got {direction}")
    others = [s for i, s in enumerate(scale) if i != direction]
    r = float(radius) * max(others)
    h = float(height) * scale[direction]
    mesh = trimesh.creation.capsule(height=max(h - 2.0 * r, 0.0), radius=r, count=list(CAPSULE_SEGMENTS))
    # trimesh's capsule lies along its z; Unity Y is ROS z, Unity X is ROS -y, Unity Z is ROS x
    v = mesh.vertices
    if direction == 0:
        v = [(x, -z, y) for x, y, z in v]       # +90 deg about x: z -> -y
    elif direction == 2:
        v = [(z, y, -x) for x, y, z in v]       # +90 deg about y: z -> x
    else:
        v = [tuple(p) for p in v]
    return make_mesh(v, mesh.faces.tolist(), field)


@dataclass
class UnityObject:
    """A Unity GameObject marked for synchronization (the thesis's
    MoveItCollisionObjectAlias): its pose relative to the robot base in Unity's frame and
    the colliders of it and its children. The recorder updates position and rotation.
    `color` (r, g, b, a) or a colour name and `type` (e.g. "box") reach the planning scene
    (ObjectColor, CollisionObject.type.key) for MTDF rule descriptors."""
    id: str
    position: tuple = (0.0, 0.0, 0.0)
    rotation: tuple = (0.0, 0.0, 0.0, 1.0)
    colliders: list = field(default_factory=list)
    color: tuple = None
    type: str = ""
    _cache: tuple = field(default=None, repr=False, compare=False)

    def shapes(self):
        """Converted shapes; the same tuple as long as the colliders are unchanged."""
        key = tuple(self.colliders)
        if self._cache is None or self._cache[0] != key:
            shapes = []
            for i, c in enumerate(key):
                shapes.extend(collider_shapes(c, i))
            self._cache = (key, ordered(tuple(shapes)))
        return self._cache[1]

    def scene_object(self):
        pose = pose_to_ros(self.position, self.rotation) if (
            self.position != (0.0, 0.0, 0.0) or self.rotation != (0.0, 0.0, 0.0, 1.0)) else IDENTITY
        return SceneObject(self.id, pose, self.shapes(), type=(self.type or "", ""))


def unity_pose(pose):
    """(position, rotation) in Unity's frame of a ROS Pose."""
    return position_to_unity(pose.position), quaternion_to_unity(pose.orientation)

