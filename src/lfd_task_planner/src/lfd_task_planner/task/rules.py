"""MTDF version 2 rule descriptors resolved against the planning scene (ROS-free).

A rule names an object by what it is instead of its id: its type (CollisionObject.type.key),
its colour (a name of COLOR_NAMES), its size (the extents of its bounding box), a region
relative to the task origin (box or vertical cylinder), and, to choose among several, the
rank-th nearest to / farthest from a point. `resolve(task, objects, origin)` maps every
descriptor of a task to an object id; a rule that matches nothing, several objects where one
is wanted, or fewer than its rank is refused with a RuleError that names the rule, its line,
the candidates and why each near miss fails.

Colours: the scene carries RGBA (PlanningScene.object_colors); `color_name(r, g, b)` is the
nearest name by CIE76 distance in CIELAB (sRGB, D65): Euclidean distance there follows how
different two colours look far better than in RGB (dark blue, mid gray and dark red keep
their names). Each name has one or two reference colours (blue also has a navy one, without
which dark blues read as purple); `color_rgba(name)` is its first, and
`color_name(*color_rgba(n)[:3]) == n` for every name. This module's COLOR_NAMES is the
colour vocabulary of the whole stack (the MTDF reader, the scene files, the planner).
"""
import math

import numpy as np

from .. import error_codes as ec

# name -> reference sRGB colours (0..1); the first is the name's colour (color_rgba): muted
# object colours rather than the pure primaries (red, green, blue, yellow and brown are the
# use-case workcell's boxes and table, so `color: blue` there draws as it always did)
_REFERENCES = {
    "red": ((0.85, 0.1, 0.1),),
    "green": ((0.1, 0.7, 0.2),),
    "blue": ((0.1, 0.3, 0.9), (0.0, 0.1, 0.5)),
    "yellow": ((0.95, 0.85, 0.1),),
    "orange": ((1.0, 0.5, 0.0),),
    "purple": ((0.5, 0.15, 0.65),),
    "cyan": ((0.0, 0.8, 0.85),),
    "magenta": ((0.9, 0.1, 0.75),),
    "white": ((1.0, 1.0, 1.0),),
    "black": ((0.0, 0.0, 0.0),),
    "gray": ((0.5, 0.5, 0.5),),
    "brown": ((0.6, 0.45, 0.3),),
}
COLOR_NAMES = tuple(_REFERENCES)

SIZE_TOLERANCE = 1e-6       # m: extents this far outside min/max still match (float noise)
REGION_TOLERANCE = 1e-6     # m: the same for regions
MISSES_SHOWN = 4            # near misses a "matches no object" message names


class RuleError(ValueError):
    """A descriptor could not be resolved; `descriptor` names it, `keyframe` is -1 (the
    whole task), `code` is MoveIt's INVALID_OBJECT_NAME."""

    def __init__(self, message, keyframe=-1, descriptor=""):
        super().__init__(message)
        self.keyframe, self.descriptor = keyframe, descriptor
        self.code = ec.INVALID_OBJECT_NAME


# ---- colours ---------------------------------------------------------------------------
def _linear(c):
    return c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4


def _lab(r, g, b):
    """CIELAB (D65) of an sRGB colour in 0..1."""
    r, g, b = (_linear(min(max(float(v), 0.0), 1.0)) for v in (r, g, b))
    x = (0.4124564 * r + 0.3575761 * g + 0.1804375 * b) / 0.95047
    y = 0.2126729 * r + 0.7151522 * g + 0.0721750 * b
    z = (0.0193339 * r + 0.1191920 * g + 0.9503041 * b) / 1.08883

    def f(t):
        return t ** (1.0 / 3.0) if t > (6.0 / 29.0) ** 3 else t / (3.0 * (6.0 / 29.0) ** 2) + 4.0 / 29.0

    fx, fy, fz = f(x), f(y), f(z)
    return (116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz))


_REFERENCE_LAB = [(name, _lab(*rgb)) for name, refs in _REFERENCES.items() for rgb in refs]


def color_name(r, g, b):
    """The COLOR_NAMES name nearest to an sRGB colour (0..1; alpha plays no part)."""
    lab = _lab(r, g, b)
    return min(_REFERENCE_LAB, key=lambda ref: math.dist(lab, ref[1]))[0]


def color_rgba(name):
    """(r, g, b, 1.0) of a colour name; ValueError for a name not in COLOR_NAMES."""
    refs = _REFERENCES.get(name)
    if refs is None:
        raise ValueError(f"unknown colour '{name}' (known: {', '.join(COLOR_NAMES)})")
    return tuple(refs[0]) + (1.0,)


# ---- sizes -----------------------------------------------------------------------------
def _disk_box(center, axis, radius):
    """(lo, hi) of a disk of `radius` about `axis` (unit) at `center`."""
    half = radius * np.sqrt(np.clip(1.0 - axis * axis, 0.0, 1.0))
    return center - half, center + half


def shape_bounds(kind, dims, pose):
    """(lo, hi) (3,) of one (kind, dims, pose) shape in its object's frame, or None for an
    unbounded one (plane). Dimensions as the planner's shapes: box (x, y, z), sphere (r,),
    cylinder and cone (radius, length along the shape's z, centred; a cone's apex at +z),
    mesh (vertices, triangles)."""
    pose = np.asarray(pose, dtype=float)
    rot, t = pose[:3, :3], pose[:3, 3]
    if kind == "box":
        half = np.abs(rot) @ (np.asarray(dims[:3], dtype=float) / 2.0)
        return t - half, t + half
    if kind == "sphere":
        r = float(dims[0])
        return t - r, t + r
    if kind in ("cylinder", "cone"):
        r, length = float(dims[0]), float(dims[1])
        axis = rot[:, 2]
        lo, hi = _disk_box(t - axis * length / 2.0, axis, r)
        if kind == "cylinder":
            lo2, hi2 = _disk_box(t + axis * length / 2.0, axis, r)
        else:
            lo2 = hi2 = t + axis * length / 2.0
        return np.minimum(lo, lo2), np.maximum(hi, hi2)
    if kind == "mesh":
        vertices = np.asarray(dims[0], dtype=float).reshape(-1, 3)
        if not len(vertices):
            return None
        pts = vertices @ rot.T + t
        return pts.min(axis=0), pts.max(axis=0)
    return None


def object_extents(obj):
    """(3,) extents of the object's bounding box in its own frame (the box around all its
    bounded shapes, each at its pose), sorted descending; None when it has no bounded shape."""
    lo = hi = None
    for kind, dims, pose in obj.shapes:
        b = shape_bounds(kind, dims, pose)
        if b is None:
            continue
        lo = b[0] if lo is None else np.minimum(lo, b[0])
        hi = b[1] if hi is None else np.maximum(hi, b[1])
    if lo is None:
        return None
    return np.sort(hi - lo)[::-1]


# ---- text ------------------------------------------------------------------------------
def _num(v):
    text = f"{float(v):.4f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _vec(v):
    return "(" + ", ".join(_num(x) for x in v) + ")"


def _dims(v):
    return " x ".join(_num(x) for x in v)


def _rule_label(rule):
    line = getattr(rule, "line", 0) or 0
    return f"rule '{rule.name}'" + (f" (line {line})" if line else "")


def _region_text(region):
    if "box" in region:
        c, s = region["box"]
        return f"box at {_vec(c)} of size {_dims(s)}"
    c, r, h = region["cylinder"]
    return f"cylinder at {_vec(c)} of radius {_num(r)}, height {_num(h)}"


# ---- matching --------------------------------------------------------------------------
def _position(obj, origin_inv):
    return (origin_inv @ np.asarray(obj.pose, dtype=float)[:, 3])[:3]


def _in_region(p, region):
    if "box" in region:
        c, s = (np.asarray(v, dtype=float) for v in region["box"])
        return bool(np.all(np.abs(p - c) <= s / 2.0 + REGION_TOLERANCE))
    c, r, h = region["cylinder"]
    d = p - np.asarray(c, dtype=float)
    return bool(math.hypot(d[0], d[1]) <= float(r) + REGION_TOLERANCE
                and abs(d[2]) <= float(h) / 2.0 + REGION_TOLERANCE)


def _misses(rule, obj, origin_inv):
    """Why `obj` fails the rule's conditions (type, color, size, region): [] if it passes."""
    why = []
    want, have = getattr(rule, "type", None), getattr(obj, "type", "") or ""
    if want is not None and have != want:
        why.append(f"is of type '{have}', not '{want}'" if have else f"has no type (the rule wants '{want}')")
    want, have = getattr(rule, "color", None), getattr(obj, "color", "") or ""
    if want is not None and have != want:
        why.append(f"is {have}, not {want}" if have else f"has no colour (the rule wants {want})")
    smin, smax = getattr(rule, "size_min", None), getattr(rule, "size_max", None)
    if smin is not None or smax is not None:
        e = object_extents(obj)
        if e is None:
            why.append("has no bounded shape to size")
        else:
            lo = None if smin is None else np.sort(np.asarray(smin, dtype=float))[::-1]
            hi = None if smax is None else np.sort(np.asarray(smax, dtype=float))[::-1]
            if (lo is not None and np.any(e < lo - SIZE_TOLERANCE)) or (
                    hi is not None and np.any(e > hi + SIZE_TOLERANCE)):
                if lo is not None and hi is not None:
                    bounds = f"not between {_dims(lo)} and {_dims(hi)} m"
                elif lo is not None:
                    bounds = f"not at least {_dims(lo)} m"
                else:
                    bounds = f"not at most {_dims(hi)} m"
                why.append(f"is {_dims(e)} m, {bounds}")
    region = getattr(rule, "region", None)
    if region:
        p = _position(obj, origin_inv)
        if not _in_region(p, region):
            why.append(f"is at {_vec(p)} from the task origin, outside the {_region_text(region)}")
    return why


def resolve_rule(rule, objects, origin, taken=None):
    """The id of the object `rule` matches among `objects` (id -> object with pose, shapes,
    type, color) not in `taken` (id -> the descriptor that matched it); RuleError if none,
    several without an order, or fewer than rank + 1."""
    taken = taken or {}
    origin_inv = np.linalg.inv(np.asarray(origin, dtype=float))
    label = _rule_label(rule)
    candidates, missed = [], []
    for oid in sorted(objects):
        why = _misses(rule, objects[oid], origin_inv)
        if why:
            missed.append((len(why), oid, why))
        elif oid in taken:          # the nearest miss of all: it would match
            missed.append((0, oid, [f"is matched by '{taken[oid]}' already"]))
        else:
            candidates.append(oid)
    near, far = getattr(rule, "nearest_to", None), getattr(rule, "farthest_from", None)
    point = near if near is not None else far
    rank = int(getattr(rule, "rank", 0) or 0)
    if not candidates:
        if not objects:
            raise RuleError(f"{label} matches no object: the planning scene has no objects",
                            descriptor=rule.name)
        missed.sort()
        shown = [f"{oid} {' and '.join(why)}" for _, oid, why in missed[:MISSES_SHOWN]]
        more = len(missed) - MISSES_SHOWN
        text = "; ".join(shown) + (f"; and {more} more" if more > 0 else "")
        raise RuleError(f"{label} matches no object: {text}", descriptor=rule.name)
    if point is None:
        if len(candidates) > 1:
            raise RuleError(f"{label} matches {len(candidates)} objects: {', '.join(candidates)}; "
                            f"add nearest_to or a region", descriptor=rule.name)
        return candidates[0]
    point = np.asarray(point, dtype=float)
    dist = {oid: float(np.linalg.norm(_position(objects[oid], origin_inv) - point)) for oid in candidates}
    order = sorted(candidates, key=lambda oid: (dist[oid] if near is not None else -dist[oid], oid))
    if rank >= len(order) or rank < 0:
        which = "nearest to" if near is not None else "farthest from"
        listed = ", ".join(f"{oid} ({_num(dist[oid])} m)" for oid in order)
        raise RuleError(f"{label} asks for rank {rank} {which} {_vec(point)}, but only {len(order)} "
                        f"object{'s' if len(order) != 1 else ''} match{'es' if len(order) == 1 else ''}: {listed} "
                        f"(rank counts from 0)", descriptor=rule.name)
    return order[rank]


def resolve(task, objects, origin):
    """descriptor name -> object id for every descriptor of the task, in declaration order:
    an id resolves to itself (it must be an object of the scene), a rule (task.rules) to the
    object it matches among those no earlier descriptor matched. RuleError otherwise."""
    rules = getattr(task, "rules", None) or {}
    names = list(getattr(task, "object_descriptors", None) or [])
    names += [n for n in rules if n not in names]
    out, taken = {}, {}
    for name in names:
        rule = rules.get(name)
        if rule is None:
            if name not in objects:
                listed = ", ".join(sorted(objects)) or "none"
                raise RuleError(f"object descriptor '{name}' is not an object of the planning scene "
                                f"(objects: {listed})", descriptor=name)
            if name in taken:
                by = rules.get(taken[name])
                by = _rule_label(by) if by is not None else f"descriptor '{taken[name]}'"
                raise RuleError(f"object descriptor '{name}' is the object {by} "
                                f"matched; declare '{name}' before the rule, or narrow the rule",
                                descriptor=name)
            oid = name
        else:
            oid = resolve_rule(rule, objects, origin, taken)
        out[name] = oid
        taken[oid] = name
    return out


def matched_text(task, matches):
    """'rules matched: red_part -> red_box, ...' for the rules among `matches` ('' if none)."""
    rules = getattr(task, "rules", None) or {}
    pairs = [f"{n} -> {oid}" for n, oid in matches.items() if n in rules]
    return ("rules matched: " + ", ".join(pairs)) if pairs else ""
