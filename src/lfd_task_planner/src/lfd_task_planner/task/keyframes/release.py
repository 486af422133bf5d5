"""`release`: the gripper opens where the held object is (a turned valve handle, an inserted
peg stays there) and the arm retreats straight back along the tool axis."""
from . import Kind, register

register(Kind("release", "end"))


def retreat(p, obj, t_obj_now, t_obj_before, q):
    """The straight retreat from q with the hand open and the object left at t_obj_now, or
    (None, why)."""
    from ..planner import _translate
    ck = p.checker
    t_tcp = p.arm.fk(q, link=p.tcp)
    t_retreat = _translate(t_tcp, (0.0, 0.0, -p.gd.retreat_distance), world=False)
    grip = {(obj.id, link) for link in p.gripper_links}
    ck.move_object(obj.id, t_obj_now)
    try:
        report = {}
        line = p._line(q, t_retreat, p._valid(p._open(), grip), report)
        return line, ("" if line is not None else p._blocked(report, p._open(), grip))
    finally:
        ck.move_object(obj.id, t_obj_before)
