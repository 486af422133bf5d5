"""A library of robot cells made on request (ROS-free): what the cell manager adds, lists and
removes, and starts again when it restarts.

    LIBRARY/                      default $ROS_HOME/lfd_cells (~/.ros/lfd_cells)
      NAME/                       a cell folder as generate_cell writes it, the ROS package NAME_cell
        urdf/NAME_cell.xacro      the arm (its support package's xacro, or the uploaded URDF) + gripper
        urdf/NAME_arm.urdf        an uploaded URDF, its meshes renamed to package://NAME_cell/meshes/...
        meshes/PKG/PATH           the uploaded meshes (each under the name the URDF gave it)
        config/...                NAME.srdf, kinematics.yaml, joint_names.yaml, controller.yaml, ...
        cell_manager.yaml         how the cell was added and how its controller is reached
      .staging/                   cells being made (CATKIN_IGNORE: never found on ROS_PACKAGE_PATH)

A cell comes from one of:
- `robot`: a support package's robot or macro xacro, or a URDF, named package://PKG/PATH (the
  package on ROS_PACKAGE_PATH; with `allow_paths`, also a file path of this machine);
- `urdf`: a URDF as text, each <mesh filename> either one of the uploaded `meshes` (name ->
  bytes; named as the URDF names it, package://PKG/PATH or a relative path) or a package://
  reference that ROS_PACKAGE_PATH resolves here.

The cell is made by lfd_task_planner.description.cell_generator.write_cell (what generate_cell
runs; its one-line refusals are given as they are) in a staging folder, checked (an arm of 6
axes in series), and moved into the library in one rename: a refusal leaves nothing behind.
Uploads are bounded (Limits: the URDF's size, the number of meshes, each mesh's and all their
bytes, the length and characters of each name); a mesh name is a relative path of plain
segments (letters, digits, '.', '_', '-'; no '..', no absolute path) with a mesh suffix.

Every refusal is a CellLibraryError (or the generator's CellGenerationError) of one line."""
import os
import re
import shutil
import tempfile
import threading
import time
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import yaml

from lfd_task_planner.description import cell_generator, cell_setup
from lfd_task_planner.description.cell import CellError, CellFiles
from lfd_task_planner.description.cell_generator import CellGenerationError
from lfd_task_planner.description.model import RobotModel, RobotModelError

MANIFEST = "cell_manager.yaml"
STAGING = ".staging"
MESH_SUFFIXES = (".stl", ".dae", ".obj", ".ply")
ARM_AXES = 6
DEFAULT_SAMPLES = cell_setup.DEFAULT_SAMPLES     # Always/Never pair samples: generate_cell's (300000)
SIMULATED = "simulated"
_SEGMENT = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]*")
MiB = 1024 * 1024


class CellLibraryError(ValueError):
    """The library cannot do what was asked; one line naming the problem and the fix."""


def _fail(message):
    raise CellLibraryError(" ".join(str(message).split()))


@dataclass
class Limits:
    """Bounds of one upload (add_robot_cell)."""
    max_urdf_bytes: int = 4 * MiB
    max_meshes: int = 64
    max_mesh_bytes: int = 16 * MiB
    max_total_bytes: int = 48 * MiB      # URDF and meshes together (the bridge's frames are 64 MiB)
    max_name_chars: int = 200


@dataclass
class CellRequest:
    """What add_robot_cell asks for. Empty strings / None: generate_cell's defaults."""
    name: str
    robot: str = ""                      # package://PKG/PATH of a support xacro or URDF (or a path)
    urdf: str = ""                       # or the URDF as text
    meshes: object = ()                  # [(mesh name, bytes)] or {name: bytes} (with `urdf`)
    base_link: str = ""
    tip_link: str = ""
    gripper: str = ""
    gripper_rpy: tuple = None
    home: object = None                  # chain-order values, {joint: value}, or generate_cell's --home text
    controller_protocol: str = ""        # one of cell_generator.KNOWN_PROTOCOLS; "" = the vendor's
    controller_address: str = ""         # "" = the simulated controller; else the real one's host


@dataclass
class LibraryCell:
    name: str
    root: Path
    settings: dict

    @property
    def files(self):
        return CellFiles(self.root, self.name)

    @property
    def namespace(self):
        return f"/{self.name}"

    @property
    def controller(self):
        """'simulated', or 'PROTOCOL at ADDRESS'."""
        address = self.settings.get("controller_address") or ""
        return f"{self.protocol} at {address}" if address else SIMULATED

    @property
    def protocol(self):
        try:
            return str((yaml.safe_load(self.files.controller.read_text()) or {}).get("controller_protocol", ""))
        except (OSError, yaml.YAMLError):
            return ""


def default_folder(env=None):
    env = os.environ if env is None else env
    home = env.get("ROS_HOME") or os.path.join(os.path.expanduser("~"), ".ros")
    return Path(home) / "lfd_cells"


def mesh_key(name, limits=Limits()):
    """The library's name of a mesh (PKG/PATH): package:// dropped, checked to be a safe
    relative path; CellLibraryError otherwise."""
    if not isinstance(name, str) or not name:
        _fail("a mesh has no name: name each mesh as the URDF's <mesh filename> names it (package://PKG/PATH)")
    shown = name if len(name) <= 80 else name[:77] + "..."
    if len(name) > limits.max_name_chars:
        _fail(f"mesh name {shown!r} is {len(name)} characters long (at most {limits.max_name_chars})")
    key = name[len("package://"):] if name.startswith("package://") else name
    parts = key.split("/")
    if key.startswith("/") or "://" in key or any(not _SEGMENT.fullmatch(p) or p in (".", "..") for p in parts):
        _fail(f"mesh name {shown!r} is not a relative path of plain segments (letters, digits, '.', '_', '-'; no "
              f"'..', no absolute path): name it as the URDF does, package://PKG/PATH")
    if not key.lower().endswith(MESH_SUFFIXES):
        _fail(f"mesh name {shown!r} is not a mesh file ({', '.join(MESH_SUFFIXES)})")
    return key


def check_upload(request, limits=Limits()):
    """The upload's bounds, before anything is written: {key: bytes} of the meshes."""
    if request.urdf and request.robot:
        _fail("give the robot either as a support file (robot) or as URDF text (urdf), not both")
    if not request.urdf and not request.robot:
        _fail("no robot given: name a support package's xacro (robot: package://PKG/urdf/ROBOT.xacro) or send "
              "the URDF as text (urdf) with its meshes")
    if request.meshes and not request.urdf:
        _fail("meshes come with a URDF as text (urdf); a support package's xacro finds its own meshes")
    size = len(request.urdf.encode("utf-8", "replace")) if request.urdf else 0
    if size > limits.max_urdf_bytes:
        _fail(f"the URDF is {size} bytes, over the limit of {limits.max_urdf_bytes} bytes (~max_urdf_bytes)")
    if len(request.meshes) > limits.max_meshes:
        _fail(f"{len(request.meshes)} meshes uploaded, over the limit of {limits.max_meshes} (~max_meshes): send "
              f"only the meshes the URDF names")
    meshes, total = {}, size
    items = request.meshes.items() if isinstance(request.meshes, dict) else request.meshes
    for name, data in items:
        key = mesh_key(name, limits)
        if key in meshes:
            _fail(f"mesh {key} uploaded twice")
        if len(data) > limits.max_mesh_bytes:
            _fail(f"mesh {key} is {len(data)} bytes, over the limit of {limits.max_mesh_bytes} bytes per mesh "
                  f"(~max_mesh_bytes)")
        if not data:
            _fail(f"mesh {key} is empty")
        total += len(data)
        meshes[key] = bytes(data)
    if total > limits.max_total_bytes:
        _fail(f"the upload is {total} bytes, over the limit of {limits.max_total_bytes} bytes (~max_total_bytes): "
              f"send lighter meshes (the collision meshes only, or decimated visuals)")
    return meshes


def _mesh_references(root):
    """[(link name, filename)] of every <mesh> of a URDF tree."""
    out = []
    for link in root.iter("link"):
        for mesh in link.iter("mesh"):
            out.append((link.get("name", "?"), mesh.get("filename", "")))
    return out


def _package_file(uri):
    """The file a package:// URI names on ROS_PACKAGE_PATH, or None."""
    from lfd_task_planner.description.model import resolve_uri
    try:
        path = Path(resolve_uri(uri))
    except RobotModelError:
        return None
    return path if path.is_file() else None


def rewrite_meshes(urdf, meshes, package):
    """The URDF text with each uploaded mesh renamed to package://PACKAGE/meshes/KEY; a mesh
    neither uploaded nor found through ROS_PACKAGE_PATH is refused. Returns (text, used keys)."""
    root = ET.fromstring(urdf)
    if root.tag != "robot":
        _fail(f"the URDF's root element is <{root.tag}>, not <robot>: send a URDF (xacro expanded)")
    renames, used = {}, set()
    for link, filename in _mesh_references(root):
        if filename in renames:
            continue
        key = filename[len("package://"):] if filename.startswith("package://") else filename
        if key in meshes:
            renames[filename] = f"package://{package}/meshes/{key}"
            used.add(key)
        elif filename.startswith("package://") and _package_file(filename) is not None:
            renames[filename] = filename
        else:
            where = ("not found on this machine's ROS_PACKAGE_PATH" if filename.startswith("package://")
                     else "not a package:// reference")
            _fail(f"mesh {filename!r} of link '{link}' is not uploaded and {where}: upload it (named "
                  f"{filename if filename.startswith('package://') else 'as the URDF names it'})")
    unused = sorted(set(meshes) - used)
    if unused:
        _fail(f"{len(unused)} uploaded mesh(es) the URDF does not name ({', '.join(unused[:3])}"
              f"{', ...' if len(unused) > 3 else ''}): name each as its <mesh filename> does")

    def swap(m):
        return f'{m.group(1)}{m.group(2)}{renames.get(m.group(3), m.group(3))}{m.group(2)}'
    text = re.sub(r'(<mesh\b[^>]*?\bfilename\s*=\s*)(["\'])(.*?)\2', swap, urdf, flags=re.S)
    return text, used


def _arm_axes(name, report, base, tip):
    joints = report.model.chain(base, tip).joint_names
    arm = [j for j in joints if not j.startswith(("joint_left_finger", "joint_right_finger"))]
    if len(arm) != ARM_AXES:
        _fail(f"the cell manager adds {ARM_AXES}-axis arms: the arm of '{name}' has {len(arm)} moving joints from "
              f"'{base}' to '{tip}' ({', '.join(arm)}); a redundant arm has no analytic IK, the RAPID and RSI back-ends "
              f"drive 6 axes, and its cells are not checked end to end here: make it with rosrun lfd_task_planner "
              f"generate_cell and start its nodes yourself")


class CellLibrary:
    """The cells of one library folder. add/remove are serialised; a refusal leaves nothing."""

    def __init__(self, folder=None, limits=None, samples=DEFAULT_SAMPLES, allow_paths=False):
        self.folder = Path(folder) if folder else default_folder()
        self.limits = limits or Limits()
        self.samples = samples
        self.allow_paths = allow_paths
        self.lock = threading.RLock()
        self.folder.mkdir(parents=True, exist_ok=True)
        staging = self.folder / STAGING
        shutil.rmtree(staging, ignore_errors=True)          # what a killed add left behind
        staging.mkdir()
        (staging / "CATKIN_IGNORE").write_text("cells being made by the cell manager\n")

    # --------------------------------------------------------------------------- reading
    def cells(self):
        out = []
        for root in sorted(self.folder.iterdir()):
            if root.name.startswith(".") or not (root / MANIFEST).is_file():
                continue
            try:
                settings = yaml.safe_load((root / MANIFEST).read_text()) or {}
            except yaml.YAMLError:
                continue
            out.append(LibraryCell(root.name, root, settings))
        return out

    def get(self, name):
        for c in self.cells():
            if c.name == name:
                return c
        return None

    def package_path(self, base=None):
        """ROS_PACKAGE_PATH with the library first (the cells are packages NAME_cell)."""
        base = os.environ.get("ROS_PACKAGE_PATH", "") if base is None else base
        parts = [p for p in base.split(os.pathsep) if p and Path(p) != self.folder]
        return os.pathsep.join([str(self.folder)] + parts)

    # ---------------------------------------------------------------------------- adding
    def add(self, request):
        """Make the cell of `request` in the library; returns (LibraryCell, CellReport)."""
        t0 = time.perf_counter()
        name = request.name
        try:
            cell_generator._valid_name(name)
        except CellGenerationError as exc:
            _fail(str(exc).replace("--name ", "name ", 1))
        meshes = check_upload(request, self.limits)
        if request.controller_protocol and request.controller_protocol not in cell_generator.KNOWN_PROTOCOLS:
            _fail(f"controller protocol {request.controller_protocol!r} is not one of "
                  f"{', '.join(cell_generator.KNOWN_PROTOCOLS)}")
        address = request.controller_address.strip()
        if address and not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9.:-]{0,252}", address):
            _fail(f"controller address {address!r} is not a host name or IP address")
        home = request.home
        if isinstance(home, str):
            home = cell_generator.parse_home(home) if home.strip() else None
        elif home is not None and not isinstance(home, dict):
            home = [float(v) for v in home] or None
        with self.lock:
            if (self.folder / name).exists():
                _fail(f"cell '{name}' is already in the library ({self.folder / name}): remove it first "
                      f"(remove_robot_cell) or choose another name")
            self._check_package_free(name)
            stage = Path(tempfile.mkdtemp(prefix=f"{name}-", dir=self.folder / STAGING))
            out = stage / name
            saved = os.environ.get("ROS_PACKAGE_PATH")
            try:
                os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join([str(stage), self.package_path(saved or "")])
                source, origin = self._source(request, meshes, out)
                report = cell_generator.write_cell(
                    source, name, out, base=request.base_link or "base_link", tip=request.tip_link or "tool0",
                    gripper=request.gripper or "lfd_two_finger_gripper",
                    gripper_rpy=tuple(request.gripper_rpy) if request.gripper_rpy else None,
                    controller=request.controller_protocol or None, home=home, samples=self.samples)
                _arm_axes(name, report, request.base_link or "base_link", request.tip_link or "tool0")
                settings = {"name": name, "source": origin, "controller_address": address,
                            "added": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                            "generation_seconds": round(time.perf_counter() - t0, 2)}
                (out / MANIFEST).write_text(f"# How the cell manager added the cell '{name}'.\n"
                                            + yaml.safe_dump(settings, sort_keys=False))
                os.rename(out, self.folder / name)
            except (RobotModelError, cell_setup.CellSetupError, CellError) as exc:
                _fail(str(exc))
            except OSError as exc:
                _fail(f"{exc.filename or self.folder}: {exc.strerror or exc}")
            finally:
                if saved is None:
                    os.environ.pop("ROS_PACKAGE_PATH", None)
                else:
                    os.environ["ROS_PACKAGE_PATH"] = saved
                shutil.rmtree(stage, ignore_errors=True)
            report.root = self.folder / name
            return self.get(name), report

    def _check_package_free(self, name):
        from lfd_task_planner.description.model import rospack
        import rospkg
        try:
            where = rospack().get_path(f"{name}_cell")
        except rospkg.ResourceNotFound:
            return
        if Path(where).parent != self.folder:
            _fail(f"the package {name}_cell is already on ROS_PACKAGE_PATH ({where}): a cell '{name}' of the library "
                  f"would not be found; choose another name")

    def _source(self, request, meshes, out):
        """(the support file write_cell reads, how the manifest names it)."""
        if request.robot:
            ref = request.robot.strip()
            if ref.startswith("package://"):
                path = _package_file(ref)
                if path is None:
                    pkg = ref[len("package://"):].partition("/")[0]
                    _fail(f"robot {ref}: no such file (is the package '{pkg}' on this machine's ROS_PACKAGE_PATH?): "
                          f"name the support package's urdf/ROBOT.xacro, or send the URDF as text with its meshes")
            elif self.allow_paths:
                path = Path(ref)
            else:
                _fail(f"robot {ref!r}: name a support file as package://PKG/PATH (a package on this machine's "
                      f"ROS_PACKAGE_PATH), or send the URDF as text with its meshes")
            return path, ref
        package = f"{request.name}_cell"
        try:
            text, used = rewrite_meshes(request.urdf, meshes, package)
        except ET.ParseError:
            # not XML: generate_cell's own reason for it (RobotModel's), nothing kept
            text, used = request.urdf, set()
            try:
                RobotModel.from_xml(text)
            except RobotModelError as exc:
                _fail(f"the URDF text: {exc}")
            except Exception as exc:  # noqa: BLE001 - the URDF parser's own error
                _fail(f"the URDF is not well-formed XML: {' '.join(str(exc).split())}")
            _fail("the URDF is not well-formed XML")
        out.mkdir(parents=True)
        (out / "package.xml").write_text(cell_generator.package_xml_text(request.name))
        for key in sorted(used):
            target = out / "meshes" / key
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(meshes[key])
        urdf_path = out / "urdf" / f"{request.name}_arm.urdf"
        urdf_path.parent.mkdir(parents=True, exist_ok=True)
        urdf_path.write_text(text)
        return urdf_path, f"URDF text ({len(request.urdf)} characters) with {len(used)} uploaded mesh(es)"

    # -------------------------------------------------------------------------- removing
    def remove(self, name):
        """Take the cell out of the library (its folder is deleted)."""
        with self.lock:
            cell = self.get(name)
            if cell is None:
                known = ", ".join(c.name for c in self.cells()) or "none"
                _fail(f"no cell '{name}' in the library {self.folder} (cells: {known})")
            trash = Path(tempfile.mkdtemp(prefix=f"{name}-removed-", dir=self.folder / STAGING))
            os.rename(cell.root, trash / name)          # gone from the library at once
            shutil.rmtree(trash, ignore_errors=True)
            return cell
