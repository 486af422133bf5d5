"""Planning-scene messages (lfd_msgs, wire-identical to moveit_msgs) to the planner's world
objects: each CollisionObject becomes a WorldObject with (kind, dims, pose) shapes, its type
(CollisionObject.type.key) and its colour (PlanningScene.object_colors, as the nearest name
of rules.COLOR_NAMES; "" without one)."""
import numpy as np

from .planner import WorldObject
from .rules import color_name
from ..transforms import pose_to_matrix

# shape_msgs/SolidPrimitive type codes; cylinder and cone dimensions are (height, radius)
BOX, SPHERE, CYLINDER, CONE = 1, 2, 3, 4


def pose_matrix(p):
    """4x4 of a geometry_msgs/Pose; an all-zero quaternion (an unset pose) is the identity."""
    q = (p.orientation.x, p.orientation.y, p.orientation.z, p.orientation.w)
    if not any(q):
        q = (0.0, 0.0, 0.0, 1.0)
    return pose_to_matrix((p.position.x, p.position.y, p.position.z), q)


def world_object(co, color=""):
    """WorldObject of a CollisionObject already validated by the scene server; `color` is
    its colour name (see world_objects)."""
    shapes = []
    for prim, pose in zip(co.primitives, co.primitive_poses):
        d = tuple(prim.dimensions)
        if prim.type == BOX:
            shapes.append(("box", d[:3], pose_matrix(pose)))
        elif prim.type == SPHERE:
            shapes.append(("sphere", d[:1], pose_matrix(pose)))
        elif prim.type in (CYLINDER, CONE):
            kind = "cylinder" if prim.type == CYLINDER else "cone"
            shapes.append((kind, (d[1], d[0]), pose_matrix(pose)))
    for mesh, pose in zip(co.meshes, co.mesh_poses):
        vertices = np.array([[v.x, v.y, v.z] for v in mesh.vertices], dtype=float)
        triangles = np.array([list(t.vertex_indices) for t in mesh.triangles], dtype=np.int64)
        shapes.append(("mesh", (vertices, triangles), pose_matrix(pose)))
    for plane, pose in zip(co.planes, co.plane_poses):
        shapes.append(("plane", tuple(plane.coef), pose_matrix(pose)))
    return WorldObject(co.id, pose_matrix(co.pose), shapes, co.type.key, color)


def color_names(scene):
    """id -> colour name of a PlanningScene message's object_colors (the last one of an id
    wins, as the scene server applies them)."""
    return {c.id: color_name(c.color.r, c.color.g, c.color.b) for c in scene.object_colors}


def world_objects(scene):
    """id -> WorldObject for the world of a PlanningScene message (with OBJECT_COLORS in
    the components asked for, the objects carry their colour names)."""
    names = color_names(scene)
    return {co.id: world_object(co, names.get(co.id, "")) for co in scene.world.collision_objects}
