"""ABB RAPID module (.mod): one CONST jointtarget per move (robot axes in degrees as the
controller counts them, i.e. after the cell's joint convention; external axes unused: 9E9),
MoveAbsJ with the planned time of each move (\\T), `fine` where the arm must stop (start,
every gripper action, the end, and corners that are not free) and the configured zone
elsewhere, the gripper as SetDO on the configured signals followed by WaitTime \\InPos (the
settle time), and a PERS tooldata of the cell's TCP in tool0."""
import math

from .common import (controller_degrees, describe, header_lines, outputs_for, program_name, quaternion_wxyz,
                     steps_with_index)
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
    body, names = [], []
    for n, step in steps_with_index(reduction):
        if isinstance(step, Move):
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
    for target, step in names:
        deg = controller_degrees(cell, step.q)
        lines.append(f"    CONST jointtarget {target} := [[{','.join(_num(x) for x in deg)}],"
                     f"[9E9,9E9,9E9,9E9,9E9,9E9]];")
    lines.append("")
    lines.append("    PROC main()")
    lines += body
    lines.append("    ENDPROC")
    lines.append("ENDMODULE")
    return {EXTENSION: "\n".join(lines) + "\n"}


def joint_resolution_rad():
    """Rounding of the written joint values (4 decimals of a degree)."""
    return math.radians(0.5e-4)
