"""From the dense planned trajectory to the few via points a controller program needs,
without losing the verified safety.

A controller moves between two joint targets on a joint-linear, synchronised path (MoveAbsJ,
MOVJ, PTP, J). Each stage of the plan is reduced on its own (Douglas-Peucker in joint space):
the straight joint line between two planned points replaces the stretch between them only if

- the TCP stays within the stage's tolerance of the planned TCP path (straight stages:
  approach, lift, place, retreat; free motions: the rest),
- the line is collision-free, checked densely with the project's collision world (no point
  of any link or of the held object moves more than `max_motion` between checks; the bound
  comes from the joint steps and each joint's reach, not from sampling), with the allowed
  contacts of the planner's verification (the held object on its support while lifting and
  placing) and the objects where the task has put them (attached between grasp and release),
- and it keeps the planner's clearance: nowhere closer to the scene than the planned stretch
  came, or than `clearance` where the plan kept more (less `slack`). The planned stretch is
  its points joined by joint lines (as a controller interpolates them), so what it kept is
  measured on those lines too, not only at the points: a plan passing an obstacle between
  two points kept what it came to there.

Otherwise the stretch is split at the planned point farthest from the line. Every gripper
action (open, close, release) and every stage boundary is a via point; the arm stops at the
start, at each gripper action and at the end. The other vias are blended when the region the
controller may cut the corner through is free: with each blend starting no earlier than half
way along the move before and ending no later than half way along the move after, every
configuration of the corner lies in v + a (m1 - v) + b (m2 - v), a, b in [0, 1], m1 and m2 the
midpoints of the two moves; that region is checked on a grid as fine as the lines. Where it
is not free, the via becomes a stop. The reduced path (with its gripper actions) is finally
replayed by the planner's own verification (task.verify); any problem refuses the export.

The path stages (trajectory, articulate, insert: the held object follows a Cartesian path at a
path speed) become linear moves instead, reduced on the TCP path (linear.py); the arm stops
where such a stage begins and ends, and where the plan comes to rest in it.
"""
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ..collision.planning_world import PlanningWorld
from ..task.trajectory import Segment, Trajectory
from ..task.verify import CONTACT_STAGES, link_radii, verify
from ..transforms import invert
from .plan_input import GRIPPER_STAGES, PATH_STAGES, STRAIGHT_STAGES, ExportError, stage_kind


@dataclass
class Move:
    """A joint move to planned point `point` (arm joints `q`, rad); with `linear`, a linear
    move of the TCP to `pose` (the TCP in the controller's base frame, 4x4, m) at
    `tcp_speed` (m/s), ending in configuration `q`."""
    point: int
    q: np.ndarray
    stop: bool
    duration: float            # planned time from the previous target (s); 0 for the first move
    speed: float               # share of the axes' maximum speed the leading axis needs (0, 1], controller axes
    stage: str
    keyframe: int
    keyframe_type: str
    object_id: str
    first: bool = False        # to the start configuration, from wherever the robot stands
    allowed: frozenset = field(default=frozenset(), repr=False)
    required: float = field(default=0.0, repr=False)
    linear: bool = False
    pose: np.ndarray = field(default=None, repr=False)
    tcp_speed: float = 0.0


@dataclass
class GripperAction:
    point: int                 # the planned point the gripper stage ends at
    action: str                # "open" or "close"
    stage: str
    keyframe: int
    object_id: str


@dataclass
class ReductionStats:
    planned_points: int = 0
    moves: int = 0
    stops: int = 0
    blended: int = 0
    corners_stopped: int = 0   # vias that became stops because their corner region is not free
    gripper_actions: int = 0
    max_deviation_m: float = 0.0          # TCP, joint-linear path against the planned path
    max_deviation_rad: float = 0.0        # arm joints (Euclidean), same
    max_corner_deviation_m: float = 0.0   # TCP, the checked corner regions against the planned path
    planned_clearance_m: float = math.inf
    clearance_m: float = math.inf         # of the joint-linear path and the corner regions
    clearance_cap_m: float = 0.0
    checked_configurations: int = 0
    check_seconds: float = 0.0
    verified: bool = False
    linear_moves: int = 0                 # of the moves, the linear ones (path stages)
    max_path_deviation_m: float = 0.0     # TCP, the linear moves' lines against the planned TCP path
    max_path_deviation_rad: float = 0.0   # tool orientation, same


@dataclass
class Reduction:
    joint_names: list          # arm joints, controller order
    steps: list                # Move and GripperAction, in program order
    stats: ReductionStats
    dense: Trajectory = None   # the reduced path as checked (arm and fingers)

    @property
    def moves(self):
        return [s for s in self.steps if isinstance(s, Move)]


class _World(PlanningWorld):
    """PlanningWorld with a distance query under a set of allowed contacts."""

    def distance(self, state, allowed):
        self._use(self._known(allowed))
        return self.checker.min_distance(state)


class _Scene:
    """Two collision worlds kept in step: the exact one (the planner's verification rules)
    and a padded one (padding = the clearance cap) for the clearance, which ignores the links
    fixed to the root (they never move)."""

    def __init__(self, cell, objects, cap):
        self.cell, self.cap = cell, cap
        self.exact = _World(cell.model, cell.disabled_pairs)
        self.clear = _World(cell.model, cell.disabled_pairs, padding=cap)
        for w in (self.exact, self.clear):
            w.set_world(objects)
        model = cell.model
        self.fixed = [l for l in self.clear.checker.collision_links if model.rigidly_attached(l)[0] == model.root]
        for oid in objects:
            for link in self.fixed:
                self.clear.checker.allow(link, oid)
        self.held = {}                    # object -> (link, link_to_object)
        self.pick_support = frozenset()

    def attach(self, obj, link, t_link):
        t_obj = self.exact.object_pose(obj)
        to_obj = invert(t_link) @ t_obj
        self.pick_support = frozenset((obj, o) for o in self.exact.objects_near(obj, t_obj, self.cell.support_distance))
        for w in (self.exact, self.clear):
            w.attach(obj, link, to_obj, touch_links=self.cell.gripper_links)
        self.held[obj] = (link, to_obj)

    def detach(self, obj, t_link):
        if obj not in self.held:
            raise ExportError(f"the plan releases '{obj}', which it does not hold")
        _, to_obj = self.held.pop(obj)
        pose = t_link @ to_obj
        for w in (self.exact, self.clear):
            w.detach(obj, pose)
        return pose

    def place_support(self, obj, t_link):
        """Objects the held object will touch when released with its link at t_link."""
        _, to_obj = self.held[obj]
        return frozenset((obj, o) for o in self.exact.objects_near(obj, t_link @ to_obj, self.cell.support_distance))

    def collisions(self, qs, names, allowed):
        """(index of the first colliding configuration, pairs) or None."""
        hits = self.exact.in_collision_batch(qs, names, allowed=allowed)
        if not hits.any():
            return None
        i = int(np.argmax(hits))
        return i, self.exact.contacts(dict(zip(names, qs[i])), allowed=allowed)

    def clearances(self, qs, names, allowed, stop_below=-math.inf, grid=None, step=0.0):
        """Lower bounds of each configuration's distance to the scene (at most `cap`); returns
        early, with the pair, at the first configuration found below `stop_below`.

        Without `grid`, every configuration the padded check flags (closer than `cap`) gets its
        exact distance. With `grid` (the configurations are a row-major grid of that shape, or
        a line of shape (n, 1), and one step along either axis moves no point of the robot more
        than `step`), distance is Lipschitz: a configuration k steps (city-block) from one at
        distance d is at least d - k * step away, so exact distances are computed only where
        these bounds do not already prove `stop_below`."""
        d = np.full(len(qs), self.cap)
        if self.cap <= 0:
            return d, None
        flagged = self.clear.in_collision_batch(qs, names, allowed=allowed)
        idx = np.flatnonzero(flagged)
        if not len(idx):
            return d, None
        if grid is None or step <= 0 or stop_below <= 0:
            pair = None
            for i in idx.tolist():
                di, p = self.clear.distance(dict(zip(names, qs[i])), allowed)
                d[i] = min(self.cap, di + self.cap)
                if d[i] < stop_below:
                    return d, (i, p)
                if pair is None or d[i] <= d[pair[0]]:
                    pair = (i, p)
            return d, pair
        rows, cols = grid
        steps_to_free = _city_block(~flagged.reshape(rows, cols)).ravel()
        lower = np.where(flagged, self.cap - steps_to_free * step, self.cap)
        coords = np.stack(np.unravel_index(np.arange(len(qs)), (rows, cols)), axis=1)
        pair = None
        while True:
            todo = np.flatnonzero(flagged & (lower < stop_below))
            if not len(todo):
                break
            i = int(todo[np.argmin(lower[todo])])
            di, p = self.clear.distance(dict(zip(names, qs[i])), allowed)
            di = min(self.cap, di + self.cap)
            if di < stop_below:
                lower[i] = di
                return lower, (i, p)
            if pair is None or di <= lower[pair[0]]:
                pair = (i, p)
            k = np.abs(coords[todo] - coords[i]).sum(axis=1)
            lower[todo] = np.maximum(lower[todo], di - k * step)
            lower[i] = di
        return lower, pair


MIN_LINEAR_PATH_M = 0.002      # a path stage whose TCP moves less (turning about the TCP) keeps joint moves
MIN_TCP_SPEED = 0.001          # m/s, the slowest linear move written


@dataclass
class _At:
    """A planned point as the start of a move (for a corner at the first via of a stage)."""
    point: int


def _city_block(free):
    """City-block distance (in grid steps) of every cell to the nearest True cell."""
    big = free.size + 1
    d = np.where(free, 0, big).astype(float)
    ar = np.arange(d.shape[1])
    for _ in range(2):
        for i in range(d.shape[0]):
            if i:
                d[i] = np.minimum(d[i], d[i - 1] + 1)
            d[i] = np.minimum.accumulate(d[i] - ar) + ar
        d = d[::-1, ::-1]
        ar = np.arange(d.shape[1])
    return d


def _to_polyline(points, poly):
    """Distance of each point to the polyline `poly` (its segments)."""
    if len(poly) == 1:
        return np.linalg.norm(points - poly[0], axis=1)
    a, b = poly[:-1], poly[1:]
    ab = b - a
    den = np.einsum("ij,ij->i", ab, ab)
    rel = points[:, None, :] - a[None, :, :]
    s = np.where(den > 0, np.einsum("kij,ij->ki", rel, ab) / np.where(den > 0, den, 1.0), 0.0)
    s = np.clip(s, 0.0, 1.0)
    near = a[None, :, :] + s[:, :, None] * ab[None, :, :]
    return np.linalg.norm(points[:, None, :] - near, axis=2).min(axis=1)


def _hausdorff(p, q):
    """Hausdorff distance between two polylines (vertices of each against the other's segments)."""
    return max(float(_to_polyline(p, q).max()), float(_to_polyline(q, p).max()))


def _reach(model, names, arm_cols, links, attach_link, held_reach):
    """Per joint of `names`, a bound on how far any point of a link (or of the held object)
    below it lies from the joint: the sum of the joint origins' offsets on the way down plus
    the link's own radius. A joint step dq then moves no point more than dq * reach."""
    radii = link_radii(model, links)
    reach = np.zeros(len(names))
    index = {n: i for i, n in enumerate(names)}
    bodies = [(l, radii[l]) for l in links] + ([(attach_link, held_reach)] if held_reach > 0 else [])
    for link, r in bodies:
        # walk from the link up to the root, adding up the joints' origin offsets
        path, below = [], link
        while True:
            j = model.parent_joint(below)
            if j is None:
                break
            path.append(j)
            below = j.parent
        acc = r
        for j in path:                       # from the link upwards
            if j.name in index and j.movable:
                k = index[j.name]
                reach[k] = max(reach[k], 1.0 if j.type == "prismatic" else acc)
            acc += float(np.linalg.norm(j.origin[:3, 3]))
    return reach


class Reducer:
    def __init__(self, plan, cell, objects, settings=None):
        self.plan, self.cell, self.objects = plan, cell, objects
        cfg = settings or cell.config
        self.cfg = cfg
        self.names = plan.joint_names
        missing = [j for j in cell.arm_joints if j not in self.names]
        if missing:
            raise ExportError(f"the plan has no values for the arm joints {missing} of cell '{cell.name}'")
        self.arm = [self.names.index(j) for j in cell.arm_joints]
        self.q = plan.positions
        self.t = plan.times
        self.scene = _Scene(cell, objects, cfg.clearance_m)
        tf = cell.model.link_transforms_batch(self.names, self.q)
        self.tcp = tf[cell.tcp][:, :3, 3]
        self.t_attach = tf[cell.attach_link]
        model = cell.model
        self.links = [l for l in model.links if model.links[l].collisions]
        self.base_reach = _reach(model, self.names, self.arm, self.links, cell.attach_link, 0.0)
        self.reach = self.base_reach
        self.stats = ReductionStats(planned_points=len(self.t), clearance_cap_m=cfg.clearance_m)
        self.dplan = np.full(len(self.t), np.nan)
        self._dense = []                     # (configs, stage segment info) of the checked path
        self._path_stages = None             # linear.PathStages, made at the first path stage

    # geometry helpers -----------------------------------------------------------------
    def _steps(self, dq):
        """(sub-steps, how far a point moves at most per sub-step) for a joint-space
        displacement dq (over all joints), so that no point moves more than max_motion
        between checks."""
        bound = float(np.abs(dq) @ self.reach)
        n = max(1, int(math.ceil(bound / self.cfg.max_motion_m)))
        return n, bound / n

    def _line(self, qa, qb):
        n, step = self._steps(qb - qa)
        s = np.linspace(0.0, 1.0, n + 1)[:, None]
        return qa + (qb - qa) * s, step

    def _tcp_of(self, qs):
        tf = self.cell.model.link_transforms_batch(self.names, qs)
        return tf[self.cell.tcp][:, :3, 3]

    def _deviation(self, a, b, line):
        """(TCP Hausdorff distance between the planned stretch a..b and the line, joint-space
        distance likewise, index of the planned point farthest from the line in joints);
        both paths taken as polylines (the plan between its points as the controller of a
        ROS driver would interpolate it, the line at its check resolution)."""
        dev_m = _hausdorff(self.tcp[a:b + 1], self._tcp_of(line))
        dev_rad = _hausdorff(self.q[a:b + 1][:, self.arm], line[:, self.arm])
        # split candidate: farthest from the line at the same progress along it
        qa, qb = self.q[a][self.arm], self.q[b][self.arm]
        seg = qb - qa
        denom = float(seg @ seg)
        inner = self.q[a + 1:b][:, self.arm]
        if len(inner) and denom > 0:
            s = np.clip((inner - qa) @ seg / denom, 0.0, 1.0)
            off = np.linalg.norm(inner - (qa + s[:, None] * seg), axis=1)
            split = a + 1 + int(np.argmax(off)) if off.max() > 1e-9 else (a + b) // 2
        else:
            split = (a + b) // 2
        return dev_m, dev_rad, split

    # the stages ---------------------------------------------------------------------------
    def _planned_clearance(self, a, b, allowed):
        """Smallest clearance of the planned stretch a..b (its points and the joint lines
        between them) under the stage's rules (computed once per stage: a boundary point
        counts under each of its stages' rules)."""
        first, d, chords = self._stage_d
        out = float(d[a - first:b - first + 1].min())
        if b > a:
            out = min(out, float(chords[a - first:b - first].min()))
        return out

    def _begin_stage(self, a, b, allowed):
        d, _ = self.scene.clearances(self.q[a:b + 1], self.names, allowed)
        # between two points nearer than the cap the plan's line may come nearer still
        chords = np.full(max(0, b - a), np.inf)
        for i in np.flatnonzero((d[:-1] < self.scene.cap) & (d[1:] < self.scene.cap)):
            line, _ = self._line(self.q[a + i], self.q[a + i + 1])
            if len(line) > 2:
                chords[i] = float(self.scene.clearances(line[1:-1], self.names, allowed)[0].min())
        self._stage_d = (a, d, chords)
        self.dplan[a:b + 1] = np.fmin(self.dplan[a:b + 1], d)
        if len(chords):
            self.dplan[a:b] = np.fmin(self.dplan[a:b], chords)

    def _chord(self, a, b, kind, allowed):
        """(None, info) if the line a -> b may replace the plan, else (why, split point)."""
        line, step = self._line(self.q[a], self.q[b])
        tol = self.cfg.straight_tolerance_m if kind in STRAIGHT_STAGES else \
            self.cfg.path_tolerance_m if kind in PATH_STAGES else self.cfg.free_tolerance_m
        dev_m, dev_rad, split = self._deviation(a, b, line)
        if dev_m > tol:
            return f"deviates {dev_m * 1000:.1f} mm (tolerance {tol * 1000:.1f} mm)", split, None
        self.stats.checked_configurations += len(line)
        hit = self.scene.collisions(line, self.names, allowed)
        if hit:
            i, pairs = hit
            return (f"the joint line from point {a} to {b} collides ({', '.join(' - '.join(p) for p in pairs)}) "
                    f"{100.0 * i / max(1, len(line) - 1):.0f} % along"), split, None
        planned = self._planned_clearance(a, b, allowed)
        required = max(0.0, min(self.cfg.clearance_m, planned) - self.cfg.clearance_slack_m)
        d, pair = self.scene.clearances(line, self.names, allowed, stop_below=required, grid=(len(line), 1),
                                        step=step)
        if d.min() < required:
            i, p = pair
            return (f"the joint line from point {a} to {b} comes within {d[i] * 1000:.1f} mm of the scene "
                    f"({' - '.join(p)}), the plan kept {planned * 1000:.1f} mm"), split, None
        return None, split, (line, dev_m, dev_rad, float(d.min()), required)

    def _reduce_stage(self, a, b, kind, allowed):
        """Planned points (after a, ending with b) the joint lines of this stage go through,
        with each line's checked configurations."""
        why, split, info = self._chord(a, b, kind, allowed)
        if why is None:
            return [(b, info)]
        if b - a <= 1:
            raise ExportError(f"stage '{self._stage_at(b)}' (points {a}-{b}): {why}; these are consecutive planned "
                              f"points, so the plan itself fails the check in this scene: not exported")
        if split <= a or split >= b:
            split = (a + b) // 2
        return self._reduce_stage(a, split, kind, allowed) + self._reduce_stage(split, b, kind, allowed)

    def _stage_at(self, k):
        for s in self.plan.segments:
            if s.first_point <= k <= s.last_point:
                return s.stage
        return "start"

    def _allowed(self, kind, seg):
        allowed = set()
        if kind == "lift":
            allowed |= self.scene.pick_support
        elif kind in ("place", "release"):
            nxt = next((s for s in self.plan.segments if s.first_point >= seg.first_point
                        and stage_kind(s.stage) == "release"), None)
            if nxt is not None and self.scene.held:
                obj = nxt.object_id
                if obj in self.scene.held:
                    allowed |= self.scene.place_support(obj, self.t_attach[nxt.last_point])
        elif kind in PATH_STAGES:
            # the held object may touch what it moves along (the planner's verification)
            points = sorted(set(range(seg.first_point - 1, seg.last_point + 1, 3)) | {seg.last_point})
            for obj, (_, to_obj) in self.scene.held.items():
                for i in points:
                    allowed |= {(obj, o) for o in self.scene.exact.objects_near(obj, self.t_attach[i] @ to_obj,
                                                                                self.cell.support_distance)}
        if kind in CONTACT_STAGES:
            allowed |= {(o, l) for o in self.objects for l in self.cell.gripper_links}
        return frozenset(allowed)

    def _held_reach(self):
        r = 0.0
        for obj, (_, to_obj) in self.scene.held.items():
            r = max(r, float(np.linalg.norm(to_obj[:3, 3])) + self.scene.exact.bounding_radius(obj))
        return r

    def _corner(self, prev, via, nxt):
        """(region free, TCP distance of the region from the planned path, clearance)."""
        v = self.q[via.point]
        m1 = (self.q[prev.point] + v) / 2.0
        m2 = (self.q[nxt.point] + v) / 2.0
        (na, sa), (nb, sb) = self._steps(m1 - v), self._steps(m2 - v)
        a = np.arange(1, na + 1) / na
        b = np.arange(1, nb + 1) / nb
        grid = (v[None, None, :] + a[:, None, None] * (m1 - v)[None, None, :]
                + b[None, :, None] * (m2 - v)[None, None, :]).reshape(-1, len(v))
        allowed = via.allowed & nxt.allowed
        required = min(via.required, nxt.required)
        self.stats.checked_configurations += len(grid)
        if self.scene.collisions(grid, self.names, allowed):
            return False, 0.0, 0.0
        d, _ = self.scene.clearances(grid, self.names, allowed, stop_below=required, grid=(na, nb),
                                     step=max(sa, sb))
        if d.min() < required:
            return False, 0.0, 0.0
        # how far the corner may stray: the region's TCP points against the planned stretch
        coarse = grid.reshape(na, nb, -1)[np.linspace(0, na - 1, min(na, 9)).astype(int)][
            :, np.linspace(0, nb - 1, min(nb, 9)).astype(int)].reshape(-1, len(v))
        tcp = self._tcp_of(coarse)
        planned = self.tcp[prev.point:nxt.point + 1]
        dev = float(np.linalg.norm(tcp[:, None, :] - planned[None, :, :], axis=2).min(axis=1).max())
        return True, dev, float(d.min())

    # the whole plan -----------------------------------------------------------------------
    def run(self):
        t0 = time.perf_counter()
        cfg, plan, stats = self.cfg, self.plan, self.stats
        first = plan.segments[0]
        start = Move(0, self.q[0][self.arm].copy(), True, 0.0, cfg.first_move_percent / 100.0, "start",
                     first.keyframe_index, first.keyframe_type, first.object_id, first=True)
        steps, stretch = [start], [start]
        dense_q, dense_t, dense_segs, events = [self.q[:1]], [self.t[:1]], [], []
        count = 1
        for seg in plan.segments:
            kind = stage_kind(seg.stage)
            a, b = seg.first_point - 1, seg.last_point
            if kind in GRIPPER_STAGES:
                arm = self.q[a:b + 1][:, self.arm]
                if np.abs(arm - arm[0]).max() > 1e-6:
                    raise ExportError(f"stage '{seg.stage}' of keyframe {seg.keyframe_index} moves the arm while "
                                      f"the gripper acts; a program can only switch the gripper at a stop")
                self._corners(stretch)
                stretch[-1].stop = True
                steps.append(GripperAction(b, "close" if kind == "close" else "open", seg.stage,
                                           seg.keyframe_index, seg.object_id))
                # the gripper stage as planned (fingers moving, arm at rest) in the checked path
                dense_q.append(self.q[a + 1:b + 1])
                dense_t.append(self.t[a + 1:b + 1])
                dense_segs.append(Segment(seg.keyframe_index, seg.keyframe_type, seg.object_id, seg.stage,
                                          count, count + b - a - 1))
                count += b - a
                if kind == "close":
                    self.scene.attach(seg.object_id, self.cell.attach_link, self.t_attach[b])
                    events.append((count - 1, "attach", seg.object_id, self.cell.attach_link))
                elif kind == "release":
                    self.scene.detach(seg.object_id, self.t_attach[b])
                    events.append((count - 1, "detach", seg.object_id, self.cell.attach_link))
                self.reach = _reach(self.cell.model, self.names, self.arm, self.links, self.cell.attach_link,
                                    self._held_reach())
                stretch = [stretch[-1]]
                continue
            if np.abs(self.q[b] - self.q[a]).max() < 1e-9 and np.abs(self.q[a:b + 1] - self.q[a]).max() < 1e-9:
                # the arm stands still through this stage: keep the time, no move
                dense_q.append(self.q[a + 1:b + 1])
                dense_t.append(self.t[a + 1:b + 1])
                dense_segs.append(Segment(seg.keyframe_index, seg.keyframe_type, seg.object_id, seg.stage,
                                          count, count + b - a - 1))
                count += b - a
                continue
            allowed = self._allowed(kind, seg)
            self._begin_stage(a, b, allowed)
            if kind in PATH_STAGES and self._paths().path_length(a, b) >= MIN_LINEAR_PATH_M:
                self._corners(stretch)
                stretch[-1].stop = True
                moves, count = self._linear_stage(seg, a, b, allowed, steps, dense_q, dense_t, dense_segs, count)
                stretch = [moves[-1]]
                continue
            prev = a
            for point, (line, dev_m, dev_rad, clearance, required) in self._reduce_stage(a, b, kind, allowed):
                dt = float(self.t[point] - self.t[prev])
                # the share of the axes' speeds in the controller's axes (a J2/J3 linkage moves
                # the controller's J3 by the difference); the joint line is the same line
                # there, since the convention is affine
                to_ctrl = self.cell.convention.to_controller
                dq = np.abs(to_ctrl(self.q[point][self.arm]) - to_ctrl(self.q[prev][self.arm]))
                speed = float(np.max(dq / (dt * self.cell.velocity_limits)))
                mv = Move(point, self.q[point][self.arm].copy(), False, dt, speed, seg.stage, seg.keyframe_index,
                          seg.keyframe_type, seg.object_id, allowed=allowed, required=required)
                steps.append(mv)
                stretch.append(mv)
                stats.max_deviation_m = max(stats.max_deviation_m, dev_m)
                stats.max_deviation_rad = max(stats.max_deviation_rad, dev_rad)
                stats.clearance_m = min(stats.clearance_m, clearance)
                ts = self.t[prev] + (self.t[point] - self.t[prev]) * np.linspace(0, 1, len(line))
                dense_q.append(line[1:])
                dense_t.append(ts[1:])
                dense_segs.append(Segment(seg.keyframe_index, seg.keyframe_type, seg.object_id, seg.stage,
                                          count, count + len(line) - 2))
                count += len(line) - 1
                prev = point
        self._corners(stretch)
        stretch[-1].stop = True
        for mv in steps:
            if isinstance(mv, Move) and not cfg.blend:
                mv.stop = True
        moves = [s for s in steps if isinstance(s, Move)]
        stats.moves = len(moves)
        stats.stops = sum(1 for m in moves if m.stop)
        stats.blended = stats.moves - stats.stops
        stats.gripper_actions = sum(1 for s in steps if isinstance(s, GripperAction))
        stats.planned_clearance_m = float(np.nanmin(self.dplan)) if np.any(~np.isnan(self.dplan)) else math.inf
        q = np.vstack(dense_q)
        t = np.concatenate(dense_t)
        dense = Trajectory(list(self.names), t, q, None, None, dense_segs)
        dense.velocities = np.vstack([np.zeros((1, q.shape[1])), np.diff(q, axis=0) / np.diff(t)[:, None]])
        dense.accelerations = np.zeros_like(q)
        self._verify(dense, events)
        stats.check_seconds = time.perf_counter() - t0
        return Reduction(list(self.cell.arm_joints), steps, stats, dense)

    def _paths(self):
        if self._path_stages is None:
            from .linear import PathStages
            self._path_stages = PathStages(self)
        return self._path_stages

    def _linear_stage(self, seg, a, b, allowed, steps, dense_q, dense_t, dense_segs, count):
        """The linear moves of path stage a..b (appended to steps and the checked path);
        returns them and the new point count of the checked path."""
        from .linear import CORNER
        paths, stats = self._paths(), self.stats
        reduced, rests = paths.reduce(a, b, allowed, seg.stage)
        moves, prev = [], a
        to_ctrl = self.cell.convention.to_controller
        for point, (line, dev_m, dev_rad, clearance, required) in reduced:
            dt = float(self.t[point] - self.t[prev])
            dq = np.abs(to_ctrl(self.q[point][self.arm]) - to_ctrl(self.q[prev][self.arm]))
            speed = float(np.max(dq / (dt * self.cell.velocity_limits)))
            stop = point in rests or point == b or paths.turn_at(point, a, b) > CORNER
            mv = Move(point, self.q[point][self.arm].copy(), stop, dt, speed, seg.stage,
                      seg.keyframe_index, seg.keyframe_type, seg.object_id, allowed=allowed, required=required,
                      linear=True, pose=self.cell.tcp_in_base(paths.t_tcp[point]),
                      tcp_speed=max(MIN_TCP_SPEED, paths.cruise(prev, point)))
            steps.append(mv)
            moves.append(mv)
            stats.linear_moves += 1
            stats.max_path_deviation_m = max(stats.max_path_deviation_m, dev_m)
            stats.max_path_deviation_rad = max(stats.max_path_deviation_rad, dev_rad)
            stats.clearance_m = min(stats.clearance_m, clearance)
            ts = self.t[prev] + (self.t[point] - self.t[prev]) * np.linspace(0, 1, len(line))
            dense_q.append(line[1:])
            dense_t.append(ts[1:])
            dense_segs.append(Segment(seg.keyframe_index, seg.keyframe_type, seg.object_id, seg.stage,
                                      count, count + len(line) - 2))
            count += len(line) - 1
            prev = point
        # blend the vias where the plan keeps moving, if the corner region is free
        chain = [None] + moves
        for i in range(1, len(chain) - 1):
            via = chain[i]
            if via.stop:
                continue
            if not self.cfg.blend:
                via.stop = True
                continue
            before = chain[i - 1] if chain[i - 1] is not None else _At(a)
            ok, dev, clearance = paths.corner(before, via, chain[i + 1])
            if ok:
                stats.max_corner_deviation_m = max(stats.max_corner_deviation_m, dev)
                stats.clearance_m = min(stats.clearance_m, clearance)
            else:
                via.stop = True
                stats.corners_stopped += 1
        return moves, count

    def _corners(self, stretch):
        """Blend the interior vias of a stretch (between two stops) whose corner is free."""
        for i in range(1, len(stretch) - 1):
            via = stretch[i]
            if not self.cfg.blend:
                via.stop = True
                continue
            ok, dev, clearance = self._corner(stretch[i - 1], via, stretch[i + 1])
            if ok:
                self.stats.max_corner_deviation_m = max(self.stats.max_corner_deviation_m, dev)
                self.stats.clearance_m = min(self.stats.clearance_m, clearance)
            else:
                via.stop = True
                self.stats.corners_stopped += 1

    def _verify(self, dense, events):
        """The planner's own verification of the reduced path."""
        world = PlanningWorld(self.cell.model, self.cell.disabled_pairs)
        world.set_world(self.objects)
        places = {}
        for k, kind, obj, link in events:
            if kind == "detach":
                # the planned release configuration is kept exactly: the object must end where
                # the plan put it (within the planner's tolerances)
                places[k] = (obj, None)
        targets = self._release_poses()
        places = {k: (obj, targets[i]) for i, (k, (obj, _)) in enumerate(sorted(places.items()))}
        names = dense.joint_names
        vmax = np.array([self.cell.model.joints[j].velocity for j in names], float)
        problems = verify(dense, events, self.cell.model, world, places, vmax * (1 + 1e-6), self.cell.gripper_links,
                          max_motion=self.cfg.max_motion_m, support_distance=self.cell.support_distance)
        if problems:
            raise ExportError("the reduced path failed the planner's verification: " + "; ".join(problems[:3]))
        self.stats.verified = True

    def _release_poses(self):
        """Where the planned trajectory puts each released object (replayed on the plan)."""
        poses = {k: v.pose.copy() for k, v in self.objects.items()}
        held, out = {}, []
        for s in self.plan.segments:
            kind = stage_kind(s.stage)
            t_link = self.t_attach[s.last_point]
            if kind == "close":
                held[s.object_id] = invert(t_link) @ poses[s.object_id]
            elif kind == "release" and s.object_id in held:
                poses[s.object_id] = t_link @ held.pop(s.object_id)
                out.append(poses[s.object_id])
        return out


def reduce(plan, cell, objects, settings=None):
    """Reduction of a PlannedTask for an ExportCell with the scene's objects at their start
    poses (id -> object with .pose and .shapes); raises ExportError when the reduced path
    cannot be shown safe."""
    missing = {s.object_id for s in plan.segments if stage_kind(s.stage) in ("close", "release")} - set(objects)
    if missing:
        raise ExportError(f"the scene has no objects {sorted(missing)} that the plan picks")
    return Reducer(plan, cell, objects, settings).run()
