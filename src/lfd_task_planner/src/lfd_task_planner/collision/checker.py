"""Collision checking of a robot (its links and attached objects) against itself and the
world objects of a scene, with FCL for the exact test.

Pipeline per configuration: a numba kernel (kernels.py) does the forward kinematics of
every collision element and a conservative broad phase (bounding spheres, then oriented
bounding boxes by separating axes, or a box-against-half-space test for planes), all for N
configurations at once; FCL's narrow phase then runs only on the candidate pairs that
remain, in a Python loop that stops at a configuration's first collision.

Conventions (all poses 4x4 in the model's root frame, normally base_link):
  shapes  (kind, dims[, pose]) or description.model.Shape; kind and dims:
            box (x, y, z); sphere (r,); cylinder (r, length) and cone (r, length), both
            centred on their origin along z, like URDF (cone apex at +z; note that
            shape_msgs orders these (height, radius)); mesh (vertices Nx3, triangles Mx3);
            plane (a, b, c, d): the solid half-space a x + b y + c z + d <= 0, so
            (0, 0, 1, 0) is a floor at z = 0 (MoveIt also treats planes as half-spaces).
  objects  a world object has a pose; its shapes' poses are relative to it (pose defaults
            to the identity, so the shapes' poses are then in the root frame).
  padding  robot (links and attached objects) against world objects: a pair collides when
            its distance is below `padding`. Self-collision is not padded.
"""
import math
import threading

import fcl
import numpy as np

from ..description.model import Shape
from .kernels import broad_phase, joint_tables, moving_frames

KINDS = ("box", "sphere", "cylinder", "cone", "mesh", "plane")
_CHUNK = 2048            # configurations per kernel call in the batch queries
_TESSELLATION = 64       # sides of the polygon standing in for a cylinder or cone in distances
_MESH_CACHE = {}         # (resolved filename, scale) -> _Geometry of a link mesh
_MAX_PAIR_SETS = 64      # pair lists a checker keeps (per layout of bodies and allowed set)
# python-fcl 0.7 leaks about 32 bytes with every fcl.CollisionObject it makes (never given
# back when the object goes): ~11 KB a plan, when every distance, every scene and every
# attach or detach made new ones. So collision objects are made once and reused: primitive
# geometry is shared per (kind, dims), each geometry keeps two scratch objects for distances
# (geometry_distance, placement), and a checker reuses the objects of the bodies it drops.
_GEOMETRIES = {}         # (kind, dims) -> _Geometry of a primitive, at most _MAX_GEOMETRIES
_MAX_GEOMETRIES = 1024
_MAX_SPARE = 16          # spare collision objects a checker keeps per geometry
_SCRATCH_LOCK = threading.Lock()


class CollisionError(ValueError):
    """A shape, object, link or configuration given to the checker cannot be used."""


# --------------------------------------------------------------------------- geometry
class _Geometry:
    """FCL geometry of one shape plus what the broad phase and distances need: the box
    bounding it in its own frame (centre, half sizes), a bounding radius about that
    centre, the vertices of meshes, and (built on first use) the geometry for distances."""

    def __init__(self, kind, fcl_geom, center, half, radius, dims=(), vertices=None, plane=None):
        self.kind, self.fcl, self.dims = kind, fcl_geom, dims
        self.center = np.asarray(center, float)
        self.half = np.asarray(half, float)
        self.radius = float(radius)
        self.vertices = vertices
        self.plane = plane           # (unit normal, offset): solid where n . x <= offset
        self._proxy = None
        self._scratch = {}           # (slot, proxy) -> a collision object for distances

    def scratch(self, slot, t, proxy=False):
        """This geometry's reusable collision object number `slot` (0 or 1: the two sides
        of a pair may be one geometry), of its distance proxy when `proxy`, posed at t.
        Callers hold _SCRATCH_LOCK."""
        key = (slot, proxy)
        obj = self._scratch.get(key)
        if obj is None:
            obj = self._scratch[key] = fcl.CollisionObject(self.proxy if proxy else self.fcl, fcl.Transform())
        obj.setRotation(np.ascontiguousarray(t[:3, :3]))
        obj.setTranslation(np.ascontiguousarray(t[:3, 3]))
        return obj

    @property
    def proxy(self):
        if self._proxy is None:
            self._proxy = _proxy(self.kind, self.dims) if self.kind in ("box", "cylinder", "cone") else self.fcl
        return self._proxy


def _bvh(vertices, triangles):
    model = fcl.BVHModel()
    model.beginModel(len(triangles), len(vertices))
    model.addSubModel(np.asarray(vertices, float), np.asarray(triangles, np.int64))
    model.endModel()
    return model


_PROXIES = {}


def _proxy(kind, dims):
    """The distance proxy of a primitive, built once per (kind, dims): scenes are set anew
    for every plan and their boxes repeat."""
    key = (kind, tuple(float(d) for d in dims))
    if key not in _PROXIES:
        if len(_PROXIES) > 1024:
            _PROXIES.clear()
        _PROXIES[key] = _make_proxy(kind, dims)
    return _PROXIES[key]


def _make_proxy(kind, dims):
    """Triangle mesh standing in for a box (exact) or a cylinder or cone (circumscribed
    64-gon: distances come out at most 0.12 % of the radius short, never long) in
    distances to anything but a sphere: FCL's GJK distance between such primitives can be
    centimetres off when faces are parallel (e.g. 3.16 for two unit boxes 3 apart)."""
    import trimesh
    if kind == "box":
        mesh = trimesh.creation.box(extents=dims)
    else:
        r = dims[0] / math.cos(math.pi / _TESSELLATION)
        if kind == "cylinder":
            mesh = trimesh.creation.cylinder(radius=r, height=dims[1], sections=_TESSELLATION)
        else:
            mesh = trimesh.creation.cone(radius=r, height=dims[1], sections=_TESSELLATION)
            mesh.apply_translation((0.0, 0.0, -dims[1] / 2.0))
    return _bvh(mesh.vertices, mesh.faces)


def _positive(dims, n, kind):
    try:
        vals = tuple(float(d) for d in dims)
    except (TypeError, ValueError):
        raise CollisionError(f"{kind}: dimensions {dims!r} are not numbers") from None
    if len(vals) != n or not all(math.isfinite(v) and v > 0 for v in vals):
        raise CollisionError(f"{kind} needs {n} positive dimension(s), got {dims!r}")
    return vals


def _mesh_geometry(vertices, triangles, label):
    v = np.asarray(vertices, float).reshape(-1, 3)
    t = np.asarray(triangles, np.int64).reshape(-1, 3)
    if len(v) == 0 or len(t) == 0 or t.min() < 0 or t.max() >= len(v) or not np.isfinite(v).all():
        raise CollisionError(f"mesh {label}: needs vertices and triangles indexing them")
    lo, hi = v.min(axis=0), v.max(axis=0)
    center = (lo + hi) / 2.0
    radius = float(np.sqrt(((v - center) ** 2).sum(axis=1)).max())
    return _Geometry("mesh", _bvh(v, t), center, (hi - lo) / 2.0, radius, vertices=v)


def make_geometry(kind, dims):
    """_Geometry of one shape (see the module docstring for kinds and dimensions); one per
    primitive kind and dimensions (shared: geometry is never changed), a new one per mesh."""
    if kind == "mesh":
        return _make_geometry(kind, dims)
    try:
        key = (kind, tuple(float(d) for d in dims))
    except (TypeError, ValueError):
        return _make_geometry(kind, dims)           # raises the error that names the problem
    geometry = _GEOMETRIES.get(key)
    if geometry is None:
        geometry = _make_geometry(kind, dims)
        if len(_GEOMETRIES) >= _MAX_GEOMETRIES:
            _GEOMETRIES.clear()
        _GEOMETRIES[key] = geometry
    return geometry


def _make_geometry(kind, dims):
    if kind == "box":
        x, y, z = _positive(dims, 3, kind)
        half = np.array([x, y, z]) / 2.0
        return _Geometry(kind, fcl.Box(x, y, z), (0, 0, 0), half, np.linalg.norm(half), (x, y, z))
    if kind == "sphere":
        (r,) = _positive(dims, 1, kind)
        return _Geometry(kind, fcl.Sphere(r), (0, 0, 0), (r, r, r), r, (r,))
    if kind in ("cylinder", "cone"):
        r, length = _positive(dims, 2, kind)
        geom = fcl.Cylinder(r, length) if kind == "cylinder" else fcl.Cone(r, length)
        return _Geometry(kind, geom, (0, 0, 0), (r, r, length / 2.0), math.hypot(r, length / 2.0), (r, length))
    if kind == "mesh":
        try:
            vertices, triangles = dims
        except (TypeError, ValueError):
            raise CollisionError("mesh dimensions must be (vertices, triangles)") from None
        return _mesh_geometry(vertices, triangles, "object")
    if kind == "plane":
        try:
            a, b, c, d = (float(v) for v in dims)
        except (TypeError, ValueError):
            raise CollisionError(f"plane needs (a, b, c, d), got {dims!r}") from None
        norm = math.sqrt(a * a + b * b + c * c)
        if not norm > 0 or not math.isfinite(d):
            raise CollisionError(f"plane ({a}, {b}, {c}, {d}) has no normal")
        n, off = np.array([a, b, c]) / norm, -d / norm
        return _Geometry(kind, fcl.Halfspace(n, off), (0, 0, 0), (0, 0, 0), 0.0, (a, b, c, d), plane=(n, off))
    raise CollisionError(f"unknown shape kind '{kind}' (known: {', '.join(KINDS)})")


def _link_shape_geometry(shape):
    """_Geometry of a URDF collision shape; meshes are loaded once per file and scale."""
    if shape.kind != "mesh":
        return make_geometry(shape.kind, shape.dims)
    from ..description.model import resolve_uri
    key = (resolve_uri(shape.filename), tuple(shape.scale))
    if key not in _MESH_CACHE:
        mesh = shape.load_mesh()
        _MESH_CACHE[key] = _mesh_geometry(mesh.vertices, mesh.faces, shape.filename)
    return _MESH_CACHE[key]


def parse_shapes(shapes):
    """[(kind, dims, pose 4x4)] from tuples (kind, dims[, pose]) or description.model.Shape."""
    if isinstance(shapes, Shape) or (isinstance(shapes, tuple) and shapes and isinstance(shapes[0], str)):
        shapes = [shapes]
    out = []
    for s in shapes:
        if isinstance(s, Shape):
            if s.kind == "mesh":
                m = s.load_mesh()
                out.append(("mesh", (m.vertices, m.faces), np.asarray(s.origin, float)))
            else:
                out.append((s.kind, s.dims, np.asarray(s.origin, float)))
            continue
        if not isinstance(s, (tuple, list)) or len(s) not in (2, 3):
            raise CollisionError(f"shape {s!r}: expected (kind, dims[, pose])")
        pose = np.eye(4) if len(s) == 2 or s[2] is None else _pose(s[2])
        out.append((str(s[0]), s[1], pose))
    if not out:
        raise CollisionError("an object needs at least one shape")
    return out


def _pose(pose):
    t = np.asarray(pose, float)
    if t.shape != (4, 4) or not np.isfinite(t).all():
        raise CollisionError(f"a pose must be a finite 4x4 matrix, got shape {t.shape}")
    return t


# ------------------------------------------------------------------------------ bodies
class _Element:
    """One shape of a body: geometry, pose in the body frame, FCL object (and the one
    for distances, made on first use); `world` is the pose of a world object's shape."""

    def __init__(self, geometry, local, obj=None):
        self.geometry, self.local = geometry, np.asarray(local, float)
        self.obj = fcl.CollisionObject(geometry.fcl, fcl.Transform()) if obj is None else obj
        self.world = None
        self._dobj = None

    @property
    def dobj(self):
        if self._dobj is None:
            proxy = self.geometry.proxy
            self._dobj = self.obj if proxy is self.geometry.fcl else fcl.CollisionObject(proxy, fcl.Transform())
        return self._dobj


class _Body:
    """A robot link, an attached object (frame = its link) or a world object."""

    def __init__(self, name, kind, elements, link=None, pose=None, touch=()):
        self.name, self.kind, self.elements = name, kind, elements
        self.link, self.touch = link, frozenset(touch)
        self.pose = np.eye(4) if pose is None else pose


class _Poses:
    """Element poses (N, elements, 3, 4) of a broad phase, with their rotations and
    translations also as contiguous arrays: FCL takes those without a copy, a third
    faster in the narrow phase's thousands of pose updates."""
    __slots__ = ("full", "rot", "trans")

    def __init__(self, full):
        self.full = full
        self.rot = np.ascontiguousarray(full[..., :3])
        self.trans = np.ascontiguousarray(full[..., 3])

    def __getitem__(self, index):
        return self.full[index]


def _set_pose(obj, t):
    obj.setRotation(t[:3, :3])
    obj.setTranslation(t[:3, 3])


def _plane_gap(geometry, t, n, off):
    """Exact signed distance of a convex shape (or a mesh surface) at pose t to the
    half-space n . x <= off."""
    r, c = t[:3, :3], t[:3, :3] @ geometry.center + t[:3, 3]
    kind = geometry.kind
    if kind == "mesh":
        return float((geometry.vertices @ (r.T @ n)).min() + n @ t[:3, 3] - off)
    if kind in ("box", "sphere"):
        if kind == "sphere":
            return float(n @ c - off - geometry.radius)
        return float(n @ c - off - np.abs(r.T @ n) @ geometry.half)
    radius, half_len = geometry.half[0], geometry.half[2]
    nz = float(n @ r[:, 2])
    rim = radius * math.sqrt(max(0.0, 1.0 - nz * nz))
    if kind == "cylinder":
        return float(n @ c - off - abs(nz) * half_len - rim)
    apex = float(n @ c + nz * half_len)
    return float(min(apex, n @ c - nz * half_len - rim) - off)


def geometry_distance(ga, ta, gb, tb):
    """Distance (0 when touching or overlapping) between two make_geometry() shapes at
    poses ta and tb. Safe where plain fcl.distance is not: planes (FCL crashes on
    half-space distances) and parallel box faces (FCL's GJK is centimetres off)."""
    if ga.plane is not None and gb.plane is not None:
        raise CollisionError("no distance between two planes")
    if gb.plane is not None or ga.plane is not None:
        shape, t, plane, tp = (ga, ta, gb, tb) if gb.plane is not None else (gb, tb, ga, ta)
        n = tp[:3, :3] @ plane.plane[0]
        return max(0.0, _plane_gap(shape, t, n, plane.plane[1] + n @ tp[:3, 3]))
    with _SCRATCH_LOCK:
        if fcl.collide(ga.scratch(0, ta), gb.scratch(1, tb), fcl.CollisionRequest()):
            return 0.0
        proxy = "sphere" not in (ga.kind, gb.kind)
        oa, ob = ga.scratch(0, ta, proxy), gb.scratch(1, tb, proxy)
        return max(0.0, float(fcl.distance(oa, ob, fcl.DistanceRequest())))


class _Tables:
    """Arrays for the kernel, rebuilt when objects, attachments or allowed pairs change."""


class _PairSet:
    """Element pairs to test (a robot element first, kernel kind), their padding and the
    body pair each belongs to; as arrays for the kernel and lists for the Python loop."""


# ----------------------------------------------------------------------------- checker
class CollisionChecker:
    """Self- and world-collision checks of one RobotModel.

    disabled_pairs: pairs of names (links or objects) that never count as colliding, as
    tuples, frozensets or objects with .link1/.link2 (SRDF disabled_collisions). Links
    without collision geometry take no part. padding: see the module docstring."""

    def __init__(self, model, disabled_pairs=(), padding=0.0):
        self.model = model
        self.joint_names = list(model.joint_names)
        self._col = {n: i for i, n in enumerate(self.joint_names)}
        self._allowed = set()
        for p in disabled_pairs:
            a, b = (p.link1, p.link2) if hasattr(p, "link1") else tuple(p)
            self._allowed.add(frozenset((a, b)))
        self._padding = float(padding)
        self._build_kinematics()
        self._links = []
        for name in model.link_order:
            link = model.links[name]
            if link.collisions:
                elements = [_Element(_link_shape_geometry(s), s.origin) for s in link.collisions]
                self._links.append(_Body(name, "link", elements, link=name))
        self.collision_links = [b.name for b in self._links]
        self._world = {}          # id -> _Body
        self._attached = {}       # id -> _Body
        self._tables = None
        self._checks = {}         # (layout, allowed pairs, padding) -> element pairs, recent last
        self._spare = {}          # _Geometry -> collision objects of dropped bodies (see _MAX_SPARE)
        self._request = fcl.CollisionRequest()
        self._distance_request = fcl.DistanceRequest()

    # kinematics -------------------------------------------------------------------
    def _build_kinematics(self):
        """Moving frames: root, then the child of each movable joint (fixed joints folded)."""
        self._frame_of, self._jpre, self._jaxis, self._jint, self._jmo = joint_tables(self.model)

    def _link_frame(self, link):
        """(frame index, fixed transform frame -> link) of a link."""
        if link not in self.model.links:
            raise CollisionError(f"unknown link '{link}'")
        moving, offset = self.model.rigidly_attached(link)
        return self._frame_of[moving], offset

    def link_poses(self, q, links):
        """Poses of the given links at q (dict link -> 4x4), by this checker's kinematics."""
        qs = self._configs(q, single=True)
        frames = np.empty((len(self._jpre) + 1, 3, 4))
        moving_frames(qs[0], self._jpre, self._jaxis, self._jint, self._jmo, frames, np.empty((3, 4)))
        out = {}
        for link in links:
            f, off = self._link_frame(link)
            t = np.eye(4)
            t[:3] = frames[f]
            out[link] = t @ off
        return out

    # configurations ------------------------------------------------------------------
    def _configs(self, q, single=False, joint_names=None):
        """(N, len(joint_names)) float array from an array (model.joint_names order, or
        the columns named by joint_names, the rest 0) or a dict name -> value."""
        if isinstance(q, dict):
            row = np.zeros(len(self.joint_names))
            for name, v in q.items():
                if name not in self._col:
                    raise CollisionError(f"unknown joint '{name}'")
                row[self._col[name]] = v
            qs = row[None]
        else:
            qs = np.asarray(q, float)
            if single:
                if qs.ndim != 1:
                    raise CollisionError(f"a configuration is a 1-D array, got shape {qs.shape}")
                qs = qs[None]
            elif qs.ndim != 2:
                raise CollisionError(f"configurations are an (N, joints) array, got shape {qs.shape}")
            if joint_names is not None:
                full = np.zeros((len(qs), len(self.joint_names)))
                if qs.shape[1] != len(joint_names):
                    raise CollisionError(f"{len(joint_names)} joint names but {qs.shape[1]} columns")
                for i, name in enumerate(joint_names):
                    if name not in self._col:
                        raise CollisionError(f"unknown joint '{name}'")
                    full[:, self._col[name]] = qs[:, i]
                qs = full
            elif qs.shape[1] != len(self.joint_names):
                raise CollisionError(f"expected {len(self.joint_names)} joint values "
                                     f"({', '.join(self.joint_names)}), got {qs.shape[1]}")
        if not np.isfinite(qs).all():
            raise CollisionError("joint values must be finite")
        return np.ascontiguousarray(qs)

    # allowed collisions -----------------------------------------------------------------
    def allow(self, a, b, allowed=True):
        """Let the pair (links or object ids) collide freely, or check it again."""
        key = frozenset((a, b))
        if allowed:
            self._allowed.add(key)
        else:
            self._allowed.discard(key)
        if self._tables is not None:              # geometry unchanged: only the pair list,
            self._tables.check = None             # found again (or cached) when next used

    def is_allowed(self, a, b):
        return frozenset((a, b)) in self._allowed

    @property
    def padding(self):
        return self._padding

    @padding.setter
    def padding(self, value):
        self._padding = float(value)
        self._tables = None

    # world objects ------------------------------------------------------------------------
    def _elements(self, shapes, allow_planes=True):
        elements = []
        for kind, dims, pose in parse_shapes(shapes):
            if kind == "plane" and not allow_planes:
                raise CollisionError("a plane cannot be attached to the robot")
            elements.append(self._element(make_geometry(kind, dims), pose))
        return elements

    def _element(self, geometry, local):
        """An element with a collision object of a dropped body when one is spare."""
        spare = self._spare.get(geometry)
        return _Element(geometry, local, spare.pop() if spare else None)

    def _drop(self, body):
        """Keep the collision objects of a body that is gone for the next elements."""
        if body is None:
            return
        if len(self._spare) > _MAX_GEOMETRIES:
            self._spare.clear()
        for el in body.elements:
            spare = self._spare.setdefault(el.geometry, [])
            if len(spare) < _MAX_SPARE:
                spare.append(el.obj)

    def _check_new_id(self, oid):
        if not isinstance(oid, str) or not oid:
            raise CollisionError(f"object ids are non-empty strings, got {oid!r}")
        if oid in self.model.links:
            raise CollisionError(f"object id '{oid}' is the name of a robot link")

    def set_object(self, oid, shapes, pose=None):
        """Add or replace world object `oid` (an attached object of that id is dropped)."""
        self._check_new_id(oid)
        body = _Body(oid, "world", self._elements(shapes), pose=np.eye(4) if pose is None else _pose(pose))
        self._drop(self._attached.pop(oid, None))
        self._drop(self._world.get(oid))
        self._world[oid] = body
        self._place(body)
        self._tables = None

    def add_box(self, oid, size, pose=None):
        """Shorthand: world object `oid` = one box of `size` at `pose`."""
        self.set_object(oid, [("box", size, np.eye(4))], pose)

    def _place(self, body):
        for el in body.elements:
            el.world = body.pose @ el.local
            _set_pose(el.obj, el.world)

    def move_object(self, oid, pose):
        """New pose of world object `oid` (its shapes keep their poses relative to it)."""
        body = self._world_body(oid)
        body.pose = _pose(pose)
        self._place(body)
        tb = self._tables
        if tb is None:
            return
        bi = next(i for i, b in enumerate(tb.bodies) if b is body)    # pairs stay, poses change
        for e, owner in enumerate(tb.owner):
            if owner == bi:
                row = e - tb.n_robot
                tb.world_box[row], tb.el_plane[row] = self._world_rows(tb.elements[e], body.pose)

    def object_pose(self, oid):
        return self._world_body(oid).pose.copy()

    def _world_body(self, oid):
        if oid not in self._world:
            raise CollisionError(f"no world object '{oid}'")
        return self._world[oid]

    def remove_object(self, oid):
        """Remove a world or an attached object."""
        body = self._world.pop(oid, None) or self._attached.pop(oid, None)
        if body is None:
            raise CollisionError(f"no object '{oid}'")
        self._drop(body)
        self._tables = None

    def clear_objects(self):
        """Remove every world and attached object."""
        for body in [*self._world.values(), *self._attached.values()]:
            self._drop(body)
        self._world.clear()
        self._attached.clear()
        self._tables = None

    @property
    def objects(self):
        return sorted(self._world)

    @property
    def attached_objects(self):
        return sorted(self._attached)

    # attached objects ---------------------------------------------------------------------
    def attach(self, oid, link, shapes=None, touch_links=(), q=None):
        """Attach object `oid` to `link`: shapes with poses in the link frame, or (shapes
        None) the world object `oid` taken from the world at configuration q, keeping its
        pose relative to the link. It never collides with `link` or `touch_links`."""
        self._link_frame(link)
        for t in touch_links:
            if t not in self.model.links:
                raise CollisionError(f"touch link '{t}' is not a robot link")
        if shapes is None:
            body = self._world_body(oid)
            if q is None:
                raise CollisionError(f"attaching world object '{oid}' needs the configuration q")
            if any(el.geometry.kind == "plane" for el in body.elements):
                raise CollisionError("a plane cannot be attached to the robot")
            to_link = np.linalg.inv(self.link_poses(q, [link])[link]) @ body.pose
            elements = [self._element(el.geometry, to_link @ el.local) for el in body.elements]
        else:
            self._check_new_id(oid)
            elements = self._elements(shapes, allow_planes=False)
        self._drop(self._world.pop(oid, None))
        self._drop(self._attached.get(oid))
        self._attached[oid] = _Body(oid, "attached", elements, link=link, touch=touch_links)
        self._tables = None

    def detach(self, oid, q):
        """Put attached object `oid` back into the world at its pose at configuration q
        (MoveIt's semantics; remove_object drops it instead). Returns that pose."""
        if oid not in self._attached:
            raise CollisionError(f"no attached object '{oid}'")
        body = self._attached.pop(oid)
        pose = self.link_poses(q, [body.link])[body.link]
        world = _Body(oid, "world", [self._element(el.geometry, el.local) for el in body.elements], pose=pose)
        self._drop(body)
        self._world[oid] = world
        self._place(world)
        self._tables = None
        return pose.copy()

    # tables ---------------------------------------------------------------------------------
    def _robot_bodies(self):
        return self._links + [self._attached[k] for k in sorted(self._attached)]

    def _build(self):
        """Element arrays for the kernel and the pair list of the allowed-collision rules."""
        tb = _Tables()
        robot, world = self._robot_bodies(), [self._world[k] for k in sorted(self._world)]
        tb.bodies = robot + world
        tb.elements, tb.owner = [], []
        frame, local, center, half, radius = [], [], [], [], []
        for bi, body in enumerate(robot):
            f, off = self._link_frame(body.link)
            for el in body.elements:
                tb.elements.append(el)
                tb.owner.append(bi)
                frame.append(f)
                local.append((off @ el.local)[:3])
        tb.n_robot = len(tb.elements)
        world_box, plane = [], []
        for bi, body in enumerate(world, start=len(robot)):
            for el in body.elements:
                tb.elements.append(el)
                tb.owner.append(bi)
                box, pl = self._world_rows(el, body.pose)
                world_box.append(box)
                plane.append(pl)
        for el in tb.elements:
            center.append(el.geometry.center)
            half.append(el.geometry.half)
            radius.append(el.geometry.radius)
        tb.el_cylinder = np.array([el.geometry.kind == "cylinder" for el in tb.elements], np.int64)
        tb.el_frame = np.array(frame, np.int64)
        tb.el_local = np.array(local, float).reshape(-1, 3, 4)
        tb.el_center = np.array(center, float).reshape(-1, 3)
        tb.el_half = np.array(half, float).reshape(-1, 3)
        tb.el_radius = np.array(radius, float)
        tb.world_box = np.array(world_box, float).reshape(-1, 3, 4)
        tb.el_plane = np.array(plane, float).reshape(-1, 5)
        # what the pair lists depend on: per body its name, kind, link, touch links and
        # which of its elements are planes (the planner attaches and detaches the same
        # object over and over, and every time the same layouts come back)
        tb.layout = tuple((b.name, b.kind, b.link, b.touch,
                           tuple(el.geometry.plane is not None for el in b.elements)) for b in tb.bodies)
        tb.check = self._check_pairs(tb)
        self._tables = tb
        return tb

    def _check_pairs(self, tb):
        """The element pairs the allowed-collision rules check, kept per layout of bodies and
        set of rules (the planner switches between a few: hand open, holding, releasing),
        at most _MAX_PAIR_SETS of them (the least recently used goes first)."""
        key = (tb.layout, frozenset(self._allowed), self._padding)
        ps = self._checks.pop(key, None)
        if ps is None:
            ps = self._pairs(tb, self._checked_body_pairs(tb))
            if len(self._checks) >= _MAX_PAIR_SETS:
                del self._checks[next(iter(self._checks))]
        self._checks[key] = ps
        return ps

    @staticmethod
    def _world_rows(el, body_pose):
        """The kernel's rows of a world element: its bounding box frame (3x4) and plane."""
        t = body_pose @ el.local
        g = el.geometry
        box = t.copy()
        box[:3, 3] = t[:3, :3] @ g.center + t[:3, 3]
        if g.plane is not None:
            n = t[:3, :3] @ g.plane[0]
            return box[:3], (n[0], n[1], n[2], 1.0, g.plane[1] + n @ t[:3, 3])
        return box[:3], (0.0, 0.0, 0.0, 0.0, 0.0)

    def _checked_body_pairs(self, tb):
        """Body index pairs the rules check: robot-world always, robot-robot unless the
        pair is allowed, an object is on its own link or touch links, or it is one body."""
        out = []
        n_robot_bodies = len(self._robot_bodies())
        for i in range(n_robot_bodies):
            a = tb.bodies[i]
            for j in range(i + 1, len(tb.bodies)):
                b = tb.bodies[j]
                if frozenset((a.name, b.name)) in self._allowed:
                    continue
                if j < n_robot_bodies and not self._may_touch(a, b):
                    continue
                out.append((i, j))
        return out

    @staticmethod
    def _may_touch(a, b):
        for x, y in ((a, b), (b, a)):
            if x.kind == "attached" and y.kind == "link" and (y.name == x.link or y.name in x.touch):
                return False
        return True

    def _pairs(self, tb, body_pairs):
        """Element pairs of the body pairs, the robot element first; with the pair's
        padding and which body pair (column) it belongs to."""
        by_body = {}
        for e, bi in enumerate(tb.owner):
            by_body.setdefault(bi, []).append(e)
        pairs, pad, col = [], [], []
        for k, (i, j) in enumerate(body_pairs):
            world = tb.bodies[j].kind == "world" or tb.bodies[i].kind == "world"
            for ea in by_body.get(i, ()):
                for eb in by_body.get(j, ()):
                    a, b = (ea, eb) if ea < tb.n_robot else (eb, ea)
                    kind = 0 if b < tb.n_robot else (2 if tb.el_plane[b - tb.n_robot, 3] else 1)
                    pairs.append((a, b, kind))
                    pad.append(self._padding if world else 0.0)
                    col.append(k)
        ps = _PairSet()
        ps.body_pairs = body_pairs
        ps.pairs = np.array(pairs, np.int64).reshape(-1, 3)
        ps.pad = np.array(pad, float)
        ps.col = np.array(col, np.int64)
        ps.a, ps.b = ps.pairs[:, 0].tolist(), ps.pairs[:, 1].tolist()
        ps.padl, ps.coll = ps.pad.tolist(), ps.col.tolist()
        return ps

    def _table(self):
        tb = self._tables if self._tables is not None else self._build()
        if tb.check is None:
            tb.check = self._check_pairs(tb)
        return tb

    # core --------------------------------------------------------------------------------
    def _broad(self, tb, qs, ps):
        n = len(qs)
        poses = np.empty((n, tb.n_robot, 3, 4))
        flags = np.empty((n, len(ps.pairs)), np.bool_)
        if len(ps.pairs) or tb.n_robot:
            broad_phase(qs, self._jpre, self._jaxis, self._jint, self._jmo, tb.el_frame, tb.el_local,
                        tb.el_center, tb.el_half, tb.el_radius, tb.el_plane, tb.el_cylinder, tb.world_box,
                        ps.pairs, ps.pad, poses, flags)
        return _Poses(poses), flags

    def _touching(self, tb, poses, n, a, b, pad):
        """FCL narrow phase of element pair (a, b) at configuration n; with padding, a
        pair closer than pad also counts."""
        ea, eb = tb.elements[a], tb.elements[b]
        ea.obj.setRotation(poses.rot[n, a])
        ea.obj.setTranslation(poses.trans[n, a])
        if b < tb.n_robot:
            eb.obj.setRotation(poses.rot[n, b])
            eb.obj.setTranslation(poses.trans[n, b])
        if fcl.collide(ea.obj, eb.obj, self._request):
            return True
        if pad > 0.0:
            return self._gap(tb, poses, n, a, b) < pad
        return False

    def _gap(self, tb, poses, n, a, b):
        """Distance between elements a and b (0 when they touch) at configuration n."""
        ea, eb = tb.elements[a], tb.elements[b]
        ta = np.eye(4)
        ta[:3] = poses[n, a]
        if eb.geometry.plane is not None:
            w = tb.el_plane[b - tb.n_robot]
            return max(0.0, _plane_gap(ea.geometry, ta, w[:3], w[4]))
        _set_pose(ea.obj, ta)
        if b < tb.n_robot:
            _set_pose(eb.obj, poses[n, b])
        if fcl.collide(ea.obj, eb.obj, self._request):
            return 0.0
        if ea.geometry.kind == "sphere" or eb.geometry.kind == "sphere":
            oa, ob = ea.obj, eb.obj            # FCL's sphere distances are exact
        else:
            oa, ob = ea.dobj, eb.dobj
            _set_pose(oa, ta)
            _set_pose(ob, poses[n, b] if b < tb.n_robot else eb.world)
        return max(0.0, float(fcl.distance(oa, ob, self._distance_request)))

    def _evaluate(self, qs, ps, per_pair):
        """(N,) any-collision flags, or (N, body pairs) flags with per_pair."""
        tb = self._table()
        out = np.zeros((len(qs), len(ps.body_pairs)) if per_pair else len(qs), bool)
        for start in range(0, len(qs), _CHUNK):
            chunk = qs[start:start + _CHUNK]
            poses, flags = self._broad(tb, chunk, ps)
            cand_n, cand_p = np.nonzero(flags)
            if not len(cand_n):
                continue
            hit = out[start:start + len(chunk)]
            a_of, b_of, pad_of, col_of = ps.a, ps.b, ps.padl, ps.coll
            touching = self._touching
            if per_pair:
                for n, p in zip(cand_n.tolist(), cand_p.tolist()):
                    c = col_of[p]
                    if not hit[n, c] and touching(tb, poses, n, a_of[p], b_of[p], pad_of[p]):
                        hit[n, c] = True
            else:
                for n, p in zip(cand_n.tolist(), cand_p.tolist()):
                    if not hit[n] and touching(tb, poses, n, a_of[p], b_of[p], pad_of[p]):
                        hit[n] = True
        return out

    # queries -----------------------------------------------------------------------------
    def in_collision(self, q):
        """True when configuration q (array over joint_names, or dict name -> value)
        collides with itself or the world (allowed pairs and padding applied)."""
        tb = self._table()
        qs = self._configs(q, single=True)
        ps = tb.check
        poses, flags = self._broad(tb, qs, ps)
        row = flags[0]
        if not row.any():
            return False
        for p in np.flatnonzero(row).tolist():
            if self._touching(tb, poses, 0, ps.a[p], ps.b[p], ps.padl[p]):
                return True
        return False

    def in_collision_batch(self, qs, joint_names=None):
        """(N,) bool for an (N, joints) array (columns joint_names, default all joints)."""
        qs = self._configs(qs, joint_names=joint_names)
        return self._evaluate(qs, self._table().check, per_pair=False)

    def contacts(self, q):
        """Colliding (name_a, name_b) pairs at configuration q, the robot side first."""
        tb = self._table()
        hit = self._evaluate(self._configs(q, single=True), tb.check, per_pair=True)[0]
        return [(tb.bodies[i].name, tb.bodies[j].name)
                for (i, j), h in zip(tb.check.body_pairs, hit) if h]

    def pair_collisions_batch(self, qs, pairs, joint_names=None):
        """(N, len(pairs)) bool: whether each named pair (links or objects) collides in
        each configuration, ignoring the allowed pairs (for computing them). No padding."""
        tb = self._table()
        index = {b.name: i for i, b in enumerate(tb.bodies)}
        body_pairs = []
        for a, b in pairs:
            for name in (a, b):
                if name not in index:
                    raise CollisionError(f"'{name}' is neither a link with geometry nor an object")
            i, j = sorted((index[a], index[b]))
            if i == j or tb.bodies[i].kind == "world":
                raise CollisionError(f"pair ({a}, {b}) needs a robot body and another body")
            body_pairs.append((i, j))
        saved, self._padding = self._padding, 0.0
        try:
            ps = self._pairs(tb, body_pairs)
        finally:
            self._padding = saved
        return self._evaluate(self._configs(qs, joint_names=joint_names), ps, per_pair=True)

    def min_distance(self, q, self_collision=False):
        """(distance, (name_a, name_b)) of the closest robot-world pair at q, minus the
        padding; with self_collision also the checked robot-robot pairs (unpadded).
        0 (or -padding) when in contact; (inf, None) when nothing is checked."""
        tb = self._table()
        ps = tb.check
        qs = self._configs(q, single=True)
        poses, _ = self._broad(tb, qs, ps)
        n_robot = tb.n_robot
        centers = np.einsum("eij,ej->ei", poses[0, :, :, :3], tb.el_center[:n_robot]) + poses[0, :, :, 3]
        lower = []
        for p, (a, b) in enumerate(zip(ps.a, ps.b)):
            world = b >= n_robot
            if not world and not self_collision:
                continue
            if world and tb.el_plane[b - n_robot, 3] != 0.0:
                bound = -np.inf
            else:
                cb = centers[b] if not world else tb.world_box[b - n_robot, :, 3]
                bound = float(np.linalg.norm(centers[a] - cb)) - tb.el_radius[a] - tb.el_radius[b]
            lower.append((bound - ps.padl[p], p))
        best, best_pair = math.inf, None
        for bound, p in sorted(lower):
            if bound >= best:
                break
            d = self._gap(tb, poses, 0, ps.a[p], ps.b[p]) - ps.padl[p]
            if d < best:
                best, best_pair = d, p
        if best_pair is None:
            return math.inf, None
        i, j = ps.body_pairs[ps.coll[best_pair]]
        return best, (tb.bodies[i].name, tb.bodies[j].name)
