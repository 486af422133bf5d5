"""Blending: the arm stops only where the gripper acts (and at the start and the end); in
between, the stages (retreat, move to the pre-grasp, approach; lift, transport, place) are
one motion timed by TOPP-RA along one smooth path.

The path of such a section is the stages' joint paths end to end. Its corners are rounded
only on the free-motion side: at an OMPL via point a cubic Bezier replaces the stretch from
d1 before to d2 after it (each at most half way to the next corner, at most `max_blend` rad
of joint-space arc); where a free motion meets a straight (Cartesian) stage the curve lies
wholly on the free motion's side and arrives at (leaves) the straight stage's end along the
straight stage's own direction, so approach, lift, place and retreat keep their planned
joint path point for point. Corners inside a straight stage sharper than `max_turn` stay
stops (as before). A blend leaves the collision-checked free path, so the whole trajectory is
replayed by the planner's verification afterwards; a collision inside a blend halves that
blend (and after `rounds` tries turns the corner into a stop) and the plan is timed again.

Shortcuts: a straight stage only needs to be straight near the object, where the gripper
acts. The planner may give each piece of a section a shortcut path (planner.py: the lift and
the retreat kept for their first few mm, the descent for its last, one collision-checked
joint-space line between them), so the lift and the descent overlap the transport instead of
running in series with it. The section keeps the shortcut when no joint travels farther on
it, else whichever of its planned and its shortcut paths is faster; a shortcut the verification finds in collision is given up for the planned path
(the free motion OMPL found) and the program is timed again.

`Program` collects a task's arm stages and gripper actions and builds the timed trajectory
with its attach/detach events; `cycle_figures` gives the cycle time, its lower bound (each
joint's minimum time for its travel) and the time spent standing.
"""
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from . import timing
from .trajectory import TrajectoryBuilder

STRAIGHT_STAGES = ("approach", "lift", "place", "retreat")
GRIPPER_STAGES = ("open", "close", "release")
LINE_STEP = 0.05        # rad between the points of a shortcut line handed to timing
SHORTCUT = -1           # the key of a section's shortcut in `shrink` (0.0: given up)


def stage_kind(stage):
    return stage.removeprefix("regrasp_")


def is_straight(stage):
    return stage_kind(stage) in STRAIGHT_STAGES


@dataclass
class Corner:
    index: int                  # point of the section's path
    back: float                 # blend extent before (joint-space arc, rad)
    ahead: float                # and after
    turn: float                 # angle between the directions in and out (rad)


@dataclass
class SectionPath:
    points: np.ndarray          # (n, dof) the blended path
    labels: np.ndarray          # (n,) piece of each point (a junction point: the earlier piece)
    stops: list                 # indices of points where the arm comes to rest (besides the ends)
    blends: list                # (first, last, corner id) point ranges replaced by a blend
    corners: list = field(default_factory=list)


def _concat(paths):
    """The pieces' points end to end without repeated points; per point its piece."""
    pts, labels = [np.asarray(paths[0][0], float)], [0]
    for k, path in enumerate(paths):
        for q in np.asarray(path, float)[1:]:
            if np.abs(q - pts[-1]).max() > 1e-9:
                pts.append(q)
                labels.append(k)
    return np.array(pts), np.array(labels)


def _turns(d, lengths):
    """_turn between each pair of consecutive segments d[i], d[i + 1], all at once."""
    den = lengths[:-1] * lengths[1:]
    dot = np.einsum("ij,ij->i", d[:-1], d[1:])
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.where(den > 0, dot / np.where(den > 0, den, 1.0), 1.0)
    return np.arccos(np.clip(c, -1.0, 1.0))


def _point_at(pts, arc, s):
    """Point of the polyline at arc length s and the direction of its segment there."""
    k = int(np.clip(np.searchsorted(arc, s, side="right") - 1, 0, len(pts) - 2))
    seg = pts[k + 1] - pts[k]
    n = float(np.linalg.norm(seg))
    u = seg / n if n > 0 else seg
    return pts[k] + u * (s - arc[k]), u


def _bezier(p0, p1, p2, p3, step):
    chord = np.linalg.norm(p1 - p0) + np.linalg.norm(p2 - p1) + np.linalg.norm(p3 - p2)
    n = max(4, int(np.ceil(chord / step)))
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    return ((1 - t) ** 3) * p0 + 3 * ((1 - t) ** 2) * t * p1 + 3 * (1 - t) * t ** 2 * p2 + t ** 3 * p3, t[:, 0]


def section_path(stages, paths, blend=True, max_blend=0.5, corner_turn=0.02, max_turn=0.35,
                 shrink=None, step=0.02, zones=None):
    """The section's path with its corners rounded (see the module). `shrink` maps a corner
    id (its point index in the unblended path) to a factor on its blend (0: a stop);
    `zones[k]` = (start, end): how much joint-space arc of straight piece k a blend may take
    at its start and at its end (default none)."""
    pts, labels = _concat(paths)
    zones = zones or {}
    shrink = shrink or {}
    n = len(pts)
    if n < 3:
        return SectionPath(pts, labels, [], [], [])
    d = np.diff(pts, axis=0)
    seg_len = np.linalg.norm(d, axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg_len)])
    straight_piece = np.array([is_straight(st) for st in stages])
    straight_seg = straight_piece[labels[1:]]
    turns = _turns(d, seg_len)
    corners, stops = [], []
    for i in range(1, n - 1):
        th = turns[i - 1]
        free_in, free_out = not straight_seg[i - 1], not straight_seg[i]
        if not (free_in or free_out):
            if th > max_turn:
                stops.append(i)             # a sharp turn inside a straight stage: stop there
            continue
        if th > corner_turn or (labels[i] != labels[i + 1] and th > 1e-6):
            corners.append([i, free_in, free_out, th])
    if not blend:
        stops += [c[0] for c in corners if c[3] > max_turn]
        return SectionPath(pts, labels, sorted(stops), [], [])
    # extents: half way to the neighbouring corner (or a stop, or the ends), free side only
    marks = sorted([0, n - 1] + stops + [c[0] for c in corners])
    out = []
    for i, free_in, free_out, th in corners:
        f = shrink.get(i, 1.0)
        k = marks.index(i)
        back = 0.5 * (arc[i] - arc[marks[k - 1]])
        ahead = 0.5 * (arc[marks[k + 1]] - arc[i])
        if not free_in:          # into a straight stage only within its zone at that end
            back = min(back, zones.get(labels[i], (0.0, 0.0))[1])
        if not free_out:
            ahead = min(ahead, zones.get(labels[i + 1], (0.0, 0.0))[0])
        back, ahead = min(back, max_blend) * f, min(ahead, max_blend) * f
        if back + ahead < 1e-6:
            if th > max_turn or f == 0.0:
                stops.append(i)
            continue
        out.append(Corner(i, back, ahead, th))
    # build: walk the path, replacing each corner's span by its curve
    new_pts, new_labels, blends, new_stops = [pts[0]], [labels[0]], [], []
    stop_set = set(stops)
    ci, k = 0, 1
    while k < n:
        if ci < len(out) and arc[k] >= arc[out[ci].index] - out[ci].back - 1e-12:
            c = out[ci]
            i = c.index
            a, ua = _point_at(pts, arc, arc[i] - c.back) if c.back > 0 else (pts[i], d[i - 1] / seg_len[i - 1])
            b, ub = _point_at(pts, arc, arc[i] + c.ahead) if c.ahead > 0 else (pts[i], d[i] / seg_len[i])
            if c.back > 0 and c.ahead > 0:
                p1, p2 = a + (2.0 / 3.0) * c.back * ua, b - (2.0 / 3.0) * c.ahead * ub
            else:
                size = c.back + c.ahead
                p1, p2 = a + 0.5 * size * ua, b - 0.5 * size * ub
            curve, t = _bezier(a, p1, p2, b, step)
            split = c.back / (c.back + c.ahead)
            first = len(new_pts)
            for q, tt in zip(curve, t):
                if np.abs(q - new_pts[-1]).max() > 1e-9:
                    new_pts.append(q)
                    new_labels.append(labels[i] if tt <= split else labels[i + 1])
            blends.append((first, len(new_pts) - 1, i))
            while k < n and arc[k] <= arc[i] + c.ahead + 1e-12:
                k += 1
            ci += 1
            continue
        if np.abs(pts[k] - new_pts[-1]).max() > 1e-9:
            new_pts.append(pts[k])
            new_labels.append(labels[k])
        if k in stop_set:
            new_stops.append(len(new_pts) - 1)
        k += 1
    return SectionPath(np.array(new_pts), np.array(new_labels), sorted(set(new_stops)), blends, out)


def time_path(path, vmax, amax, dt, stops=()):
    """(ts, q, qd, qdd) of the path at rest at both ends and at the given stop points."""
    cuts = [0] + [s for s in stops if 0 < s < len(path) - 1] + [len(path) - 1]
    parts = [timing._parameterize_smooth(path[a:b + 1], vmax, amax, dt) for a, b in zip(cuts[:-1], cuts[1:])]
    ts, q, qd, qdd = [parts[0][0]], [parts[0][1]], [parts[0][2]], [parts[0][3]]
    for pt, pq, pqd, pqdd in parts[1:]:
        ts.append(ts[-1][-1] + pt[1:])
        q.append(pq[1:])
        qd.append(pqd[1:])
        qdd.append(pqdd[1:])
    return np.concatenate(ts), np.concatenate(q), np.concatenate(qd), np.concatenate(qdd), parts


def sample_labels(path, labels, parts, stops):
    """The piece of every timed sample: by the arc length travelled within its stretch."""
    cuts = [0] + [s for s in stops if 0 < s < len(path) - 1] + [len(path) - 1]
    out = [labels[0]]
    for (a, b), (_, q, _, _) in zip(zip(cuts[:-1], cuts[1:]), parts):
        sub = path[a:b + 1]
        chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(sub, axis=0), axis=1))])
        trav = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
        if trav[-1] > 0:
            trav *= chord[-1] / trav[-1]
        idx = np.clip(np.searchsorted(chord, trav - 1e-12, side="left"), 0, len(sub) - 1)
        out.extend(labels[a:b + 1][idx][1:])
    return np.maximum.accumulate(np.array(out))


class Program:
    """A task's arm stages and gripper actions in order, timed into one trajectory."""

    def __init__(self, joint_names, start, arm_cols, finger_cols, vmax_arm, amax_arm, vmax_fingers,
                 amax_fingers, dt, blend=True, max_blend=0.1, tcp=None, blend_zone=0.02, line_tolerance=0.002):
        """tcp: (N, arm dof) -> (N, 3) TCP positions; without it blends stay off the straight
        stages and there are no shortcuts. blend_zone (m): a blend may leave a straight stage
        only this near its end that meets a free motion (at most half the line); elsewhere the
        TCP stays within line_tolerance (m) of the line, checked on every sample."""
        self.tcp, self.blend_zone, self.line_tolerance = tcp, blend_zone, line_tolerance
        self.joint_names, self.start = list(joint_names), np.asarray(start, float)
        self.arm_cols, self.finger_cols = list(arm_cols), list(finger_cols)
        self.vmax_arm, self.amax_arm = np.asarray(vmax_arm, float), np.asarray(amax_arm, float)
        self.vmax_fingers, self.amax_fingers = np.asarray(vmax_fingers, float), np.asarray(amax_fingers, float)
        self.dt, self.blend, self.max_blend = dt, blend, max_blend
        self.items = []          # ("arm", stage, keyframe, path) / ("gripper", stage, keyframe, f_from, f_to, event)
        self._cache = {}

    def arm(self, stage, keyframe, path, short=None):
        """short: the piece's path in its section's shortcut (every piece of the section
        needs one), None: no shortcut."""
        self.items.append(("arm", stage, keyframe, np.asarray(path, float),
                           None if short is None else np.asarray(short, float)))

    def timed(self, stage, keyframe, ts, q, qd, qdd):
        """An arm stage timed by its keyframe kind (a held object's path at its speed), at rest
        at both ends: it separates sections like a gripper action."""
        self.items.append(("timed", stage, keyframe, np.asarray(ts, float), np.asarray(q, float),
                           np.asarray(qd, float), np.asarray(qdd, float)))

    def gripper(self, stage, keyframe, f_from, f_to, event=None):
        """event: None, or (kind, object, link) made at the action's end (attach/detach)."""
        self.items.append(("gripper", stage, keyframe, np.asarray(f_from, float), np.asarray(f_to, float), event))

    def _sections(self):
        """Items grouped: runs of arm stages between gripper actions. An action that moves
        nothing (opening an open gripper) still is a stop: its segment is part of the plan's
        stage sequence that the exporters and the clients read."""
        out, run = [], []
        for item in self.items:
            if item[0] == "arm":
                run.append(item)
                continue
            if run:
                out.append(("arm", run))
                run = []
            out.append((item[0], item))
        if run:
            out.append(("arm", run))
        return out

    @staticmethod
    def _shortcut(run):
        """The run with every piece's shortcut path (see the module), or None unless every
        piece has one."""
        if any(r[4] is None for r in run):
            return None
        return [(r[0], r[1], r[2], r[4], None) for r in run]

    def _time_section(self, sid, run, shrink):
        """(ts, q, qd, qdd, labels, sp, run): the section timed; `run` is the one timed (the
        planned one or its shortcut, whichever is faster and not given up)."""
        key = (sid, tuple(sorted(shrink.items())))
        if key not in self._cache:
            corners = {k: v for k, v in shrink.items() if k != SHORTCUT}
            short = self._shortcut(run) if shrink.get(SHORTCUT, 1.0) > 0 else None
            timed = None
            if short is not None:
                timed = self._time_run(short, corners)
                # the planned path is timed only when it could be faster: not when no joint travels
                # farther on the shortcut, nor when the shortcut takes no longer than its bound
                if not _travels_less(short, run) and timed[0][-1] > self._bound(run):
                    planned = self._time_run(run, corners)
                    if planned[0][-1] <= timed[0][-1]:
                        timed = planned
            if timed is None:
                timed = self._time_run(run, corners)
            self._cache[key] = timed
        return self._cache[key]

    def _bound(self, run):
        """A lower bound of any timing of the run's path: its slowest joint's minimum time."""
        q = np.concatenate([r[3] for r in run])
        return max(joint_minimum_time(q[:, i], self.vmax_arm[i], self.amax_arm[i]) for i in range(q.shape[1]))

    def _time_run(self, run, shrink):
        """The run's section path (its corners rounded within `shrink`) timed."""
        if True:
            stages = [r[1] for r in run]
            paths = [r[3] for r in run]
            sp = section_path(stages, paths, blend=self.blend, max_blend=self.max_blend,
                              shrink=shrink, zones=self._zones(run))
            ts, q, qd, qdd, parts = time_path(sp.points, self.vmax_arm, self.amax_arm, self.dt, sp.stops)
            if sp.blends:
                # rounding a sharp corner can take longer than stopping at it: keep the faster
                sp0 = section_path(stages, paths, blend=False)
                timed0 = time_path(sp0.points, self.vmax_arm, self.amax_arm, self.dt, sp0.stops)
                if timed0[0][-1] < ts[-1]:
                    sp, (ts, q, qd, qdd, parts) = sp0, timed0
            labels = sample_labels(sp.points, sp.labels, parts, sp.stops)
            return ts, q, qd, qdd, labels, sp, run

    def _zones(self, run):
        """Per straight piece: the joint-space arc at its start and at its end whose TCP lies
        within blend_zone of that end (and within half the line)."""
        if self.tcp is None or not self.blend:
            return {}
        out = {}
        for k, (_, stage, _, path, _) in enumerate(run):
            if not is_straight(stage) or len(path) < 2:
                continue
            x = self.tcp(path)
            length = float(np.linalg.norm(x[-1] - x[0]))
            zone = min(self.blend_zone, 0.5 * length)
            arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
            near_start = np.linalg.norm(x - x[0], axis=1) <= zone
            near_end = np.linalg.norm(x - x[-1], axis=1) <= zone
            start = arc[np.argmin(near_start) - 1] if not near_start.all() else 0.5 * arc[-1]
            end = arc[-1] - arc[len(x) - np.argmin(near_end[::-1])] if not near_end.all() else 0.5 * arc[-1]
            out[k] = (float(start), float(end))
        return out

    def line_problems(self, traj, where):
        """Samples of a straight stage farther than line_tolerance from its planned line and
        outside the blend zone at its ends (see __init__): Findings with their point."""
        from .verify import Finding
        if self.tcp is None:
            return []
        out = []
        pieces = {(r[1], r[2].index): r for run in self._run_of.values() for r in run}
        for seg in traj.segments:
                piece = pieces.get((seg.stage, seg.keyframe_index)) if is_straight(seg.stage) else None
                if piece is None:
                    continue
                ends = self.tcp(piece[3][[0, -1]])
                x = self.tcp(traj.positions[seg.first_point:seg.last_point + 1][:, self.arm_cols])
                u = ends[1] - ends[0]
                length = float(np.linalg.norm(u))
                if length == 0:
                    continue
                u /= length
                rel = x - ends[0]
                along = np.clip(rel @ u, 0.0, length)
                off = np.linalg.norm(rel - np.outer(along, u), axis=1)
                zone = min(self.blend_zone, 0.5 * length) if self.blend else 0.0
                in_zone = np.minimum(np.linalg.norm(x - ends[0], axis=1), np.linalg.norm(x - ends[1], axis=1)) <= zone
                bad = np.flatnonzero((off > self.line_tolerance) & ~in_zone)
                if len(bad):
                    k = seg.first_point + int(bad[0])
                    out.append(Finding(f"point {k} (stage '{seg.stage}'): the tool is {off[bad[0]] * 1000:.1f} mm off "
                                       f"its straight line (tolerance {self.line_tolerance * 1000:.1f} mm)", k))
        return out

    def build(self, verify=None, rounds=4):
        """(trajectory, events, problems): timed, and with `verify(traj, events)` replayed; a
        problem inside a blend shrinks it and the program is timed again."""
        sections = self._sections()
        shrink = {}
        for attempt in range(rounds + 2):
            traj, events, where = self._assemble(sections, shrink)
            problems = self.line_problems(traj, where)
            if not problems and verify is not None:
                problems = verify(traj, events)
            if not problems:
                return traj, events, problems
            point = getattr(problems[0], "point", None)
            sid = self._shortcut_at(where, point)
            if sid is not None:                 # give the shortcut up: the planned path, checked by OMPL
                shrink[sid] = {SHORTCUT: 0.0}
                continue
            hit = self._blend_at(where, point)
            if hit is None:
                return traj, events, problems
            sid, corner = hit
            f = shrink.setdefault(sid, {}).get(corner, 1.0)
            shrink[sid][corner] = 0.0 if attempt >= rounds - 1 else f * 0.5
        return traj, events, problems

    @staticmethod
    def _shortcut_at(where, point):
        """The section whose shortcut holds trajectory point `point` (None: none does)."""
        if point is None:
            return None
        for sid, first, sp, sample_of_path, short in where:
            if short and first <= point <= first + len(sample_of_path) - 1:
                return sid
        return None

    @staticmethod
    def _blend_at(where, point):
        """(section, corner) whose blend holds trajectory point `point` (or is nearest before it)."""
        if point is None:
            return None
        for sid, first, sp, sample_of_path, _ in where:
            if first <= point <= first + len(sample_of_path) - 1:
                k = int(sample_of_path[point - first])
                best = None
                for a, b, corner in sp.blends:
                    if a - 2 <= k <= b + 2:
                        return sid, corner
                    if b < k:
                        best = corner
                return None if best is None else (sid, best)
        return None

    def _assemble(self, sections, shrink):
        b = TrajectoryBuilder(self.joint_names, self.start)
        self._run_of = {sid: content for sid, (kind, content) in enumerate(sections) if kind == "arm"}
        events, where = [], []
        for sid, (kind, content) in enumerate(sections):
            if kind == "timed":
                _, stage, kf, ts, q, qd, qdd = content
                b.append(ts, q, qd, qdd, self.arm_cols, kf.index, kf.type, kf.object, stage)
                continue
            if kind == "gripper":
                _, stage, kf, f_from, f_to, event = content
                if np.abs(f_to - f_from).max() > 1e-9:
                    ts, q, qd, qdd = timing.straight_move(f_from, f_to, self.vmax_fingers, self.amax_fingers,
                                                          self.dt)
                else:
                    ts, q, qd, qdd = timing.cubic_move(f_from, f_to, self.vmax_fingers, self.amax_fingers, self.dt)
                b.append(ts, q, qd, qdd, self.finger_cols, kf.index, kf.type, kf.object, stage)
                if event is not None:
                    events.append((b.count - 1, event[0], event[1], event[2]))
                continue
            ts, q, qd, qdd, labels, sp, timed = self._time_section(sid, content, shrink.get(sid, {}))
            short = timed is not content
            content = self._run_of[sid] = timed
            first = b.count
            # nearest path point of each sample, for mapping a finding back to its blend
            where.append((sid, first - 1, sp, _nearest_path_points(sp.points, q), short))
            k, n = 1, len(ts)
            while k < n:
                e = k
                while e + 1 < n and labels[e + 1] == labels[k]:
                    e += 1
                _, stage, kf, _, _ = content[labels[k]]
                sl = slice(k - 1, e + 1)
                b.append(ts[sl] - ts[k - 1], q[sl], qd[sl], qdd[sl], self.arm_cols, kf.index, kf.type, kf.object,
                         stage)
                k = e + 1
        return b.build(), events, where


def _travels_less(short, run):
    """No joint travels farther along the shortcut's pieces than along the planned ones."""
    def travel(pieces):
        return sum(np.abs(np.diff(r[3], axis=0)).sum(axis=0) for r in pieces)
    return bool(np.all(travel(short) <= travel(run) + 1e-9))


@njit(cache=True)
def _nearest_path_points_kernel(path, q):
    out = np.zeros(q.shape[0], dtype=np.int64)
    j = 0
    for i in range(q.shape[0]):
        lo, hi = max(0, j - 2), min(path.shape[0], j + 40)
        best, arg = np.inf, lo
        for m in range(lo, hi):
            d = 0.0
            for c in range(q.shape[1]):
                d += (path[m, c] - q[i, c]) ** 2
            if d < best:
                best, arg = d, m
        j = arg
        out[i] = j
    return out


def _nearest_path_points(path, q):
    """For each sample, the index of the nearest point of the path (in order, a local search)."""
    return _nearest_path_points_kernel(np.ascontiguousarray(path, dtype=np.float64),
                                       np.ascontiguousarray(q, dtype=np.float64))


# the figures -------------------------------------------------------------------------------


def rest_to_rest_time(distance, vmax, amax):
    """Minimum time to move `distance` from rest to rest within vmax, amax (trapezoid)."""
    distance = abs(float(distance))
    if distance == 0.0:
        return 0.0
    if distance * amax <= vmax * vmax:
        return 2.0 * np.sqrt(distance / amax)
    return distance / vmax + vmax / amax


def joint_minimum_time(q, vmax, amax, merge=1e-4):
    """A joint's minimum time to travel its 1-D path q (samples) from rest to rest: it must
    stop wherever it turns back, so its runs each cost a rest-to-rest move. Runs shorter
    than `merge` are merged into their neighbours (merging only lowers the bound)."""
    dq = np.diff(np.asarray(q, float))
    dq = dq[np.abs(dq) > 0]
    if not len(dq):
        return 0.0
    runs, cur, sign = [], 0.0, np.sign(dq[0])
    for x in dq:
        if np.sign(x) == sign or sign == 0:
            cur += x
        else:
            runs.append(cur)
            cur, sign = x, np.sign(x)
    runs.append(cur)
    # merge short runs: a short reversal counts as no reversal (the sum's magnitude bounds both)
    merged, absorb = [], False
    for r in runs:
        short = abs(r) < merge
        if merged and (short or absorb):
            merged[-1] += abs(r)
        else:
            merged.append(abs(r))
        absorb = short          # a short run joins both its neighbours
    return float(sum(rest_to_rest_time(r, vmax, amax) for r in merged))


@dataclass
class CycleFigures:
    duration: float
    lower_bound: float
    standing: float             # s the arm stands still (gripper actions and stops)
    arm_moves: int              # arm stages
    stops: int                  # places the arm comes to rest between the start and the end
    gripper_time: float

    @property
    def ratio(self):
        return self.duration / self.lower_bound if self.lower_bound > 0 else float("nan")


def cycle_figures(traj, arm_cols, vmax_arm, amax_arm, finger_cols=(), vmax_fingers=(), amax_fingers=(),
                  rest=1e-6):
    """Cycle time, its lower bound and the standing time of a planned trajectory. The lower
    bound, from the same path and limits: per stretch between two gripper actions (where
    the arm must stand), the slowest joint's minimum time for its travel on that stretch
    (joint_minimum_time), plus each gripper action's fingers' minimum time for theirs."""
    t, q, qd = traj.times, traj.positions, traj.velocities
    arm = q[:, arm_cols]
    bound, gripper_time = 0.0, 0.0
    groups = []
    for seg in traj.segments:
        g = stage_kind(seg.stage) in GRIPPER_STAGES
        if groups and groups[-1][0] == g:
            groups[-1][2] = seg.last_point
        else:
            groups.append([g, max(0, seg.first_point - 1), seg.last_point])
    for g, a, b in groups:
        if g:
            gripper_time += float(t[b] - t[a])
            if len(finger_cols):
                bound += max(joint_minimum_time(q[a:b + 1, c], vmax_fingers[i], amax_fingers[i])
                             for i, c in enumerate(finger_cols))
        else:
            bound += max(joint_minimum_time(arm[a:b + 1, i], vmax_arm[i], amax_arm[i]) for i in range(len(arm_cols)))
    still = (np.abs(qd[:, arm_cols]).max(axis=1) <= rest)
    same = np.abs(np.diff(arm, axis=0)).max(axis=1) <= 1e-9
    standing_steps = still[:-1] & still[1:] & same
    standing = float(np.sum(np.diff(t)[standing_steps]))
    # stops: rests strictly inside the trajectory (a run of still points counts once)
    inner = still[1:-1]
    stops = int(np.sum(inner & ~np.r_[True, inner[:-1]]))
    moves = sum(1 for s in traj.segments if stage_kind(s.stage) not in GRIPPER_STAGES)
    return CycleFigures(traj.duration, bound, standing, moves, stops, gripper_time)
