"""A robot cell as the nodes load it: the model from robot_description, its planning
groups, allowed collisions and default start from robot_description_semantic; and where a
cell's files are (`locate`).

The default start of a cell (`default_start`) is the SRDF's group state `home` (written by
generate_cell: the arm at zero when that is free of collisions and clear of the mounting
plane, else the nearest such configuration it found), every other joint at 0 moved into its
limits. The scene server starts its joint state there, so the task planner plans from
there unless a scene file's `joint_state:` or a client's robot state says otherwise.

A cell is a folder with `urdf/NAME_cell.xacro` and `config/` (`NAME.srdf`,
`kinematics.yaml`, `joint_names.yaml`, `controller.yaml`, `grasp_data.yaml`). It is named
by its folder (any path), by `package://PACKAGE[/SUBFOLDER]` (a package on
ROS_PACKAGE_PATH, e.g. a generated cell outside robots/, which is its own package), or by
its bare name: a cell of `lfd_robots` (robots/NAME), else the package NAME_cell (or NAME)
on ROS_PACKAGE_PATH."""
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .model import RobotModel

HOME = "home"
CELL_PACKAGE = "lfd_robots"


class CellError(ValueError):
    """A cell cannot be found or read (one line naming the file and the fix)."""


@dataclass
class Robot:
    model: RobotModel
    groups: dict                     # group name -> (base link, tip link)
    disabled_pairs: set = field(default_factory=set)
    home: dict = None                # the SRDF's 'home' group state (joint -> value), if any


def load_robot(urdf_xml, srdf_xml=""):
    """Robot from the description strings; without an SRDF the ROS-Industrial convention
    gives the group `manipulator` = base_link -> tool0 and no allowed collisions."""
    model = RobotModel.from_xml(urdf_xml)
    groups, disabled, home = {}, set(), None
    if srdf_xml.strip():
        from . import srdf
        semantic = srdf.parse(srdf_xml)
        for group in semantic.groups:
            if group.chains:
                groups[group.name] = tuple(group.chains[0])
        disabled = {frozenset((d.link1, d.link2)) for d in semantic.disabled_collisions}
        state = semantic.group_state(HOME, "manipulator") or semantic.group_state(HOME)
        if state is not None:
            home = {j: v for j, v in state.joints.items() if j in model.joints and model.joints[j].movable}
    if not groups and "tool0" in model.links and "base_link" in model.links:
        groups["manipulator"] = ("base_link", "tool0")
    return Robot(model, groups, disabled, home)


def zero_start(model):
    """Every movable joint at 0, moved into its limits (MoveIt's default state)."""
    lo, hi = model.limits()
    return dict(zip(model.joint_names, np.clip(np.zeros(len(lo)), lo, hi).tolist()))


def default_start(robot):
    """joint -> value: the SRDF's home where it names the joint, else 0 within the limits."""
    start = zero_start(robot.model)
    start.update(robot.home or {})
    return start


# ---------------------------------------------------------------------------- files
@dataclass
class CellFiles:
    """The files of one cell folder."""
    root: Path
    name: str

    @property
    def xacro(self):
        return self.root / "urdf" / f"{self.name}_cell.xacro"

    @property
    def config(self):
        return self.root / "config"

    @property
    def srdf(self):
        return self.config / f"{self.name}.srdf"

    @property
    def grasp_data(self):
        return self.config / "grasp_data.yaml"

    @property
    def kinematics(self):
        return self.config / "kinematics.yaml"

    @property
    def joint_names(self):
        return self.config / "joint_names.yaml"

    @property
    def controller(self):
        return self.config / "controller.yaml"

    def missing(self):
        return [p for p in (self.xacro, self.srdf, self.grasp_data, self.kinematics, self.joint_names,
                            self.controller) if not p.is_file()]

    def robot_description(self, **xacro_args):
        from .model import expand_xacro
        return expand_xacro(self.xacro, **xacro_args)

    def parameters(self, **xacro_args):
        """The parameters a cell's nodes read, relative to its namespace: robot_description,
        robot_description_semantic, and the keys of joint_names.yaml and controller.yaml
        (controller_joint_names, controller_protocol, ...). The task planner's private
        ~grasp_data is `self.grasp_data`."""
        import yaml
        params = {"robot_description": self.robot_description(**xacro_args),
                  "robot_description_semantic": self.srdf.read_text()}
        for path in (self.joint_names, self.controller):
            if path.is_file():
                params.update(yaml.safe_load(path.read_text()) or {})
        return params

    def load(self, **xacro_args):
        """(Robot, grasp data text) as the nodes get them."""
        return load_robot(self.robot_description(**xacro_args), self.srdf.read_text()), self.grasp_data.read_text()


def _robots_dir():
    """The lfd_robots package: through ROS_PACKAGE_PATH, else this repository's robots/."""
    try:
        import rospkg
        return Path(rospkg.RosPack().get_path(CELL_PACKAGE))
    except Exception:  # noqa: BLE001 - rospkg absent or the package not on the path
        return Path(__file__).resolve().parents[4] / "robots"


def _package_dir(name):
    import rospkg
    try:
        return Path(rospkg.RosPack().get_path(name))
    except rospkg.ResourceNotFound:
        raise CellError(f"package '{name}' is not on ROS_PACKAGE_PATH: add the folder that holds it "
                        f"(export ROS_PACKAGE_PATH=FOLDER:$ROS_PACKAGE_PATH)") from None


def _on_package_path(name):
    """The folder of the cell called `name` on ROS_PACKAGE_PATH: the package NAME_cell (what
    generate_cell makes outside robots/) or the package NAME; None when neither is found."""
    try:
        import rospkg
        pack = rospkg.RosPack()
    except Exception:  # noqa: BLE001 - rospkg absent
        return None
    for pkg in (f"{name}_cell", name):
        try:
            root = Path(pack.get_path(pkg))
        except rospkg.ResourceNotFound:
            continue
        if (root / "urdf").is_dir():
            return root
    return None


def known_cells():
    """Names of the cells that a bare name finds: lfd_robots' cells and the NAME_cell
    packages on ROS_PACKAGE_PATH."""
    names = set()
    robots = _robots_dir()
    if robots.is_dir():
        names |= {d.name for d in robots.iterdir() if (d / "urdf" / f"{d.name}_cell.xacro").is_file()}
    try:
        import rospkg
        names |= {p[:-len("_cell")] for p in rospkg.RosPack().list() if p.endswith("_cell")}
    except Exception:  # noqa: BLE001 - rospkg absent
        pass
    return sorted(names)


def locate(ref):
    """CellFiles of a cell named by folder, package:// URI or name: a cell of lfd_robots
    (robots/NAME), else the package NAME_cell or NAME on ROS_PACKAGE_PATH."""
    text = os.fspath(ref)
    if text.startswith("package://"):
        pkg, _, sub = text[len("package://"):].partition("/")
        root = _package_dir(pkg) / sub
    elif os.sep in text or text.startswith(".") or Path(text).is_dir():
        root = Path(text)
    else:
        root = _robots_dir() / text
        if not root.is_dir():
            found = _on_package_path(text)
            if found is None:
                known = ", ".join(known_cells()) or "none"
                raise CellError(f"cell '{text}' is neither a folder nor a cell of lfd_robots nor a package "
                                f"{text}_cell on ROS_PACKAGE_PATH (cells found: {known}); give the cell's folder, "
                                f"or add the folder holding it to ROS_PACKAGE_PATH "
                                f"(export ROS_PACKAGE_PATH=FOLDER:$ROS_PACKAGE_PATH)")
            root = found
    root = root.resolve() if root.exists() else root
    if not root.is_dir():
        raise CellError(f"cell '{text}': no folder {root}; make the cell with "
                        f"rosrun lfd_task_planner generate_cell SUPPORT.xacro --name NAME --out DIR")
    found = sorted((root / "urdf").glob("*_cell.xacro"))
    if len(found) != 1:
        what = "no urdf/*_cell.xacro" if not found else f"{len(found)} urdf/*_cell.xacro files"
        raise CellError(f"cell '{text}': {what} in {root}; a cell folder holds one urdf/NAME_cell.xacro "
                        f"(rosrun lfd_task_planner generate_cell makes it)")
    files = CellFiles(root, found[0].name[:-len("_cell.xacro")])
    missing = files.missing()
    if missing:
        names = [str(p.relative_to(root)) for p in missing]
        fix = (f"rosrun lfd_task_planner generate_cell {files.xacro} --config-only --name {files.name} --out {root} "
               f"writes the SRDF and kinematics.yaml" if set(missing) <= {files.srdf, files.kinematics} else
               "rosrun lfd_task_planner generate_cell SUPPORT.xacro --name NAME --out DIR writes a whole cell")
        raise CellError(f"cell '{text}': {', '.join(names)} missing in {root}; {fix}")
    return files
