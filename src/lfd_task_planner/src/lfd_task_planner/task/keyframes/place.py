"""`place`: the held object set down at its place pose (relative to the task origin) with the
same grasp: the place configuration, the straight descent to it and, hand open, the retreat."""
import numpy as np

from ...transforms import pose_to_matrix
from . import Kind, register

register(Kind("place", "end"))


def target(keyframe, origin):
    return origin @ pose_to_matrix(keyframe.position, keyframe.orientation)


def descend_and_retreat(p, cand, obj, t_obj, t_place, q_seed, closed_f):
    """(q_place, descend (from the place up to the pre-place), retreat (from the place)), or
    _CandidateFailed naming the stage. The scene holds the object at t_obj (restored)."""
    from ..planner import _CandidateFailed, _translate
    gd, ck = p.gd, p.checker
    g = cand.tcp_in_object
    open_f = p._open()
    t_place_tcp = t_place @ g
    t_preplace = _translate(t_place_tcp, (0.0, 0.0, gd.approach_distance))
    t_retreat = _translate(t_place_tcp, (0.0, 0.0, -gd.retreat_distance), world=False)
    grip = {(obj.id, link) for link in p.gripper_links}
    near_place = {(obj.id, s) for s in p._supports(obj.id, t_place)}
    ck.attach(obj.id, p.attach_link, p.link_to_tcp @ np.linalg.inv(g), touch_links=p.gripper_links)
    try:
        held = p._valid(closed_f, near_place)
        place_sols = p._iks(t_place_tcp, q_seed, held)
        descents, report, blocked = [], {}, ""
        for q in place_sols:
            descents.append((q, p._line(q, t_preplace, held, report)))
            if descents[-1][1] is None:
                blocked = p._blocked(report, closed_f, near_place)
        no_place = "" if place_sols else p._no_ik_reason(t_place_tcp, q_seed, closed_f, near_place)
    finally:
        ck.detach(obj.id, t_obj)
    if not place_sols:
        raise _CandidateFailed(-1, "place", f"place pose unreachable with this grasp: {no_place}")
    ck.move_object(obj.id, t_place)
    try:
        valid_release = p._valid(open_f, grip)
        for q_place, descend in descents:
            if descend is None:
                continue
            retreat = p._line(q_place, t_retreat, valid_release, report)
            if retreat is not None:
                return q_place, descend, retreat
            blocked = p._blocked(report, open_f, grip)
        stage = "descend" if all(d is None for _, d in descents) else "retreat"
        why = "no straight descent to the place pose" if stage == "descend" else \
            "no straight retreat from the place pose"
        raise _CandidateFailed(-1, stage, f"{why}: {blocked}")
    finally:
        ck.move_object(obj.id, t_obj)
