"""A robot cell from a ROS-Industrial support package in one step (generate_cell).

    write_cell(SUPPORT.xacro or URDF, name, out) ->
      out/urdf/NAME_cell.xacro     the arm from its support package (included, not copied)
                                   plus the project's gripper, mounted on tool0
      out/config/NAME.srdf         groups, end effector, disabled pairs, group state 'home'
      out/config/kinematics.yaml   analytic OPW or numeric IK, and why
      out/config/joint_names.yaml  controller_joint_names (the support package's order)
      out/config/controller.yaml   controller_protocol from the vendor, and the joint
                                   convention (controller axes vs URDF joints) with its source
      out/config/grasp_data.yaml   the gripper's grasp data, eef_parent_link = the mount
      out/config/joint_limits.yaml the arm's velocity limits (the URDF's) and placeholder
                                   accelerations, in MoveIt's convention, each with its source
      out/package.xml              when out is not inside a ROS package: the cell is then
                                   the package NAME_cell (package://NAME_cell/...)

The support file may be the package's robot xacro (it instantiates the arm: included as
it is), its macro xacro (the macro is called with prefix ""; `macro` names it when the
file defines several) or a URDF. It is referred to as $(find PACKAGE)/PATH, so its package
must be on ROS_PACKAGE_PATH (its meshes need that too); a file outside any package is
referred to by its path relative to the cell xacro.

Mounting: the ROS-Industrial convention is tool0, z out of the tool plate, which every
support package has, while `flange` is x out where it exists (and several arms have none).
The gripper's approach axis is its z, so on tool0 it needs no rotation (`gripper_rpy`
0 0 0); another `tip` must have z along the last joint's axis, or give `gripper_rpy`.

Joint convention (controller.yaml `joint_convention`, description/joint_convention.py):
read from the support package's robot_interface_streaming_*.launch (J23_factor, Fanuc) or
robot_interface_download_*.launch (J23_coupled, ABB) when the package has them, else from
the per-vendor, per-model table below with its cited source; `joint_convention` gives it
instead. The report says where it came from.

Every failure is a CellGenerationError of one line naming the problem and the fix."""
import math
import os
import re
import tempfile
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from . import cell_setup
from .convention_lookup import (ABB_J23_COUPLED, FANUC_DEFAULT, FANUC_J23_FACTOR, FANUC_SOURCE,  # noqa: F401
                                IDENTITY_VENDORS, STALE_LAUNCH_DEFAULTS, joint_convention_of,
                                read_joint_convention)
from .joint_convention import JointConvention, JointConventionError  # noqa: F401
from .model import RobotModel, RobotModelError, rospack

MARKER = "written by lfd_task_planner generate_cell"
GRIPPERS = {
    "lfd_two_finger_gripper": dict(
        include="$(find lfd_robots)/gripper/urdf/two_finger_gripper.xacro",
        grasp_data=("lfd_robots", "gripper/config/grasp_data.yaml"),
        description="the use-case two-finger gripper"),
}
NO_GRIPPER = "none"
# vendor -> (protocol, comment); matched against the package, robot and macro names
VENDORS = (
    (("abb",), "ABB", "abb_rapid",
     "an ABB IRC5 running abb_driver's RAPID server (ROS_motionServer, ROS_stateServer, ROS_motion)"),
    (("motoman", "yaskawa"), "Yaskawa Motoman", "motoros",
     "a Yaskawa YRC1000 / DX200 / DX100 / FS100 running MotoROS (an FS100 is big-endian: "
     "set controller_byte_order: big)"),
    (("fanuc",), "Fanuc", "ros_industrial",
     "a Fanuc controller running fanuc_driver's Karel programs (ros_state, ros_relay): the "
     "generic simple_message streaming protocol"),
    (("lbr", "iiwa"), "KUKA Sunrise", "ros_industrial",
     "an LBR iiwa on a KUKA Sunrise cabinet, which speaks FRI (or iiwa_stack's Java application), neither "
     "RSI nor simple_message: no back-end here drives it, ros_industrial is only a placeholder; plan here and "
     "drive it with its own driver"),
    (("kuka",), "KUKA", "kuka_rsi",
     "a KUKA KRC4 running the RSI program of kuka_rsi_hw_interface (kuka_experimental): XML over UDP, "
     "the controller sending every 4 ms to rsi/listen_address:rsi/listen_port, where the control server "
     "listens"),
    (("ur", "universal_robot"), "Universal Robots", "ros_industrial",
     "Universal Robots arms use their own drivers: ros_industrial is the generic default here"),
)
KNOWN_PROTOCOLS = ("ros_industrial", "ros_industrial_download", "abb_rapid", "motoros", "kuka_rsi")
RSI_LISTEN_PORT = 49152     # kuka_rsi_hw_interface's default listen port (its rsi/listen_port)

XACRO_NAMESPACES = ("http://ros.org/wiki/xacro", "http://wiki.ros.org/xacro", "http://www.ros.org/wiki/xacro")


class CellGenerationError(ValueError):
    """The cell cannot be made as asked; one line naming the problem and the fix."""


@dataclass
class Arm:
    """The support file as the cell uses it."""
    source: Path
    kind: str                   # "urdf", "robot xacro" or "macro xacro"
    package: str = ""           # ROS package holding the file ("" when none)
    reference: str = ""         # the file as the cell xacro names it
    macro: str = ""             # macro called (macro xacro)
    model: RobotModel = None    # the arm alone
    vendor: tuple = None        # entry of VENDORS, or None


@dataclass
class CellReport:
    name: str
    root: Path
    files: list = field(default_factory=list)
    model: RobotModel = None
    srdf: object = None
    kinematics: dict = None
    home: dict = None
    home_source: str = ""
    protocol: str = ""
    joint_names: list = field(default_factory=list)
    convention: JointConvention = None
    convention_origin: str = ""         # how the convention was found (launch file, table, given)
    notes: list = field(default_factory=list)
    seconds: dict = field(default_factory=dict)


# ----------------------------------------------------------------------------- helpers
def _fail(message):
    raise CellGenerationError(" ".join(str(message).split()))


def _package_of(path):
    """(package name, package folder) of the nearest package.xml above path, or (None, None)."""
    for folder in Path(path).resolve().parents:
        manifest = folder / "package.xml"
        if manifest.is_file():
            try:
                name = ET.parse(manifest).getroot().findtext("name", "").strip()
            except ET.ParseError:
                _fail(f"{manifest} is not well-formed XML; fix the manifest of the package holding {path}")
            return (name or folder.name), folder
    return None, None


def _reference(source, cell_urdf_dir):
    """(package, how the cell xacro names the file)."""
    pkg, folder = _package_of(source)
    if pkg is None:
        return "", os.path.relpath(Path(source).resolve(), Path(cell_urdf_dir).resolve())
    import rospkg
    try:
        found = Path(rospack().get_path(pkg)).resolve()
    except rospkg.ResourceNotFound:
        _fail(f"package '{pkg}' ({folder}) is not on ROS_PACKAGE_PATH, and the cell will find it as "
              f"$(find {pkg}): export ROS_PACKAGE_PATH={folder.parent}:$ROS_PACKAGE_PATH")
    if found != folder.resolve():
        _fail(f"ROS_PACKAGE_PATH finds package '{pkg}' at {found}, not at {folder} where {Path(source).name} is: "
              f"put {folder.parent} first on ROS_PACKAGE_PATH or use the file of {found}")
    return pkg, f"$(find {pkg})/{Path(source).resolve().relative_to(folder.resolve()).as_posix()}"


def _macros(path):
    """{macro name: [(param, has default)]} defined at the top of a xacro file."""
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as exc:
        _fail(f"{path}: not well-formed XML: {exc}")
    out = {}
    for node in root.iter():
        tag = node.tag if isinstance(node.tag, str) else ""
        ns, _, local = tag[1:].partition("}") if tag.startswith("{") else ("", "", tag)
        if local == "macro" and (ns in XACRO_NAMESPACES or tag == "xacro:macro"):
            import xacro
            params, rest = [], node.get("params", "")
            while rest.strip():
                pname, value, rest = xacro.parse_macro_arg(rest)
                params.append((pname, value is not None or pname.startswith("*")))
            out[node.get("name", "")] = params
    return out


def vendor_of(*names):
    text = " ".join(n.lower() for n in names if n)
    for keys, vendor, protocol, comment in VENDORS:
        if any(re.search(rf"(^|[^a-z]){re.escape(k)}", text) for k in keys):
            return keys, vendor, protocol, comment
    return None


def _valid_name(name):
    if not re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", name or ""):
        _fail(f"--name {name!r}: a cell name is a letter followed by letters, digits or '_' (it names the "
              f"files and the robot NAME_cell)")


# ------------------------------------------------------------------------------- arm
def inspect_arm(source, out_urdf_dir, macro=None, xacro_args=None):
    """The Arm of a support file, with its model expanded alone."""
    source = Path(source)
    if not source.is_file():
        _fail(f"{source}: no such file; give the support package's xacro (urdf/ROBOT.xacro or "
              f"urdf/ROBOT_macro.xacro) or a URDF")
    pkg, reference = _reference(source, out_urdf_dir)
    arm = Arm(source.resolve(), "urdf" if source.suffix == ".urdf" else "robot xacro", pkg, reference)
    args = dict(xacro_args or {})
    error = None
    try:
        model = RobotModel.from_file(source, **args) if arm.kind != "urdf" else RobotModel.from_file(source)
    except RobotModelError as exc:
        if arm.kind == "urdf" or str(exc).startswith("xacro:"):
            _fail(str(exc))
        model, error = None, exc         # no robot in it (a macro file): its macros below
    if model is not None and len(model.links) > 1 and not macro:
        arm.model = model
    else:
        if arm.kind == "urdf":
            _fail(f"{source}: the URDF has no joints; give the arm's description")
        defined = _macros(source)
        if not defined and error is not None:
            _fail(str(error))
        if macro:
            if macro not in defined:
                _fail(f"macro '{macro}' is not defined in {source} (it defines: {', '.join(defined) or 'none'}); "
                      f"correct --macro")
            chosen = macro
        else:
            arms = [m for m, params in defined.items() if any(p == "prefix" for p, _ in params)]
            if not arms:
                _fail(f"{source} neither describes a robot nor defines a macro with a 'prefix' parameter; give the "
                      f"support package's robot or macro xacro")
            if len(arms) > 1:
                _fail(f"{source} defines the macros {', '.join(arms)}: name the arm's with --macro")
            chosen = arms[0]
        needed = [p for p, has_default in defined[chosen] if p != "prefix" and not has_default]
        if needed:
            _fail(f"macro '{chosen}' needs the parameters {', '.join(needed)}, which generate_cell cannot fill: give "
                  f"a xacro that calls the macro (the support package's robot xacro) instead")
        arm.kind, arm.macro = "macro xacro", chosen
        with tempfile.TemporaryDirectory() as tmp:
            wrapper = Path(tmp) / "arm.xacro"
            wrapper.write_text(f'<robot name="{chosen}" xmlns:xacro="http://ros.org/wiki/xacro">'
                               f'<xacro:include filename="{arm.source}"/><xacro:{chosen} prefix=""/></robot>')
            try:
                arm.model = RobotModel.from_file(wrapper, **args)
            except RobotModelError as exc:
                _fail(str(exc))
    arm.vendor = vendor_of(pkg, arm.model.name, arm.macro, source.stem)
    return arm


MIN_ARM_JOINTS = 6      # the planner sets the gripper's position and orientation: 6 joints in series


def longest_chain(model, base):
    """The movable joints of the longest serial path from `base` down the tree (the arm)."""
    best = []
    stack = [(base, [])]
    while stack:
        link, path = stack.pop()
        children = model.child_joints(link)
        if not children and len(path) > len(best):
            best = path
        for j in children:
            stack.append((j.child, path + [j] if j.movable else path))
    return best


def arm_end(model, base):
    """The link at the end of the arm's longest chain: tool0 or flange below its last
    moving link when there is one (the ROS-Industrial tool frames), else that link."""
    for name in ("tool0", "flange"):
        if name in model.links:
            try:
                if len([j for j in model.path_joints(base, name) if j.movable]) >= MIN_ARM_JOINTS:
                    return name
            except RobotModelError:
                pass
    chain = longest_chain(model, base)
    if not chain:
        return None
    return chain[-1].child


def tool_rpy(model, base, tip):
    """(r, p, y) that turns the gripper's z (its approach) onto the tool axis pointing out of
    the arm at `tip`: the last moving joint's axis, signed away from the wrist."""
    import numpy as np
    joints = [j for j in model.path_joints(base, tip) if j.movable]
    t = model.link_transforms({})
    last = joints[-1]
    axis = t[last.child][:3, :3] @ np.asarray(last.axis, float)
    tip_at = t[tip][:3, 3]
    for j in reversed(joints):
        lever = float(axis @ (tip_at - t[j.child][:3, 3]))
        if abs(lever) > 1e-3:
            axis = axis if lever > 0 else -axis
            break
        lever = float(axis @ (tip_at - t[j.parent][:3, 3]))
        if abs(lever) > 1e-3:
            axis = axis if lever > 0 else -axis
            break
    d = t[tip][:3, :3].T @ axis
    d = d / np.linalg.norm(d)
    roll = math.asin(max(-1.0, min(1.0, -float(d[1]))))
    pitch = math.atan2(float(d[0]), float(d[2]))
    return tuple(0.0 if abs(v) < 1e-9 else v for v in (roll, pitch, 0.0))


def rpy_text(rpy):
    return " ".join("0" if v == 0 else f"{v:.6f}" for v in rpy)


def _not_an_arm(model, base, chain):
    names = ", ".join(f"{j.name} ({j.type})" for j in chain) or "none"
    moving = [j for j in model.joints.values() if j.movable]
    _fail(f"'{model.name}' is not an arm that generate_cell can use: the longest chain of moving joints from "
          f"'{base}' has {len(chain)} ({names}) of its {len(moving)} moving joints, and the planner needs "
          f"{MIN_ARM_JOINTS} in series to set the gripper's position and orientation; give an arm's description"
          + (" (or --base at the arm's base link)" if len(moving) >= MIN_ARM_JOINTS else ""))


def check_mount(model, base, tip, gripper_rpy_given):
    """One-line errors for a missing base or tip, a description that is no arm, a tip with
    the arm still moving below it, and a tip whose z is not the tool axis; each names the
    fix that works (the tip at the end of the arm, the --gripper-rpy it needs)."""
    if base not in model.links:
        _fail(f"the base link '{base}' is not in '{model.name}' (links: {', '.join(model.link_order)}); "
              f"name it with --base")
    chain = longest_chain(model, base)
    if len(chain) < MIN_ARM_JOINTS:
        _not_an_arm(model, base, chain)
    end = arm_end(model, base)
    if tip not in model.links:
        rpy = tool_rpy(model, base, end)
        turn = "" if rpy == (0.0, 0.0, 0.0) else f" --gripper-rpy {rpy_text(rpy)}"
        what = ("the ROS-Industrial tool frame, z out of the tool plate, where the gripper goes"
                if tip == "tool0" else f"links: {', '.join(model.link_order)}")
        _fail(f"the arm '{model.name}' has no link '{tip}' ({what}): its chain ends at '{end}': give "
              f"--tip {end}{turn}")
    try:
        joints = [j for j in model.path_joints(base, tip) if j.movable]
    except RobotModelError as exc:
        _fail(f"{exc}; give a --tip below --base (the end of the arm is '{end}')")
    try:
        beyond = [j.name for j in model.path_joints(tip, end) if j.movable] if end != tip else []
    except RobotModelError:
        beyond = []                           # the end is not below the tip
    if beyond:
        _fail(f"'{tip}' is not the end of the arm: {', '.join(beyond)} still move below it, and the gripper goes "
              f"on the last link; give --tip {end}"
              + ("" if tool_rpy(model, base, end) == (0.0, 0.0, 0.0)
                 else f" --gripper-rpy {rpy_text(tool_rpy(model, base, end))}"))
    if not joints:
        _fail(f"no movable joint between '{base}' and '{tip}': give --tip {end}")
    if gripper_rpy_given:
        return
    t = model.link_transforms({})
    last = joints[-1]
    axis = (t[last.child][:3, :3] @ last.axis) if last.type != "prismatic" else None
    if axis is None:
        return
    rot = t[tip][:3, :3]
    if abs(float(rot[:, 2] @ axis)) > 0.999:
        return
    hint = ""
    for k, name in ((0, "x"), (1, "y")):
        if abs(float(rot[:, k] @ axis)) > 0.999:
            hint = f" (its {name} is along it, like an x-out ROS-I flange)"
    other = " (or mount on tool0)" if "tool0" in model.links and tip != "tool0" else ""
    _fail(f"the z axis of '{tip}' is not along {last.name}'s axis{hint}, so the gripper would not point out of the "
          f"tool plate: give --gripper-rpy {rpy_text(tool_rpy(model, base, tip))}, which turns the gripper's z onto "
          f"the tool axis{other}")


# ------------------------------------------------------------------------------ files
def cell_xacro_text(name, arm, gripper, tip, gripper_rpy, xacro_args):
    lines = ['<?xml version="1.0"?>',
             f"<!-- Cell '{name}': {arm.model.name} from {arm.package or 'a file'} "
             f"({arm.reference}) with {GRIPPERS[gripper]['description'] if gripper != NO_GRIPPER else 'no gripper'}"
             f"{' on ' + tip if gripper != NO_GRIPPER else ''}.",
             f"     {MARKER}; make it again rather than editing it. -->",
             f'<robot name="{name}_cell" xmlns:xacro="http://ros.org/wiki/xacro">']
    for key, value in sorted((xacro_args or {}).items()):
        lines.append(f'  <xacro:arg name="{key}" default="{value}"/>')
    lines.append(f'  <xacro:include filename="{arm.reference}"/>')
    if gripper != NO_GRIPPER:
        lines.append(f'  <xacro:include filename="{GRIPPERS[gripper]["include"]}"/>')
    if arm.kind == "macro xacro":
        lines.append(f'  <xacro:{arm.macro} prefix=""/>')
    if gripper != NO_GRIPPER:
        rpy = " ".join(_number(v) for v in gripper_rpy)
        lines.append(f'  <xacro:{gripper} prefix="" parent="{tip}" rpy="{rpy}"/>')
    lines.append("</robot>")
    return "\n".join(lines) + "\n"


def _number(v):
    text = repr(float(v))
    return text[:-2] if text.endswith(".0") else text


def controller_names(arm, chain_joints):
    """(controller_joint_names, where from): the support package's joint_names file for
    this arm when it lists the chain's joints, else the chain order."""
    folder = _package_of(arm.source)[1]
    if folder is not None:
        stem = re.sub(r"_macro$", "", arm.source.name.split(".")[0])
        candidates = [folder / "config" / f"joint_names_{stem}.yaml"]
        candidates += sorted(p for p in (folder / "config").glob("joint_names*.yaml") if p not in candidates)
        for path in candidates:
            if not path.is_file():
                continue
            try:
                names = (yaml.safe_load(path.read_text()) or {}).get("controller_joint_names")
            except yaml.YAMLError:
                continue
            if isinstance(names, list) and sorted(map(str, names)) == sorted(chain_joints):
                return [str(n) for n in names], f"{arm.package}/config/{path.name}"
    return list(chain_joints), "the kinematic chain"


def joint_names_text(name, arm, names, origin):
    return (f"# Arm joints of the '{name}' cell ({arm.model.name}), in controller order ({origin}).\n"
            f"controller_joint_names: [{', '.join(repr(n) for n in names)}]\n")


def joint_convention_text(convention, origin):
    """The joint_convention block of controller.yaml."""
    body = yaml.safe_dump({"joint_convention": convention.to_dict()}, sort_keys=False, default_flow_style=None,
                          width=10000)
    import textwrap
    comment = (f"How the controller's axis values relate to the URDF's (lfd_task_planner.description.joint_convention; the "
               f"exporters and the control back-ends apply it): {convention.describe()}. Found from "
               f"{' '.join(origin.split())}.")
    return "".join(f"# {line}\n" for line in textwrap.wrap(comment, 96, break_on_hyphens=False)) + body


def controller_text(name, arm, protocol, given, convention=None, origin=""):
    if given:
        comment = "given with --controller"
        vendor = arm.vendor[1] if arm.vendor else "unknown vendor"
    elif arm.vendor:
        _, vendor, _, comment = arm.vendor
    else:
        vendor, comment = "unknown vendor", ("no vendor recognised in the package or robot name: ros_industrial is "
                                             "the generic simple_message streaming default")
    return (f"# The controller of the '{name}' cell ({vendor}): {comment}.\n"
            f"# Load into the cell's namespace (rosparam load ... /{name}); the control server reads these when\n"
            f"# started with _backend:=simple_message, sim_controller_node when started without ~protocol.\n"
            f"controller_protocol: {protocol}\n"
            + (f"controller_vendor: {vendor}\n" if vendor != "unknown vendor" else "")
            + ("# kuka_rsi_hw_interface's parameters: where this side listens for the KRC4's datagrams (the\n"
               "# IP and port set in the controller's RSI configuration, ros_rsi_ethernet.xml).\n"
               f"rsi:\n  listen_address: 127.0.0.1\n  listen_port: {RSI_LISTEN_PORT}\n"
               if protocol == "kuka_rsi" else "controller_byte_order: little\n")
            + (joint_convention_text(convention, origin) if convention is not None else ""))


# the program format each vendor's controller runs (lfd_task_planner.export)
VENDOR_FORMAT = {"ABB": "rapid", "Yaskawa Motoman": "inform", "KUKA": "krl", "Fanuc": "tp"}


def export_text(name, vendor, flange_link):
    """config/export.yaml of a new cell: the settings export_program needs for the format of
    the vendor's controller (every format when the vendor is unknown), the outputs and the
    tool load marked as examples (examples: [...]: export_program warns while they are)."""
    fmt = VENDOR_FORMAT.get(vendor)
    formats = [fmt] if fmt else ([] if vendor else ["rapid", "krl", "tp"])
    short = re.sub(r"[^A-Z0-9]", "", name.upper())
    prog = f"LFD_{name.upper()}"[:24]
    sections = {
        "rapid": ["rapid:",
                  f"  module: {prog}",
                  "  signals: {1: doGripperClose, 2: doGripperOpen}   # EXAMPLE names: the IRC5's I/O configuration",
                  "  tool_name: tGripper",
                  "  zone: z10                   # blended vias (fine at stops)",
                  "  first_speed: v100"],
        "inform": ["inform:",
                   f"  job: {('LFD' + short)[:8]}",
                   "  tool: 0                     # ///TOOL",
                   "  pl: 3                       # positioning level of blended vias (PL=0 at stops)",
                   "  outputs: {1: 1, 2: 2}       # EXAMPLE: gripper output -> OT# number",
                   "  # Pulses per degree of the axes S, L, U, R, B, T: EXAMPLE VALUES ONLY, not this robot's.",
                   "  # Copy the controller's ratios (its parameters, or what MotoROS reports) and set",
                   "  # pulses_example to false before a job runs on a robot.",
                   "  pulses_per_degree: [1000.0, 1000.0, 1000.0, 500.0, 500.0, 400.0]",
                   "  pulses_example: true"],
        "krl": ["krl:",
                f"  name: {prog}",
                "  outputs: {1: 1, 2: 2}       # EXAMPLE: $OUT numbers of the gripper valve",
                "  cptp: 10                    # $APO.CPTP of blended vias",
                "  acc_percent: 50             # $ACC_AXIS of every axis"],
        "tp": ["tp:",
               f"  name: {('LFD' + short)[:8]}",
               "  outputs: {1: 1, 2: 2}       # EXAMPLE: DO numbers of the gripper valve",
               "  cnt: 20                     # CNT of blended vias (FINE at stops)",
               "  uframe: 0",
               "  utool: 1"],
    }
    examples = ["gripper", "tool"] + [f for f in formats if f != "inform"]
    lines = [f"# Export settings of the '{name}' cell ({vendor or 'unknown vendor'}), {MARKER} from the",
             f"# vendor's defaults; read by rosrun lfd_task_planner export_program --cell {name} ... (docs/export.md).",
             "# The output numbers and the tool load are EXAMPLES: set the cell's wiring and the gripper's",
             "# load, then remove the sections from 'examples' (export_program warns while they are listed).",
             f"examples: [{', '.join(examples)}]",
             f"name: {prog}",
             f"flange_link: {flange_link}            # the controller's tool frame with no tool (zero TCP)",
             "gripper:                      # EXAMPLE: a double-acting valve, output -> state (true = on)",
             "  close: {1: true, 2: false}",
             "  open: {1: false, 2: true}",
             "  settle_s: 0.5",
             "tool:                         # EXAMPLE load of the gripper in the flange frame",
             "  mass_kg: 0.5",
             "  cog_m: [0.0, 0.0, 0.04]"]
    if not formats:
        lines.append(f"# {vendor} controllers run none of the formats export_program writes (rapid, inform, "
                     f"krl, tp).")
    for f in formats:
        lines += sections[f]
    return "\n".join(lines) + "\n"


def grasp_data_text(name, gripper, base, tip, grasp_data=None):
    if grasp_data is not None:
        path = Path(grasp_data)
        if not path.is_file():
            _fail(f"--grasp-data {path}: no such file")
        return path.read_text()
    if gripper == NO_GRIPPER:
        return None
    pkg, rel = GRIPPERS[gripper]["grasp_data"]
    try:
        template = Path(rospack().get_path(pkg)) / rel
    except Exception:  # noqa: BLE001 - rospkg raises its own type
        template = Path(__file__).resolve().parents[4] / "robots" / rel
    text = template.read_text()
    text = re.sub(r"(?m)^base_link: .*$", f"base_link: {base}", text)
    text = re.sub(r"(?m)^(\s+eef_parent_link: ).*$", rf"\g<1>{tip}", text)
    return f"# The grasp data of the '{name}' cell, {MARKER} from {pkg}/{rel}.\n" + text


def package_xml_text(name):
    return f"""<?xml version="1.0"?>
<!-- The robot cell '{name}' as a ROS package, so that it is found through ROS_PACKAGE_PATH
     (package://{name}_cell/config/grasp_data.yaml ...). {MARKER}. -->
<package format="2">
  <name>{name}_cell</name>
  <version>0.1.0</version>
  <description>Robot cell '{name}' of the LfD pick-and-place stack.</description>
  <maintainer email="maintainers@example.com">LfD stack maintainers</maintainer>
  <license>BSD-3-Clause</license>
  <buildtool_depend>catkin</buildtool_depend>
  <exec_depend>lfd_robots</exec_depend>
  <export>
    <architecture_independent/>
  </export>
</package>
"""


def _guard(path):
    """Refuse to overwrite a cell xacro that generate_cell did not write."""
    if path.is_file() and MARKER not in path.read_text(errors="replace"):
        _fail(f"{path} exists and was not written by generate_cell: choose another --out or --name (or remove it)")


def write_config(model, config_dir, name, base="base_link", tip="tool0", samples=cell_setup.DEFAULT_SAMPLES,
                 seed=0, home=None, clearance=cell_setup.FLOOR_CLEARANCE, report=None):
    """NAME.srdf and kinematics.yaml of a cell model into config_dir (the Setup Assistant step)."""
    report = report or CellReport(name, Path(config_dir).parent)
    details = {}
    try:
        srdf, kinematics = cell_setup.generate(model, base=base, tip=tip, samples=samples, seed=seed, home=home,
                                               clearance=clearance, details=details)
    except (cell_setup.CellSetupError, RobotModelError) as exc:
        _fail(str(exc))
    config_dir = Path(config_dir)
    config_dir.mkdir(parents=True, exist_ok=True)
    srdf_path, kin_path = config_dir / f"{name}.srdf", config_dir / "kinematics.yaml"
    srdf_path.write_text(srdf.to_xml())
    kin_path.write_text(yaml.safe_dump(kinematics, sort_keys=False, default_flow_style=None))
    report.files += [srdf_path, kin_path]
    report.model, report.srdf, report.kinematics = model, srdf, kinematics
    report.home, report.home_source = details.get("home"), details.get("home_source", "")
    report.seconds.update(details.get("seconds", {}))
    return report


def write_cell(source, name, out, base="base_link", tip="tool0", gripper="lfd_two_finger_gripper",
               gripper_rpy=None, macro=None, xacro_args=None, grasp_data=None, controller=None, home=None,
               samples=cell_setup.DEFAULT_SAMPLES, seed=0, clearance=cell_setup.FLOOR_CLEARANCE,
               joint_convention=None):
    """Write the cell folder `out` for the arm of `source`; returns a CellReport.
    `joint_convention` (a JointConvention or a YAML file) replaces the one found for the arm."""
    t0 = time.perf_counter()
    _valid_name(name)
    if gripper not in GRIPPERS and gripper != NO_GRIPPER:
        _fail(f"unknown gripper '{gripper}': known are {', '.join(list(GRIPPERS) + [NO_GRIPPER])}")
    if controller is not None and controller not in KNOWN_PROTOCOLS:
        _fail(f"--controller {controller!r} is not one of {', '.join(KNOWN_PROTOCOLS)}")
    out = Path(out)
    urdf_dir, config_dir = out / "urdf", out / "config"
    xacro_path = urdf_dir / f"{name}_cell.xacro"
    _guard(xacro_path)
    report = CellReport(name, out)
    arm = inspect_arm(source, urdf_dir, macro, xacro_args)
    report.seconds["arm"] = time.perf_counter() - t0
    check_mount(arm.model, base, tip, gripper_rpy is not None or gripper == NO_GRIPPER)
    if gripper != NO_GRIPPER:
        tool, _ = cell_setup.gripper_parts(arm.model, base, tip)
        if tool:
            _fail(f"'{arm.model.name}' already carries a tool with joints ({', '.join(tool)}): give --gripper none to "
                  f"keep it (and --grasp-data for it), or the bare arm's xacro")
    urdf_dir.mkdir(parents=True, exist_ok=True)
    xacro_path.write_text(cell_xacro_text(name, arm, gripper, tip, gripper_rpy or (0.0, 0.0, 0.0), xacro_args))
    report.files.append(xacro_path)
    if not arm.package:
        report.notes.append(f"{arm.source.name} is in no ROS package: the cell names it by the relative path "
                            f"{arm.reference}; keep both where they are")
    t1 = time.perf_counter()
    try:
        model = RobotModel.from_file(xacro_path)
    except RobotModelError as exc:
        _fail(f"the written cell does not expand: {exc}")
    report.seconds["cell"] = time.perf_counter() - t1
    write_config(model, config_dir, name, base, tip, samples, seed, home, clearance, report)
    chain = model.chain(base, tip).joint_names
    names, origin = controller_names(arm, chain)
    report.joint_names = names
    protocol = controller or (arm.vendor[2] if arm.vendor else "ros_industrial")
    report.protocol = protocol
    if joint_convention is not None:
        conv = joint_convention if isinstance(joint_convention, JointConvention) \
            else read_joint_convention(joint_convention)
        how = "--joint-convention" + ("" if isinstance(joint_convention, JointConvention) else f" {joint_convention}")
    else:
        conv, how = joint_convention_of(arm, len(names))
    try:
        conv.check_axes(len(names), "joint convention")
    except JointConventionError as exc:
        _fail(f"{exc} ({', '.join(names)})")
    report.convention, report.convention_origin = conv, how
    if how.startswith("an assumption"):
        report.notes.append(f"joint convention is {how}")
    files = {config_dir / "joint_names.yaml": joint_names_text(name, arm, names, origin),
             config_dir / "controller.yaml": controller_text(name, arm, protocol, controller is not None, conv, how)}
    from ..task.joint_limits import joint_limits_document
    limited = [j for j in chain if math.isfinite(float(model.joints[j].velocity)) and float(model.joints[j].velocity) > 0]
    if limited:
        files[config_dir / "joint_limits.yaml"] = joint_limits_document(
            model, limited, {"velocity": f"the URDF limits of {arm.reference or arm.source.name}"})
    if len(limited) < len(chain):
        report.notes.append("joint_limits.yaml: no velocity limit in the URDF for "
                            + ", ".join(j for j in chain if j not in limited) + " (the planner assumes a slow default)")
    vendor = arm.vendor[1] if arm.vendor else None
    files[config_dir / "export.yaml"] = export_text(name, vendor, "tool0" if "tool0" in model.links else tip)
    grasp = grasp_data_text(name, gripper, base, tip, grasp_data)
    if grasp is not None:
        files[config_dir / "grasp_data.yaml"] = grasp
    else:
        report.notes.append("no grasp_data.yaml: the task planner needs one (--grasp-data FILE)")
    if _package_of(out / "x")[0] is None:
        files[out / "package.xml"] = package_xml_text(name)
        report.notes.append(f"the cell is the ROS package {name}_cell once {out.resolve().parent} is on "
                            f"ROS_PACKAGE_PATH")
    for path, text in files.items():
        path.write_text(text)
        report.files.append(path)
    report.seconds["total"] = time.perf_counter() - t0
    return report


def parse_home(text, joints=None):
    """Values of --home: 'q1 q2 ...' (chain order) or 'joint=value ...'; degrees with a 'd' suffix."""
    items = str(text).replace(",", " ").split()
    out = {}
    values = []
    for item in items:
        key, sep, value = item.partition("=")
        raw = value if sep else key
        try:
            v = math.radians(float(raw[:-1])) if raw.endswith("d") else float(raw)
        except ValueError:
            _fail(f"--home {text!r}: '{item}' is not a number (radians, or degrees with a d suffix)")
        if sep:
            out[key] = v
        else:
            values.append(v)
    if out and values:
        _fail(f"--home {text!r}: give either all values in chain order or joint=value pairs")
    return out or values

