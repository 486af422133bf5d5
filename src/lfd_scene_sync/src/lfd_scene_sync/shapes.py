"""Collision shapes of the scene (shape_msgs semantics) and their validation.

Shapes are immutable values, so an object moved or copied shares them, and two scenes
compare equal when their geometry is equal.
"""
import math
from dataclasses import dataclass

from .geometry import SceneError, check_finite

# shape_msgs/SolidPrimitive type codes and the meaning of `dimensions`
BOX, SPHERE, CYLINDER, CONE = 1, 2, 3, 4
PRIMITIVE_NAMES = {BOX: "BOX", SPHERE: "SPHERE", CYLINDER: "CYLINDER", CONE: "CONE"}
PRIMITIVE_CODES = {v.lower(): k for k, v in PRIMITIVE_NAMES.items()}
DIMENSION_NAMES = {BOX: ("x", "y", "z"), SPHERE: ("radius",),
                   CYLINDER: ("height", "radius"), CONE: ("height", "radius")}


@dataclass(frozen=True)
class Primitive:
    type: int                # BOX, SPHERE, CYLINDER or CONE
    dimensions: tuple        # see DIMENSION_NAMES

    @property
    def name(self):
        return PRIMITIVE_NAMES[self.type]


@dataclass(frozen=True)
class Mesh:
    vertices: tuple          # ((x, y, z), ...)
    triangles: tuple         # ((i, j, k), ...) indices into vertices, counter-clockwise


@dataclass(frozen=True)
class Plane:
    coef: tuple              # a, b, c, d of a x + b y + c z + d = 0


def make_primitive(type_code, dimensions, field="primitive"):
    """Checked Primitive: a known type with the right number of finite, non-negative
    dimensions."""
    try:
        type_code = int(type_code)
    except (TypeError, ValueError):
        raise SceneError(f"{field} type {type_code!r} is not a number") from None
    if type_code not in PRIMITIVE_NAMES:
        raise SceneError(f"{field} has unknown type {type_code} "
                         f"(BOX=1, SPHERE=2, CYLINDER=3, CONE=4)")
    name, want = PRIMITIVE_NAMES[type_code], DIMENSION_NAMES[type_code]
    dims = tuple(float(d) for d in dimensions)
    if len(dims) != len(want):
        raise SceneError(f"{field} {name} needs {len(want)} dimension{'s' if len(want) > 1 else ''}, "
                         f"got {len(dims)} ({', '.join(want)})")
    for label, d in zip(want, dims):
        if not math.isfinite(d):
            raise SceneError(f"{field} {name} {label} is {d}")
        if d < 0.0:
            raise SceneError(f"{field} {name} {label} is negative ({d})")
    return Primitive(type_code, dims)


def make_mesh(vertices, triangles, field="mesh"):
    """Checked Mesh: finite vertices, at least one triangle, indices in range."""
    verts = tuple((float(x), float(y), float(z)) for x, y, z in vertices)
    for i, v in enumerate(verts):
        if not (math.isfinite(v[0]) and math.isfinite(v[1]) and math.isfinite(v[2])):
            raise SceneError(f"{field} vertices[{i}] has a non-finite value {v}")
    tris = tuple((int(a), int(b), int(c)) for a, b, c in triangles)
    if not tris:
        raise SceneError(f"{field} has no triangles")
    n = len(verts)
    for i, t in enumerate(tris):
        for k in t:
            if not 0 <= k < n:
                raise SceneError(f"{field} triangles[{i}] index {k} is out of range "
                                 f"({n} vertices)")
    return Mesh(verts, tris)


def make_plane(coef, field="plane"):
    """Checked Plane: 4 finite coefficients with a non-zero normal."""
    c = tuple(float(v) for v in coef)
    if len(c) != 4:
        raise SceneError(f"{field} needs 4 coefficients (a, b, c, d), got {len(c)}")
    check_finite(c, f"{field} coef")
    if c[0] == 0.0 and c[1] == 0.0 and c[2] == 0.0:
        raise SceneError(f"{field} has a zero normal (a, b, c)")
    return Plane(c)


def shape_label(shapes, index):
    """Field name of shapes[index] as the message spells it, e.g. 'primitives[1]'."""
    kind = type(shapes[index][0])
    seen = sum(1 for s, _ in shapes[:index] if type(s) is kind)
    return {Primitive: "primitives", Mesh: "meshes", Plane: "planes"}[kind] + f"[{seen}]"


_KIND_ORDER = {Primitive: 0, Mesh: 1, Plane: 2}


def ordered(shapes):
    """Shapes in message order (primitives, meshes, planes), stable within each kind."""
    return tuple(sorted(shapes, key=lambda sp: _KIND_ORDER[type(sp[0])]))
