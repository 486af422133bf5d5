"""Scene files: a whole planning scene as readable YAML (objects, shapes, poses, colours,
attached objects, joint state), so a workcell can live in the repository.

Loading gives a non-diff SceneDiff that the scene applies atomically with the same checks
as a service request; every error names the file, the line, the object and the field.
The format is documented in src/lfd_scene_sync/README.md.
"""
import math
import os
from dataclasses import dataclass, field

import yaml

from .geometry import IDENTITY, SceneError, make_pose
from .scene import ADD, AttachOp, ObjectOp, SceneDiff
from .shapes import (PRIMITIVE_CODES, PRIMITIVE_NAMES, Mesh, Primitive, make_mesh, make_plane,
                     make_primitive, ordered)

TOP_KEYS = {"name", "description", "frame", "task_origin", "metadata", "objects", "attached",
            "joint_state", "colors"}
OBJECT_KEYS = {"id", "frame", "pose", "color", "type", "shapes", "subframes", "mass", "friction"}
PHYSICS_KEYS = ("mass", "friction")      # for the physics check (kg, Coulomb coefficient); not on the wire
ATTACHED_KEYS = OBJECT_KEYS | {"link", "touch_links", "weight"}
SHAPE_KINDS = ("box", "sphere", "cylinder", "cone", "mesh", "plane")


@dataclass
class SceneFile:
    """A loaded scene file: the scene as a non-diff SceneDiff plus the file's metadata
    (task_origin, description ...) that is not part of the scene."""
    diff: SceneDiff
    path: str = ""
    metadata: dict = field(default_factory=dict)

    @property
    def task_origin(self):
        """The task origin (Pose in `frame`) stored in the file, or None."""
        return self.metadata.get("task_origin")


def resolve_path(path):
    """A plain path, file:///path or package://pkg/rel (through ROS_PACKAGE_PATH)."""
    if path.startswith("package://"):
        import rospkg
        pkg, _, rel = path[len("package://"):].partition("/")
        try:
            return os.path.join(rospkg.RosPack().get_path(pkg), rel)
        except rospkg.ResourceNotFound:
            raise SceneError(f"{path}: package '{pkg}' is not on ROS_PACKAGE_PATH") from None
    if path.startswith("file://"):
        return path[len("file://"):]
    return os.path.expanduser(path)


# ---- loading ---------------------------------------------------------------------------
class _LineLoader(yaml.SafeLoader):
    """SafeLoader that remembers the 1-based line of every mapping and sequence."""

    def __init__(self, stream):
        super().__init__(stream)
        self.lines = {}


def _mapping(loader, node):
    value = loader.construct_mapping(node, deep=True)
    loader.lines[id(value)] = node.start_mark.line + 1
    return value


def _sequence(loader, node):
    value = loader.construct_sequence(node, deep=True)
    loader.lines[id(value)] = node.start_mark.line + 1
    return value


_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_MAPPING_TAG, _mapping)
_LineLoader.add_constructor(yaml.resolver.BaseResolver.DEFAULT_SEQUENCE_TAG, _sequence)


class _Reader:
    def __init__(self, source, lines):
        self.source, self.lines = source, lines

    def where(self, node, fallback=None):
        line = self.lines.get(id(node)) or (self.lines.get(id(fallback)) if fallback is not None else None)
        return f"{self.source}:{line}" if line else self.source

    def fail(self, node, text, fallback=None):
        raise SceneError(f"{self.where(node, fallback)}: {text}")

    def mapping(self, node, what, keys, fallback=None):
        if not isinstance(node, dict):
            self.fail(node, f"{what} must be a mapping, got {type(node).__name__}", fallback)
        unknown = sorted(set(map(str, node)) - keys)
        if unknown:
            self.fail(node, f"{what}: unknown key '{unknown[0]}' (known: {', '.join(sorted(keys))})")
        return node

    def numbers(self, value, what, n=None):
        if isinstance(value, (int, float)) and not isinstance(value, bool) and n in (None, 1):
            value = [value]
        if not isinstance(value, list) or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
            raise SceneError(f"{what} must be a list of numbers, got {value!r}")
        if n is not None and len(value) != n:
            raise SceneError(f"{what} needs {n} values, got {len(value)}")
        return [float(v) for v in value]

    def pose(self, node, what):
        if node is None:
            return IDENTITY
        if not isinstance(node, dict):
            raise SceneError(f"{what} must be a mapping with position and orientation (or rpy)")
        unknown = sorted(set(map(str, node)) - {"position", "orientation", "rpy"})
        if unknown:
            raise SceneError(f"{what}: unknown key '{unknown[0]}' (position, orientation, rpy)")
        if "orientation" in node and "rpy" in node:
            raise SceneError(f"{what}: give orientation or rpy, not both")
        position = self.numbers(node.get("position", [0.0, 0.0, 0.0]), f"{what}.position", 3)
        if "rpy" in node:
            r, p, y = self.numbers(node["rpy"], f"{what}.rpy", 3)
            orientation = _rpy_quaternion(r, p, y)
        else:
            orientation = self.numbers(node.get("orientation", [0.0, 0.0, 0.0, 1.0]),
                                       f"{what}.orientation", 4)
        return make_pose(position, orientation, what)

    def shape(self, node, index):
        what = f"shapes[{index}]"
        if not isinstance(node, dict):
            raise SceneError(f"{what} must be a mapping like {{box: [x, y, z]}}")
        kinds = [k for k in node if k in SHAPE_KINDS]
        unknown = sorted(set(map(str, node)) - set(SHAPE_KINDS) - {"pose"})
        if unknown:
            raise SceneError(f"{what}: unknown key '{unknown[0]}' (one of {', '.join(SHAPE_KINDS)}, and pose)")
        if len(kinds) != 1:
            raise SceneError(f"{what} needs exactly one of {', '.join(SHAPE_KINDS)}")
        kind, value = kinds[0], node[kinds[0]]
        pose = self.pose(node.get("pose"), f"{what}.pose")
        if kind == "mesh":
            if not isinstance(value, dict) or set(value) != {"vertices", "triangles"}:
                raise SceneError(f"{what} mesh needs vertices and triangles")
            verts = [self.numbers(v, f"{what} mesh vertices[{i}]", 3) for i, v in enumerate(value["vertices"])]
            tris = []
            for i, t in enumerate(value["triangles"]):
                if not (isinstance(t, list) and len(t) == 3 and all(isinstance(k, int) for k in t)):
                    raise SceneError(f"{what} mesh triangles[{i}] must be 3 vertex indices")
                tris.append(t)
            return make_mesh(verts, tris, what), pose
        if kind == "plane":
            return make_plane(self.numbers(value, f"{what} plane"), what), pose
        return make_primitive(PRIMITIVE_CODES[kind], self.numbers(value, f"{what} {kind}"), what), pose

    def object(self, node, section, index, keys, default_frame):
        self.mapping(node, f"{section}[{index}]", keys)
        oid = node.get("id")
        if not isinstance(oid, str) or not oid:
            self.fail(node, f"{section}[{index}]: id must be a non-empty string")
        label = f"{self.where(node)}: {section}[{index}] '{oid}'"
        try:
            shapes = node.get("shapes")
            if not isinstance(shapes, list) or not shapes:
                raise SceneError("shapes must be a non-empty list")
            op = ObjectOp(ADD, oid, str(node.get("frame", default_frame) or ""),
                          self.pose(node.get("pose"), "pose"),
                          ordered(tuple(self.shape(s, i) for i, s in enumerate(shapes))), label=label)
            subframes = node.get("subframes") or {}
            if not isinstance(subframes, dict):
                raise SceneError("subframes must be a mapping name -> pose")
            op.subframes = tuple((str(n), self.pose(p, f"subframes.{n}")) for n, p in subframes.items())
            op.type = _object_type(node.get("type"))
            color = None
            if "color" in node:
                color = _color(self, node["color"], "color")
            return op, color
        except SceneError as exc:
            raise exc.prefixed(label) from None


def _object_type(value):
    """(key, db) of an object's `type:`: a text (the key: box, table ...) or {key, db}."""
    if value is None or value == "":
        return ("", "")
    if isinstance(value, str):
        return (value, "")
    if not isinstance(value, dict) or set(map(str, value)) - {"key", "db"}:
        raise SceneError(f"type must be a text (e.g. box) or a mapping with key and db, got {value!r}")
    return (str(value.get("key", "") or ""), str(value.get("db", "") or ""))


def _color(reader, value, what):
    """(r, g, b, a) of a `color:`: a colour name (lfd_task_planner.task.rules.COLOR_NAMES)
    or [r, g, b] / [r, g, b, a] in 0..1 (alpha 1 when not given)."""
    if isinstance(value, str):
        from lfd_task_planner.task.rules import COLOR_NAMES, color_rgba
        if value not in COLOR_NAMES:
            raise SceneError(f"{what} '{value}' is not a colour name (known: {', '.join(COLOR_NAMES)}; "
                             f"or give [r, g, b, a] in 0..1)")
        return color_rgba(value)
    if not isinstance(value, list):
        raise SceneError(f"{what} must be a colour name or a list of numbers, got {value!r}")
    if len(value) not in (3, 4):
        raise SceneError(f"{what} needs 3 or 4 values (r, g, b and optionally a), got {len(value)}")
    rgba = tuple(reader.numbers(value, what))
    return rgba + (1.0,) if len(rgba) == 3 else rgba


def loads(text, source="<scene>"):
    """SceneFile from YAML text; SceneError names the source and line."""
    loader = _LineLoader(text)
    try:
        data = loader.get_single_data()
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        where = f"{source}:{mark.line + 1}:{mark.column + 1}" if mark else source
        raise SceneError(f"{where}: YAML syntax error: {exc.problem or exc}") from None
    except yaml.YAMLError as exc:
        raise SceneError(f"{source}: YAML error: {exc}") from None
    finally:
        loader.dispose()
    r = _Reader(source, loader.lines)
    if data is None:
        data = {}
    r.mapping(data, "the file", TOP_KEYS)
    frame = str(data.get("frame", "") or "")
    diff = SceneDiff(is_diff=False, name=str(data.get("name", "") or ""))
    meta = {k: data[k] for k in ("description", "metadata") if k in data}
    if "task_origin" in data:
        try:
            meta["task_origin"] = r.pose(data["task_origin"], "task_origin")
        except SceneError as exc:
            raise exc.prefixed(r.where(data["task_origin"], data)) from None
    for section, keys in (("objects", OBJECT_KEYS), ("attached", ATTACHED_KEYS)):
        items = data.get(section) or []
        if not isinstance(items, list):
            r.fail(items, f"{section} must be a list", data)
        for i, node in enumerate(items):
            op, color = r.object(node, section, i, keys, frame)
            if section == "objects":
                diff.objects.append(op)
            else:
                link = node.get("link")
                if not isinstance(link, str):
                    r.fail(node, f"{op.label.split(': ', 1)[1]}: link must be a link name")
                touch = node.get("touch_links") or []
                if not (isinstance(touch, list) and all(isinstance(t, str) for t in touch)):
                    r.fail(node, f"{op.label.split(': ', 1)[1]}: touch_links must be a list of link names")
                if "frame" not in node:
                    op.frame = link
                weight = node.get("weight", 0.0)
                diff.attached.append(AttachOp(link, op, tuple(touch), None, float(weight), op.label))
            if color is not None:
                diff.colors.append((op.id, color, op.label))
            physics = {}
            for key in PHYSICS_KEYS:
                if key in node:
                    value = node[key]
                    if isinstance(value, bool) or not isinstance(value, (int, float)) or not \
                            math.isfinite(float(value)) or not float(value) > 0:
                        r.fail(node, f"{op.label.split(': ', 1)[1]}: {key} must be a number > 0, got {value!r}")
                    physics[key] = float(value)
            if physics:
                meta.setdefault("physics", {})[op.id] = physics
    colors = data.get("colors") or {}
    if not isinstance(colors, dict):
        r.fail(colors, "colors must be a mapping id -> [r, g, b, a]", data)
    for oid, c in colors.items():
        try:
            diff.colors.append((str(oid), _color(r, c, f"colors.{oid}"), r.where(colors, data)))
        except SceneError as exc:
            raise exc.prefixed(r.where(colors, data)) from None
    joints = data.get("joint_state") or {}
    if not isinstance(joints, dict):
        r.fail(joints, "joint_state must be a mapping joint -> position", data)
    for name, value in joints.items():
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            r.fail(joints, f"joint_state.{name} must be a number, got {value!r}", data)
        diff.joints.append((str(name), float(value), f"{r.where(joints, data)}: joint_state"))
    return SceneFile(diff, source, meta)


def load(path):
    """SceneFile from a path (plain, file:// or package://)."""
    real = resolve_path(path)
    try:
        with open(real, encoding="utf-8") as f:
            text = f.read()
    except OSError as exc:
        raise SceneError(f"{path}: cannot read the scene file ({exc.strerror})") from None
    return loads(text, path)


# ---- saving ----------------------------------------------------------------------------
class _Dumper(yaml.SafeDumper):
    """Lists of scalars in flow style ([x, y, z]); everything else in block style."""


def _represent_list(dumper, data):
    flow = all(not isinstance(v, (list, dict)) for v in data)
    return dumper.represent_sequence("tag:yaml.org,2002:seq", data, flow_style=flow)


_Dumper.add_representer(list, _represent_list)


def _pose(pose):
    out = {"position": list(pose.position)}
    if pose.orientation != (0.0, 0.0, 0.0, 1.0):
        out["orientation"] = list(pose.orientation)
    return out


def _shape(shape, pose):
    if isinstance(shape, Primitive):
        out = {PRIMITIVE_NAMES[shape.type].lower(): list(shape.dimensions)}
    elif isinstance(shape, Mesh):
        out = {"mesh": {"vertices": [list(v) for v in shape.vertices],
                        "triangles": [list(t) for t in shape.triangles]}}
    else:
        out = {"plane": list(shape.coef)}
    if pose != IDENTITY:
        out["pose"] = _pose(pose)
    return out


def _object(obj, colors):
    out = {"id": obj.id}
    if obj.pose != IDENTITY:
        out["pose"] = _pose(obj.pose)
    if obj.type[1]:
        out["type"] = {"key": obj.type[0], "db": obj.type[1]}
    elif obj.type[0]:
        out["type"] = obj.type[0]
    if obj.id in colors:
        out["color"] = _color_out(colors[obj.id])
    out["shapes"] = [_shape(s, p) for s, p in obj.shapes]
    if obj.subframes:
        out["subframes"] = {n: _pose(p) for n, p in obj.subframes}
    return out


def _color_out(rgba):
    """A colour as written: its name when it is exactly a name's colour, else [r, g, b, a]."""
    try:
        from lfd_task_planner.task.rules import color_name, color_rgba
    except ImportError:             # the scene core without the planner: numbers only
        return list(rgba)
    name = color_name(*rgba[:3])
    return name if tuple(color_rgba(name)) == tuple(rgba) else list(rgba)


def dumps(scene, metadata=None, header=""):
    """YAML text of the whole scene (world objects in the planning frame, attached
    objects relative to their links); metadata (task_origin ...) is kept."""
    metadata = metadata or {}
    data = {"name": scene.name, "frame": scene.planning_frame}
    if "description" in metadata:
        data["description"] = metadata["description"]
    if metadata.get("task_origin") is not None:
        data["task_origin"] = _pose(metadata["task_origin"])
    if "metadata" in metadata:
        data["metadata"] = metadata["metadata"]
    physics = metadata.get("physics") or {}
    data["objects"] = [dict(_object(o, scene.colors), **physics.get(o.id, {})) for o in scene.world.values()]
    if scene.attached:
        data["attached"] = []
        for a in scene.attached.values():
            item = {"id": a.object.id, "link": a.link}
            if a.touch_links:
                item["touch_links"] = list(a.touch_links)
            if a.weight:
                item["weight"] = a.weight
            item.update({k: v for k, v in _object(a.object, scene.colors).items() if k != "id"})
            data["attached"].append(item)
    known = set(scene.world) | set(scene.attached)
    extra = {i: _color_out(c) for i, c in scene.colors.items() if i not in known}
    if extra:
        data["colors"] = extra
    data["joint_state"] = dict(scene.joints)
    text = yaml.dump(data, Dumper=_Dumper, sort_keys=False, default_flow_style=False, width=100)
    return (header if header.endswith("\n") or not header else header + "\n") + text


def save(scene, path, metadata=None, header=None):
    """Write the scene to `path` (plain, file:// or package://)."""
    real = resolve_path(path)
    header = header if header is not None else (
        "# Planning scene saved by lfd_scene_sync (format: src/lfd_scene_sync/README.md)")
    text = dumps(scene, metadata, header)
    try:
        with open(real, "w", encoding="utf-8") as f:
            f.write(text)
    except OSError as exc:
        raise SceneError(f"{path}: cannot write the scene file ({exc.strerror})") from None
    return real


def _rpy_quaternion(roll, pitch, yaw):
    """Quaternion (x, y, z, w) of URDF fixed-axis roll, pitch, yaw."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)
