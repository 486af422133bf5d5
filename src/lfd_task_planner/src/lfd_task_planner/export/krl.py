"""KUKA KRL program (.src + .dat): the targets as E6AXIS aggregates (degrees, after the cell's
joint convention) in the data list, PTP to each with $VEL_AXIS set per move (per cent of the
axes' maximum speed, the share the move's leading axis needs to keep the planned time) and
$ACC_AXIS once, C_PTP with $APO.CPTP where the corner may be blended, the gripper as $OUT[]
after WAIT SEC 0 (an advance run stop, so the outputs switch when the robot has arrived)
followed by WAIT SEC (the settle time). The DEF and DEFDAT names are the file name.

Linear moves (the path stages): LIN to a FRAME of the data list (the TCP of TOOL_LFD in the
robot's base frame: $BASE=$NULLFRAME, with ROBROOT at WORLD as for a robot on the floor; mm,
ABC in degrees) with $VEL.CP the path speed in m/s and $ORI_TYPE=#VAR, exact where the plan
stops and C_DIS ($APO.CDIS = krl.cdis, 1 mm) elsewhere. A FRAME carries no Status and Turn:
a CP motion ignores them and keeps the configuration it starts in, the planned one (the
motion into a path stage is a PTP to its planned joint values)."""

from .common import (controller_degrees, describe, euler_zyx_deg, frame_line, header_lines, outputs_for, percent,
                     program_name, speed_mm_s, steps_with_index, target_mm)
from .waypoints import Move

EXTENSIONS = (".src", ".dat")
NAME_LIMIT = 24


def _f(x, digits=4):
    s = f"{x:.{digits}f}"
    return "0.0" if float(s) == 0 else s


def name_for(cell, name=None):
    """The DEF / DEFDAT name (= the file name): `name`, else krl.name, else the settings' name."""
    return program_name(name or cell.config.krl.get("name"), cell.config.name, NAME_LIMIT, upper=False,
                        what="KRL program")


def write(reduction, cell, name=None, source="the plan"):
    cfg = cell.config
    kc = cfg.krl
    prog = name_for(cell, name)
    outs = cfg.outputs("krl")
    n_axes = len(cell.arm_joints)
    t = cell.flange_to_tcp
    a, b, c = euler_zyx_deg(t[:3, :3])
    cog = [1000.0 * x for x in cfg.tool_cog_m]
    src = ["&ACCESS RVP", "&REL 1", f"DEF {prog}()"]
    src += [f"  ; {s}" for s in header_lines(reduction, cell, source)]
    src += ["  ; Axis angles in degrees, A1-A6 = " + ", ".join(cell.arm_joints) + ".",
            "  DECL INT AX",
            "  $TOOL=TOOL_LFD",
            f"  $LOAD.M={_f(cfg.tool_mass_kg, 3)}",
            f"  $LOAD.CM={{X {_f(cog[0], 3)},Y {_f(cog[1], 3)},Z {_f(cog[2], 3)},A 0.0,B 0.0,C 0.0}}",
            f"  FOR AX=1 TO {n_axes}",
            f"    $ACC_AXIS[AX]={kc.get('acc_percent', 50)}",
            "  ENDFOR",
            f"  $APO.CPTP={kc.get('cptp', 10)}"]
    if reduction.stats.linear_moves:
        src += [f"  ; {frame_line(cell)}",
                "  $BASE=$NULLFRAME",
                "  $ORI_TYPE=#VAR",
                f"  $APO.CDIS={_f(kc.get('cdis', 1.0), 1)}"]
    dat = ["&ACCESS RVP", "&REL 1", f"DEFDAT {prog}",
           f"  ; Joint targets of {prog}.src (degrees), and the tool: the cell's TCP in tool0 (mm, ABC in degrees).",
           f"  DECL FRAME TOOL_LFD={{X {_f(1000 * t[0, 3], 3)},Y {_f(1000 * t[1, 3], 3)},Z {_f(1000 * t[2, 3], 3)},"
           f"A {_f(a)},B {_f(b)},C {_f(c)}}}"]
    for n, step in steps_with_index(reduction):
        if isinstance(step, Move) and step.linear:
            pos, rot = target_mm(step)
            ea, eb, ec = euler_zyx_deg(rot)
            dat.append(f"  DECL FRAME XP{n}={{X {_f(pos[0], 3)},Y {_f(pos[1], 3)},Z {_f(pos[2], 3)},"
                       f"A {_f(ea)},B {_f(eb)},C {_f(ec)}}}")
            v = speed_mm_s(step) / 1000.0
            src += [f"  ; {describe(step)}", f"  $VEL.CP={v:.4f}", f"  LIN XP{n}" + ("" if step.stop else " C_DIS")]
        elif isinstance(step, Move):
            deg = controller_degrees(cell, step.q)
            axes = ",".join(f"A{i + 1} {_f(v)}" for i, v in enumerate(deg))
            ext = ",".join(f"E{i} 0.0" for i in range(1, 7))
            dat.append(f"  DECL E6AXIS XP{n}={{{axes},{ext}}}")
            vel = int(cfg.first_move_percent) if step.first else int(percent(step.speed, 1, cfg.max_speed_percent))
            src += [f"  ; {describe(step)}", f"  FOR AX=1 TO {n_axes}", f"    $VEL_AXIS[AX]={max(1, vel)}",
                    "  ENDFOR", f"  PTP XP{n}" + ("" if step.stop else " C_PTP")]
        else:
            src += [f"  ; {describe(step)}", "  WAIT SEC 0 ; advance run stop: switch when the robot is here"]
            for out, state in outputs_for(step.action, cfg):
                src.append(f"  $OUT[{outs[out]}]={'TRUE' if state else 'FALSE'}")
            src.append(f"  WAIT SEC {cfg.gripper.settle_s:.2f}")
    src.append("END")
    dat.append("ENDDAT")
    return {".src": "\n".join(src) + "\n", ".dat": "\n".join(dat) + "\n"}
