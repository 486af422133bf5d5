"""Robot model from URDF or xacro: links with their geometry, joints with limits, the tree,
kinematic chains with fixed joints folded, and forward kinematics for every link (single
configuration or N at once)."""
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..transforms import axis_rotation, axis_rotations, make_transform

MOVABLE = ("revolute", "continuous", "prismatic")
_MESHES = {}                # (path, scale, mtime) -> trimesh.Trimesh as read


class RobotModelError(ValueError):
    """The description cannot be used: says which link, joint or file is wrong."""


@dataclass(frozen=True)
class Shape:
    """One visual or collision element: kind is box, cylinder, sphere or mesh."""
    kind: str
    dims: tuple = ()            # box (x, y, z); cylinder (radius, length); sphere (radius,)
    filename: str = ""          # mesh URI as written in the URDF
    scale: tuple = (1.0, 1.0, 1.0)
    origin: np.ndarray = field(default_factory=lambda: np.eye(4), compare=False)
    rgba: tuple = ()

    def load_mesh(self):
        """The mesh as a trimesh.Trimesh, scaled, in the shape's own frame (a copy of the
        one read per file, scale and modification time: the checker and the cell generator
        both need the meshes)."""
        import trimesh
        path = resolve_uri(self.filename)
        try:
            key = (path, tuple(self.scale), os.stat(path).st_mtime_ns)
        except OSError as exc:
            raise RobotModelError(f"mesh {self.filename}: cannot read {path}: {exc.strerror}") from None
        if key not in _MESHES:
            if len(_MESHES) > 256:
                _MESHES.clear()
            mesh = trimesh.load(path, force="mesh")
            mesh.apply_scale(self.scale)
            _MESHES[key] = mesh
        return _MESHES[key].copy()


@dataclass
class Link:
    name: str
    collisions: list = field(default_factory=list)
    visuals: list = field(default_factory=list)


@dataclass
class Joint:
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray
    axis: np.ndarray
    lower: float = -np.inf
    upper: float = np.inf
    velocity: float = np.inf
    effort: float = 0.0
    mimic: tuple = None         # (joint, multiplier, offset)

    @property
    def movable(self):
        return self.type in MOVABLE

    def motion(self, q):
        """Transform of the child relative to the joint frame at position q."""
        t = np.eye(4)
        if self.type in ("revolute", "continuous"):
            t[:3, :3] = axis_rotation(self.axis, q)
        elif self.type == "prismatic":
            t[:3, 3] = self.axis * q
        return t


_ROSPACK = {}


def rospack():
    """A rospkg.RosPack for the current ROS_PACKAGE_PATH (one per value of it: each new
    RosPack crawls the whole path again, 25 ms per mesh URI of a support package)."""
    import rospkg
    key = os.environ.get("ROS_PACKAGE_PATH", "")
    if key not in _ROSPACK:
        _ROSPACK.clear()
        _ROSPACK[key] = rospkg.RosPack()
    return _ROSPACK[key]


def resolve_uri(uri):
    """package://pkg/path (through ROS_PACKAGE_PATH), file:///path, or a plain path."""
    if uri.startswith("package://"):
        import rospkg
        pkg, _, rel = uri[len("package://"):].partition("/")
        try:
            root = rospack().get_path(pkg)
        except rospkg.ResourceNotFound as exc:
            raise RobotModelError(f"mesh {uri}: package '{pkg}' is not on ROS_PACKAGE_PATH") from exc
        return os.path.join(root, rel)
    if uri.startswith("file://"):
        return uri[len("file://"):]
    return uri


def expand_xacro(path, **args):
    """Expand a xacro file with the ROS 1 xacro ($(find) through ROS_PACKAGE_PATH), with the
    xacro 1.14 features current support packages use (`xacro.load_yaml`, `xacro.arg`,
    `math.`, `!degrees` ...) supplied to the pinned 1.13.3 by `xacro_compat`; a failure is a
    RobotModelError of one line naming the file and the fix."""
    from . import xacro_compat
    try:
        return xacro_compat.expand(path, args)
    except xacro_compat.XacroError as exc:
        raise RobotModelError(str(exc)) from None


def _shape(geometry, origin, rgba=()):
    from urdf_parser_py import urdf as u
    t = make_transform(origin.xyz, origin.rpy) if origin is not None else np.eye(4)
    if isinstance(geometry, u.Box):
        return Shape("box", tuple(geometry.size), origin=t, rgba=rgba)
    if isinstance(geometry, u.Cylinder):
        return Shape("cylinder", (geometry.radius, geometry.length), origin=t, rgba=rgba)
    if isinstance(geometry, u.Sphere):
        return Shape("sphere", (geometry.radius,), origin=t, rgba=rgba)
    if isinstance(geometry, u.Mesh):
        scale = tuple(geometry.scale) if geometry.scale else (1.0, 1.0, 1.0)
        return Shape("mesh", filename=geometry.filename, scale=scale, origin=t, rgba=rgba)
    raise RobotModelError(f"unsupported geometry {type(geometry).__name__}")


class RobotModel:
    """The kinematic tree of one robot description."""

    def __init__(self, name, links, joints):
        self.name = name
        self.links = {l.name: l for l in links}
        self.joints = {j.name: j for j in joints}
        self._parent_joint = {}
        self._children = {name: [] for name in self.links}
        for j in joints:
            for end in (j.parent, j.child):
                if end not in self.links:
                    raise RobotModelError(f"joint '{j.name}' refers to unknown link '{end}'")
            if j.child in self._parent_joint:
                raise RobotModelError(f"link '{j.child}' has two parent joints")
            self._parent_joint[j.child] = j
            self._children[j.parent].append(j)
        roots = [l for l in self.links if l not in self._parent_joint]
        if len(roots) != 1:
            raise RobotModelError(f"the description must have one root link, found {roots}")
        self.root = roots[0]
        self.link_order = self._topological_links()
        self.joint_names = [self._parent_joint[l].name for l in self.link_order[1:]
                            if self._parent_joint[l].movable]

    # construction ---------------------------------------------------------------
    @classmethod
    def from_xml(cls, xml):
        from urdf_parser_py import urdf as u
        from urdf_parser_py.xml_reflection import core
        saved, core.on_error = core.on_error, (lambda *_: None)   # unknown tags are fine
        try:
            robot = u.URDF.from_xml_string(xml)
        except Exception as exc:  # the parser raises many types for bad XML
            raise RobotModelError(f"cannot parse the robot description: {exc}") from exc
        finally:
            core.on_error = saved
        materials = {m.name: tuple(m.color.rgba) for m in robot.materials if m.color is not None}
        links = []
        for l in robot.links:
            link = Link(l.name)
            for c in l.collisions:
                link.collisions.append(_shape(c.geometry, c.origin))
            for v in l.visuals:
                rgba = ()
                if v.material is not None:
                    if v.material.color is not None:
                        rgba = tuple(v.material.color.rgba)
                    else:
                        rgba = materials.get(v.material.name, ())
                link.visuals.append(_shape(v.geometry, v.origin, rgba))
            links.append(link)
        joints = []
        for j in robot.joints:
            if j.type not in MOVABLE + ("fixed",):
                raise RobotModelError(f"joint '{j.name}': type '{j.type}' is not supported")
            origin = make_transform(j.origin.xyz, j.origin.rpy) if j.origin is not None else np.eye(4)
            axis = np.array(j.axis if j.axis is not None else (1.0, 0.0, 0.0), dtype=float)
            if j.type != "fixed":
                n = np.linalg.norm(axis)
                if not n > 0:
                    raise RobotModelError(f"joint '{j.name}': zero axis")
                axis = axis / n
            lower, upper, vel, eff = -np.inf, np.inf, np.inf, 0.0
            if j.limit is not None:
                vel, eff = float(j.limit.velocity), float(j.limit.effort or 0.0)
                if j.type != "continuous":
                    lower, upper = float(j.limit.lower or 0.0), float(j.limit.upper or 0.0)
            mimic = None
            if j.mimic is not None:
                mimic = (j.mimic.joint, float(j.mimic.multiplier if j.mimic.multiplier is not None else 1.0),
                         float(j.mimic.offset or 0.0))
            joints.append(Joint(j.name, j.type, j.parent, j.child, origin, axis, lower, upper,
                                vel, eff, mimic))
        return cls(robot.name, links, joints)

    @classmethod
    def from_file(cls, path, **xacro_args):
        """A .urdf, or a .xacro (or .urdf.xacro) expanded with the given xacro arguments."""
        path = Path(path)
        if path.suffix == ".xacro" or xacro_args:
            return cls.from_xml(expand_xacro(path, **xacro_args))
        try:
            text = path.read_text()
        except OSError as exc:
            raise RobotModelError(f"{path}: {exc.strerror or exc}") from None
        return cls.from_xml(text)

    def _topological_links(self):
        order, stack = [], [self.root]
        while stack:
            link = stack.pop()
            order.append(link)
            stack.extend(j.child for j in reversed(self._children[link]))
        return order

    # structure --------------------------------------------------------------------
    def parent_joint(self, link):
        return self._parent_joint.get(link)

    def child_joints(self, link):
        return list(self._children[link])

    def path_joints(self, base, tip):
        """Joints from base down to tip (tip must be a descendant of base)."""
        for name in (base, tip):
            if name not in self.links:
                raise RobotModelError(f"unknown link '{name}'")
        path, link = [], tip
        while link != base:
            j = self._parent_joint.get(link)
            if j is None:
                raise RobotModelError(f"link '{tip}' is not below link '{base}'")
            path.append(j)
            link = j.parent
        return path[::-1]

    def chain(self, base, tip):
        return KinematicChain(self.path_joints(base, tip), base, tip)

    def rigidly_attached(self, link):
        """The nearest ancestor-or-self link that a movable joint moves, and the fixed
        transform from it to `link` (fixed-joint folding upwards)."""
        t = np.eye(4)
        while True:
            j = self._parent_joint.get(link)
            if j is None or j.movable:
                return link, t
            t = j.origin @ t
            link = j.parent

    def limits(self, names=None):
        names = self.joint_names if names is None else names
        lo = np.array([self.joints[n].lower for n in names])
        hi = np.array([self.joints[n].upper for n in names])
        return lo, hi

    # kinematics ---------------------------------------------------------------------
    def _joint_value(self, joint, positions):
        if joint.mimic is not None:
            src, mult, off = joint.mimic
            return mult * positions.get(src, 0.0) + off
        return positions.get(joint.name, 0.0)

    def link_transforms(self, positions=None):
        """Pose of every link in the root frame; `positions` maps joint name -> value
        (joints not given are at 0; mimic joints follow their source)."""
        positions = positions or {}
        out = {self.root: np.eye(4)}
        for link in self.link_order[1:]:
            j = self._parent_joint[link]
            t = out[j.parent] @ j.origin
            if j.movable:
                t = t @ j.motion(self._joint_value(j, positions))
            out[link] = t
        return out

    def link_transforms_batch(self, names, q):
        """Like link_transforms for N configurations: q is (N, len(names)) -> link: (N,4,4)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n = q.shape[0]
        col = {name: i for i, name in enumerate(names)}
        out = {self.root: np.broadcast_to(np.eye(4), (n, 4, 4)).copy()}
        for link in self.link_order[1:]:
            j = self._parent_joint[link]
            t = out[j.parent] @ j.origin
            if j.movable:
                if j.mimic is not None:
                    src, mult, off = j.mimic
                    vals = mult * q[:, col[src]] + off if src in col else np.full(n, off)
                else:
                    vals = q[:, col[j.name]] if j.name in col else np.zeros(n)
                m = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
                if j.type == "prismatic":
                    m[:, :3, 3] = vals[:, None] * j.axis
                else:
                    m[:, :3, :3] = axis_rotations(j.axis, vals)
                t = t @ m
            out[link] = t
        return out


class KinematicChain:
    """Serial chain base -> tip with fixed joints folded into the movable ones:
    T(q) = P_0 M_0(q_0) P_1 M_1(q_1) ... P_{n-1} M_{n-1}(q_{n-1}) P_n."""

    def __init__(self, joints, base, tip):
        self.base, self.tip = base, tip
        self.joints = [j for j in joints if j.movable]
        self.joint_names = [j.name for j in self.joints]
        self.types = [j.type for j in self.joints]
        self.axes = [j.axis.copy() for j in self.joints]
        self.lower = np.array([j.lower for j in self.joints])
        self.upper = np.array([j.upper for j in self.joints])
        self.velocity = np.array([j.velocity for j in self.joints])
        self.pre = []
        t = np.eye(4)
        for j in joints:
            t = t @ j.origin
            if j.movable:
                self.pre.append(t)
                t = np.eye(4)
        self.post = t

    @property
    def dof(self):
        return len(self.joints)

    def fk(self, q):
        t = np.eye(4)
        for pre, joint, qi in zip(self.pre, self.joints, q):
            t = t @ pre @ joint.motion(qi)
        return t @ self.post

    def fk_batch(self, q):
        """(N, dof) -> (N, 4, 4)."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        n = q.shape[0]
        t = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
        for i, (pre, joint) in enumerate(zip(self.pre, self.joints)):
            t = t @ pre
            if joint.type == "prismatic":
                t[:, :3, 3] += (t[:, :3, :3] @ joint.axis) * q[:, i:i + 1]
            else:
                t[:, :3, :3] = t[:, :3, :3] @ axis_rotations(joint.axis, q[:, i])
        return t @ self.post

    def zero_screws(self):
        """Axis direction and a point on it for every joint at q = 0, in the base frame
        (the product-of-exponentials description of the chain), and the tip pose at 0."""
        dirs, points, t = [], [], np.eye(4)
        for pre in self.pre:
            t = t @ pre
            dirs.append(t[:3, :3] @ self.axes[len(dirs)])
            points.append(t[:3, 3].copy())
        return np.array(dirs), np.array(points), t @ self.post

    def within_limits(self, q, tol=1e-9):
        q = np.asarray(q)
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))
