"""One holding of an object, whatever its keyframes: a pick, the held keyframes (trajectory,
articulate, insert: each kind says where the object goes), and its end (place or release).
For each grasp candidate, best first: the pick's approach and lift (keyframes/pick.py), per
held keyframe a transport to where its path starts and the path followed with that grasp
(held_motion.py), then the end; the free motion to the pre-grasp last. The first candidate
for which every stage succeeds is the plan; otherwise the failure that got furthest is
reported with its keyframe, stage and pose."""
import numpy as np

from .. import error_codes as ec
from . import free_motion, held_motion
from .keyframes import kind, pick as pick_kind, place as place_kind, release as release_kind
from ..transforms import invert


def plan_episode(p, keyframes, obj, poses, origin, q_cur, fingers_cur, deadline, cancelled):
    """(pieces, release poses, the object's final pose) of keyframes [pick, held..., end]."""
    from .planner import PlanningFailure, _CandidateFailed
    first, held, end = keyframes[0], keyframes[1:-1], keyframes[-1]
    t_obj = poses[obj.id]
    lift = not held or kind(held[0].type).object_path(held[0], origin, t_obj).lift_first
    t_end = place_kind.target(end, origin) if end.type == "place" else t_obj
    candidates = p._grasp_candidates(obj, t_obj, t_end)
    if not candidates:
        raise PlanningFailure(ec.PLANNING_FAILED, f"keyframe {first.index}: no grasp of '{obj.id}' fits the "
                              f"gripper (needs a width between {p.gd.min_finger_width} and "
                              f"{p.gd.max_grasp_width} m)", first.index)
    failures = []
    for cand in candidates:
        p._deadline_check(deadline, cancelled, first.index)
        try:
            return _try(p, cand, keyframes, obj, t_obj, origin, q_cur, fingers_cur, lift, deadline, cancelled)
        except _CandidateFailed as f:
            failures.append(f)
    worst = max(failures, key=lambda f: (f.keyframe, getattr(f, "pose", -1)))
    code = ec.NO_IK_SOLUTION if worst.stage in ("grasp", "place") else ec.PLANNING_FAILED
    kf = next((k for k in keyframes if k.index == worst.keyframe), first)
    raise PlanningFailure(code, f"keyframe {worst.keyframe} ({kf.type} '{obj.id}', stage '{worst.stage}'): "
                          f"{worst.why} (all {len(candidates)} grasp candidates failed)", worst.keyframe)


def _try(p, cand, keyframes, obj, t_obj, origin, q_cur, fingers_cur, lift, deadline, cancelled):
    from .planner import _CandidateFailed
    first, held, end = keyframes[0], keyframes[1:-1], keyframes[-1]
    ck, g = p.checker, cand.tcp_in_object
    try:
        q_grasp, approach, up, closed_f = pick_kind.approach_and_lift(p, cand, obj, t_obj, q_cur, lift=lift)
    except _CandidateFailed as f:
        raise _CandidateFailed(first.index, f.stage, str(f)) from None
    link_to_obj = p.link_to_tcp @ invert(g)
    pieces = []
    q = up[-1]
    t_now = p.arm.fk(q, link=p.tcp) @ invert(g)
    ck.attach(obj.id, p.attach_link, link_to_obj, touch_links=p.gripper_links)
    try:
        for kf in held:
            path = kind(kf.type).object_path(kf, origin, t_now)
            near = set()
            for i in path.touch:
                near |= {(obj.id, s) for s in p._supports(obj.id, path.poses[i])}
            valid = p._valid(closed_f, near)
            try:
                qpath, idx, turn = held_motion.follow(p, path, g, q, valid, closed_f, near)
                x = p._tcp_positions(qpath)
                timed = held_motion.time_path(qpath, idx, path, x, p.vmax_arm, p.amax_arm, p.cfg.sample_dt,
                                              p.arm_joints)
            except held_motion.PathFailure as f:
                c = _CandidateFailed(kf.index, kf.type, f"{path.name(f.pose)} of the path: {f}")
                c.pose = f.pose
                raise c from None
            pieces.extend(_connect(p, q, qpath[0], closed_f, "transport", kf, deadline, cancelled))
            pieces.append(("timed", kf.type, kf) + tuple(timed))
            q = qpath[-1]
            t_now = path.poses[-1] @ turn
    finally:
        ck.detach(obj.id, t_obj)
    if end.type == "place":
        t_place = place_kind.target(end, origin)
        try:
            q_place, descend, retreat = place_kind.descend_and_retreat(p, cand, obj, t_obj, t_place, q, closed_f)
        except _CandidateFailed as f:
            raise _CandidateFailed(end.index, f.stage, str(f)) from None
        ck.attach(obj.id, p.attach_link, link_to_obj, touch_links=p.gripper_links)
        try:
            pieces.extend(_connect(p, q, descend[-1], closed_f, "transport", end, deadline, cancelled))
        finally:
            ck.detach(obj.id, t_obj)
        pieces += [("arm", "place", end, descend[::-1]), ("gripper", "release", end, closed_f, p._open()),
                   ("arm", "retreat", end, retreat)]
        t_final = t_place
    else:
        retreat, why = release_kind.retreat(p, obj, t_now, t_obj, q)
        if retreat is None:
            raise _CandidateFailed(end.index, "retreat", f"no straight retreat after the release: {why}")
        pieces += [("gripper", "release", end, closed_f, p._open()), ("arm", "retreat", end, retreat)]
        t_final = t_now
    to_pre = _connect(p, q_cur, approach[-1], fingers_cur, "move_to_pregrasp", first, deadline, cancelled,
                      attached=False)
    head = to_pre + [("gripper", "open", first, fingers_cur, p._open()),
                     ("arm", "approach", first, approach[::-1]), ("gripper", "close", first, p._open(), closed_f)]
    if len(up) > 1:
        head.append(("arm", "lift", first, up))
    return head + pieces, [t_final], t_final


def _connect(p, q_from, q_to, fingers, stage, kf, deadline, cancelled, attached=True):
    """A free motion (the held object attached when `attached`, already in the scene) as
    pieces; none when the two configurations are the same."""
    import time
    from .planner import _CandidateFailed
    if np.abs(np.asarray(q_to) - np.asarray(q_from)).max() < 1e-9:
        return []
    budget = min(p.cfg.free_motion_budget, max(0.05, deadline - time.perf_counter()))
    path = free_motion.plan(q_from, q_to, p._valid(fingers), p.arm.chain.lower, p.arm.chain.upper, budget,
                            p.cfg.joint_step, cancelled=cancelled, valid_batch=p._valid_batch(fingers))
    if path is None:
        raise _CandidateFailed(kf.index, stage, f"no collision-free {stage.replace('_', ' ')} path within "
                               f"{budget:.2f} s")
    return [("arm", stage, kf, free_motion.densify(path, p.cfg.path_step))]
