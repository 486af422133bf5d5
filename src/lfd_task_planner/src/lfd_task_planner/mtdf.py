"""MTDF (manipulation task description format) parsing and validation.

Every problem is reported, each naming the keyframe index, the field and the YAML line,
so a recorder author can fix the file in one pass. docs/mtdf.md is the format's spec.
"""
import math
from dataclasses import dataclass, field

import numpy as np
import yaml

from .unity import unity_to_ros_position, unity_to_ros_quaternion

FORMAT_VERSION = 1
QUATERNION_TOLERANCE = 1e-3
TOP_LEVEL_KEYS = {"version", "frame", "name", "description", "object_descriptors", "keyframes"}
KEYFRAME_KEYS = {"pick": {"type", "object_descriptor"},
                 "place": {"type", "object_descriptor", "place_pose"}}


class MtdfError(ValueError):
    """The task is not valid MTDF; `errors` lists every problem found."""

    def __init__(self, errors):
        self.errors = list(errors)
        super().__init__("; ".join(e.text for e in self.errors))

    @property
    def first(self):
        return self.errors[0]


@dataclass
class Problem:
    text: str
    keyframe: int = -1          # index into keyframes, -1 for the task as a whole
    line: int = 0               # 1-based YAML line, 0 when unknown


@dataclass
class Keyframe:
    index: int
    type: str                   # "pick" or "place"
    object: str
    position: np.ndarray = None       # place pose relative to the task origin (ROS frame)
    orientation: np.ndarray = None    # quaternion x, y, z, w (unit)
    line: int = 0


@dataclass
class Task:
    object_descriptors: list
    keyframes: list
    version: int = FORMAT_VERSION
    frame: str = "ros"
    name: str = ""
    places: dict = field(default_factory=dict)   # object -> index of its last place


def _line(node):
    return node.start_mark.line + 1 if node is not None else 0


def _child(mapping_node, key):
    """The value node of `key` in a YAML mapping node (for its line number)."""
    if isinstance(mapping_node, yaml.MappingNode):
        for k, v in mapping_node.value:
            if getattr(k, "value", None) == key:
                return v
    return None


def _numbers(value, n):
    if not isinstance(value, (list, tuple)) or len(value) != n:
        return None
    if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value):
        return None
    return [float(v) for v in value]


def parse(text, scene_objects=None):
    """Task from MTDF YAML text; scene_objects (ids in the planning scene), when given, must
    hold every descriptor. Raises MtdfError with every problem found."""
    try:
        root = yaml.compose(text)
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}: " if mark is not None else ""
        problem = getattr(exc, "problem", None) or str(exc)
        raise MtdfError([Problem(f"not valid YAML: {where}{problem}",
                                 line=mark.line + 1 if mark is not None else 0)]) from exc
    problems = []

    def bad(text, keyframe=-1, node=None):
        where = f"keyframe {keyframe}" if keyframe >= 0 else "task"
        line = _line(node)
        problems.append(Problem(f"{where}{f' (line {line})' if line else ''}: {text}", keyframe, line))

    if not isinstance(data, dict):
        raise MtdfError([Problem("task: the document must be a mapping with object_descriptors "
                                 "and keyframes", line=_line(root))])
    for key in sorted(set(data) - TOP_LEVEL_KEYS, key=str):
        bad(f"unknown top-level key '{key}'", node=_child(root, key))
    version = data.get("version", FORMAT_VERSION)
    if version != FORMAT_VERSION:
        bad(f"version: {version!r} is not supported (this planner reads version {FORMAT_VERSION})",
            node=_child(root, "version"))
    frame = data.get("frame", "ros")
    if frame not in ("ros", "unity"):
        bad(f"frame: '{frame}' is neither 'ros' nor 'unity'", node=_child(root, "frame"))

    descriptors = data.get("object_descriptors")
    if not isinstance(descriptors, list) or not descriptors or \
            not all(isinstance(d, str) and d for d in descriptors):
        bad("object_descriptors: must be a non-empty list of object ids (strings)",
            node=_child(root, "object_descriptors"))
        descriptors = [d for d in descriptors or [] if isinstance(d, str)] if isinstance(descriptors, list) else []
    else:
        seen = set()
        for d in descriptors:
            if d in seen:
                bad(f"object_descriptors: '{d}' is listed twice", node=_child(root, "object_descriptors"))
            seen.add(d)
        if scene_objects is not None:
            for d in descriptors:
                if d not in scene_objects:
                    bad(f"object_descriptors: '{d}' is not an object of the planning scene",
                        node=_child(root, "object_descriptors"))

    keyframes_node = _child(root, "keyframes")
    raw = data.get("keyframes")
    if not isinstance(raw, list) or not raw:
        bad("keyframes: must be a non-empty list", node=keyframes_node)
        raw = []
    nodes = keyframes_node.value if isinstance(keyframes_node, yaml.SequenceNode) else [None] * len(raw)

    keyframes, holding, held_since, places = [], None, -1, {}
    for i, (kf, node) in enumerate(zip(raw, nodes)):
        if not isinstance(kf, dict):
            bad("must be a mapping with type and object_descriptor", i, node)
            continue
        kind = kf.get("type")
        if kind not in KEYFRAME_KEYS:
            bad(f"type: unknown keyframe type {kind!r} (pick or place)", i, _child(node, "type") or node)
            continue
        for key in sorted(set(kf) - KEYFRAME_KEYS[kind], key=str):
            bad(f"unknown field '{key}' for a {kind} keyframe", i, _child(node, key) or node)
        obj = kf.get("object_descriptor")
        if not isinstance(obj, str) or not obj:
            bad("object_descriptor: missing or not a string", i, node)
            continue
        if obj not in descriptors:
            bad(f"object_descriptor: '{obj}' is not declared in object_descriptors", i,
                _child(node, "object_descriptor") or node)
        keyframe = Keyframe(i, kind, obj, line=_line(node))
        if kind == "pick":
            if holding is not None and holding != obj:
                bad(f"picks '{obj}' while still holding '{holding}' (picked at keyframe {held_since})", i, node)
            elif holding == obj:
                bad(f"picks '{obj}' again: it is already held since keyframe {held_since}", i, node)
            holding, held_since = obj, i
        else:
            if holding != obj:
                why = f"holding '{holding}'" if holding else "holding nothing"
                bad(f"places '{obj}' without a preceding pick of it ({why})", i, node)
            holding = None
            keyframe.position, keyframe.orientation = _place_pose(kf.get("place_pose"), i,
                                                                  _child(node, "place_pose") or node, bad)
            places[obj] = i
            if keyframe.position is not None and frame == "unity":
                keyframe.position = np.array(unity_to_ros_position(keyframe.position))
                keyframe.orientation = np.array(unity_to_ros_quaternion(keyframe.orientation))
        keyframes.append(keyframe)
    if holding is not None:
        bad(f"the task ends while '{holding}' (picked at keyframe {held_since}) is still held",
            held_since, nodes[held_since] if held_since < len(nodes) else None)
    if problems:
        raise MtdfError(problems)
    return Task(list(descriptors), keyframes, version, frame, str(data.get("name", "")), places)


def _place_pose(pose, i, node, bad):
    """(position, unit quaternion) of a place keyframe, or (None, None) after reporting."""
    if not isinstance(pose, dict):
        bad("place_pose: missing; needs position [x, y, z] and orientation [x, y, z, w]", i, node)
        return None, None
    position = _numbers(pose.get("position"), 3)
    orientation = _numbers(pose.get("orientation"), 4)
    ok = True
    if position is None:
        bad(f"place_pose.position: must be 3 numbers, got {pose.get('position')!r}", i,
            _child(node, "position") or node)
        ok = False
    elif not all(math.isfinite(v) for v in position):
        bad(f"place_pose.position: NaN or infinite value in {position}", i, _child(node, "position") or node)
        ok = False
    if orientation is None:
        bad(f"place_pose.orientation: must be 4 numbers (x, y, z, w), got {pose.get('orientation')!r}", i,
            _child(node, "orientation") or node)
        ok = False
    elif not all(math.isfinite(v) for v in orientation):
        bad(f"place_pose.orientation: NaN or infinite value in {orientation}", i,
            _child(node, "orientation") or node)
        ok = False
    else:
        norm = math.sqrt(sum(v * v for v in orientation))
        if abs(norm - 1.0) > QUATERNION_TOLERANCE:
            bad(f"place_pose.orientation: quaternion {orientation} has norm {norm:.4f}, not 1 "
                f"(tolerance {QUATERNION_TOLERANCE})", i, _child(node, "orientation") or node)
            ok = False
        else:
            orientation = [v / norm for v in orientation]
    for key in sorted(set(pose) - {"position", "orientation"}, key=str):
        bad(f"place_pose: unknown field '{key}'", i, _child(node, key) or node)
    if not ok:
        return None, None
    return np.array(position), np.array(orientation)


def dump(task):
    """MTDF YAML text of a Task (ROS frame), the inverse of parse."""
    out = {"version": FORMAT_VERSION, "frame": "ros", "object_descriptors": list(task.object_descriptors),
           "keyframes": []}
    if task.name:
        out["name"] = task.name
    for kf in task.keyframes:
        entry = {"type": kf.type, "object_descriptor": kf.object}
        if kf.type == "place":
            entry["place_pose"] = {"position": [float(v) for v in kf.position],
                                   "orientation": [float(v) for v in kf.orientation]}
        out["keyframes"].append(entry)
    return yaml.safe_dump(out, sort_keys=False, default_flow_style=None)
