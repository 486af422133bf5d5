"""Where a generated cell's joint convention comes from: the support package's launch
defaults (fanuc_driver's J23_factor, abb_driver's J23_coupled), else built-in per-model
tables with their sources, else the vendor's convention; every answer says how it was found
(the cell generator writes that into controller.yaml)."""
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import yaml

from .joint_convention import JointConvention, JointConventionError


def _fail(message):
    from .cell_generator import CellGenerationError
    raise CellGenerationError(" ".join(str(message).split()))


def package_folder(path):
    """The folder of the nearest package.xml above path, or None."""
    for folder in Path(path).resolve().parents:
        if (folder / "package.xml").is_file():
            return folder
    return None


# Joint conventions where the support package has no launch file (the copies in ../shared
# have none). Fanuc: fanuc_driver sends J3_controller = J3_urdf - J23_factor * J2_urdf
# (fanuc_utils.h linkage_transform, applied with -J23_factor in fanuc_joint_streamer_node.cpp;
# fanuc_driver's robot_interface_streaming.launch has no default, each support package's
# robot_interface_streaming_<model>.launch gives one). ABB: abb_driver with J23_coupled true
# sends J3_controller = J3 + J2 (abb_joint_downloader_node.cpp, abb_utils.cpp); default false
# in abb_driver's robot_interface.launch, per model in robot_interface_download_<model>.launch.
FANUC_SOURCE = "robot_interface_streaming_{model}.launch of ros-industrial/fanuc 8fee5e3"
FANUC_J23_FACTOR = {m: 1 for m in ("lrmate200i", "lrmate200ib", "lrmate200ic", "lrmate200id", "m10ia", "m16ib",
                                   "m20ia", "m20ib", "m6ib", "m710ic", "m900ia", "m900ib", "r1000ia", "cr7ia",
                                   "cr35ia")}
FANUC_J23_FACTOR["m430ia"] = -1
FANUC_DEFAULT = 1       # every Fanuc support package of ros-industrial/fanuc 8fee5e3 but the M-430iA's
ABB_J23_COUPLED = {     # model -> (J23_coupled, where the value comes from)
    "irb2400": (True, "robot_interface_download_irb2400.launch of ros-industrial/abb 77db19b"),
    "irb4400": (True, "robot_interface_download_irb4400l_30_243.launch of ros-industrial/abb 77db19b"),
    "irb5400": (True, "robot_interface_download_irb5400.launch of ros-industrial/abb 77db19b "
                      "(being verified: ros-industrial/abb#206)"),
    "irb6600": (False, "robot_interface_download_irb6600.launch of ros-industrial/abb 77db19b"),
    "irb6640": (False, "robot_interface_download_irb6640.launch of ros-industrial/abb 77db19b"),
    "irb120": (False, "robot_interface_download_irb120_3_58.launch of ros-industrial/abb_experimental"),
    "irb1200": (False, "robot_interface_download_irb1200_*.launch of ros-industrial/abb_experimental"),
    "irb1600": (False, "serial arm: default corrected to false in 2025, ros-industrial/abb_experimental#155"),
    "irb2600": (False, "robot_interface_download_irb2600_12_165.launch of ros-industrial/abb_experimental"),
    "irb4600": (False, "robot_interface_download_irb4600_*.launch of ros-industrial/abb_experimental"),
}
# launch-file defaults known to be wrong: (vendor, model) -> why the table's value is taken instead
STALE_LAUNCH_DEFAULTS = {
    ("ABB", "irb1600"): "the IRB 1600 is serial and uncoupled; copies of its launch file from before "
                        "ros-industrial/abb_experimental#155 (2025) still say J23_coupled true",
}
IDENTITY_VENDORS = {
    "Yaskawa Motoman": "MotoROS / motoman_driver apply no joint coupling on the ROS side",
    "KUKA": "kuka_rsi_hw_interface sends the URDF's axis values (in degrees) without coupling",
    "KUKA Sunrise": "the LBR iiwa's drivers take the URDF's joint values",
    "Universal Robots": "the UR drivers take the URDF's joint values",
}

def _model_key(table, names):
    """The longest key of `table` that occurs in the names (package, robot, macro, file)."""
    text = " ".join(n.lower() for n in names if n)
    found = [k for k in table if re.search(rf"(^|[^a-z0-9]){re.escape(k)}", text)]
    return max(found, key=len) if found else None


def _launch_default(folder, stem, arg):
    """(value text, package-relative path) of the default of `arg` in the support package's
    robot_interface_*_<stem>.launch; else in its other robot_interface_*.launch files when
    they all agree; None when no launch file sets it."""
    launch = Path(folder) / "launch"
    if not launch.is_dir():
        return None
    found = []
    for path in sorted(launch.glob("robot_interface*.launch")):
        try:
            root = ET.parse(path).getroot()
        except ET.ParseError as exc:
            _fail(f"{path}: not well-formed XML ({exc}); fix the launch file or remove it")
        for node in root.iter("arg"):
            if node.get("name") == arg and node.get("default") is not None:
                found.append((node.get("default").strip(), f"{Path(folder).name}/launch/{path.name}",
                              path.stem.endswith(f"_{stem}")))
    exact = [f[:2] for f in found if f[2]]
    if exact:
        return exact[0]
    if found and len({v for v, _, _ in found}) == 1:
        return found[0][:2]
    return None


def _j23_from_launch(vendor, value, where):
    """JointConvention of a launch default: Fanuc J23_factor or ABB J23_coupled."""
    if vendor == "Fanuc":
        try:
            factor = float(value)
        except ValueError:
            _fail(f"{where}: J23_factor default {value!r} is not a number; set it in the launch file")
        return (_fanuc(factor, f"fanuc_driver J23_factor {value} from {where}"), where)
    low = value.lower()
    if low not in ("true", "false", "1", "0"):
        _fail(f"{where}: J23_coupled default {value!r} is not true or false; set it in the launch file")
    coupled = low in ("true", "1")
    return (_abb(coupled, f"abb_driver J23_coupled {low} from {where}"), where)


def _fanuc(factor, source):
    # fanuc_driver: J3_controller = J3_urdf - J23_factor * J2_urdf (fanuc_utils.h linkage_transform,
    # called with -J23_factor in fanuc_joint_streamer_node.cpp)
    if factor == 0:
        return JointConvention(source=source)
    return JointConvention(((2, 1, -float(factor)),), source=source + "; fanuc_utils.h linkage_transform")


def _abb(coupled, source):
    # abb_driver with J23_coupled: J3_controller = J3 + J2 (abb_joint_downloader_node.cpp, abb_utils.cpp)
    if not coupled:
        return JointConvention(source=source)
    return JointConvention(((2, 1, 1.0),), source=source + "; abb_joint_downloader_node.cpp")


def joint_convention_of(arm, n_axes):
    """(JointConvention, how it was found) of the arm: from its support package's launch
    defaults, else from the built-in tables, else the vendor's default (stated)."""
    vendor = arm.vendor[1] if arm.vendor else None
    names = (arm.package, arm.model.name, arm.macro, arm.source.stem)
    stem = re.sub(r"_macro$", "", arm.source.name.split(".")[0])
    folder = package_folder(arm.source)
    if vendor in ("Fanuc", "ABB") and n_axes < 3:
        return JointConvention(source=f"identity: {n_axes} axes, no J2/J3 linkage"), "fewer than 3 axes"
    if vendor == "Fanuc":
        key = _model_key(FANUC_J23_FACTOR, names)
        found = _launch_default(folder, stem, "J23_factor") if folder else None
        if found:
            return _j23_from_launch(vendor, found[0], found[1])[0], f"the support package's {found[1]}"
        if key:
            factor = FANUC_J23_FACTOR[key]
            where = FANUC_SOURCE.format(model=key)
            return (_fanuc(factor, f"fanuc_driver J23_factor {factor} for {key}, built-in table: {where}"),
                    f"the built-in table ({where}; the support package has no launch file)")
        return (_fanuc(FANUC_DEFAULT, f"fanuc_driver J23_factor {FANUC_DEFAULT} assumed: model not in the "
                                      f"built-in table, all but the M-430iA use {FANUC_DEFAULT}"),
                f"an assumption: no launch file and the model is not in the table; CHECK the J23_factor of "
                f"the model's robot_interface_streaming_*.launch and give --joint-convention")
    if vendor == "ABB":
        key = _model_key(ABB_J23_COUPLED, names)
        found = _launch_default(folder, stem, "J23_coupled") if folder else None
        if found and key and ("ABB", key) in STALE_LAUNCH_DEFAULTS:
            coupled, where = ABB_J23_COUPLED[key]
            return (_abb(coupled, f"abb_driver J23_coupled {str(coupled).lower()} for {key}, built-in table: "
                                  f"{where}"),
                    f"the built-in table, not {found[1]}: {STALE_LAUNCH_DEFAULTS[('ABB', key)]}")
        if found:
            return _j23_from_launch(vendor, found[0], found[1])[0], f"the support package's {found[1]}"
        if key:
            coupled, where = ABB_J23_COUPLED[key]
            return (_abb(coupled, f"abb_driver J23_coupled {str(coupled).lower()} for {key}, built-in table: "
                                  f"{where}"),
                    f"the built-in table ({where}; the support package has no launch file)")
        return (_abb(False, "abb_driver J23_coupled false assumed: abb_driver's robot_interface.launch default, "
                            "model not in the built-in table"),
                "an assumption: no launch file and the model is not in the table; CHECK whether the arm has a "
                "J2/J3 parallel linkage (J23_coupled) and give --joint-convention")
    if vendor in IDENTITY_VENDORS:
        return (JointConvention(source=f"identity: {IDENTITY_VENDORS[vendor]}"),
                f"the vendor ({vendor}: {IDENTITY_VENDORS[vendor]})")
    return (JointConvention(source="identity assumed: no vendor recognised"),
            "an assumption: no vendor recognised; CHECK how the controller counts its axes and give "
            "--joint-convention")


def read_joint_convention(path):
    """JointConvention of a YAML file holding a joint_convention mapping (or a controller.yaml)."""
    path = Path(path)
    if not path.is_file():
        _fail(f"--joint-convention {path}: no such file")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        _fail(f"--joint-convention {path}: not valid YAML: {exc}")
    try:
        if isinstance(data, dict) and "joint_convention" in data:
            return JointConvention.from_dict(data["joint_convention"], f"{path}: joint_convention")
        return JointConvention.from_dict(data, str(path))
    except JointConventionError as exc:
        _fail(str(exc))
