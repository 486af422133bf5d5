"""ABB RAPID module (.mod): one CONST jointtarget per move (robot axes in degrees as the
controller counts them, i.e. after the cell's joint convention; external axes unused: 9E9),
MoveAbsJ with the planned time of each move (\\T), `fine` where the arm must stop (start,
every gripper action, the end, and corners that are not free) and the configured zone
elsewhere, the gripper as SetDO on the configured signals followed by WaitTime \\InPos (the
settle time), and a PERS tooldata of the cell's TCP in tool0.

Linear moves (the path stages): MoveL to a CONST robtarget (the TCP in wobj0, the robot's base
frame, in mm with a unit quaternion; confdata [cf1, cf4, cf6, cfx] of the planned
configuration: the quadrants of axes 1, 4 and 6 and cfx by ABB's table, from the wrist
centre in front of / behind axis 1 and the lower arm and the sign of axis 5) with ConfL \\On
(the controller keeps that configuration, or stops), at a CONST speeddata of the path speed
(v_tcp in mm/s), `fine` where the plan stops and rapid.path_zone (z1) elsewhere."""
import math

from .common import (controller_degrees, describe, frame_line, header_lines, outputs_for, posture, program_name,
                     quaternion_wxyz, speed_mm_s, steps_with_index, target_mm)
from .waypoints import Move

EXTENSION = ".mod"
NAME_LIMIT = 32


def _num(x, digits=4):
    s = f"{x:.{digits}f}"
    return "0" if float(s) == 0 else s.rstrip("0").rstrip(".") if "." in s else s


def name_for(cell, name=None):
    """The module name: `name`, else the settings' rapid.module, else their name."""
    return program_name(name or cell.config.rapid.get("module"), cell.config.name, NAME_LIMIT, upper=False,
                        what="RAPID module")


def write(reduction, cell, name=None, source="the plan"):
    """{file suffix: text}; name defaults to the config's."""
    cfg = cell.config
    rc = cfg.rapid
    module = name_for(cell, name)
    tool = rc.get("tool_name", "tLfdGripper")
    zone = rc.get("zone", "z10")
    first_speed = rc.get("first_speed", "v100")
    signals = cfg.outputs("rapid")
    t = cell.flange_to_tcp
    q = quaternion_wxyz(t[:3, :3])
    cog = [1000.0 * c for c in cfg.tool_cog_m]
    lines = [f"MODULE {module}"]
    lines += [f"    ! {s}" for s in header_lines(reduction, cell, source)]
    lines.append("    ! Joint targets in degrees, robot axes 1-6 in controller order: "
                 + ", ".join(cell.arm_joints) + ".")
    lines.append(f"    ! Gripper: signals {', '.join(signals[n] for n in sorted(signals))}; "
                 f"wait {cfg.gripper.settle_s:.2f} s after switching.")
    lines.append(f"    PERS tooldata {tool} := [TRUE,[[{_num(1000 * t[0, 3], 3)},{_num(1000 * t[1, 3], 3)},"
                 f"{_num(1000 * t[2, 3], 3)}],[{','.join(_num(x, 6) for x in q)}]],"
                 f"[{_num(cfg.tool_mass_kg, 3)},[{','.join(_num(c, 3) for c in cog)}],[1,0,0,0],0,0,0]];")
    body, names, speeds = [], [], {}
    path_zone = rc.get("path_zone", "z1")
    if reduction.stats.linear_moves:
        lines.append(f"    ! {frame_line(cell)}")
        lines.append("    ! Robtargets: [mm], [q1..q4], confdata [cf1,cf4,cf6,cfx] of the planned configuration, "
                     "kept by ConfL \\On.")
        body.append("        ConfL \\On;")
    for n, step in steps_with_index(reduction):
        if isinstance(step, Move) and step.linear:
            target = f"p{n:03d}"
            names.append((target, step))
            v = speed_mm_s(step)
            speed = speeds.setdefault(v, "vLin" + _num(v, 1).replace(".", "_"))
            body.append(f"        ! {describe(step)}, linear at {_num(v, 1)} mm/s")
            body.append(f"        MoveL {target}, {speed}, {'fine' if step.stop else path_zone}, {tool}\\WObj:=wobj0;")
        elif isinstance(step, Move):
            target = f"jt{n:03d}"
            names.append((target, step))
            body.append(f"        ! {describe(step)}")
            if step.first:
                body.append(f"        MoveAbsJ {target}, {first_speed}, fine, {tool};")
            else:
                body.append(f"        MoveAbsJ {target}, v1000 \\T:={max(0.001, step.duration):.3f}, "
                            f"{'fine' if step.stop else zone}, {tool};")
        else:
            body.append(f"        ! {describe(step)}")
            for out, state in outputs_for(step.action, cfg):
                body.append(f"        SetDO {signals[out]}, {1 if state else 0};")
            body.append(f"        WaitTime \\InPos, {cfg.gripper.settle_s:.2f};")
    for v, speed in speeds.items():
        lines.append(f"    CONST speeddata {speed} := [{_num(v, 1)},500,5000,1000];")
    for target, step in names:
        if step.linear:
            lines.append(f"    CONST robtarget {target} := {robtarget(cell, step)};")
            continue
        deg = controller_degrees(cell, step.q)
        lines.append(f"    CONST jointtarget {target} := [[{','.join(_num(x) for x in deg)}],"
                     f"[9E9,9E9,9E9,9E9,9E9,9E9]];")
    lines.append("")
    lines.append("    PROC main()")
    lines += body
    lines.append("    ENDPROC")
    lines.append("ENDMODULE")
    return {EXTENSION: "\n".join(lines) + "\n"}


def confdata(cell, q):
    """[cf1, cf4, cf6, cfx] of URDF arm joint values q."""
    pose = posture(cell, q)
    cf = [int(math.floor(pose.degrees[i] / 90.0)) for i in (0, 3, 5)]
    cfx = (0 if pose.front else 4) + (0 if pose.above else 2) + (0 if pose.wrist_positive else 1)
    return cf + [cfx]


def robtarget(cell, step):
    """The robtarget aggregate of a linear move."""
    pos, rot = target_mm(step)
    q = quaternion_wxyz(rot)
    return (f"[[{','.join(_num(x, 3) for x in pos)}],[{','.join(_num(x, 9) for x in q)}],"
            f"[{','.join(str(c) for c in confdata(cell, step.q))}],[9E9,9E9,9E9,9E9,9E9,9E9]]")


def joint_resolution_rad():
    """Rounding of the written joint values (4 decimals of a degree)."""
    return math.radians(0.5e-4)
