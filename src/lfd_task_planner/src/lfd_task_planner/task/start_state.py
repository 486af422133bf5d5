"""Where a plan starts: the robot's current state from the cell's joint_states (what the
control server reports), so that the plan's first point is where the robot stands and the
control server's start check (~start_tolerance) accepts it.

ROS-free: the node feeds every joint_states message into `CurrentState.update` (with the
time it arrived, on a monotonic clock) and asks `CurrentState.start` at each request.

Rules (README "Task planning", docs/web_twin.md):
- the latest position of each joint by name (messages may carry some joints only, e.g. a
  gripper driver of its own; joint order does not matter);
- a message whose names and positions differ in length, repeat a name, or hold a value that
  is not finite is ignored as a whole, and the reason is kept for the answer;
- an arm joint (of the planning group) without a position younger than `timeout` seconds
  refuses the request (START_STATE_INVALID, the joints and their age named): a stopped
  control server's last state is not taken for where the robot is;
- a finger joint that joint_states does not carry takes the planning scene's value (the
  answer says so); a finger joint it carries must be fresh like an arm joint;
- no joint_states ever received: the caller falls back to the planning scene's robot state
  (the SRDF's home unless a scene file or apply_planning_scene set another) and says so.
"""
import math
import threading
import time
from dataclasses import dataclass, field

DEFAULT_TIMEOUT = 2.0          # s; the control server publishes at ~rate (50 Hz by default)
MOVING = 1e-3                  # rad/s (or m/s): a joint faster than this is reported as moving


class StartStateError(Exception):
    """No usable start: the message names the joints and why."""


@dataclass
class StartChoice:
    positions: dict                        # joint -> position the plan starts at
    source: str                            # "joint_states" or "scene"
    note: str                              # for the answer's message, e.g. "from joint_states ..."
    from_scene: list = field(default_factory=list)     # joints whose value came from the scene


def _fmt_age(seconds):
    return f"{seconds:.1f} s" if seconds >= 0.1 else f"{seconds * 1000:.0f} ms"


class CurrentState:
    """The latest joint_states, per joint, with the time each value arrived."""

    def __init__(self, topic="joint_states", clock=time.monotonic):
        self.topic = topic
        self.clock = clock
        self._lock = threading.Lock()
        self._joints = {}                  # name -> (position, velocity or None, arrival)
        self._messages = 0
        self._problem = None               # (arrival, text) of the last ignored message

    @property
    def seen(self):
        with self._lock:
            return self._messages > 0

    def update(self, names, positions, velocities=(), now=None):
        """Take one message; returns None, or why it was ignored."""
        now = self.clock() if now is None else now
        names, positions, velocities = list(names), list(positions), list(velocities or ())
        problem = None
        if len(names) != len(positions):
            problem = f"{len(names)} names but {len(positions)} positions"
        elif len(set(names)) != len(names):
            dup = sorted({n for n in names if names.count(n) > 1})
            problem = f"joint {dup[0]!r} named more than once"
        elif velocities and len(velocities) != len(names):
            velocities = []                # JointState allows leaving velocities out; a wrong count is not used
        if problem is None:
            for n, v in zip(names, positions):
                if not isinstance(v, (int, float)) or not math.isfinite(v):
                    problem = f"position of {n} is {v}"
                    break
        with self._lock:
            if problem is not None:
                self._problem = (now, f"a {self.topic} message was ignored: {problem}")
                return self._problem[1]
            self._messages += 1
            for i, (n, v) in enumerate(zip(names, positions)):
                vel = velocities[i] if velocities else None
                self._joints[n] = (float(v), None if vel is None or not math.isfinite(vel) else float(vel), now)
        return None

    def start(self, arm_joints, finger_joints, scene_positions, timeout=DEFAULT_TIMEOUT, now=None):
        """StartChoice from joint_states (see the module's rules); None when no message was
        ever taken (the caller falls back to the scene). Raises StartStateError."""
        now = self.clock() if now is None else now
        with self._lock:
            if self._messages == 0:
                if self._problem is not None:
                    raise StartStateError(f"no usable {self.topic} yet ({self._problem[1]})")
                return None
            joints = dict(self._joints)
            problem = self._problem
        positions, stale, missing, from_scene, moving = {}, [], [], [], []
        newest = None
        for j in list(arm_joints) + list(finger_joints):
            entry = joints.get(j)
            if entry is None:
                if j in finger_joints and j in scene_positions:
                    positions[j] = float(scene_positions[j])
                    from_scene.append(j)
                else:
                    missing.append(j)
                continue
            value, vel, arrival = entry
            age = now - arrival
            if age > timeout:
                stale.append((j, age))
                continue
            positions[j] = value
            newest = age if newest is None else min(newest, age)
            if vel is not None and abs(vel) > MOVING:
                moving.append((j, vel))
        if missing or stale:
            parts = []
            if missing:
                parts.append(f"{self.topic} has no position for {', '.join(missing)} "
                             f"(it names {', '.join(sorted(joints)) or 'no joint'})")
            if stale:
                oldest = max(a for _, a in stale)
                parts.append(f"the last {self.topic} value of {', '.join(j for j, _ in stale)} is "
                             f"{_fmt_age(oldest)} old (more than ~joint_states_timeout {timeout:g} s): is the "
                             f"control server running?")
            if problem is not None and now - problem[0] <= max(timeout, 1.0) * 5:
                parts.append(problem[1])
            raise StartStateError("start state: " + "; ".join(parts) +
                                  " (~start_state:=scene plans from the planning scene's robot state instead)")
        note = f"from the robot's current state ({self.topic}, {_fmt_age(newest or 0.0)} old)"
        if from_scene:
            note += f"; {', '.join(from_scene)} from the planning scene ({self.topic} does not carry them)"
        if moving:
            j, v = max(moving, key=lambda x: abs(x[1]))
            note += (f"; the robot was moving ({j} at {v:.3f}/s): the plan starts where it was, and the "
                     f"control server refuses it unless the robot stands there")
        return StartChoice(positions, "joint_states", note, from_scene)


def scene_note(scene_positions, default_positions, joints, reason):
    """The message part for a plan from the planning scene's robot state."""
    at_home = all(abs(float(scene_positions.get(j, 0.0)) - float(default_positions.get(j, 0.0))) < 1e-9
                  for j in joints)
    where = ("the cell's default start (the SRDF's home)" if at_home else
             "the planning scene's robot state (set by its scene file's joint_state or apply_planning_scene)")
    return f"from {where}: {reason}"
