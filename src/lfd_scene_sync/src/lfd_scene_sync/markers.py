"""visualization_msgs markers of the scene so rviz shows every object in its colour:
one marker per shape (namespace = object id, marker id = shape index), primitives as rviz
primitives, meshes and cones as TRIANGLE_LIST, planes as thin squares; markers of removed
objects or shapes are deleted."""
import math

from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from .geometry import Pose
from .messages import pose_to_msg
from .shapes import BOX, CONE, CYLINDER, SPHERE, Mesh, Plane, Primitive

DEFAULT_COLOR = (0.5, 0.6, 0.7, 1.0)
ATTACHED_COLOR = (0.6, 0.3, 0.8, 1.0)
PLANE_SIZE = 2.0        # m, side of the square that shows an (infinite) plane
PLANE_THICKNESS = 0.001
CONE_SEGMENTS = 24


def _cone_triangles(height, radius):
    """Triangle corners of a cone along z, centred (base at -h/2, apex at +h/2)."""
    pts = []
    h = height / 2.0
    ring = [(radius * math.cos(2 * math.pi * i / CONE_SEGMENTS),
             radius * math.sin(2 * math.pi * i / CONE_SEGMENTS)) for i in range(CONE_SEGMENTS)]
    for i in range(CONE_SEGMENTS):
        (x0, y0), (x1, y1) = ring[i], ring[(i + 1) % CONE_SEGMENTS]
        pts += [(x0, y0, -h), (x1, y1, -h), (0.0, 0.0, h)]
        pts += [(0.0, 0.0, -h), (x1, y1, -h), (x0, y0, -h)]
    return [Point(*p) for p in pts]


def _plane_pose(coef):
    """Pose of a square lying in the plane a x + b y + c z + d = 0 (its z = the normal)."""
    a, b, c, d = coef
    n = math.sqrt(a * a + b * b + c * c)
    nx, ny, nz = a / n, b / n, c / n
    origin = (-d * nx / n, -d * ny / n, -d * nz / n)
    # shortest rotation taking z to the normal
    w = 1.0 + nz
    if w < 1e-9:
        q = (1.0, 0.0, 0.0, 0.0)
    else:
        q = (-ny, nx, 0.0, w)
        s = math.sqrt(sum(v * v for v in q))
        q = tuple(v / s for v in q)
    return Pose(origin, q)


class MarkerBuilder:
    """Markers for changed objects; remembers how many markers each object has so that
    removed shapes and objects get DELETE actions, and caches mesh point lists."""

    def __init__(self, frame):
        self.frame = frame
        self._counts = {}       # object id -> number of markers published
        self._points = {}       # id(shape) -> (shape, [Point])

    def _triangles(self, shape):
        hit = self._points.get(id(shape))
        if hit is not None and hit[0] is shape:
            return hit[1]
        if len(self._points) > 4096:        # replaced meshes: start afresh rather than grow
            self._points.clear()
        if isinstance(shape, Mesh):
            v = [Point(*p) for p in shape.vertices]
            pts = [v[i] for t in shape.triangles for i in t]
        else:
            pts = _cone_triangles(*shape.dimensions)
        self._points[id(shape)] = (shape, pts)
        return pts

    def _marker(self, oid, index, shape, pose, rgba):
        m = Marker(ns=oid, id=index, action=Marker.ADD)
        m.header.frame_id = self.frame
        m.color = ColorRGBA(*rgba)
        m.frame_locked = False
        if isinstance(shape, Primitive):
            d = shape.dimensions
            if shape.type == BOX:
                m.type = Marker.CUBE
                m.scale.x, m.scale.y, m.scale.z = d
            elif shape.type == SPHERE:
                m.type = Marker.SPHERE
                m.scale.x = m.scale.y = m.scale.z = 2 * d[0]
            elif shape.type == CYLINDER:
                m.type = Marker.CYLINDER
                m.scale.x = m.scale.y = 2 * d[1]
                m.scale.z = d[0]
            elif shape.type == CONE:
                m.type = Marker.TRIANGLE_LIST
                m.scale.x = m.scale.y = m.scale.z = 1.0
                m.points = self._triangles(shape)
        elif isinstance(shape, Mesh):
            m.type = Marker.TRIANGLE_LIST
            m.scale.x = m.scale.y = m.scale.z = 1.0
            m.points = self._triangles(shape)
        elif isinstance(shape, Plane):
            m.type = Marker.CUBE
            m.scale.x = m.scale.y = PLANE_SIZE
            m.scale.z = PLANE_THICKNESS
            pose = pose * _plane_pose(shape.coef)
        m.pose = pose_to_msg(pose)
        return m

    def object_markers(self, scene, oid):
        """ADD markers of one object (world or attached) as it is now, DELETE markers for
        shapes it no longer has (all of them when it is gone)."""
        out = []
        if oid in scene.world:
            obj, base = scene.world[oid], scene.world[oid].pose
            default = DEFAULT_COLOR
        elif oid in scene.attached:
            att = scene.attached[oid]
            obj, base = att.object, scene.attached_world_pose(att)
            default = ATTACHED_COLOR
        else:
            obj = None
        n = 0
        if obj is not None:
            rgba = scene.colors.get(oid, default)
            for n, (shape, pose) in enumerate(obj.shapes, 1):
                out.append(self._marker(oid, n - 1, shape, base * pose, rgba))
        for i in range(n, self._counts.get(oid, 0)):
            m = Marker(ns=oid, id=i, action=Marker.DELETE)
            m.header.frame_id = self.frame
            out.append(m)
        if n:
            self._counts[oid] = n
        else:
            self._counts.pop(oid, None)
        return out

    def changed(self, scene, ids):
        """MarkerArray for the objects in `ids` (world, attached or removed)."""
        markers = []
        for oid in ids:
            markers.extend(self.object_markers(scene, oid))
        return MarkerArray(markers=markers)

    def full(self, scene):
        """DELETEALL, then every object."""
        clear = Marker(action=Marker.DELETEALL)
        clear.header.frame_id = self.frame
        self._counts.clear()
        self._points.clear()
        markers = [clear]
        for oid in list(scene.world) + list(scene.attached):
            markers.extend(self.object_markers(scene, oid))
        return MarkerArray(markers=markers)
