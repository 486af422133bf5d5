"""The MuJoCo model of a cell and its scene, as MJCF generated in code.

The robot (a RobotModel) becomes a tree of bodies with the URDF's joint origins: revolute
and continuous joints as hinges, prismatic joints (the gripper fingers) as slides, within
the URDF's limits. Each movable joint has a position servo (MuJoCo `position` actuator,
stiffness `kp`) and a velocity actuator (gain `kv`) that together give
kp (q_ref - q) + kv (qd_ref - qd): a PD servo with the plan's velocity fed forward. The arm's
actuators are unlimited in force, the fingers' are capped at the URDF effort (the gripper's
grip force). Every joint carries an armature (reflected rotor inertia) and every robot body
is gravity compensated (`gravcomp`), as an industrial controller compensates gravity.
Collision geometry: boxes, cylinders and spheres as they are; meshes as their convex
hulls (what MuJoCo collides meshes as). Link masses come from the collision geometry at a
nominal density (the URDF's inertials are not read; the servo and the gravity compensation
make the arm follow its path whatever they are).

Scene objects: an object the task moves (picked) is a free body with a mass (the object's
`mass`, else its volume at `density`) and a friction coefficient (`friction`); any other
object (the table, fixtures) is fixed to the world. Shapes: box, cylinder, sphere, a cone
as its bounding cylinder, a mesh as its convex hull, a plane as a plane.

Contacts: free objects touch each other, the fixed objects and the robot; the robot does not
touch itself or the fixed objects (the planner checks those with FCL), so a link's rough
geometry against the table cannot disturb the servo. In a contact between a free object and
the robot the object's friction applies (its geoms have a higher MuJoCo `priority`); between
two objects the larger of the two.
"""
from dataclasses import dataclass, field
import xml.etree.ElementTree as ET

import numpy as np
from scipy.spatial.transform import Rotation

# contact groups (MuJoCo contype / conaffinity bits): robot, free object, fixed object
ROBOT, FREE, FIXED = 1, 2, 4
OBJECT_PREFIX = "object/"


@dataclass
class PhysicsConfig:
    """Every number the physics check assumes; the defaults are documented in docs/physics.md."""
    timestep: float = 0.0005             # s, MuJoCo's step (0.002 s: grasped parts shake ~3 mm loose)
    settle_time: float = 2.0             # s simulated after the trajectory ends
    gravity: float = 9.81                # m/s^2 along -z of the planning frame
    density: float = 500.0               # kg/m^3 of an object without a mass (wood, packed cardboard)
    friction: float = 0.6                # object against the gripper and the table (dry wood, plastic)
    robot_friction: float = 0.6          # robot geoms (applies only against objects of lower priority)
    link_density: float = 1000.0         # kg/m^3 of robot links (their mass only loads the servo)
    arm_kp: float = 2.0e5                # N m/rad of an arm joint's position servo
    arm_kv: float = 2.0e3                # N m s/rad of its velocity feed-forward servo
    arm_armature: float = 2.0            # kg m^2 reflected rotor inertia per arm joint
    finger_kp: float = 4.0e3             # N/m of a finger's position servo
    finger_kv: float = 60.0              # N s/m
    finger_armature: float = 0.2         # kg reflected inertia of a finger drive
    finger_force: float = None           # N grip force cap per finger; None: the URDF effort
    squeeze: float = 0.01                # m a holding finger is commanded beyond its planned position
    contact_solref: tuple = (0.001, 1.0)           # MuJoCo solref (time constant = 2 steps, damping ratio)
    contact_solimp: tuple = (0.95, 0.99, 0.0005)   # MuJoCo solimp
    impratio: float = 10.0               # friction cone hardness (MuJoCo's advice for grasping)
    noslip_iterations: int = 0           # MuJoCo noslip solver passes (removes creep in sticking contacts)
    properties: dict = field(default_factory=dict)   # object id -> {"mass": kg, "friction": mu, "fixed": bool}
    # the verdicts
    position_tolerance: float = 0.002    # m from the place pose after settling: stands
    angle_tolerance: float = 0.05        # rad from the place orientation: stands
    topple_angle: float = 0.35           # rad (20 deg) turned away from the place orientation: toppled
    drop: float = 0.01                   # m below the place pose: fell (off its support, or out of the hand)
    slip_tolerance: float = 0.002        # m the object may move against the gripper while held


def _fmt(values):
    return " ".join(f"{float(v):.9g}" for v in np.ravel(values))


def _quat_wxyz(r):
    x, y, z, w = Rotation.from_matrix(r).as_quat()
    return (w, x, y, z)


def _place(elem, t):
    elem.set("pos", _fmt(t[:3, 3]))
    elem.set("quat", _fmt(_quat_wxyz(t[:3, :3])))


def _mesh_vertices(vertices):
    v = np.asarray(vertices, float).reshape(-1, 3)
    return _fmt(v)


def shape_volume(kind, dims):
    """m^3 of an object shape (kind, dims) as the model builds it."""
    if kind == "box":
        return float(np.prod(dims[:3]))
    if kind == "sphere":
        return 4.0 / 3.0 * np.pi * dims[0] ** 3
    if kind in ("cylinder", "cone"):
        return np.pi * dims[0] ** 2 * dims[1]
    if kind == "mesh":
        import trimesh
        return float(trimesh.Trimesh(np.asarray(dims[0], float), np.asarray(dims[1])).convex_hull.volume)
    return 0.0


class ModelBuilder:
    """MJCF of a robot model and the scene objects; `names` maps what the report needs."""

    def __init__(self, robot, cfg):
        self.robot, self.cfg = robot, cfg
        self.root = ET.Element("mujoco", model=f"physics_check_{robot.name}")
        ET.SubElement(self.root, "compiler", angle="radian", inertiafromgeom="auto", boundmass="1e-4",
                      boundinertia="1e-8")
        ET.SubElement(self.root, "option", timestep=f"{cfg.timestep:.9g}", gravity=f"0 0 {-cfg.gravity:.9g}",
                      integrator="implicitfast", cone="elliptic", impratio=f"{cfg.impratio:.9g}",
                      noslip_iterations=str(cfg.noslip_iterations))
        default = ET.SubElement(self.root, "default")
        ET.SubElement(default, "geom", solref=_fmt(cfg.contact_solref), solimp=_fmt(cfg.contact_solimp))
        self.assets = ET.SubElement(self.root, "asset")
        self.world = ET.SubElement(self.root, "worldbody")
        self.actuators = ET.SubElement(self.root, "actuator")
        self.arm_joints, self.finger_joints, self.mimics = [], [], []
        self._meshes = 0

    # geometry ----------------------------------------------------------------------------
    def _geom(self, parent, kind, dims, t, group, mesh_vertices=None, **attrs):
        g = ET.SubElement(parent, "geom")
        if kind == "box":
            g.set("type", "box")
            g.set("size", _fmt(np.asarray(dims[:3], float) / 2.0))
        elif kind == "sphere":
            g.set("type", "sphere")
            g.set("size", _fmt(dims[:1]))
        elif kind in ("cylinder", "cone"):
            g.set("type", "cylinder")
            g.set("size", _fmt((dims[0], dims[1] / 2.0)))
        elif kind == "mesh":
            name = f"mesh{self._meshes}"
            self._meshes += 1
            ET.SubElement(self.assets, "mesh", name=name, vertex=_mesh_vertices(mesh_vertices))
            g.set("type", "mesh")
            g.set("mesh", name)
        elif kind == "plane":
            a, b, c, d = dims
            n = np.array([a, b, c], float)
            n /= np.linalg.norm(n)
            tp = np.eye(4)
            z = np.array([0.0, 0.0, 1.0])
            axis = np.cross(z, n)
            if np.linalg.norm(axis) > 1e-9:
                tp[:3, :3] = Rotation.from_rotvec(axis / np.linalg.norm(axis)
                                                  * np.arccos(np.clip(n @ z, -1, 1))).as_matrix()
            elif n[2] < 0:
                tp[:3, :3] = np.diag([1.0, -1.0, -1.0])
            tp[:3, 3] = -d * n / np.linalg.norm([a, b, c])
            t = t @ tp
            g.set("type", "plane")
            g.set("size", "0 0 1")
        else:
            raise ValueError(f"shape kind '{kind}' is not modelled")
        _place(g, t)
        g.set("contype", str(group))
        g.set("conaffinity", str({ROBOT: 0, FREE: ROBOT | FREE | FIXED, FIXED: FREE}[group]))
        for k, v in attrs.items():
            g.set(k, v)
        return g

    # the robot ---------------------------------------------------------------------------------
    def add_robot(self):
        base = ET.SubElement(self.world, "body", name=self.robot.root)
        self._link_geoms(base, self.robot.root)
        self._children(base, self.robot.root)

    def _link_geoms(self, body, link):
        shapes = self.robot.links[link].collisions
        for s in shapes:
            verts = None
            if s.kind == "mesh":
                verts = np.asarray(s.load_mesh().vertices)
            self._geom(body, s.kind, s.dims, s.origin, ROBOT, verts, density=f"{self.cfg.link_density:.9g}",
                       friction=f"{self.cfg.robot_friction:.9g} 0.005 0.0001")
        if not shapes:
            ET.SubElement(body, "inertial", pos="0 0 0", mass="0.001", diaginertia="1e-7 1e-7 1e-7")

    def _children(self, parent_body, link):
        for j in self.robot.child_joints(link):
            body = ET.SubElement(parent_body, "body", name=j.child, gravcomp="1")
            _place(body, j.origin)
            if j.movable:
                self._joint(body, j)
            self._link_geoms(body, j.child)
            self._children(body, j.child)

    def _joint(self, body, j):
        cfg = self.cfg
        finger = j.type == "prismatic"
        attrs = dict(name=j.name, type="slide" if finger else "hinge", axis=_fmt(j.axis),
                     armature=f"{cfg.finger_armature if finger else cfg.arm_armature:.9g}")
        if j.type != "continuous" and np.isfinite(j.lower) and np.isfinite(j.upper) and j.upper > j.lower:
            attrs.update(limited="true", range=_fmt((j.lower, j.upper)))
        ET.SubElement(body, "joint", **attrs)
        if j.mimic is not None:                     # follows its source through an equality constraint
            src, mult, off = j.mimic
            self.mimics.append((j.name, src, mult, off))
            return
        kp, kv = (cfg.finger_kp, cfg.finger_kv) if finger else (cfg.arm_kp, cfg.arm_kv)
        pos = dict(name=f"pos/{j.name}", joint=j.name, kp=f"{kp:.9g}")
        vel = dict(name=f"vel/{j.name}", joint=j.name, kv=f"{kv:.9g}")
        if finger:
            force = cfg.finger_force if cfg.finger_force is not None else (j.effort or 20.0)
            pos.update(forcelimited="true", forcerange=_fmt((-force, force)))
            vel.update(forcelimited="true", forcerange=_fmt((-force, force)))
            self.finger_joints.append(j.name)
        else:
            self.arm_joints.append(j.name)
        ET.SubElement(self.actuators, "position", **pos)
        ET.SubElement(self.actuators, "velocity", **vel)

    # the scene -----------------------------------------------------------------------------------
    def add_object(self, obj, free):
        props = self.cfg.properties.get(obj.id, {})
        shapes = [s for s in obj.shapes if s[0] != "plane" or not free]
        friction = float(props.get("friction", self.cfg.friction))
        common = dict(friction=f"{friction:.9g} 0.005 0.0001")
        if not free:
            body = ET.SubElement(self.world, "body", name=OBJECT_PREFIX + obj.id)
            _place(body, obj.pose)
            for kind, dims, t in shapes:
                self._geom(body, kind, dims, t, FIXED, dims[0] if kind == "mesh" else None, **common)
            return
        volume = sum(shape_volume(k, d) for k, d, _ in shapes)
        mass = float(props.get("mass", self.cfg.density * volume))
        density = mass / volume if volume > 0 else self.cfg.density
        body = ET.SubElement(self.world, "body", name=OBJECT_PREFIX + obj.id)
        _place(body, obj.pose)
        ET.SubElement(body, "freejoint", name=OBJECT_PREFIX + obj.id)
        for kind, dims, t in shapes:
            self._geom(body, kind, dims, t, FREE, dims[0] if kind == "mesh" else None, priority="1",
                       density=f"{density:.9g}", condim="4", **common)

    def xml(self):
        if self.mimics:
            eq = ET.SubElement(self.root, "equality")
            for name, src, mult, off in self.mimics:
                ET.SubElement(eq, "joint", joint1=name, joint2=src, polycoef=_fmt((off, mult, 0, 0, 0)))
        return ET.tostring(self.root, encoding="unicode")


def build(robot, objects, free_ids, cfg=None):
    """(MJCF text, arm joint names, finger joint names) of the robot and the scene objects
    (id -> WorldObject); the objects in `free_ids` are free bodies, the others fixed."""
    cfg = cfg or PhysicsConfig()
    b = ModelBuilder(robot, cfg)
    b.add_robot()
    for oid, obj in objects.items():
        fixed = cfg.properties.get(oid, {}).get("fixed")
        b.add_object(obj, free=(oid in free_ids) if fixed is None else not fixed)
    return b.xml(), b.arm_joints, b.finger_joints
