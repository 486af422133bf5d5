"""Is a place physically valid? A placed object may not penetrate any other object (the
table, a stacked box, a box still waiting to be picked) by more than a stated tolerance, and
it must rest on something: lowered by a few millimetres it would press into a support
(FCL's contact depths; planes by their signed gap). Problems name the objects."""
from dataclasses import dataclass

import fcl
import numpy as np

from .checker import _SCRATCH_LOCK, _plane_gap, make_geometry

PENETRATION_TOLERANCE = 0.001      # m a place may overlap another object (recording noise)
SUPPORT_GAP = 0.002                # m a place may hover above its support
DROP = 0.004                       # m the support test lowers the object by


@dataclass
class PlaceProblem:
    kind: str                      # "penetration" or "unsupported"
    other: str                     # the object penetrated ("" when unsupported)
    depth: float                   # m
    text: str


def _depth(ga, ta, gb, tb):
    """How deep two shapes overlap (0 when apart or touching)."""
    if ga.plane is not None and gb.plane is not None:
        return 0.0
    if ga.plane is not None or gb.plane is not None:
        shape, t, plane, tp = (ga, ta, gb, tb) if gb.plane is not None else (gb, tb, ga, ta)
        n = tp[:3, :3] @ plane.plane[0]
        return max(0.0, -_plane_gap(shape, t, n, plane.plane[1] + n @ tp[:3, 3]))
    res = fcl.CollisionResult()
    with _SCRATCH_LOCK:          # the shapes' reusable collision objects (see checker.py)
        hit = fcl.collide(ga.scratch(0, ta), gb.scratch(1, tb),
                          fcl.CollisionRequest(num_max_contacts=16, enable_contact=True), res)
    if not hit:
        return 0.0
    return max((float(c.penetration_depth) for c in res.contacts), default=0.0)


def overlap(shapes_a, pose_a, shapes_b, pose_b):
    """Deepest overlap between two objects' shapes ((kind, dims, pose) in each object's frame)."""
    a = [(make_geometry(k, d), pose_a @ p) for k, d, p in shapes_a]
    b = [(make_geometry(k, d), pose_b @ p) for k, d, p in shapes_b]
    return max((_depth(ga, ta, gb, tb) for ga, ta in a for gb, tb in b), default=0.0)


def check_place(oid, shapes, pose, others, tolerance=PENETRATION_TOLERANCE, gap=SUPPORT_GAP,
                drop=DROP, up=(0.0, 0.0, 1.0)):
    """Problems (empty when valid) of object `oid` (its shapes) placed at `pose` among
    `others`: id -> (shapes, pose), the scene as it is at that moment. `up` is the planning
    frame's up direction (gravity is -up)."""
    up = np.asarray(up, float) / np.linalg.norm(up)
    depths = {other: overlap(shapes, pose, s, p) for other, (s, p) in others.items() if other != oid}
    problems = [PlaceProblem("penetration", other, d,
                             f"the place puts '{oid}' {1000 * d:.1f} mm into '{other}' (more than the "
                             f"{1000 * tolerance:.1f} mm allowed)")
                for other, d in sorted(depths.items(), key=lambda kv: -kv[1]) if d > tolerance]
    if problems:
        return problems
    lowered = pose.copy()
    lowered[:3, 3] -= up * (gap + drop)
    for other, (s, p) in others.items():
        if other != oid and overlap(shapes, lowered, s, p) - depths[other] > drop / 2:
            return []                                  # something is below it within the gap
    return [PlaceProblem("unsupported", "", 0.0,
                         f"the place leaves '{oid}' resting on nothing (no object or table within "
                         f"{1000 * gap:.1f} mm below it)")]
