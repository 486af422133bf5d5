"""Which planning-scene changes an execution makes, and when (ROS-free).

A plan (the task planner's `planned_task`) lists its attach and detach events by trajectory
point. The control server says what it runs (`executing`: the trajectory as started, every
joint of the server, the times possibly the plan's shifted by a constant for the approach to
the first point; empty after a stop) and how far it is (`feedback_states`: the trajectory
time now, the robot's actual positions). `ExecutionFollower` puts the three together:

- `set_plan(plan)`: the last plan; only an execution of this plan is followed (also one that
  started before the plan arrived, when the plan is older than that start: the plan and the
  executing trajectory come on two topics, in no set order).
- `executing(stamp, names, times, positions)`: an execution starts (or a stop, when empty). It
  is followed when it is the last plan point by point (every plan joint within
  `match_tolerance`, the times the plan's shifted by one constant), else ignored with the
  reason. A new trajectory (or a stop) ends the one followed until then.
- `feedback(stamp, t, names, actual, desired)`: the changes due now: every event whose
  point's time the trajectory time has passed, in order, each with the robot state that goes
  with it (the plan's point when the robot tracked the trajectory within `tolerance`, else
  where the robot actually is). When the trajectory is no longer running (time back to 0
  after it ran) and the robot stands at its last point, the rest is due ("completed");
  elsewhere the execution "stopped": nothing further is due, so an object held then stays
  attached. After an end the robot's standing state is given once (`final_joints`).

A plan whose events were applied is not followed a second time (plan again). Bad input
raises `FollowerError` naming the field.
"""
import math
from dataclasses import dataclass, field

import numpy as np

ATTACH, DETACH = "attach", "detach"


class FollowerError(ValueError):
    """Bad input: the message names the field and where."""


@dataclass(frozen=True)
class Event:
    kind: str                   # ATTACH or DETACH
    object_id: str
    link: str
    point: int                  # index into the plan's points
    touch_links: tuple = ()
    keyframe: int = -1
    stage: str = ""
    object_pose: object = None  # planned pose in the planning frame (informative)


@dataclass
class Plan:
    joint_names: list
    times: np.ndarray           # (N,)
    positions: np.ndarray       # (N, J)
    events: list                # [Event], in trajectory order
    stamp: float = 0.0
    frame: str = ""
    consumed: bool = False      # an execution of it applied events

    @classmethod
    def make(cls, joint_names, times, positions, events, stamp=0.0, frame="", where="plan"):
        """A checked Plan; FollowerError names the field at fault."""
        names = [str(n) for n in joint_names]
        if not names:
            raise FollowerError(f"{where}: trajectory.joint_names is empty")
        if len(set(names)) != len(names):
            dup = next(n for n in names if names.count(n) > 1)
            raise FollowerError(f"{where}: trajectory.joint_names names '{dup}' more than once")
        times = np.asarray(times, float).reshape(-1)
        if len(times) == 0:
            raise FollowerError(f"{where}: trajectory has no points")
        rows = [list(p) for p in positions]
        if len(rows) != len(times):
            raise FollowerError(f"{where}: {len(rows)} position rows for {len(times)} points")
        for i, r in enumerate(rows):
            if len(r) != len(names):
                raise FollowerError(f"{where}: trajectory.points[{i}].positions has {len(r)} values for "
                                    f"{len(names)} joints")
        pos = np.asarray(rows, float)
        if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(times))):
            bad = int(np.argmax(~np.isfinite(pos).all(axis=1) | ~np.isfinite(times)))
            raise FollowerError(f"{where}: trajectory.points[{bad}] is not finite")
        if np.any(np.diff(times) <= 0):
            bad = int(np.argmax(np.diff(times) <= 0)) + 1
            raise FollowerError(f"{where}: trajectory.points[{bad}].time_from_start does not increase")
        last = -1
        for i, e in enumerate(events):
            label = f"{where}: events[{i}]"
            if e.kind not in (ATTACH, DETACH):
                raise FollowerError(f"{label}: type {e.kind!r} is neither attach nor detach")
            if not e.object_id:
                raise FollowerError(f"{label}: object_id is empty")
            if not e.link:
                raise FollowerError(f"{label} '{e.object_id}': link_name is empty")
            if not 0 <= e.point < len(times):
                raise FollowerError(f"{label} '{e.object_id}': point {e.point} is not a point of the "
                                    f"trajectory (0 .. {len(times) - 1})")
            if e.point < last:
                raise FollowerError(f"{label} '{e.object_id}': point {e.point} before the previous "
                                    f"event's {last} (events go in trajectory order)")
            last = e.point
        return cls(names, times, pos, list(events), float(stamp), frame)


@dataclass
class Change:
    """One scene change due now: the event and the robot state for it (joint -> value);
    at_plan: the robot was where the plan put it (within the tolerance)."""
    event: Event
    joints: dict
    at_plan: bool
    time: float                 # the event's time in the executing trajectory


@dataclass
class Update:
    changes: list = field(default_factory=list)
    ended: str = None           # None, "completed" or "stopped"
    message: str = ""
    final_joints: dict = None   # where the robot stands after an end (given once)


@dataclass
class _Execution:
    plan: Plan
    stamp: float
    names: list                 # the executing trajectory's joints
    times: np.ndarray           # its times
    positions: np.ndarray       # its positions in the plan's joint order
    shift: float
    next_event: int = 0
    progress: float = 0.0
    seen_motion: bool = False


class ExecutionFollower:
    def __init__(self, tolerance=1e-3, match_tolerance=1e-6, time_tolerance=1e-6, end_tolerance=0.01,
                 start_time=None):
        """tolerance: how far (rad or m, any plan joint) the robot may be from where the
        trajectory wants it for an event to take the plan's state; end_tolerance: how near
        its last point a robot that finished must stand for the rest of the events to be
        applied; start_time: executions stamped earlier are ignored (their start was not seen)."""
        for name, v in (("tolerance", tolerance), ("match_tolerance", match_tolerance),
                        ("time_tolerance", time_tolerance), ("end_tolerance", end_tolerance)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise FollowerError(f"{name} must be a positive number, got {v!r}")
        self.tolerance, self.match_tolerance = float(tolerance), float(match_tolerance)
        self.time_tolerance, self.end_tolerance = float(time_tolerance), float(end_tolerance)
        self.start_time = start_time
        self.plan = None
        self.active = None
        self._final_after = None        # stamp after which the standing state is reported
        self._last_actual = None
        self._unmatched = None          # (stamp, names, times, positions) of the last ignored start

    # the plan ------------------------------------------------------------------------------
    def set_plan(self, plan):
        """The last plan (a Plan, or None when the last one was unusable). An execution in
        progress keeps following the plan it started with."""
        self.plan = plan
        if plan is None:
            return "no plan to follow"
        text = (f"plan of {len(plan.times)} points, {plan.times[-1]:.2f} s, {len(plan.events)} scene events "
                f"({', '.join(f'{e.kind} {e.object_id}' for e in plan.events) or 'none'})")
        # the plan may arrive after its execution started (two topics, no order between them)
        pending, self._unmatched = self._unmatched, None
        if pending is not None and self.active is None and pending[0] >= plan.stamp:
            try:
                shift, pos = self.match(plan, *pending[1:])
            except FollowerError:
                return text
            self.active = _Execution(plan, pending[0], list(pending[1]), np.asarray(pending[2], float), pos, shift)
            self._final_after = None
            text += (f"; following its execution, which started before the plan arrived ({len(plan.times)} "
                     f"points, {shift:+.3f} s shift)")
        return text

    # the control server's executing trajectory ---------------------------------------------
    def match(self, plan, names, times, positions):
        """(shift s, positions in plan joint order) when the trajectory is `plan` (times
        shifted by one constant); else FollowerError with the first difference."""
        names = list(names)
        if len(times) != len(plan.times):
            raise FollowerError(f"{len(times)} points, the plan has {len(plan.times)}")
        missing = [j for j in plan.joint_names if j not in names]
        if missing:
            raise FollowerError(f"no joint '{missing[0]}' of the plan")
        rows = [list(p) for p in positions]
        if any(len(r) != len(names) for r in rows):
            bad = next(i for i, r in enumerate(rows) if len(r) != len(names))
            raise FollowerError(f"points[{bad}] has {len(rows[bad])} positions for {len(names)} joints")
        order = [names.index(j) for j in plan.joint_names]
        pos = np.asarray(rows, float)[:, order]
        gap = np.abs(pos - plan.positions)
        if not np.all(gap <= self.match_tolerance):
            i, k = np.unravel_index(int(np.argmax(np.where(np.isfinite(gap), gap, np.inf))), gap.shape)
            raise FollowerError(f"point {i}: {plan.joint_names[k]} at {pos[i, k]:.6f}, the plan's at "
                                f"{plan.positions[i, k]:.6f}")
        times = np.asarray(times, float)
        d = times - plan.times
        shift = float(d[0])
        off = np.abs(d - shift)
        if not np.all(off <= self.time_tolerance):
            i = int(np.argmax(off))
            raise FollowerError(f"point {i} at {times[i]:.6f} s, the plan's {plan.times[i]:.6f} s shifted by "
                                f"{shift:.6f} s is {plan.times[i] + shift:.6f} s (not the plan's times "
                                f"shifted by one constant)")
        return shift, pos

    def executing(self, stamp, names, times, positions):
        """A trajectory the control server started (empty: it stopped). Returns an Update:
        `ended` when it ends the execution followed until then; `message` says what happens."""
        up = Update()
        if self.active is not None:
            ex = self.active
            self.active = None
            up.ended = "stopped"
            self._final_after = stamp
            held = self._held(ex)
            up.message = (f"execution stopped at {ex.progress:.2f} s of {ex.times[-1]:.2f} s"
                          f"{' (replaced by a new trajectory)' if len(times) else ''}; "
                          f"{len(ex.plan.events) - ex.next_event} scene events not applied"
                          + (f"; {', '.join(held)} stays attached" if held else ""))
        if len(times) == 0:
            return up
        why = None
        if self.start_time is not None and stamp < self.start_time:
            why = "it started before this follower did (its earlier scene changes are unknown)"
        elif self.plan is None:
            why = "no plan has been received"
        elif self.plan.consumed:
            why = "it is the last plan, which was already executed (plan again)"
        else:
            try:
                shift, pos = self.match(self.plan, names, times, positions)
            except FollowerError as exc:
                why = f"it is not the last plan ({exc})"
        prefix = up.message + "; " if up.message else ""
        self._unmatched = None
        if why and not (self.start_time is not None and stamp < self.start_time):
            # kept: the plan it is may still be on its way (see set_plan)
            self._unmatched = (stamp, list(names), list(times), [list(p) for p in positions])
        if why:
            up.message = f"{prefix}executing trajectory of {len(times)} points ignored: {why}"
            return up
        self.active = _Execution(self.plan, stamp, list(names), np.asarray(times, float), pos, shift)
        self._final_after = None
        up.message = (f"{prefix}following the execution of the last plan ({len(times)} points, "
                      f"{shift:+.3f} s shift, {len(self.plan.events)} scene events)")
        return up

    # the control server's feedback ----------------------------------------------------------
    def feedback(self, stamp, t, names, actual, desired=None):
        """The state now: trajectory time t (s; 0 when no trajectory runs), actual (and
        desired) positions by joint name. Returns an Update with the changes due."""
        up = Update()
        names = list(names)
        if len(actual) != len(names):
            raise FollowerError(f"feedback_states: {len(names)} joint_names but {len(actual)} actual.positions")
        if desired is not None and len(desired) not in (0, len(names)):
            raise FollowerError(f"feedback_states: {len(names)} joint_names but {len(desired)} "
                                f"desired.positions")
        if not math.isfinite(t) or t < 0:
            raise FollowerError(f"feedback_states: desired.time_from_start {t} is not a time")
        now = dict(zip(names, (float(v) for v in actual)))
        want = dict(zip(names, (float(v) for v in desired))) if desired else None
        ex = self.active
        if ex is None:
            self._report_final(stamp, t, now, up)
            return up
        if stamp < ex.stamp:
            return up                               # a state from before the start
        missing = [j for j in ex.plan.joint_names if j not in now]
        if missing:
            raise FollowerError(f"feedback_states: no actual position of joint '{missing[0]}'")
        plan = ex.plan
        if t > 0:
            ex.seen_motion = True
            ex.progress = max(ex.progress, t)
            target = self._desired(ex, t, want)
            err = max(abs(now[j] - target[k]) for k, j in enumerate(plan.joint_names))
            tracked = err <= self.tolerance
            while ex.next_event < len(plan.events):
                e = plan.events[ex.next_event]
                at = float(ex.times[e.point])
                if at > ex.progress + self.time_tolerance:
                    break
                up.changes.append(self._change(ex, e, at, tracked, now))
                ex.next_event += 1
            if up.changes:
                plan.consumed = True
            return up
        if not ex.seen_motion:
            return up                               # not started yet
        # no trajectory runs any more: finished, or stopped short by the controller
        last = ex.positions[-1]
        off = max(abs(now[j] - last[k]) for k, j in enumerate(plan.joint_names))
        self.active = None
        self._final_after = stamp
        if off <= self.end_tolerance:
            for e in plan.events[ex.next_event:]:
                up.changes.append(self._change(ex, e, float(ex.times[e.point]), True, now))
            if up.changes:
                plan.consumed = True
            ex.next_event = len(plan.events)
            up.ended = "completed"
            up.message = f"execution completed ({ex.times[-1]:.2f} s)"
        else:
            up.ended = "stopped"
            held = self._held(ex)
            up.message = (f"execution stopped at {ex.progress:.2f} s of {ex.times[-1]:.2f} s (no trajectory runs "
                          f"and the robot stands {off:.4f} from its last point); "
                          f"{len(plan.events) - ex.next_event} scene events not applied"
                          + (f"; {', '.join(held)} stays attached" if held else ""))
        self._report_final(stamp, t, now, up)
        return up

    # helpers --------------------------------------------------------------------------------
    def _desired(self, ex, t, want):
        """Where the trajectory wants the plan joints at t: the controller's desired
        positions when it reports them, else the executing trajectory interpolated."""
        plan = ex.plan
        if want is not None and all(j in want for j in plan.joint_names):
            return [want[j] for j in plan.joint_names]
        return [float(np.interp(t, ex.times, ex.positions[:, k])) for k in range(len(plan.joint_names))]

    def _change(self, ex, e, at, tracked, now):
        plan = ex.plan
        if tracked:
            joints = dict(zip(plan.joint_names, (float(v) for v in plan.positions[e.point])))
        else:
            joints = {j: now[j] for j in plan.joint_names}
        return Change(e, joints, tracked, at)

    @staticmethod
    def _held(ex):
        held = []
        for e in ex.plan.events[:ex.next_event]:
            if e.kind == ATTACH:
                held.append(e.object_id)
            elif e.object_id in held:
                held.remove(e.object_id)
        return held

    def _report_final(self, stamp, t, now, up):
        """After an end: the robot's state once it stands (two equal feedbacks, no trajectory)."""
        if self._final_after is None or stamp < self._final_after or t > 0:
            self._last_actual = None
            return
        prev, self._last_actual = self._last_actual, now
        if prev is not None and prev.keys() == now.keys() and all(abs(prev[j] - now[j]) <= 1e-9 for j in now):
            up.final_joints = dict(now)
            self._final_after = None
            self._last_actual = None
