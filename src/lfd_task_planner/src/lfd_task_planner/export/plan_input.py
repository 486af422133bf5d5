"""What the exporter starts from: a planned task (the planner's PlanResult, the demo
report's planned trajectory YAML, or a compute_motion_plan_from_task response) as one
PlannedTask, and a robot cell (the planner's view of robots/<cell> plus its export.yaml and
the joint convention of its controller.yaml)."""
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from ..description import joint_convention
from ..task.trajectory import Segment
from ..transforms import invert
from . import config as export_config

GRIPPER_STAGES = ("open", "close", "release")
STRAIGHT_STAGES = ("approach", "lift", "place", "retreat")
# the held object follows a Cartesian path at a path speed: exported as linear moves
PATH_STAGES = ("trajectory", "articulate", "insert")


class ExportError(ValueError):
    """The task cannot be exported; the message says why (nothing is written)."""


def stage_kind(stage):
    """A regrasp's stages act as their kind (regrasp_close is a close)."""
    return stage.removeprefix("regrasp_")


@dataclass
class PlannedTask:
    joint_names: list
    times: np.ndarray                 # (N,)
    positions: np.ndarray             # (N, dof)
    segments: list                    # task.trajectory.Segment, in point order
    source: str = ""

    def events(self, attach_link):
        """(point, "attach"/"detach", object, link): a close ends with the object taken, a
        release ends with it put down (the planner's own convention)."""
        out = []
        for s in self.segments:
            kind = stage_kind(s.stage)
            if kind == "close":
                out.append((s.last_point, "attach", s.object_id, attach_link))
            elif kind == "release":
                out.append((s.last_point, "detach", s.object_id, attach_link))
        return out


def _check(task):
    n = len(task.times)
    where = task.source or "the plan"
    if n < 2:
        raise ExportError(f"{where}: the trajectory has fewer than two points")
    if task.positions.shape != (n, len(task.joint_names)):
        raise ExportError(f"{where}: {task.positions.shape[1] if task.positions.ndim == 2 else '?'} positions "
                          f"per point for {len(task.joint_names)} joints")
    if not np.all(np.isfinite(task.positions)) or not np.all(np.isfinite(task.times)):
        raise ExportError(f"{where}: NaN or infinite values in the trajectory")
    if np.any(np.diff(task.times) <= 0):
        raise ExportError(f"{where}: time_from_start is not strictly increasing")
    if not task.segments:
        raise ExportError(f"{where}: no segments (which points belong to which stage); the exporter needs "
                          f"them to find the gripper actions")
    expect = 1
    for s in task.segments:
        if s.first_point != expect or s.last_point < s.first_point or s.last_point >= n:
            raise ExportError(f"{where}: segment '{s.stage}' of keyframe {s.keyframe_index} covers points "
                              f"{s.first_point}-{s.last_point}; expected to start at {expect} and end before {n}")
        expect = s.last_point + 1
    if expect != n:
        raise ExportError(f"{where}: the segments end at point {expect - 1}, the trajectory at {n - 1}")
    return task


def from_plan_result(result):
    """PlannedTask of the planner's PlanResult (or a Trajectory)."""
    traj = getattr(result, "trajectory", result)
    if getattr(result, "code", 1) != 1 or traj is None:
        raise ExportError(f"the plan failed ({getattr(result, 'message', 'no trajectory')}); nothing to export")
    return _check(PlannedTask(list(traj.joint_names), np.asarray(traj.times, float),
                              np.asarray(traj.positions, float), list(traj.segments), "the PlanResult"))


def from_response(res):
    """PlannedTask of a compute_motion_plan_from_task response (lfd_msgs/TaskPlanning)."""
    if res.error_code.val != 1:
        raise ExportError(f"the plan failed ({res.message}); nothing to export")
    pts = res.trajectory.points
    segs = [Segment(s.keyframe_index, s.keyframe_type, s.object_id, s.stage, s.first_point, s.last_point)
            for s in res.segments]
    return _check(PlannedTask(list(res.trajectory.joint_names),
                              np.array([p.time_from_start.to_sec() for p in pts], float),
                              np.array([list(p.positions) for p in pts], float), segs, "the planning response"))


def from_dict(data, source="planned trajectory"):
    """PlannedTask of the demo report's planned trajectory (segments, joint_names, points)."""
    if not isinstance(data, dict):
        raise ExportError(f"{source}: expected a mapping with segments, joint_names and points")
    for key in ("segments", "joint_names", "points"):
        if key not in data:
            raise ExportError(f"{source}: '{key}' is missing (the demo's <cell>_planned_trajectory.yaml has "
                              f"segments, joint_names and points)")
    try:
        segs = [Segment(int(s["keyframe"]), str(s["type"]), str(s["object"]), str(s["stage"]),
                        int(s["points"][0]), int(s["points"][1])) for s in data["segments"]]
        times = np.array([float(p["time_from_start"]) for p in data["points"]])
        positions = np.array([[float(v) for v in p["positions"]] for p in data["points"]])
    except (KeyError, IndexError, TypeError, ValueError) as exc:
        raise ExportError(f"{source}: malformed segment or point ({exc!r})") from None
    return _check(PlannedTask([str(n) for n in data["joint_names"]], times, positions, segs, source))


def load_plan(plan):
    """PlannedTask of any accepted input: a PlannedTask, a PlanResult or Trajectory, a
    planning response, a report YAML file path, or its loaded mapping."""
    if isinstance(plan, PlannedTask):
        return _check(plan)
    if isinstance(plan, (str, Path)):
        try:
            text = Path(plan).read_text(encoding="utf-8")
        except OSError as exc:
            raise ExportError(f"{plan}: cannot read the planned trajectory ({exc.strerror})") from None
        try:
            return from_dict(yaml.safe_load(text), str(plan))
        except yaml.YAMLError as exc:
            raise ExportError(f"{plan}: not valid YAML: {exc}") from None
    if isinstance(plan, dict):
        return from_dict(plan)
    if hasattr(plan, "error_code") and hasattr(plan, "segments"):
        return from_response(plan)
    if hasattr(plan, "positions") or hasattr(plan, "trajectory"):
        return from_plan_result(plan)
    raise ExportError(f"cannot export a {type(plan).__name__}: give a PlanResult, a planning response or the "
                      f"planned trajectory YAML")


@dataclass
class ExportCell:
    """The robot cell as the exporter needs it (taken from the cell's TaskPlanner)."""
    name: str
    model: object                     # RobotModel
    disabled_pairs: set
    arm_joints: list
    finger_joints: list
    tcp: str
    attach_link: str
    gripper_links: list
    velocity_limits: np.ndarray       # arm joints, rad/s (the URDF limits: the axes' maximum speeds)
    config: export_config.ExportConfig = None
    support_distance: float = 0.002
    extra: dict = field(default_factory=dict)
    convention: joint_convention.JointConvention = None   # controller axes from URDF joints (controller.yaml)
    tip: str = ""                     # the arm's tip link (the SRDF's manipulator chain)
    arm: object = None                # ArmKinematics of the chain (IK of the linear moves)

    def __post_init__(self):
        if self.convention is None:
            self.convention = joint_convention.JointConvention(
                source=f"identity: no joint convention was given for cell '{self.name}'")
        try:
            self.convention.check_axes(len(self.arm_joints), f"cell '{self.name}' joint convention")
        except joint_convention.JointConventionError as exc:
            raise ExportError(str(exc)) from None

    def controller_values(self, q):
        """The controller's axis values (rad, controller order) of URDF arm joint values q."""
        return self.convention.to_controller(q)

    @property
    def flange_link(self):
        """The controller's zero-tool frame: export.yaml's flange_link, else tool0 (the
        ROS-Industrial tool frame) when the cell has it, else the arm's tip."""
        if self.config.flange_link:
            return self.config.flange_link
        return "tool0" if "tool0" in self.model.links or not self.tip else self.tip

    @property
    def base_link(self):
        """The controller's base frame, in which Cartesian targets are given: export.yaml's
        base_link, else `base` (ROS-Industrial's link for the controller's base frame) when
        the cell has it, else the arm's chain base."""
        if self.config.base_link:
            return self.config.base_link
        if "base" in self.model.links:
            return "base"
        return self.arm.base if self.arm is not None else self.model.root

    def tcp_in_base(self, t_root_tcp):
        """TCP poses (..., 4, 4) in the model's root frame -> in the controller's base frame."""
        base = self.base_link
        if base not in self.model.links:
            raise ExportError(f"{self.config.source}: base_link '{base}' is not a link of the cell")
        t = self.model.link_transforms({})
        if self.model.rigidly_attached(base)[0] != self.model.root:
            raise ExportError(f"{self.config.source}: base_link '{base}' moves with the arm; the controller's base "
                              f"frame is fixed to the robot's foot")
        return invert(t[base]) @ t_root_tcp

    @property
    def flange_to_tcp(self):
        """The TCP in the controller's zero-tool frame (config flange_link, normally tool0)."""
        flange = self.flange_link
        if flange not in self.model.links:
            raise ExportError(f"{self.config.source}: flange_link '{flange}' is not a link of the cell")
        t = self.model.link_transforms({})
        return invert(t[flange]) @ t[self.tcp]


def cell_convention(cell):
    """The JointConvention of a cell (name of lfd_robots or folder): its controller.yaml's
    joint_convention; the identity, saying so, when the cell or the file is not found."""
    try:
        root = cell_dir(cell)
    except ExportError:
        return joint_convention.JointConvention(
            source=f"identity: cell '{cell}' not found, so no controller.yaml states its joint convention")
    path = root / "config" / "controller.yaml"
    if not path.is_file():
        return joint_convention.JointConvention(source=f"identity: {path} is missing")
    try:
        return joint_convention.load(path)
    except joint_convention.JointConventionError as exc:
        raise ExportError(str(exc)) from None


def _convention(value, name):
    if value is None:
        return cell_convention(name)
    if isinstance(value, joint_convention.JointConvention):
        return value
    try:
        if isinstance(value, dict):
            return joint_convention.from_controller_yaml(value, "<controller settings>") \
                if "joint_convention" in value else joint_convention.JointConvention.from_dict(value)
        return joint_convention.load(value)
    except joint_convention.JointConventionError as exc:
        raise ExportError(str(exc)) from None


def cell_from_planner(planner, name, config=None, disabled_pairs=None, convention=None):
    """ExportCell of a TaskPlanner; `config` an ExportConfig, a path or a mapping.
    disabled_pairs defaults to the SRDF pairs the planner was built with. `convention` is a
    JointConvention, a controller.yaml path or mapping; by default the cell `name`'s."""
    if disabled_pairs is None:
        disabled_pairs = planner.disabled_pairs
    if config is None or isinstance(config, dict):
        config = export_config.parse(config or {}, "<settings>")
    elif not isinstance(config, export_config.ExportConfig):
        config = export_config.load(config)
    model = planner.model
    limits = np.array([model.joints[j].velocity for j in planner.arm_joints], float)
    if not np.all(np.isfinite(limits)) or np.any(limits <= 0):
        raise ExportError(f"cell '{name}': every arm joint needs a velocity limit in the URDF (the speeds "
                          f"are given as a share of it)")
    return ExportCell(name, model, {frozenset((p.link1, p.link2)) if hasattr(p, "link1") else frozenset(p) for p in disabled_pairs}, list(planner.arm_joints),
                      list(planner.finger_joints), planner.tcp, planner.attach_link, list(planner.gripper_links),
                      limits, config, planner.cfg.support_distance, convention=_convention(convention, name),
                      tip=getattr(planner.arm, "tip", ""), arm=getattr(planner, "arm", None))


def cell_dir(cell):
    """The folder of a cell: a directory, a package:// URI, or a name (a cell of lfd_robots,
    else the package NAME_cell on ROS_PACKAGE_PATH; description.cell.locate)."""
    return _locate(cell).root


def _locate(cell):
    from ..description.cell import CellError, locate
    try:
        return locate(cell)
    except CellError as exc:
        raise ExportError(str(exc)) from None


def cell_vendor(cell):
    """(vendor, protocol) of a cell's controller as its controller.yaml names it
    (controller_vendor, else the vendor of controller_protocol); vendor None when unknown."""
    try:
        path = cell_dir(cell) / "config" / "controller.yaml"
        data = yaml.safe_load(path.read_text()) if path.is_file() else {}
    except (ExportError, OSError, yaml.YAMLError):
        return None, None
    data = data if isinstance(data, dict) else {}
    protocol = data.get("controller_protocol")
    vendor = data.get("controller_vendor") or PROTOCOL_VENDORS.get(protocol)
    return vendor, protocol


# which controller vendor a protocol belongs to, and which program format each vendor runs
PROTOCOL_VENDORS = {"abb_rapid": "ABB", "motoros": "Yaskawa Motoman", "kuka_rsi": "KUKA"}
VENDOR_FORMATS = {"ABB": "rapid", "Yaskawa Motoman": "inform", "KUKA": "krl", "Fanuc": "tp"}


def load_cell(cell, config=None, planner_config=None):
    """(ExportCell, TaskPlanner) of a cell (a name, a package:// URI or a directory holding
    urdf/<name>_cell.xacro and config/<name>.srdf, grasp_data.yaml, export.yaml, and
    controller.yaml with the joint convention). The arm is the SRDF's manipulator group
    (base -> the cell's tip, whatever link generate_cell mounted the gripper on)."""
    from ..description.cell import load_robot
    from ..description.model import RobotModelError
    from ..kinematics import ArmKinematics
    from ..task import TaskPlanner
    from ..task.grasps import GraspData
    files = _locate(cell)
    root, name = files.root, files.name
    for p in (files.xacro, files.srdf, files.grasp_data):
        if not p.is_file():
            raise ExportError(f"cell '{name}': {p} is missing")
    if config is None:
        path = root / "config" / "export.yaml"
        config = export_config.load(path) if path.is_file() else export_config.parse({}, f"{name} (defaults)")
    try:
        robot = load_robot(files.robot_description(), files.srdf.read_text())
    except RobotModelError as exc:
        raise ExportError(f"cell '{name}': {exc}") from None
    if "manipulator" not in robot.groups:
        raise ExportError(f"cell '{name}': {files.srdf} has no group 'manipulator' with a chain; make the SRDF "
                          f"again: rosrun lfd_task_planner generate_cell {files.xacro} --config-only --name {name} "
                          f"--out {root} --tip TIP")
    base, tip = robot.groups["manipulator"]
    model = robot.model
    planner = TaskPlanner(model, ArmKinematics(model, base, tip), GraspData.from_yaml(files.grasp_data.read_text()),
                          robot.disabled_pairs, planner_config)
    return cell_from_planner(planner, name, config, robot.disabled_pairs, cell_convention(root)), planner
