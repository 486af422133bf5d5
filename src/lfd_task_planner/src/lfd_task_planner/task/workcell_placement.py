"""Where to put a demonstrated task in front of a robot: the whole workcell (its objects and
the task origin) shifted and turned about the robot's base on a coarse grid, refined around
the best, each candidate planned in full; the best by cycle time or by reach margin, or a
plain statement that none plans and why."""
import math
import time
from collections import Counter
from dataclasses import dataclass, field, replace

import numpy as np

from .. import error_codes as ec
from .figures import _arm_points, arm_reach, reach_margin


@dataclass
class Candidate:
    offset: tuple                   # (dx m, dy m, yaw deg) of the workcell about the base
    transform: np.ndarray
    result: object = None           # PlanResult, None when skipped as out of reach
    seconds: float = 0.0
    reach_margin: float = math.nan

    @property
    def ok(self):
        return self.result is not None and self.result.code == ec.SUCCESS


@dataclass
class PlacementReport:
    best: Candidate = None
    tried: list = field(default_factory=list)
    message: str = ""
    stopped: str = ""               # why placements were left untried: "", "deadline" or "max_plans"
    untried: int = 0                # placements of the grid (and refinement) left untried


def offset_transform(dx, dy, yaw_deg):
    c, s = math.cos(math.radians(yaw_deg)), math.sin(math.radians(yaw_deg))
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:2, 3] = (dx, dy)
    return t


def moved(objects, origin, t):
    """The workcell moved by t (planning frame): every object (with its type and colour) and
    the task origin."""
    return {k: replace(o, pose=t @ o.pose) for k, o in objects.items()}, t @ origin


def _targets(task, objects, origin):
    """World positions the hand must reach: every picked object and every place."""
    from ..transforms import pose_to_matrix
    pts = []
    for kf in task.keyframes:
        if kf.type == "pick":
            pts.append(objects[kf.object].pose[:3, 3])
        else:
            pts.append((origin @ pose_to_matrix(kf.position, kf.orientation))[:3, 3])
    return np.array(pts)


class _ReachFilter:
    """Cheap test that every target lies within the arm's reach of the shoulder circle,
    with the wrist centre above the target by the tool's length (a top grasp)."""

    def __init__(self, planner, slack=0.03):
        arm = planner.arm
        self.radius = arm_reach(arm)
        zero = np.zeros((1, arm.chain.dof))
        shoulder, wrist = _arm_points(arm, zero)
        tcp = planner.model.link_transforms(dict(zip(arm.joint_names, zero[0])))[planner.tcp][:3, 3]
        self.shoulder = shoulder[0]
        self.tool = float(np.linalg.norm(tcp - wrist[0]))
        self.slack = slack

    def distances(self, points):
        az = np.arctan2(points[:, 1], points[:, 0])
        r = math.hypot(self.shoulder[0], self.shoulder[1])
        s = np.c_[r * np.cos(az), r * np.sin(az), np.full(len(points), self.shoulder[2])]
        w = points + np.array([0.0, 0.0, self.tool])
        return np.linalg.norm(w - s, axis=1)

    def ok(self, points):
        return bool(np.all(self.distances(points) <= self.radius + self.slack))


def search(planner, task, objects, origin, start=None, span=0.3, step=0.15, yaws=(0.0,), refine=True,
           budget=5.0, key="cycle_time", max_plans=80, deadline=None):
    """PlacementReport over workcell offsets within +-span (m, grid step) and the given
    yaws (deg); key 'cycle_time' (shortest) or 'reach_margin' (largest). No placement is
    started after `deadline` (time.perf_counter(); default 600 s from now) nor after
    max_plans planned ones: the report says which stopped the search (`stopped`) and how
    many placements it left untried."""
    start = start or {}
    reach = _ReachFilter(planner)
    tried, seen, untried = [], set(), {}
    deadline = deadline or (time.perf_counter() + 600.0)

    def attempt(dx, dy, yaw):
        k = (round(dx, 4), round(dy, 4), round(yaw, 2))
        if k in seen:
            return None
        if len([c for c in tried if c.result is not None]) >= max_plans:
            untried.setdefault(k, "max_plans")
            return None
        if time.perf_counter() > deadline:
            untried.setdefault(k, "deadline")
            return None
        seen.add(k)
        t = offset_transform(dx, dy, yaw)
        cand = Candidate(k, t)
        tried.append(cand)
        objs, org = moved(objects, origin, t)
        if not reach.ok(_targets(task, objs, org)):
            return cand
        t0 = time.perf_counter()
        cand.result = planner.plan(task, objs, org, start, budget=budget)
        cand.seconds = time.perf_counter() - t0
        if cand.ok:
            cand.reach_margin = reach_margin(planner, cand.result, reach.radius)
        return cand

    def score(c):
        return c.result.trajectory.duration if key == "cycle_time" else -c.reach_margin

    n = int(round(span / step)) if step > 0 else 0
    grid = sorted(((i * step, j * step, yaw) for i in range(-n, n + 1) for j in range(-n, n + 1) for yaw in yaws),
                  key=lambda o: (math.hypot(o[0], o[1]), abs(o[2])))
    for dx, dy, yaw in grid:
        attempt(dx, dy, yaw)
    good = [c for c in tried if c.ok]
    if refine and good:
        best = min(good, key=score)
        dx, dy, yaw = best.offset
        h = step / 2
        for ddx in (-h, 0.0, h):
            for ddy in (-h, 0.0, h):
                attempt(dx + ddx, dy + ddy, yaw)
        good = [c for c in tried if c.ok]
    report = PlacementReport(tried=tried, untried=len(untried))
    report.stopped = next(iter(untried.values()), "")
    planned = [c for c in tried if c.result is not None]
    if good:
        report.best = min(good, key=score)
        b = report.best
        report.message = (f"best placement: workcell shifted by ({b.offset[0]:+.3f}, {b.offset[1]:+.3f}) m, "
                          f"turned {b.offset[2]:+.0f} deg: cycle time {b.result.trajectory.duration:.1f} s, "
                          f"reach margin {1000 * b.reach_margin:.0f} mm ({len(good)} of {len(planned)} "
                          f"planned placements succeed)")
    else:
        skipped = len(tried) - len(planned)
        causes = Counter(_cause(c.result.message) for c in planned)
        top = "; ".join(f"{n} x {c}" for c, n in causes.most_common(3))
        report.message = (f"no placement of the task within +-{span:.2f} m (step {step:.2f} m, yaws "
                          f"{', '.join(f'{y:.0f}' for y in yaws)} deg) plans: {len(tried)} tried, {skipped} "
                          f"out of the arm's reach ({reach.radius:.2f} m)" + (f"; {top}" if top else ""))
    if report.stopped:
        why = ("at its time limit" if report.stopped == "deadline" else f"at its limit of {max_plans} planned placements")
        report.message += f"; the search stopped {why} with {report.untried} placements untried"
    return report


def _cause(message):
    """The cause part of a planner message (after the keyframe), whole: without the count of
    grasp candidates and the regrasp's own reason that may follow it, never cut mid-word."""
    text = message.split("): ", 1)[-1] if "): " in message else message
    return text.split(" (all ")[0].split("; regrasp: ")[0].strip()
