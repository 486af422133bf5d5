"""From an MTDF task to one joint trajectory: per pick, move to pre-grasp, open, approach,
close, attach, lift; per place, transport, descend, open, detach, retreat. A grasp is only
taken when the same object-in-hand transform also reaches its place pose free of
collisions (MTC's backward propagation); when a later stage fails, the next grasp is tried.
Every failure names the keyframe and the cause."""
import dataclasses
import time
from dataclasses import dataclass, field

import numpy as np

from .. import error_codes as ec
from . import blending, episode, free_motion, joint_limits, rules, timing
from .cartesian import straight_line
from .grasps import score, shape_grasps
from ..collision.placement import check_place
from ..collision.planning_world import PlanningWorld
from .regrasp import resting_poses
from .trajectory import TrajectoryBuilder
from ..transforms import invert, pose_to_matrix
from .verify import verify


@dataclass
class PlannerConfig:
    velocity_scaling: float = 0.5          # fraction of the URDF joint velocity limits
    acceleration: float = None             # rad/s^2 for every arm joint; None: joint_limits (else 4.0)
    joint_limits: dict = None              # joint -> joint_limits.JointLimit (the cell's joint_limits.yaml)
    acceleration_scaling: float = 1.0      # fraction of the joint_limits accelerations
    blend: bool = False                    # round the corners between gripper actions (blending.py)
    max_blend: float = 0.1                 # rad of joint-space arc a blend may take either side of a corner
    blend_zone: float = 0.02               # m: a blend leaves a straight stage only this near its free end
    straight_keep: object = "auto"         # m of a straight stage kept straight next to the gripper action,
                                           # beyond it a joint-space shortcut when faster; "auto": the
                                           # grasp's deepest finger overlap + KEEP_MARGIN; None: whole lines
    gripper_acceleration: float = 0.5      # m/s^2 for the finger joints
    cartesian_step: float = 0.005          # m between IK points of straight motions
    joint_step: float = 0.005              # rad between collision checks of free motions (~5 mm at 1 m)
    path_step: float = 0.05                # rad between the points of a free motion handed to timing
    max_grasps: int = 24                   # candidates tried per pick, best first
    free_motion_budget: float = 2.0        # s per free motion (within the request budget)
    sample_dt: float = 0.02                # s between trajectory points
    support_distance: float = 0.002        # m: objects this close at pick/place are supports
    place_tolerance: float = 0.001         # m a place may overlap another object
    require_support: bool = True           # a placed object must rest on something
    winding_cost: float = 10.0             # per rad a joint lies beyond half a turn from mid-range
    return_to_start: bool = False          # end the program where it started ('return' stage)
    verification_retries: int = 2          # plans again when the dense replay finds a collision
    regrasp: bool = True                   # set the object down and take it again when no grasp serves both
    regrasp_spots: int = 6                 # set-down spots planned in full before giving up


KEEP_MARGIN = 0.002       # m beyond grasp_max_depth: the fingertips are clear of the object


def _renamed(keyframe, obj):
    import copy
    k = copy.copy(keyframe)
    k.object = obj
    return k


def episodes(keyframes):
    """The task's keyframes in holdings: each from a pick up to the place or release that ends it
    (the MTDF reader guarantees the order)."""
    out, cur = [], []
    for kf in keyframes:
        cur.append(kf)
        if kf.type in ("place", "release"):
            out.append(cur)
            cur = []
    if cur:
        out.append(cur)
    return out


class PlanningFailure(Exception):
    def __init__(self, code, message, keyframe=-1):
        super().__init__(message)
        self.code, self.keyframe = code, keyframe


class _CandidateFailed(Exception):
    """One grasp candidate failed at a stage; the planner tries the next one."""

    def __init__(self, keyframe, stage, why):
        super().__init__(why)
        self.keyframe, self.stage, self.why = keyframe, stage, why


@dataclass
class WorldObject:
    """A collision object: id, pose in the planning frame, shapes in the object's frame as
    (kind, dims, pose) tuples (mesh dims = (vertices, triangles))."""
    id: str
    pose: np.ndarray
    shapes: list
    type: str = ""              # what it is (CollisionObject.type.key), for MTDF rule descriptors
    color: str = ""             # a colour name (mtdf.COLOR_NAMES) or ""


@dataclass
class PlanResult:
    code: int
    message: str
    trajectory: object = None
    failed_keyframe: int = -1
    seconds: float = 0.0
    events: list = field(default_factory=list)   # (point index, "attach"/"detach", object, link)
    matches: str = ""                            # which object each rule descriptor matched
    task: object = None                          # the task as planned (rule descriptors resolved to ids)


def _translate(t, dxyz, world=True):
    d = np.eye(4)
    d[:3, 3] = dxyz
    return d @ t if world else t @ d


class TaskPlanner:
    """Plans MTDF tasks for one robot cell."""

    def __init__(self, model, arm, grasp_data, disabled_pairs=(), config=None):
        self.model, self.arm, self.gd = model, arm, grasp_data
        self.disabled_pairs = tuple(disabled_pairs)
        self.checker = PlanningWorld(model, disabled_pairs)
        self.verifier = PlanningWorld(model, disabled_pairs)    # replays plans independently
        self.cfg = config or PlannerConfig()
        self.arm_joints = arm.joint_names
        self.finger_joints = list(grasp_data.joints)
        for j in self.finger_joints:
            if j not in model.joints:
                raise ValueError(f"grasp_data joint '{j}' is not in the robot description")
        self.joint_names = self.arm_joints + self.finger_joints
        self.arm_cols = list(range(len(self.arm_joints)))
        self.finger_cols = list(range(len(self.arm_joints), len(self.joint_names)))
        self.tcp = grasp_data.tcp_link
        if self.tcp not in model.links:
            raise ValueError(f"grasp_data tcp_link '{self.tcp}' is not in the robot description")
        self.attach_link, self.link_to_tcp = model.rigidly_attached(self.tcp)
        self.gripper_links = self._gripper_links()
        scale = self.cfg.velocity_scaling
        vmax, amax = joint_limits.arm_limits(model, self.arm_joints, self.cfg.joint_limits, scale,
                                             self.cfg.acceleration, self.cfg.acceleration_scaling)
        self.vmax_arm, self.amax_arm = np.array(vmax), np.array(amax)
        self.vmax_fingers = np.array([min(model.joints[j].velocity, 1.0) for j in self.finger_joints])
        self.velocity_limits = np.array([model.joints[j].velocity for j in self.joint_names])
        self.amax_fingers = np.full(len(self.finger_joints), self.cfg.gripper_acceleration)
        self.tip_offset = self._fingertip_offset()
        keep = self.cfg.straight_keep
        if keep == "auto":
            keep = float(grasp_data.grasp_max_depth) + KEEP_MARGIN
        elif keep is not None and not (isinstance(keep, (int, float)) and keep > 0):
            raise ValueError(f"straight_keep must be 'auto', None or > 0 m, not {keep!r}")
        self.straight_keep = keep
        lo, hi = self.arm.chain.lower, self.arm.chain.upper
        self.mid_range = np.where(np.isfinite(lo) & np.isfinite(hi), (lo + hi) / 2.0, 0.0)

    # cell facts -----------------------------------------------------------------------
    def _gripper_links(self):
        """Links moved with the attach link but not on the arm chain: palm, fingers, tcp."""
        out, stack = [], [self.attach_link]
        while stack:
            link = stack.pop()
            for j in self.model.child_joints(link):
                out.append(j.child)
                stack.append(j.child)
        return [self.attach_link] + out

    def _fingertip_offset(self):
        """How far beyond the TCP (along its z) the finger geometry reaches, at q = 0."""
        t = self.model.link_transforms({})
        to_tcp = invert(t[self.tcp])
        reach = 0.0
        for link in self.gripper_links:
            for shape in self.model.links[link].collisions:
                if shape.kind != "box":
                    continue
                corners = np.array([[sx, sy, sz] for sx in (-.5, .5) for sy in (-.5, .5) for sz in (-.5, .5)])
                pts = (corners * np.array(shape.dims)) @ shape.origin[:3, :3].T + shape.origin[:3, 3]
                pts = (to_tcp @ t[link] @ np.c_[pts, np.ones(8)].T).T
                if link != self.attach_link:
                    reach = max(reach, float(pts[:, 2].max()))
        return reach

    # helpers ------------------------------------------------------------------------------
    def full(self, q_arm, fingers):
        return np.concatenate([q_arm, fingers])

    def _valid(self, fingers, allowed=()):
        """Validity callable over arm configurations with the fingers fixed."""
        def check(q):
            return not self.checker.in_collision(self._state(q, fingers), allowed=allowed)
        check.batch = self._valid_batch(fingers, allowed)     # the same answers, many at once
        return check

    def _valid_batch(self, fingers, allowed=()):
        """Validity of many arm configurations at once (fingers fixed): bool array."""
        names = self.arm_joints + self.finger_joints

        def check(qs):
            full = np.hstack([qs, np.repeat(np.asarray(fingers, float)[None], len(qs), axis=0)])
            return ~self.checker.in_collision_batch(full, names, allowed=allowed)
        return check

    def _state(self, q_arm, fingers):
        s = dict(zip(self.arm_joints, q_arm))
        s.update(zip(self.finger_joints, fingers))
        return s

    def _supports(self, obj_id, pose):
        """Objects touching obj_id when it sits at pose (its support surfaces)."""
        return set(self.checker.objects_near(obj_id, pose, self.cfg.support_distance))

    def _deadline_check(self, deadline, cancelled, keyframe):
        if cancelled is not None and cancelled():
            raise PlanningFailure(ec.PREEMPTED, f"keyframe {keyframe}: planning cancelled", keyframe)
        if time.perf_counter() > deadline:
            raise PlanningFailure(ec.TIMED_OUT, f"keyframe {keyframe}: planning budget exhausted", keyframe)

    # planning -------------------------------------------------------------------------------
    def plan(self, task, objects, origin, start, budget=10.0, feedback=None, cancelled=None):
        """PlanResult for the task; `objects` maps id -> WorldObject (planning frame),
        `origin` is the task origin (4x4), `start` maps joint name -> position."""
        t0 = time.perf_counter()
        deadline = t0 + budget
        matched = ""
        if getattr(task, "rules", None):
            try:
                task, matched = self._resolve_rules(task, objects, origin)
            except rules.RuleError as exc:
                return PlanResult(exc.code, str(exc), failed_keyframe=exc.keyframe,
                                  seconds=time.perf_counter() - t0)
        for attempt in range(1 + self.cfg.verification_retries):
            try:
                result = self._plan(task, objects, origin, start, deadline, feedback, cancelled)
            except PlanningFailure as exc:
                result = PlanResult(exc.code, str(exc), failed_keyframe=exc.keyframe)
            # a sampled free motion can graze an obstacle between its checked states, which
            # only the dense replay sees: plan again (new samples) while the budget lasts
            if result.code != ec.INVALID_MOTION_PLAN or time.perf_counter() > deadline:
                break
        result.seconds = time.perf_counter() - t0
        result.task = task
        if matched:
            result.message = f"{result.message}; {matched}"
            result.matches = matched
        return result

    @staticmethod
    def _resolve_rules(task, objects, origin):
        """(the task with every keyframe naming the object its descriptor matched, the text of
        the matches); rules.RuleError names the descriptor and the first keyframe using it."""
        try:
            matches = rules.resolve(task, objects, origin)
        except rules.RuleError as exc:
            kf = next((k.index for k in task.keyframes if k.object == exc.descriptor), -1)
            where = f"keyframe {kf}: " if kf >= 0 else ""
            err = rules.RuleError(f"{where}{exc}", kf, exc.descriptor)
            raise err from None
        keyframes = [dataclasses.replace(k, object=matches.get(k.object, k.object)) if dataclasses.is_dataclass(k)
                     else _renamed(k, matches.get(k.object, k.object)) for k in task.keyframes]
        renamed = dataclasses.replace(task, keyframes=keyframes,
                                      object_descriptors=[matches.get(d, d) for d in task.object_descriptors],
                                      places={matches.get(o, o): i for o, i in getattr(task, "places", {}).items()},
                                      rules={}) if dataclasses.is_dataclass(task) else task
        return renamed, rules.matched_text(task, matches)

    def _plan(self, task, objects, origin, start, deadline, feedback, cancelled):
        for d in task.object_descriptors:
            if d not in objects:
                raise PlanningFailure(ec.INVALID_OBJECT_NAME,
                                      f"task: object '{d}' is not in the planning scene", -1)
        self.checker.set_world(objects)
        q_arm = np.array([float(start.get(j, 0.0)) for j in self.arm_joints])
        q_home = q_arm.copy()
        fingers = np.array([float(start.get(j, 0.0)) for j in self.finger_joints])
        if not self.arm.chain.within_limits(q_arm):
            raise PlanningFailure(ec.START_STATE_INVALID, "start state: arm joints outside their limits")
        contacts = self.checker.contacts(self._state(q_arm, fingers))
        if contacts:
            raise PlanningFailure(ec.START_STATE_IN_COLLISION,
                                  f"start state in collision: {', '.join(' - '.join(p) for p in contacts)}")
        program = blending.Program(self.joint_names, self.full(q_arm, fingers), self.arm_cols, self.finger_cols,
                                   self.vmax_arm, self.amax_arm, self.vmax_fingers, self.amax_fingers,
                                   self.cfg.sample_dt, blend=self.cfg.blend, max_blend=self.cfg.max_blend,
                                   tcp=self._tcp_positions, blend_zone=self.cfg.blend_zone)
        poses = {k: v.pose.copy() for k, v in objects.items()}
        targets = []
        count = len(task.keyframes)
        for ep in episodes(task.keyframes):
            pick, end = ep[0], ep[-1]
            if feedback:
                feedback(pick.index, count, "pick", f"planning pick of '{pick.object}'")
            obj = objects[pick.object]
            if [k.type for k in ep] == ["pick", "place"]:
                place = end
                t_place = origin @ pose_to_matrix(place.position, place.orientation)
                self._check_place(place, obj, t_place, objects, poses)
                plan, releases = self._plan_keyframes(pick, place, obj, objects, poses, t_place, q_arm, fingers,
                                                      deadline, cancelled)
                t_final = t_place
            else:
                if end.type == "place":
                    self._check_place(end, obj, origin @ pose_to_matrix(end.position, end.orientation), objects,
                                      poses)
                plan, releases, t_final = episode.plan_episode(self, ep, obj, poses, origin, q_arm, fingers,
                                                               deadline, cancelled)
            targets.extend((end.object, t) for t in releases)
            self._shortcut_to_pregrasp(program, plan, fingers)
            # arm stages blend into one motion until a gripper action forces a stop (blending.py)
            for piece in plan:
                if piece[0] == "arm":
                    program.arm(piece[1], piece[2], piece[3], piece[4] if len(piece) > 4 else None)
                    continue
                if piece[0] == "timed":
                    program.timed(*piece[1:])
                    continue
                _, stage, kf, f_from, f_to = piece
                event = ("attach" if stage.endswith("close") else "detach" if stage.endswith("release") else None)
                program.gripper(stage, kf, f_from, f_to, event and (event, kf.object, self.attach_link))
            q_arm, fingers = plan[-1][3][-1], self._open()
            poses[pick.object] = t_final
            self.checker.move_object(pick.object, t_final)
            if feedback:
                feedback(end.index, count, end.type, f"{end.type}d '{end.object}'")
        if self.cfg.return_to_start and count:
            piece = self._return_home(q_arm, q_home, fingers, task.keyframes[-1], deadline, cancelled)
            program.arm(piece[1], piece[2], piece[3])
        traj, events, problems = program.build(lambda tr, ev: self.verify(tr, ev, objects, targets))
        if problems:
            kf = self._keyframe_at(traj, getattr(problems[0], "point", None))
            where = f"keyframe {kf}: " if kf >= 0 else ""
            raise PlanningFailure(ec.INVALID_MOTION_PLAN, f"{where}the planned trajectory failed verification: "
                                  + "; ".join(problems[:3]), kf)
        return PlanResult(ec.SUCCESS, f"planned {count} keyframes", traj, events=events)

    def _shortcut_to_pregrasp(self, program, plan, fingers):
        """The shortcut of the section [last retreat,] move_to_pregrasp (the scene as it is
        before this pick, the fingers as they are): the retreat's kept part becomes the
        program's last item's shortcut, the line the move's."""
        if not plan or plan[0][0] != "arm" or plan[0][1] != "move_to_pregrasp" or self.straight_keep is None:
            return
        move = plan[0][3]
        last = program.items[-1] if program.items else None
        head = last[3] if (last is not None and last[0] == "arm" and blending.is_straight(last[1])
                           and np.allclose(last[3][-1], move[0], atol=1e-9)) else None
        h, line, _ = self._shortcut(head, None, self._valid_batch(fingers), start=move[0], end=move[-1])
        if line is None:
            return
        if head is not None:
            program.items[-1] = last[:4] + (h,)
        plan[0] = plan[0][:4] + (line,)

    @staticmethod
    def _keyframe_at(traj, point):
        """The keyframe whose segment holds trajectory point `point` (-1 when unknown)."""
        if point is None:
            return -1
        for seg in traj.segments:
            if seg.first_point <= point <= seg.last_point:
                return seg.keyframe_index
        return -1

    def _check_place(self, place, obj, t_place, objects, poses):
        """A place must not push the object into another (the table, a stacked box, a box
        still waiting to be picked) and must leave it resting on something."""
        others = {k: (objects[k].shapes, poses[k]) for k in objects}
        problems = check_place(obj.id, obj.shapes, t_place, others, tolerance=self.cfg.place_tolerance,
                               gap=self.cfg.support_distance)
        if not self.cfg.require_support:
            problems = [p for p in problems if p.kind != "unsupported"]
        if problems:
            p = problems[0]
            code = ec.GOAL_IN_COLLISION if p.kind == "penetration" else ec.INVALID_GOAL_CONSTRAINTS
            raise PlanningFailure(code, f"keyframe {place.index} (place '{obj.id}'): {p.text}", place.index)

    def verify(self, traj, events, objects, targets):
        """Problems of a trajectory replayed against the scene (see verify.py); targets lists
        (object id, place pose) in the order of the release events."""
        releases = [e[0] for e in events if e[1] == "detach"]
        places = dict(zip(releases, targets))
        self.verifier.set_world(objects)
        return verify(traj, events, self.model, self.verifier, places, self.velocity_limits,
                      self.gripper_links, support_distance=self.cfg.support_distance)

    def _return_home(self, q_arm, q_home, fingers, last, deadline, cancelled):
        """The 'return' stage: a free motion from the last retreat back to the start."""
        budget = min(self.cfg.free_motion_budget, max(0.05, deadline - time.perf_counter()))
        path = free_motion.plan(q_arm, q_home, self._valid(fingers), self.arm.chain.lower, self.arm.chain.upper,
                                budget, self.cfg.joint_step, cancelled=cancelled,
                                valid_batch=self._valid_batch(fingers))
        if path is None:
            raise PlanningFailure(ec.PLANNING_FAILED, f"keyframe {last.index}: no collision-free path back "
                                  f"to the start configuration within {budget:.2f} s", last.index)
        return ("arm", "return", last, free_motion.densify(path, self.cfg.path_step))

    def _tcp_positions(self, q_arm):
        """TCP positions (N, 3) of arm configurations (N, dof)."""
        t = self.arm.chain.fk_batch(q_arm) @ invert(self.arm.tip_from_link(self.tcp))
        return t[:, :3, 3]

    def _open(self):
        return np.array(self.gd.pregrasp_posture, dtype=float)

    def _flush(self, builder, pieces):
        """Time consecutive arm pieces as one motion (at rest at both ends) and append them,
        each sample labelled with the piece whose stretch of path length it lies in."""
        if not pieces:
            return
        path, ends = [pieces[0][3][0]], []
        for piece in pieces:
            path.extend(piece[3][1:])
            ends.append(len(path) - 1)
        path = np.array(path)
        ts, q, qd, qdd = timing.parameterize(path, self.vmax_arm, self.amax_arm, self.cfg.sample_dt)
        chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
        travelled = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
        if travelled[-1] > 0:
            travelled *= chord[-1] / travelled[-1]
        labels = np.clip(np.searchsorted(chord[ends], travelled - 1e-12, side="left"), 0, len(pieces) - 1)
        labels = np.maximum.accumulate(labels)
        k, n = 1, len(ts)
        while k < n:
            e = k
            while e + 1 < n and labels[e + 1] == labels[k]:
                e += 1
            _, stage, kf, _ = pieces[labels[k]]
            sl = slice(k - 1, e + 1)
            builder.append(ts[sl] - ts[k - 1], q[sl], qd[sl], qdd[sl], self.arm_cols,
                           kf.index, kf.type, kf.object, stage)
            k = e + 1

    def _grasp_candidates(self, obj, t_obj, t_place, limit=-1):
        gs = []
        for kind, dims, pose in obj.shapes:
            mesh = None
            if kind == "mesh":
                import trimesh
                mesh = trimesh.Trimesh(np.asarray(dims[0]), np.asarray(dims[1]), process=False)
            gs.extend(shape_grasps(kind, dims, pose, self.gd, self.tip_offset, mesh=mesh))
        gs.sort(key=lambda g: -min(score(g, t_obj), score(g, t_place)))
        return gs[: self.cfg.max_grasps] if limit == -1 else gs[:limit]

    def _motion_cost(self, cand, t_obj, t_place, q_cur):
        """Joint cost (configuration_cost) of going from q_cur to the grasp and on to the
        place with this grasp, collisions ignored (a ranking, not a check)."""
        best = np.inf
        for q_pick in self.arm.ik(t_obj @ cand.tcp_in_object, link=self.tcp, seed=q_cur, all_solutions=True)[:4]:
            c = self.configuration_cost(q_pick, q_cur)
            places = self.arm.ik(t_place @ cand.tcp_in_object, link=self.tcp, seed=q_pick, all_solutions=True)
            if places:
                best = min(best, c + float(self.configuration_costs(places, q_pick).min()))
        return best

    def _plan_keyframes(self, pick, place, obj, objects, poses, t_place, q_cur, fingers, deadline, cancelled):
        """The pieces of one pick and place, and the poses the object is released at: directly,
        or when no grasp serves both ends, with a regrasp on the way."""
        t_obj = poses[obj.id]
        try:
            return self._plan_pair(pick, place, obj, t_obj, t_place, q_cur, fingers, deadline, cancelled), [t_place]
        except PlanningFailure as direct:
            # only a failure on the place side can be mended by taking the object differently
            if not self.cfg.regrasp or direct.keyframe != place.index or direct.code in (ec.PREEMPTED, ec.TIMED_OUT):
                raise
            failure = direct
        why = self._regrasp(pick, place, obj, objects, poses, t_place, q_cur, fingers, deadline, cancelled)
        if isinstance(why, tuple):
            return why
        raise PlanningFailure(failure.code, f"{failure}; regrasp: {why}", failure.keyframe)

    def _regrasp(self, pick, place, obj, objects, poses, t_place, q_cur, fingers, deadline, cancelled):
        """(pieces, release poses) through a set-down spot where one grasp reaches the pick and
        another the place, or why there is none. The set-down's stages are the place
        keyframe's, named regrasp_*."""
        t_obj = poses[obj.id]
        cands = self._grasp_candidates(obj, t_obj, t_place, limit=None)
        reach, grip = {}, {(obj.id, link) for link in self.gripper_links}
        valid_open = self._valid(self._open(), grip)

        def reaches(i, t):
            """Grasp i has a collision-free open-hand IK solution with the object at t."""
            key = (i, t.tobytes())
            if key not in reach:
                self.checker.move_object(obj.id, t)
                try:
                    reach[key] = bool(self._iks(t @ cands[i].tcp_in_object, q_cur, valid_open, limit=1))
                finally:
                    self.checker.move_object(obj.id, t_obj)
            return reach[key]

        at_pick = [i for i in range(len(cands)) if reaches(i, t_obj)]
        at_place = [i for i in range(len(cands)) if reaches(i, t_place)]
        if not at_pick or not at_place:
            return "no grasp reaches the " + ("pick" if not at_pick else "place")
        others = {k: (o.shapes, poses[k]) for k, o in objects.items()}
        tried, last, spots = 0, "", 0
        out_of_time = False
        for t_mid in resting_poses(obj.shapes, t_obj, t_place):
            if tried >= self.cfg.regrasp_spots:
                break
            if time.perf_counter() > deadline:
                out_of_time = True
                break
            first_grasps = [cands[i] for i in at_pick if reaches(i, t_mid)]
            second_grasps = [cands[i] for i in at_place if reaches(i, t_mid)] if first_grasps else []
            if not second_grasps:
                continue
            if check_place(obj.id, obj.shapes, t_mid, others, tolerance=self.cfg.place_tolerance,
                           gap=self.cfg.support_distance):
                continue
            spots += 1
            tried += 1
            down = dataclasses.replace(place, type="place")
            try:
                first = self._plan_pair(pick, down, obj, t_obj, t_mid, q_cur, fingers, deadline, cancelled,
                                        candidates=first_grasps)
            except PlanningFailure as exc:
                if exc.code == ec.PREEMPTED:
                    raise
                last = str(exc)
                continue
            self.checker.move_object(obj.id, t_mid)
            try:
                again = dataclasses.replace(place, type="pick")
                second = self._plan_pair(again, place, obj, t_mid, t_place, first[-1][3][-1], self._open(),
                                         deadline, cancelled, candidates=second_grasps)
            except PlanningFailure as exc:
                if exc.code == ec.PREEMPTED:
                    raise
                last = str(exc)
                continue
            finally:
                self.checker.move_object(obj.id, t_obj)
            mid = [(p[0], "regrasp_" + p[1]) + p[2:] for p in first[5:] + second[:5]]
            return first[:5] + mid + second[5:], [t_mid, t_place]
        if not spots:
            if out_of_time:
                return "the planning budget ran out before a set-down spot was found"
            return "no free spot on the support where one grasp reaches the pick and another the place"
        return f"{tried} set-down spots tried, the last: {last}"

    def _plan_pair(self, pick, place, obj, t_obj, t_place, q_cur, fingers_cur, deadline, cancelled,
                   candidates=None):
        if candidates is None:
            candidates = self._grasp_candidates(obj, t_obj, t_place)
        # equally good grasps (the symmetries of a box): the one the arm reaches with least
        # joint travel and no wrist winding first
        candidates.sort(key=lambda g: (-round(min(score(g, t_obj), score(g, t_place)), 3),
                                       self._motion_cost(g, t_obj, t_place, q_cur)))
        if not candidates:
            raise PlanningFailure(ec.PLANNING_FAILED,
                                  f"keyframe {pick.index}: no grasp of '{obj.id}' fits the gripper "
                                  f"(needs a width between {self.gd.min_finger_width} and "
                                  f"{self.gd.max_grasp_width} m)", pick.index)
        failures = []
        for cand in candidates:
            self._deadline_check(deadline, cancelled, pick.index)
            try:
                return self._try_grasp(cand, pick, place, obj, t_obj, t_place, q_cur, fingers_cur, deadline,
                                       cancelled)
            except _CandidateFailed as f:
                failures.append(f)
        # the furthest stage reached tells the user most
        order = ["grasp", "approach", "lift", "place", "descend", "retreat", "transport", "move_to_pregrasp"]
        worst = max(failures, key=lambda f: (f.keyframe, order.index(f.stage) if f.stage in order else 0))
        code = ec.NO_IK_SOLUTION if worst.stage in ("grasp", "place") else ec.PLANNING_FAILED
        what = "pick" if worst.keyframe == pick.index else "place"
        raise PlanningFailure(code, f"keyframe {worst.keyframe} ({what} '{obj.id}'): {worst.why} "
                              f"(all {len(candidates)} grasp candidates failed)", worst.keyframe)

    def _iks(self, target, seed, valid, limit=4):
        """Up to `limit` valid IK solutions for the tcp pose, the cheapest first (see
        configuration_cost: little joint travel, and no winding beyond half a turn from
        mid-range)."""
        sols = self.arm.ik(target, link=self.tcp, seed=seed, accept=valid, all_solutions=True)
        if not sols:
            return sols
        order = np.argsort(self.configuration_costs(sols, seed), kind="stable")
        return [sols[i] for i in order[:limit]]

    def configuration_cost(self, q, seed):
        """Joint travel from the seed (rad), plus a steep price per radian that a joint is
        more than half a turn from the middle of its range: among the 2*pi turns of a wrist,
        the one near the middle wins even when another one is nearer, so that repeated
        cycles do not wind the wrist up."""
        q = np.asarray(q, float)
        travel = 0.0 if seed is None else float(np.abs(q - np.asarray(seed, float)).sum())
        excess = np.maximum(0.0, np.abs(q - self.mid_range) - np.pi)
        return travel + self.cfg.winding_cost * float(excess.sum())

    def configuration_costs(self, qs, seed):
        """configuration_cost of each row of qs, at once."""
        qs = np.asarray(qs, float)
        travel = 0.0 if seed is None else np.abs(qs - np.asarray(seed, float)).sum(axis=1)
        excess = np.maximum(0.0, np.abs(qs - self.mid_range) - np.pi)
        return travel + self.cfg.winding_cost * excess.sum(axis=1)

    def _line(self, q, target, valid, report=None):
        return straight_line(self.arm, q, target, self.tcp, self.cfg.cartesian_step, accept=valid, report=report)

    def _blocked(self, report, fingers, allowed=()):
        """Why a straight motion failed, in words (what collides, or the kinematics)."""
        why = report.get("why")
        at = f"{1000 * report.get('distance', 0.0):.0f} mm along"
        if why == "refused":
            pairs = self.checker.contacts(self._state(report["q"], fingers), allowed=allowed)
            return f"{', '.join(' - '.join(p) for p in pairs) or 'a collision'} {at}"
        if why == "jump":
            return f"a joint would jump {at} (a singularity or a change of arm configuration)"
        if why == "unreachable":
            return f"the line leaves the reachable workspace {at}"
        return "no reason recorded"

    def _no_ik_reason(self, target, seed, fingers, allowed=()):
        """Why no valid IK solution exists for target: out of reach, or what collides."""
        sols = self.arm.ik(target, link=self.tcp, seed=seed, all_solutions=True)
        if not sols:
            return "out of reach (no IK solution)"
        pairs = self.checker.contacts(self._state(sols[0], fingers), allowed=allowed)
        return f"every IK solution collides ({', '.join(' - '.join(p) for p in pairs) or 'collision'})"

    def _shortcut(self, head, tail, valid_batch, start=None, end=None):
        """(head, line, tail): the shortcut of a section (blending.py) whose first stage `head`
        leaves a gripper action and whose last stage `tail` arrives at one (either may be None;
        then the line starts at `start` / ends at `end`): the straight stages kept for
        straight_keep m next to the gripper, one joint-space line between them, collision-free
        by `valid_batch` every joint_step. The keep is doubled until the line is free, up to
        the whole stage; (None, None, None) when no line is."""
        keep = self.straight_keep
        if keep is None:
            return None, None, None
        xh = None if head is None else self._tcp_positions(head)
        xt = None if tail is None else self._tcp_positions(tail)
        longest = max(0.0 if xh is None else float(np.linalg.norm(xh[-1] - xh[0])),
                      0.0 if xt is None else float(np.linalg.norm(xt[-1] - xt[0])))
        while True:
            h = t = None
            a, b = start, end
            if head is not None:
                far = np.flatnonzero(np.linalg.norm(xh - xh[0], axis=1) > keep + 1e-9)
                h = head[:max(2, far[0])] if len(far) else head
                a = h[-1]
            if tail is not None:
                far = np.flatnonzero(np.linalg.norm(xt - xt[-1], axis=1) > keep + 1e-9)
                t = tail[min(len(tail) - 2, far[-1] + 1):] if len(far) else tail
                b = t[0]
            n = max(2, int(np.ceil(np.abs(b - a).max() / self.cfg.joint_step)) + 1)
            line = np.linspace(a, b, n)
            # every 8th configuration first: a line that collides is mostly refused there
            if valid_batch(line[::8]).all() and valid_batch(np.delete(line, np.s_[::8], axis=0)).all():
                return h, free_motion.densify([a, b], self.cfg.path_step), t
            if keep >= longest:
                return None, None, None
            keep *= 2.0

    def _try_grasp(self, cand, pick, place, obj, t_obj, t_place, q_cur, fingers_cur, deadline, cancelled=None):
        gd, ck = self.gd, self.checker
        g = cand.tcp_in_object
        open_f = self._open()
        closed_f = np.array(gd.posture_for_width(cand.width))
        t_grasp = t_obj @ g
        t_pre = _translate(t_grasp, (0.0, 0.0, -gd.approach_distance), world=False)
        t_lift = _translate(t_grasp, (0.0, 0.0, gd.lift_distance))
        t_place_tcp = t_place @ g
        t_preplace = _translate(t_place_tcp, (0.0, 0.0, gd.approach_distance))
        t_retreat = _translate(t_place_tcp, (0.0, 0.0, -gd.retreat_distance), world=False)
        grip = {(obj.id, link) for link in self.gripper_links}
        near_pick = {(obj.id, s) for s in self._supports(obj.id, t_obj)}
        near_place = {(obj.id, s) for s in self._supports(obj.id, t_place)}
        link_to_obj = self.link_to_tcp @ invert(g)
        valid_open = self._valid(open_f, grip)

        # 1. the pick: grasp configuration, straight approach, and (object in hand) lift
        grasp_sols = self._iks(t_grasp, q_cur, valid_open)
        if not grasp_sols:
            raise _CandidateFailed(pick.index, "grasp", "no collision-free IK solution for the grasp pose: "
                                   + self._no_ik_reason(t_grasp, q_cur, open_f, grip))
        stage, report, blocked = "approach", {}, ""
        for q_grasp in grasp_sols:
            approach = self._line(q_grasp, t_pre, valid_open, report)
            if approach is None:
                blocked = self._blocked(report, open_f, grip)
                continue
            ck.attach(obj.id, self.attach_link, link_to_obj, touch_links=self.gripper_links)
            try:
                lift = self._line(q_grasp, t_lift, self._valid(closed_f, near_pick), report)
                if lift is None:
                    blocked = self._blocked(report, closed_f, near_pick)
            finally:
                ck.detach(obj.id, t_obj)
            if lift is not None:
                break
            stage = "lift"
        else:
            why = "no straight approach to the grasp" if stage == "approach" else "no straight lift after the grasp"
            raise _CandidateFailed(pick.index, stage, f"{why}: {blocked}")
        # 2. the place with the same grasp (backward propagation): descent and retreat
        ck.attach(obj.id, self.attach_link, link_to_obj, touch_links=self.gripper_links)
        try:
            held = self._valid(closed_f, near_place)
            place_sols = self._iks(t_place_tcp, q_grasp, held)
            descents, report, blocked = [], {}, ""
            for q in place_sols:
                descents.append((q, self._line(q, t_preplace, held, report)))
                if descents[-1][1] is None:
                    blocked = self._blocked(report, closed_f, near_place)
            no_place = "" if place_sols else self._no_ik_reason(t_place_tcp, q_grasp, closed_f, near_place)
        finally:
            ck.detach(obj.id, t_obj)
        if not place_sols:
            raise _CandidateFailed(place.index, "place", f"place pose unreachable with this grasp: {no_place}")
        ck.move_object(obj.id, t_place)
        try:
            valid_release = self._valid(open_f, grip)
            for q_place, descend in descents:
                if descend is None:
                    continue
                retreat = self._line(q_place, t_retreat, valid_release, report)
                if retreat is not None:
                    break
                blocked = self._blocked(report, open_f, grip)
            else:
                stage = "descend" if all(d is None for _, d in descents) else "retreat"
                why = "no straight descent to the place pose" if stage == "descend" else \
                    "no straight retreat from the place pose"
                raise _CandidateFailed(place.index, stage, f"{why}: {blocked}")
        finally:
            ck.move_object(obj.id, t_obj)
        # 4. free motions: to the pre-grasp (object in the world), transport (object in hand)
        budget = min(self.cfg.free_motion_budget, max(0.05, deadline - time.perf_counter()))
        to_pre = free_motion.plan(q_cur, approach[-1], self._valid(fingers_cur), self.arm.chain.lower,
                                  self.arm.chain.upper, budget, self.cfg.joint_step, cancelled=cancelled,
                                  valid_batch=self._valid_batch(fingers_cur))
        if to_pre is None:
            raise _CandidateFailed(pick.index, "move_to_pregrasp", f"no collision-free path to the "
                                   f"pre-grasp within {budget:.2f} s")
        ck.attach(obj.id, self.attach_link, link_to_obj, touch_links=self.gripper_links)
        try:
            budget = min(self.cfg.free_motion_budget, max(0.05, deadline - time.perf_counter()))
            transport = free_motion.plan(lift[-1], descend[-1], self._valid(closed_f), self.arm.chain.lower,
                                         self.arm.chain.upper, budget, self.cfg.joint_step,
                                         cancelled=cancelled, valid_batch=self._valid_batch(closed_f))
            short = (None, None, None) if transport is None else \
                self._shortcut(lift, descend[::-1], self._valid_batch(closed_f))
        finally:
            ck.detach(obj.id, t_obj)
        if transport is None:
            raise _CandidateFailed(place.index, "transport", f"no collision-free transport path within "
                                   f"{budget:.2f} s")
        return [
            ("arm", "move_to_pregrasp", pick, free_motion.densify(to_pre, self.cfg.path_step)),
            ("gripper", "open", pick, fingers_cur, open_f),
            ("arm", "approach", pick, approach[::-1]),
            ("gripper", "close", pick, open_f, closed_f),
            ("arm", "lift", pick, lift, short[0]),
            ("arm", "transport", place, free_motion.densify(transport, self.cfg.path_step), short[1]),
            ("arm", "place", place, descend[::-1], short[2]),
            ("gripper", "release", place, closed_f, open_f),
            ("arm", "retreat", place, retreat),
        ]


