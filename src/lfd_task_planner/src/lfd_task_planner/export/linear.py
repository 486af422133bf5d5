"""Linear moves of the path stages (trajectory, articulate, insert: the held object follows a
Cartesian path at a path speed).

A controller's linear move (MoveL, MOVL, LIN, L) takes the TCP on a straight line between two
targets, its orientation turning uniformly with the distance covered, at a programmed TCP
speed, keeping the arm's configuration. Each path stage is first cut where the plan comes to
rest (the corners of a drawn square: stops of the program), then reduced piece by piece
(Douglas-Peucker on the TCP path): the straight TCP line between two planned points replaces
the stretch between them only if

- it stays within the path tolerance of the planned TCP path (`path_tolerance_m`, Hausdorff
  distance of the line and the planned TCP polyline) and the tool's orientation along it
  within `path_tolerance_rad` of the planned one at the same place,
- the joint configurations along the line, solved by IK at the check resolution (no point of
  the robot or the held object moves more than `max_motion` between two, each seeded with the
  one before), never jump and arrive at the planned configuration of the end point: the
  configuration (arm branch, wrist, turns) stays the planned one, as the controller keeps it,
- and these configurations are collision-free and keep the clearance, under the same rules
  as the joint lines (the held object may touch what it moves along, as in the planner's
  verification).

Otherwise the stretch is split at the planned point farthest from the line. The speed of a
move is the TCP speed the plan cruises at between its two points (from the plan's TCP path
and times: for an angular rate, the TCP's speed along its circle). The vias where the plan
stops, or where its path turns by more than 20 degrees, are stops; the others are blended
where the region the blend may take (the TCP in the triangle of the via and the two moves'
midpoints, orientation likewise, solved by IK with the via's configuration) is free."""
import math

import numpy as np
from scipy.spatial.transform import Rotation, Slerp

from ..transforms import invert
from .plan_input import ExportError

MAX_JOINT_STEP = 0.15            # rad between two IK points of a line: more is a jump (branch change)
REST_SHARE = 0.25                # a planned point slower than this share of the stage's speed is a rest
CORNER = math.radians(20.0)      # a via where the planned path turns more is a stop (as the planner's)
SAME_CONFIGURATION = 1e-4        # rad: the line's IK arrives at the planned configuration


def _angles(ra, rb):
    """Rotation angles between two stacks of rotation matrices."""
    c = (np.einsum("kij,kij->k", ra, rb) - 1.0) / 2.0
    return np.arccos(np.clip(c, -1.0, 1.0))


def _segment_distance(points, a, b):
    """(distance of each point to the segment a-b, parameter of its nearest point)."""
    d = b - a
    den = float(d @ d)
    s = np.clip((points - a) @ d / den, 0.0, 1.0) if den > 1e-18 else np.zeros(len(points))
    return np.linalg.norm(points - (a + s[:, None] * d), axis=1), s


class PathStages:
    """The linear-move reduction of a Reducer's path stages (shares its plan, scene and rules)."""

    def __init__(self, reducer):
        self.r = reducer
        cell = reducer.cell
        if cell.arm is None:
            raise ExportError(f"cell '{cell.name}': linear moves need the arm's kinematics (an ExportCell made "
                              f"with cell_from_planner or load_cell)")
        self.arm = cell.arm
        tf = cell.model.link_transforms_batch(reducer.names, reducer.q)
        self.t_tcp = tf[cell.tcp]                                # root frame
        root = cell.model.link_transforms({})
        self.root_to_chain = invert(root[self.arm.base]) if self.arm.base in root else np.eye(4)

    # ---------------------------------------------------------------------------- geometry
    def speeds(self, a, b):
        """Planned TCP speed of each interval a..b (m/s)."""
        p, t = self.r.tcp[a:b + 1], self.r.t[a:b + 1]
        return np.linalg.norm(np.diff(p, axis=0), axis=1) / np.diff(t)

    def cruise(self, a, b):
        """The TCP speed the plan cruises at between points a and b: the median of the
        intervals within 10 % of the fastest (the ramps at the stops left out)."""
        v = self.speeds(a, b)
        if not len(v) or v.max() <= 0:
            return 0.0
        return float(np.median(v[v >= 0.9 * v.max()]))

    def path_length(self, a, b):
        return float(np.linalg.norm(np.diff(self.r.tcp[a:b + 1], axis=0), axis=1).sum())

    def rests(self, a, b):
        """Planned points strictly between a and b where the plan comes to rest: the slowest
        of each run of points slower than REST_SHARE of the stage's fastest, runs reaching
        the stage's ends left out (the stage starts and ends at rest anyway)."""
        p, t = self.r.tcp, self.r.t
        if b - a < 2:
            return []
        k = np.arange(a, b + 1)
        lo, hi = np.maximum(k - 1, a), np.minimum(k + 1, b)
        v = np.linalg.norm(p[hi] - p[lo], axis=1) / (t[hi] - t[lo])
        top = float(self.speeds(a, b).max())
        slow = np.flatnonzero(v <= REST_SHARE * top)
        out, group = [], []
        for i in slow.tolist() + [None]:
            if group and (i is None or i != group[-1] + 1):
                if group[0] != 0 and group[-1] != len(k) - 1:
                    out.append(group[int(np.argmin(v[group]))])
                group = []
            if i is not None:
                group.append(i)
        return [int(k[i]) for i in out]

    def turn_at(self, k, a, b):
        """How far (rad) the planned TCP path turns at point k (its directions of travel just
        before and after k, within the stage a..b)."""
        p = self.r.tcp
        before = next((p[k] - p[i] for i in range(k - 1, a - 1, -1) if np.linalg.norm(p[k] - p[i]) > 1e-5), None)
        after = next((p[i] - p[k] for i in range(k + 1, b + 1) if np.linalg.norm(p[i] - p[k]) > 1e-5), None)
        if before is None or after is None:
            return 0.0
        c = float(before @ after / (np.linalg.norm(before) * np.linalg.norm(after)))
        return math.acos(max(-1.0, min(1.0, c)))

    def deviation(self, a, b):
        """(TCP distance, orientation angle, split point): how far the straight TCP line a-b
        (orientation slerped with the distance covered) is from the planned points a..b,
        and the planned point farthest from it."""
        pa, pb = self.r.tcp[a], self.r.tcp[b]
        pts = self.r.tcp[a:b + 1]
        dist, s = _segment_distance(pts, pa, pb)
        dev_m = max(float(dist.max()), self._line_to_plan(a, b))
        rots = self.t_tcp[a:b + 1, :3, :3]
        if float(np.linalg.norm(pb - pa)) < 1e-9:             # turning on the spot: by the turn made
            turned = _angles(np.repeat(rots[:1], len(rots), 0), rots)
            s = turned / turned[-1] if turned[-1] > 1e-12 else np.zeros(len(rots))
        slerp = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([rots[0], rots[-1]])))
        ang = _angles(slerp(np.clip(s, 0.0, 1.0)).as_matrix(), rots)
        dev_rad = float(ang.max())
        if b - a < 2:
            return dev_m, dev_rad, (a + b) // 2
        inner = slice(1, b - a)
        tol_m, tol_rad = self.r.cfg.path_tolerance_m, self.r.cfg.path_tolerance_rad
        score = np.maximum(dist[inner] / tol_m, ang[inner] / tol_rad)
        return dev_m, dev_rad, a + 1 + int(np.argmax(score))

    def _line_to_plan(self, a, b):
        """How far the line's points get from the planned TCP polyline a..b."""
        from .waypoints import _to_polyline
        n = max(2, int(math.ceil(float(np.linalg.norm(self.r.tcp[b] - self.r.tcp[a])) / 0.0005)) + 1)
        line = self.r.tcp[a] + np.linspace(0.0, 1.0, n)[:, None] * (self.r.tcp[b] - self.r.tcp[a])
        return float(_to_polyline(line, self.r.tcp[a:b + 1]).max())

    def poses(self, ta, tb, n):
        """n + 1 TCP poses from ta to tb: position on the line, orientation slerped."""
        s = np.linspace(0.0, 1.0, n + 1)
        out = np.repeat(np.eye(4)[None], n + 1, axis=0)
        out[:, :3, :3] = Slerp([0.0, 1.0], Rotation.from_matrix(np.stack([ta[:3, :3], tb[:3, :3]])))(s).as_matrix()
        out[:, :3, 3] = ta[:3, 3] + s[:, None] * (tb[:3, 3] - ta[:3, 3])
        return out

    def solve(self, poses, q_seed):
        """IK of TCP poses (root frame), each seeded with the one before (arm joints), or
        (None, index, why) at the first pose without a near solution."""
        out, q = [], np.asarray(q_seed, float)
        tcp = self.r.cell.tcp
        for i, t in enumerate(poses):
            sols = self.arm.ik(self.root_to_chain @ t, link=tcp, seed=q)
            if not sols:
                return None, i, "out of reach"
            nq = np.asarray(sols[0], float)
            if np.abs(nq - q).max() > MAX_JOINT_STEP:
                return None, i, f"the configuration jumps by {np.abs(nq - q).max():.2f} rad (a branch change or a " \
                                f"singularity)"
            out.append(nq)
            q = nq
        return np.array(out), None, ""

    def line(self, a, b):
        """Configurations (full joint vectors) of the linear move a -> b at the check
        resolution, or (None, why)."""
        r = self.r
        ta, tb = self.t_tcp[a], self.t_tcp[b]
        qa_arm = r.q[a][r.arm]
        dist = float(np.linalg.norm(tb[:3, 3] - ta[:3, 3]))
        turn = float(_angles(ta[None, :3, :3], tb[None, :3, :3])[0])
        n = max(1, int(math.ceil(max(dist, turn * 0.1) / (0.5 * r.cfg.max_motion_m))))
        for _ in range(8):
            arm, i, why = self.solve(self.poses(ta, tb, n)[1:], qa_arm)
            if arm is None:
                return None, f"no IK {100.0 * (i + 1) / n:.0f} % along the line: {why}", 0.0
            arm = np.vstack([qa_arm[None], arm])
            full = np.repeat(r.q[a][None], len(arm), axis=0)
            full[:, r.arm] = arm
            bounds = np.abs(np.diff(full, axis=0)) @ r.reach
            worst = float(bounds.max()) if len(bounds) else 0.0
            if worst <= r.cfg.max_motion_m * (1 + 1e-9):
                break
            n = int(math.ceil(n * worst / r.cfg.max_motion_m * 1.1)) + 1
        else:
            return None, "the line cannot be sampled at the check resolution", 0.0
        end = float(np.abs(arm[-1] - r.q[b][r.arm]).max())
        if end > SAME_CONFIGURATION:
            return None, (f"the line's configuration arrives {end:.3f} rad from the planned one at point {b} "
                          f"(another arm configuration)"), 0.0
        full[-1] = r.q[b]
        return full, "", worst

    def chord(self, a, b, allowed):
        """(None, split, info) when the linear move a -> b may replace the plan, else (why, split, None)."""
        r, cfg = self.r, self.r.cfg
        dev_m, dev_rad, split = self.deviation(a, b)
        if dev_m > cfg.path_tolerance_m or dev_rad > cfg.path_tolerance_rad:
            return (f"the line deviates {dev_m * 1000:.2f} mm / {dev_rad:.4f} rad (tolerance "
                    f"{cfg.path_tolerance_m * 1000:.2f} mm / {cfg.path_tolerance_rad:.4f} rad)"), split, None
        line, why, step = self.line(a, b)
        if line is None:
            return f"the linear move from point {a} to {b}: {why}", split, None
        r.stats.checked_configurations += len(line)
        hit = r.scene.collisions(line, r.names, allowed)
        if hit:
            i, pairs = hit
            return (f"the linear move from point {a} to {b} collides ({', '.join(' - '.join(p) for p in pairs)}) "
                    f"{100.0 * i / max(1, len(line) - 1):.0f} % along"), split, None
        planned = r._planned_clearance(a, b, allowed)
        required = max(0.0, min(cfg.clearance_m, planned) - cfg.clearance_slack_m)
        d, pair = r.scene.clearances(line, r.names, allowed, stop_below=required, grid=(len(line), 1), step=step)
        if d.min() < required:
            i, p = pair
            return (f"the linear move from point {a} to {b} comes within {d[i] * 1000:.1f} mm of the scene "
                    f"({' - '.join(p)}), the plan kept {planned * 1000:.1f} mm"), split, None
        return None, split, (line, dev_m, dev_rad, float(d.min()), required)

    def reduce(self, a, b, allowed, stage):
        """[(point, info)] of the linear moves through the stage a..b, and the rests."""
        rests = self.rests(a, b)
        cuts = [a] + rests + [b]
        out = []
        for s, e in zip(cuts[:-1], cuts[1:]):
            out += self._reduce(s, e, allowed, stage)
        return out, set(rests)

    def _reduce(self, a, b, allowed, stage):
        why, split, info = self.chord(a, b, allowed)
        if why is None:
            return [(b, info)]
        if b - a <= 1:
            raise ExportError(f"stage '{stage}' (points {a}-{b}): {why}; these are consecutive planned points, so "
                              f"the plan itself fails the check in this scene: not exported")
        if split <= a or split >= b:
            split = (a + b) // 2
        return self._reduce(a, split, allowed, stage) + self._reduce(split, b, allowed, stage)

    # ---------------------------------------------------------------------------- corners
    def corner(self, prev, via, nxt):
        """(region free, TCP distance of the region from the planned path, clearance) of a
        blend at linear via `via` between the moves from `prev` and to `nxt`: TCP poses
        v + a (m1 - v) + b (m2 - v), a, b in [0, 1] (m1, m2 the moves' midpoints, the
        orientation likewise about the via's), by IK with the via's configuration."""
        r = self.r
        tv = self.t_tcp[via.point]
        mids = []
        for other in (prev, nxt):
            m = self.poses(tv, self.t_tcp[other.point], 2)[1]
            mids.append(m)
        rv = Rotation.from_matrix(tv[:3, :3])
        logs = [(rv.inv() * Rotation.from_matrix(m[:3, :3])).as_rotvec() for m in mids]
        q_v = r.q[via.point][r.arm]
        ends = []
        for m in mids:
            q_m, _, _ = self.solve(self.poses(tv, m, 8)[1:], q_v)
            if q_m is None:
                return False, 0.0, 0.0
            ends.append(q_m[-1])
        full_v = r.q[via.point]
        d_ends = []
        for qm in ends:
            d = np.zeros(len(full_v))
            d[r.arm] = qm - q_v
            d_ends.append(r._steps(d)[0])
        na, nb = d_ends
        for _ in range(3):
            grid, poses = self._corner_grid(tv, mids, rv, logs, q_v, full_v, na, nb)
            if grid is None:
                return False, 0.0, 0.0
            g = grid.reshape(na + 1, nb + 1, -1)
            bound = max(float((np.abs(np.diff(g, axis=0)) @ r.reach).max()),
                        float((np.abs(np.diff(g, axis=1)) @ r.reach).max()))
            if bound <= r.cfg.max_motion_m * (1 + 1e-9):
                break
            na, nb = 2 * na, 2 * nb
        else:
            return False, 0.0, 0.0
        allowed = via.allowed & nxt.allowed
        required = min(via.required, nxt.required)
        r.stats.checked_configurations += len(grid)
        if r.scene.collisions(grid, r.names, allowed):
            return False, 0.0, 0.0
        d, _ = r.scene.clearances(grid, r.names, allowed, stop_below=required, grid=(na + 1, nb + 1), step=bound)
        if d.min() < required:
            return False, 0.0, 0.0
        from .waypoints import _to_polyline
        dev = float(_to_polyline(np.array(poses), r.tcp[prev.point:nxt.point + 1]).max())
        return True, dev, float(d.min())

    def _corner_grid(self, tv, mids, rv, logs, q_v, full_v, na, nb):
        """Configurations ((na + 1) * (nb + 1), dof) of the corner region's grid (row-major,
        a = 0..1 down, b = 0..1 across, the via at the first) and their TCP positions, each
        solved from its neighbour; (None, None) where IK jumps or fails."""
        r = self.r
        grid_q = np.empty((na + 1, nb + 1, len(r.arm)))
        poses = []
        for i, av in enumerate(np.arange(0, na + 1) / na):
            seed = grid_q[i - 1, 0] if i else q_v
            for j, bv in enumerate(np.arange(0, nb + 1) / nb):
                t = np.eye(4)
                t[:3, 3] = tv[:3, 3] + av * (mids[0][:3, 3] - tv[:3, 3]) + bv * (mids[1][:3, 3] - tv[:3, 3])
                t[:3, :3] = (rv * Rotation.from_rotvec(av * logs[0] + bv * logs[1])).as_matrix()
                poses.append(t[:3, 3])
                q, _, _ = self.solve([t], seed)
                if q is None:
                    return None, None
                grid_q[i, j] = q[0]
                seed = q[0]
        grid = np.repeat(full_v[None], (na + 1) * (nb + 1), axis=0)
        grid[:, r.arm] = grid_q.reshape(-1, len(r.arm))
        return grid, np.array(poses)
