"""Play a planned (or executed) joint trajectory in MuJoCo and say, per object, whether what
the plan builds still stands: where each object ends after the task and `settle_time` of
settling against where the MTDF puts it, how far it slipped in the fingers while held, and
whether it fell or toppled.

The trajectory is interpolated (cubic Hermite through its positions and velocities) at
every MuJoCo step and fed to the joint servos (model.py). The fingers follow the plan; while
an object is held (from the start of the 'close' stage to the start of the 'release' stage)
each finger is commanded `squeeze` beyond its planned position in its closing direction, so
it presses with its force cap (the URDF effort) as a real gripper closed on a part does;
the squeeze ramps in over the close stage and is dropped when the release starts.
"""
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial.transform import Rotation

from ..transforms import invert, pose_to_matrix, rotation_angle_between
from .model import OBJECT_PREFIX, PhysicsConfig, build


@dataclass
class ObjectResult:
    id: str
    verdict: str                 # stands, slid, toppled, fell, slipped, released
    keyframe: int = -1           # the keyframe that puts it there (its last place), -1 if none
    target: np.ndarray = None    # 4x4 place pose (planning frame), None when released or not moved
    final: np.ndarray = None     # 4x4 pose after settling
    error: float = 0.0           # m from the target after settling
    drop: float = 0.0            # m below the target (positive: lower)
    angle: float = 0.0           # rad from the target orientation
    slip: float = 0.0            # m, largest drift against the gripper while held
    slip_angle: float = 0.0      # rad, the same for the orientation
    text: str = ""

    @property
    def ok(self):
        return self.verdict in ("stands", "released")


@dataclass
class PhysicsResult:
    objects: dict = field(default_factory=dict)     # id -> ObjectResult, in the task's order
    seconds: float = 0.0                            # wall-clock time of the check
    simulated: float = 0.0                          # s simulated (trajectory + settling)
    steps: int = 0
    tracking: float = 0.0                           # rad, largest arm joint deviation from the plan

    @property
    def ok(self):
        return all(o.ok for o in self.objects.values())

    @property
    def problems(self):
        return [o for o in self.objects.values() if not o.ok]

    @property
    def message(self):
        if not self.ok:
            return "; ".join(o.text for o in self.problems)
        placed = [o for o in self.objects.values() if o.target is not None]
        worst = max((o.error for o in placed), default=0.0)
        slip = max((o.slip for o in self.objects.values()), default=0.0)
        return (f"physics: {len(placed)} placed objects stand after {self.simulated:.1f} s simulated "
                f"(largest error {1000 * worst:.1f} mm, largest slip in the fingers {1000 * slip:.1f} mm; "
                f"checked in {self.seconds:.1f} s)")


def place_targets(task, origin):
    """object id -> (place pose in the planning frame, keyframe index) of the last place
    keyframe of each object (the MTDF's place poses are relative to the task origin)."""
    out = {}
    for kf in task.keyframes:
        if kf.type == "place":
            out[kf.object] = (origin @ pose_to_matrix(kf.position, kf.orientation), kf.index)
        elif kf.type == "release":
            out[kf.object] = (None, kf.index)
    return out


def _hermite(times, q, qd, t):
    """Positions and velocities at times t (cubic Hermite; held at the ends)."""
    t = np.clip(t, times[0], times[-1])
    i = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 2)
    h = (times[i + 1] - times[i])[:, None]
    s = (t - times[i])[:, None] / h
    p0, p1, v0, v1 = q[i], q[i + 1], qd[i] * h, qd[i + 1] * h
    s2, s3 = s * s, s * s * s
    pos = (2 * s3 - 3 * s2 + 1) * p0 + (s3 - 2 * s2 + s) * v0 + (-2 * s3 + 3 * s2) * p1 + (s3 - s2) * v1
    vel = ((6 * s2 - 6 * s) * p0 + (3 * s2 - 4 * s + 1) * v0 + (-6 * s2 + 6 * s) * p1 + (3 * s2 - 2 * s) * v1) / h
    return pos, vel


def _holdings(traj, events):
    """(object, link, t_close_start, t_closed, t_release_start, detach point, directions per
    column) per holding, from the attach/detach events and the close/release segments."""
    times, pos = traj.times, traj.positions
    seg_of = []
    for s in traj.segments or []:
        seg_of.append((s.first_point, s.last_point, s.stage))

    def segment(point, suffix):
        for first, last, stage in seg_of:
            if first <= point <= last and stage.endswith(suffix):
                return first, last
        return None

    out, open_ = [], {}
    for point, kind, obj, link in events:
        if kind == "attach":
            close = segment(point, "close") or (max(point - 1, 1), point)
            open_[obj] = (link, close, point)
        elif kind == "detach" and obj in open_:
            link, (c0, c1), pa = open_.pop(obj)
            release = segment(point, "release") or (point, point)
            r0 = max(release[0] - 1, 0)
            direction = np.sign(pos[c1] - pos[max(c0 - 1, 0)])
            out.append((obj, link, times[max(c0 - 1, 0)], times[c1], times[r0], point, direction))
    return out


def check_plan(robot, objects, traj, events, targets, cfg=None):
    """PhysicsResult of playing `traj` (joint_names, times, positions, velocities, segments)
    with `events` ((point, "attach"/"detach", object, link), as PlanResult.events) among
    `objects` (id -> WorldObject, planning frame = the robot's root link) against `targets`
    (id -> (place pose or None, keyframe), place_targets())."""
    import mujoco

    t0 = time.perf_counter()
    cfg = cfg or PhysicsConfig()
    moved = {e[2] for e in events} | set(targets)
    xml, arm, fingers = build(robot, objects, moved, cfg)
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)

    names = list(traj.joint_names)
    times = np.asarray(traj.times, float)
    q = np.asarray(traj.positions, float)
    qd = np.asarray(traj.velocities, float) if traj.velocities is not None else np.gradient(q, times, axis=0)
    col = {n: i for i, n in enumerate(names)}
    actuated = [j for j in arm + fingers if j in col]
    qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in actuated])
    dadr = np.array([m.jnt_dofadr[m.joint(j).id] for j in actuated])
    pos_act = np.array([m.actuator(f"pos/{j}").id for j in actuated])
    vel_act = np.array([m.actuator(f"vel/{j}").id for j in actuated])
    cols = np.array([col[j] for j in actuated])
    arm_mask = np.array([j in arm for j in actuated])

    # the start: the robot at the trajectory's first point, objects at their scene poses
    d.qpos[qadr] = q[0, cols]
    mujoco.mj_forward(m, d)

    dt = m.opt.timestep
    n_steps = int(np.ceil((times[-1] + cfg.settle_time) / dt))
    ts = (np.arange(n_steps) + 1) * dt          # the time at the end of each step
    # each step is commanded the reference at its start (d.time): with the velocity fed forward
    # the arm then follows the plan within a fraction of a milliradian
    ref_q, ref_qd = _hermite(times, q[:, cols], qd[:, cols], ts - dt)
    ref_qd[ts - dt > times[-1]] = 0.0
    plan_q, _ = _hermite(times, q[:, cols], qd[:, cols], ts)

    holdings = _holdings(traj, events)
    squeeze = np.zeros_like(ref_q)
    finger_cols = ~arm_mask
    for obj, link, tc0, tc1, tr0, _, direction in holdings:
        ramp = np.clip((ts - tc0) / max(tc1 - tc0, dt), 0.0, 1.0) * (ts < tr0)
        squeeze += ramp[:, None] * (direction[cols] * finger_cols)[None] * cfg.squeeze
    ctrl_q = ref_q + squeeze

    body = {oid: m.body(OBJECT_PREFIX + oid).id for oid in objects if oid in moved}
    link_body = {h[1]: m.body(h[1]).id for h in holdings}
    # per holding: the object's pose in the gripper link at the closed grip, then its drift
    watch = []
    for obj, link, tc0, tc1, tr0, _, _ in holdings:
        watch.append([obj, link, int(round(tc1 / dt)), int(round(tr0 / dt)), None, 0.0, 0.0])

    def pose(body_id):
        t = np.eye(4)
        t[:3, :3] = d.xmat[body_id].reshape(3, 3)
        t[:3, 3] = d.xpos[body_id]
        return t

    tracking = 0.0
    sample_every = max(1, int(round(0.01 / dt)))
    samples = set(range(0, n_steps, sample_every)) | {w[2] for w in watch} | {w[3] for w in watch}
    ctrl = np.zeros((n_steps, m.nu))
    ctrl[:, pos_act] = ctrl_q
    ctrl[:, vel_act] = ref_qd
    for k in range(n_steps):
        d.ctrl[:] = ctrl[k]
        mujoco.mj_step(m, d)
        if k in samples:
            if ts[k] <= times[-1]:
                dev = np.abs(d.qpos[qadr[arm_mask]] - plan_q[k, arm_mask])
                tracking = max(tracking, float(dev.max(initial=0.0)))
            for w in watch:
                if w[2] <= k <= w[3]:
                    rel = invert(pose(link_body[w[1]])) @ pose(body[w[0]])
                    if w[4] is None:
                        w[4] = rel
                    else:
                        w[5] = max(w[5], float(np.linalg.norm(rel[:3, 3] - w[4][:3, 3])))
                        w[6] = max(w[6], rotation_angle_between(rel[:3, :3], w[4][:3, :3]))

    result = PhysicsResult(simulated=n_steps * dt, steps=n_steps, tracking=tracking)
    slips = {}
    for obj, _, _, _, _, s, a in watch:
        prev = slips.get(obj, (0.0, 0.0))
        slips[obj] = (max(prev[0], s), max(prev[1], a))
    order = [o for o in targets] + [o for o in body if o not in targets]
    for oid in order:
        if oid not in body:
            continue
        final = pose(body[oid])
        target, kf = targets.get(oid, (None, -1))
        slip, slip_angle = slips.get(oid, (0.0, 0.0))
        r = ObjectResult(oid, "stands", kf, target, final, slip=slip, slip_angle=slip_angle)
        where = f"keyframe {kf} ({'place' if target is not None else 'release'} '{oid}')" if kf >= 0 else f"'{oid}'"
        if target is None:
            r.verdict = "released"
            r.text = f"{where}: released, ends at {_xyz(final)}"
        else:
            r.error = float(np.linalg.norm(final[:3, 3] - target[:3, 3]))
            r.drop = float(target[2, 3] - final[2, 3])
            r.angle = rotation_angle_between(final[:3, :3], target[:3, :3])
            away = f"{1000 * r.error:.1f} mm from its place"
            if r.drop > cfg.drop:
                r.verdict = "fell"
                r.text = f"{where}: fell off (ends {1000 * r.drop:.0f} mm below its place, {away})"
            elif r.angle > cfg.topple_angle:
                r.verdict = "toppled"
                r.text = f"{where}: toppled (turned {np.degrees(r.angle):.0f} deg, {away})"
            elif r.error > cfg.position_tolerance or r.angle > cfg.angle_tolerance:
                r.verdict = "slid"
                r.text = (f"{where}: slid {1000 * r.error:.1f} mm (turned {np.degrees(r.angle):.1f} deg) "
                          f"from its place")
            else:
                r.text = f"{where}: stands ({1000 * r.error:.2f} mm from its place)"
        if slip > cfg.slip_tolerance and r.verdict in ("stands", "released", "slid"):
            r.verdict = "slipped"
            r.text = (f"{where}: slipped {1000 * slip:.1f} mm in the fingers during transport "
                      f"(turned {np.degrees(slip_angle):.1f} deg; more than {1000 * cfg.slip_tolerance:.1f} mm)"
                      + (f", ends {1000 * r.error:.1f} mm from its place" if target is not None else ""))
        elif slip > cfg.slip_tolerance:
            r.text += f"; it slipped {1000 * slip:.1f} mm in the fingers first"
        result.objects[oid] = r
    result.seconds = time.perf_counter() - t0
    return result


def _xyz(t):
    return "(" + ", ".join(f"{v:.3f}" for v in t[:3, 3]) + ")"


def check_task(planner, result, task, objects, origin, cfg=None):
    """check_plan of a TaskPlanner's PlanResult for its task (the place targets from the MTDF)."""
    return check_plan(planner.model, objects, result.trajectory, result.events, place_targets(task, origin), cfg)
