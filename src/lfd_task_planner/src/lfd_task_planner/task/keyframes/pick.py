"""`pick`: the grasp candidates of the object (grasps.py), and for one candidate the grasp
configuration, the straight approach with the hand open and, object in hand, the lift."""
import numpy as np

from . import Kind, register

register(Kind("pick", "start"))


def approach_and_lift(p, cand, obj, t_obj, q_cur, lift=True):
    """(q_grasp, approach (from the grasp back to the pre-grasp), lift (from the grasp) or
    [q_grasp], closed finger posture), or _CandidateFailed naming the stage."""
    from ..planner import _CandidateFailed, _translate
    gd, ck = p.gd, p.checker
    g = cand.tcp_in_object
    open_f = p._open()
    closed_f = np.array(gd.posture_for_width(cand.width))
    t_grasp = t_obj @ g
    t_pre = _translate(t_grasp, (0.0, 0.0, -gd.approach_distance), world=False)
    t_lift = _translate(t_grasp, (0.0, 0.0, gd.lift_distance))
    grip = {(obj.id, link) for link in p.gripper_links}
    near_pick = {(obj.id, s) for s in p._supports(obj.id, t_obj)}
    valid_open = p._valid(open_f, grip)
    grasp_sols = p._iks(t_grasp, q_cur, valid_open)
    if not grasp_sols:
        raise _CandidateFailed(-1, "grasp", "no collision-free IK solution for the grasp pose: "
                               + p._no_ik_reason(t_grasp, q_cur, open_f, grip))
    stage, report, blocked = "approach", {}, ""
    for q_grasp in grasp_sols:
        approach = p._line(q_grasp, t_pre, valid_open, report)
        if approach is None:
            blocked = p._blocked(report, open_f, grip)
            continue
        if not lift:
            return q_grasp, approach, np.asarray([q_grasp]), closed_f
        ck.attach(obj.id, p.attach_link, p.link_to_tcp @ np.linalg.inv(g), touch_links=p.gripper_links)
        try:
            up = p._line(q_grasp, t_lift, p._valid(closed_f, near_pick), report)
            if up is None:
                blocked = p._blocked(report, closed_f, near_pick)
        finally:
            ck.detach(obj.id, t_obj)
        if up is not None:
            return q_grasp, approach, up, closed_f
        stage = "lift"
    why = "no straight approach to the grasp" if stage == "approach" else "no straight lift after the grasp"
    raise _CandidateFailed(-1, stage, f"{why}: {blocked}")
