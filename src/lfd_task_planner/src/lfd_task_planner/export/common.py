"""What the four writers share: program names, speed shares in percent, the comment text of
each step, the joint convention's header text and the controller's axis values, the tool
frame in each vendor's angle convention, and for linear moves the Cartesian target and the
arm's posture (configuration) at it."""
import math
import re
import textwrap
from dataclasses import dataclass

import numpy as np

from .plan_input import ExportError
from .waypoints import GripperAction, Move


def program_name(preferred, fallback, limit, upper=True, what="program"):
    """A controller name: letters, digits and _, starting with a letter, at most `limit`."""
    name = str(preferred or fallback)
    name = re.sub(r"[^A-Za-z0-9_]", "_", name)
    if upper:
        name = name.upper()
    if not name or not name[0].isalpha():
        raise ExportError(f"{what} name '{preferred or fallback}' must start with a letter")
    if len(name) > limit:
        raise ExportError(f"{what} name '{name}' is longer than the {limit} characters this format allows")
    return name


def percent(fraction, lo, hi, decimals=0):
    """fraction (0..1] of the maximum speed as a percentage, rounded up (never slower than
    planned), within [lo, hi]."""
    scale = 10 ** decimals
    p = math.ceil(fraction * 100.0 * scale - 1e-9) / scale
    return min(hi, max(lo, p))


def ascii_text(text):
    """Comments stay ASCII (controllers read their programs as ASCII)."""
    return "".join(c if 32 <= ord(c) < 127 else "?" for c in str(text))


def describe(step):
    """Text of a step for the program's comments."""
    return ascii_text(_describe(step))


def _describe(step):
    if isinstance(step, Move):
        if step.first:
            return "start: from where the robot stands (not checked)"
        return f"kf {step.keyframe} {step.keyframe_type} {step.object_id}: {step.stage}"
    return f"gripper {step.action} ({step.stage} {step.object_id})"


def short(step, limit=32):
    """Comment text of a step within `limit` characters (INFORM and TP comments)."""
    if isinstance(step, Move):
        text = "START: FROM ROBOT, UNCHECKED" if step.first else \
            f"KF{step.keyframe} {step.object_id} {step.stage.replace('move_to_', 'to_')}"
    else:
        text = f"GRIP {step.action.upper()} {step.object_id}"
    return ascii_text(text)[:limit]


def outputs_for(action, cfg):
    """[(output number, state)] that perform a gripper action, in number order."""
    states = cfg.gripper.close if action == "close" else cfg.gripper.open
    return sorted(states.items())


def quaternion_wxyz(r):
    """Unit quaternion (w, x, y, z) of a rotation matrix, w >= 0."""
    m = np.asarray(r, float)
    tr = m[0, 0] + m[1, 1] + m[2, 2]
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        q = [0.25 * s, (m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s]
    elif m[0, 0] > m[1, 1] and m[0, 0] > m[2, 2]:
        s = math.sqrt(1.0 + m[0, 0] - m[1, 1] - m[2, 2]) * 2
        q = [(m[2, 1] - m[1, 2]) / s, 0.25 * s, (m[0, 1] + m[1, 0]) / s, (m[0, 2] + m[2, 0]) / s]
    elif m[1, 1] > m[2, 2]:
        s = math.sqrt(1.0 + m[1, 1] - m[0, 0] - m[2, 2]) * 2
        q = [(m[0, 2] - m[2, 0]) / s, (m[0, 1] + m[1, 0]) / s, 0.25 * s, (m[1, 2] + m[2, 1]) / s]
    else:
        s = math.sqrt(1.0 + m[2, 2] - m[0, 0] - m[1, 1]) * 2
        q = [(m[1, 0] - m[0, 1]) / s, (m[0, 2] + m[2, 0]) / s, (m[1, 2] + m[2, 1]) / s, 0.25 * s]
    q = np.array(q)
    q /= np.linalg.norm(q)
    q[np.abs(q) < 1e-12] = 0.0
    first = q[np.flatnonzero(q)[0]]          # the sign that makes the first non-zero part positive
    return q if first > 0 else -q


def euler_zyx_deg(r):
    """(A, B, C) in degrees with R = Rz(A) Ry(B) Rx(C) (KUKA's ABC)."""
    m = np.asarray(r, float)
    b = math.asin(max(-1.0, min(1.0, -m[2, 0])))
    if abs(m[2, 0]) < 1 - 1e-9:
        a = math.atan2(m[1, 0], m[0, 0])
        c = math.atan2(m[2, 1], m[2, 2])
    else:                                   # gimbal lock: put it all in A
        a = math.atan2(-m[0, 1], m[1, 1])
        c = 0.0
    return tuple(math.degrees(x) for x in (a, b, c))


def fixed_xyz_deg(r):
    """(W, P, R) in degrees with R = Rz(R) Ry(P) Rx(W) (rotations about the fixed x, y, z)."""
    a, b, c = euler_zyx_deg(r)
    return c, b, a


def header_lines(reduction, cell, source):
    """The facts every program states at its top, as plain sentences."""
    st = reduction.stats
    if st.linear_moves:
        counts = [f"{st.moves} moves ({st.moves - st.linear_moves} joint, {st.linear_moves} linear, "
                  f"{st.blended} blended), {st.gripper_actions} gripper actions."]
        deviation = [f"largest deviation from the plan {1000 * st.max_deviation_m:.1f} mm (TCP) on joint moves,",
                     f"{1000 * st.max_path_deviation_m:.2f} mm / {st.max_path_deviation_rad:.4f} rad on linear moves "
                     f"(their lines solved by IK, in the planned configuration)."]
    else:
        counts = [f"{st.moves} joint moves ({st.blended} blended), {st.gripper_actions} gripper actions."]
        deviation = [f"largest deviation from the plan {1000 * st.max_deviation_m:.1f} mm (TCP)."]
    return [
        ascii_text(f"Exported by lfd_task_planner export_program, cell {cell.name}, from {source}."),
        *counts,
        f"Every move and corner was checked collision-free ({st.checked_configurations} states),",
        f"held object attached; clearance kept at least {1000 * st.clearance_m:.1f} mm,",
        *deviation,
        "The first move, from where the robot stands to the start, is not checked.",
        convention_line(cell),
    ]


def frame_line(cell):
    """Where the Cartesian targets of linear moves are given (programs with linear moves)."""
    return ascii_text(f"Linear moves: TCP targets in the robot's base frame (link '{cell.base_link}'), mm; the tool "
                      f"is the TCP '{cell.tcp}' in the flange '{cell.flange_link}'.")


def convention_line(cell):
    """The joint convention the joint values are written in (the cell's controller.yaml)."""
    return ascii_text(f"Joint values as the controller counts its axes: {cell.convention.describe()}.")


def convention_comments(cell, limit):
    """convention_line cut into comments of at most `limit` characters (INFORM, TP)."""
    text = ascii_text(f"JOINTS: {cell.convention.describe()}")
    return textwrap.wrap(text, limit, break_long_words=True, break_on_hyphens=False)


def controller_degrees(cell, q):
    """The controller's axis values in degrees of URDF arm joint values q (rad)."""
    return np.degrees(cell.controller_values(q))


def steps_with_index(reduction):
    """(number of the move from 0, step) for Moves and (None, step) for GripperActions."""
    out, n = [], 0
    for s in reduction.steps:
        if isinstance(s, Move):
            out.append((n, s))
            n += 1
        elif isinstance(s, GripperAction):
            out.append((None, s))
    return out


# --------------------------------------------------------------------- linear moves
@dataclass
class Posture:
    """The three choices of a 6-axis arm's configuration at a joint position, and the
    controller's axis values there (deg)."""
    front: bool            # the wrist centre in front of axis 1 (in the arm's direction, which turns with axis 1)
    above: bool            # the wrist centre in front of the lower arm (axis 2 -> axis 3): elbow up
    wrist_positive: bool   # axis 5 >= 0 as the controller counts it
    degrees: np.ndarray    # controller axis values, degrees


def _line_point(p1, w1, p2, w2):
    """Midpoint of the closest points of two lines (p2 when they are parallel)."""
    d = p1 - p2
    a, b, c = w1 @ w1, w1 @ w2, w2 @ w2
    den = a * c - b * b
    if abs(den) < 1e-12:
        return p2
    s = (b * (w2 @ d) - c * (w1 @ d)) / den
    t = (a * (w2 @ d) - b * (w1 @ d)) / den
    return 0.5 * ((p1 + s * w1) + (p2 + t * w2))


def _arm_geometry(cell, q):
    """(axis points and directions of the six arm joints, wrist centre) in the root frame."""
    model = cell.model
    tf = model.link_transforms(dict(zip(cell.arm_joints, np.asarray(q, float))))
    pts, dirs = [], []
    for name in cell.arm_joints:
        j = model.joints[name]
        t = tf[j.child]
        pts.append(t[:3, 3])
        w = t[:3, :3] @ np.asarray(j.axis, float)
        dirs.append(w / np.linalg.norm(w))
    return pts, dirs, _line_point(pts[3], dirs[3], pts[4], dirs[4])


def posture(cell, q):
    """Posture of URDF arm joint values q (rad), by the arm's geometry (not by joint ranges):
    front / behind axis 1, in front of / behind the lower arm, the sign of axis 5."""
    if len(cell.arm_joints) != 6:
        raise ExportError(f"cell '{cell.name}': linear moves are written for 6-axis arms (their configuration "
                          f"data), this arm has {len(cell.arm_joints)} axes")
    q = np.asarray(q, float)
    pts, dirs, wc = _arm_geometry(cell, q)
    # the arm's forward direction: where the wrist centre lies with only axis 1 turned
    z = np.zeros(6)
    z[0] = q[0]
    p0, d0, w0 = _arm_geometry(cell, z)
    f = (w0 - p0[0]) - ((w0 - p0[0]) @ d0[0]) * d0[0]
    front = float((wc - pts[0]) @ f) > 0.0
    # in front of the lower arm: the side of the line axis 2 -> axis 3 the wrist centre is on
    # at the zero position (the usual arms' elbow-up branch)
    pz, dz, wz = _arm_geometry(cell, np.zeros(6))
    sign = np.sign(np.cross(dz[1], pz[2] - pz[1]) @ (wz - pz[1])) or 1.0
    above = float(sign * np.cross(dirs[1], pts[2] - pts[1]) @ (wc - pts[1])) > 0.0
    deg = controller_degrees(cell, q)
    return Posture(front, above, bool(deg[4] >= 0.0), deg)


def target_mm(step):
    """(x, y, z) in mm and the rotation matrix of a linear move's TCP target."""
    return 1000.0 * step.pose[:3, 3], step.pose[:3, :3]


def speed_mm_s(step, decimals=1):
    """The linear move's TCP speed in mm/s, rounded to `decimals` (at least one step of it)."""
    v = round(1000.0 * step.tcp_speed, decimals)
    return max(v, 10.0 ** -decimals)
