"""Tests of the robot cells in robots/ (ROS package lfd_robots).

No ROS master is needed: the cells are expanded with the ROS 1 xacro CLI,
validated with urdfdom's check_urdf and inspected as XML with a small numpy
forward-kinematics model. Tests that compare against the ROS-Industrial
support packages need ../shared/ros-industrial and are skipped without it.
"""

import math
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import pytest
import yaml

REPO_ROOT = Path(__file__).resolve().parents[1]
ROBOTS = REPO_ROOT / "robots"
SHARED = REPO_ROOT.parent / "shared"
ROS_INDUSTRIAL = SHARED / "ros-industrial"
SHARED_GRASP_DATA = SHARED / "usecase" / "grasp_data.yaml"

needs_shared = pytest.mark.skipif(
    not ROS_INDUSTRIAL.is_dir(), reason="../shared is absent"
)


def _ros_package_path():
    parts = [str(ROBOTS)]
    parts += [p for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
    if ROS_INDUSTRIAL.is_dir():
        parts.append(str(ROS_INDUSTRIAL))
    seen, out = set(), []
    for p in parts:
        key = os.path.realpath(p)
        if key not in seen:
            seen.add(key)
            out.append(p)
    return os.pathsep.join(out)


@pytest.fixture(autouse=True, scope="module")
def cells_on_the_package_path():
    """Subprocesses (xacro resolves $(find ...) through rospkg) inherit this (conftest restores it)."""
    os.environ["ROS_PACKAGE_PATH"] = _ros_package_path()


# --------------------------------------------------------------------------
# Expected facts
# --------------------------------------------------------------------------

MIN_FINGER_WIDTH = 0.030
MAX_FINGER_WIDTH = 0.049
MAX_GRASP_WIDTH = 0.044
FINGER_THICKNESS = 0.006
GRASP_MAX_DEPTH = 0.006
FINGER_TRAVEL = 0.0095
TCP_IN_FLANGE = (0.074, 0.0, 0.0)  # flange frame: x out of the tool plate

APPENDIX_B_HAND = {
    "end_effector_name": "hand",
    "end_effector_type": "finger",
    "max_finger_width": 0.049,
    "min_finger_width": 0.030,
    "max_grasp_width": 0.044,
    "gripper_finger_width": 0.006,
    "joints": ["joint_left_finger", "joint_right_finger"],
    "pregrasp_posture": [0.04, -0.04],
    "grasp_posture": [0.0, 0.0],
    "tcp_to_eef_mount_transform": [0, 0, 0, 0, 0, 0],
    "grasp_resolution": 0.05,
    "angle_resolution": 90,
    "grasp_max_depth": 0.006,
    "grasp_min_depth": 0.003,
    "grasp_depth_resolution": 1.0,
    "approach_distance_desired": 0.05,
    "retreat_distance_desired": 0.05,
    "lift_distance_desired": 0.01,
    "grasp_padding_on_approach": 0.003,
    "pregrasp_time_from_start": 0.0,
    "grasp_time_from_start": 0.0,
}


@dataclass(frozen=True)
class CellSpec:
    name: str
    xacro: Path
    arm_joints: tuple
    arm_links: tuple
    mesh_package: str
    support_xacro: str
    support_joint_names: str
    # joints of the support URDF that the cell models differently
    support_joints_not_kept: frozenset
    # tool0 position in base_link at the all-zero configuration
    tool0_at_zero: tuple


CELLS = {
    "gp8": CellSpec(
        name="gp8",
        xacro=ROBOTS / "gp8" / "urdf" / "gp8_cell.xacro",
        arm_joints=("joint_1_s", "joint_2_l", "joint_3_u", "joint_4_r", "joint_5_b", "joint_6_t"),
        arm_links=("base_link", "link_1_s", "link_2_l", "link_3_u", "link_4_r", "link_5_b", "link_6_t"),
        mesh_package="motoman_gp8_support",
        support_xacro="motoman_gp8_support/urdf/gp8.xacro",
        support_joint_names="motoman_gp8_support/config/joint_names_gp8.yaml",
        support_joints_not_kept=frozenset({"joint_6_t-tool0"}),
        tool0_at_zero=(0.040 + 0.340 + 0.080, 0.0, 0.330 + 0.345 + 0.040),
    ),
    "irb1600": CellSpec(
        name="irb1600",
        xacro=ROBOTS / "irb1600" / "urdf" / "irb1600_cell.xacro",
        arm_joints=("joint_1", "joint_2", "joint_3", "joint_4", "joint_5", "joint_6"),
        arm_links=("base_link", "link_1", "link_2", "link_3", "link_4", "link_5", "link_6"),
        mesh_package="abb_irb1600_support",
        support_xacro="abb_irb1600_support/urdf/irb1600_6_12.xacro",
        support_joint_names="abb_irb1600_support/config/joint_names_irb1600_6_12.yaml",
        support_joints_not_kept=frozenset(),
        tool0_at_zero=(0.15 + 0.300 + 0.300 + 0.065, 0.0, 0.4865 + 0.475),
    ),
}
CELL_NAMES = sorted(CELLS)
GRIPPER_LINKS = ("gripper_base", "left_finger", "right_finger", "tcp")


# --------------------------------------------------------------------------
# URDF model and forward kinematics
# --------------------------------------------------------------------------

def _floats(text, default):
    if text is None:
        return tuple(default)
    return tuple(float(v) for v in text.split())


@dataclass(frozen=True)
class Joint:
    name: str
    type: str
    parent: str
    child: str
    xyz: tuple
    rpy: tuple
    axis: tuple
    limit: dict = field(default=None)


@dataclass
class Model:
    name: str
    root: ET.Element
    links: dict
    joints: dict

    @property
    def child_to_joint(self):
        return {j.child: j for j in self.joints.values()}

    def movable(self):
        return [j for j in self.joints.values() if j.type in ("revolute", "prismatic", "continuous")]


def parse_urdf(path):
    root = ET.parse(str(path)).getroot()
    links = {e.get("name"): e for e in root.findall("link")}
    joints = {}
    for e in root.findall("joint"):
        origin = e.find("origin")
        axis = e.find("axis")
        limit = e.find("limit")
        joints[e.get("name")] = Joint(
            name=e.get("name"),
            type=e.get("type"),
            parent=e.find("parent").get("link"),
            child=e.find("child").get("link"),
            xyz=_floats(origin.get("xyz") if origin is not None else None, (0, 0, 0)),
            rpy=_floats(origin.get("rpy") if origin is not None else None, (0, 0, 0)),
            axis=_floats(axis.get("xyz") if axis is not None else None, (1, 0, 0)),
            limit=None if limit is None else {k: float(v) for k, v in limit.attrib.items()},
        )
    return Model(root.get("name"), root, links, joints)


def rpy_matrix(rpy):
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return rz @ ry @ rx


def axis_angle_matrix(axis, angle):
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def transform(xyz=(0, 0, 0), rot=None):
    t = np.eye(4)
    if rot is not None:
        t[:3, :3] = rot
    t[:3, 3] = xyz
    return t


def joint_transform(joint, q):
    t = transform(joint.xyz, rpy_matrix(joint.rpy))
    if joint.type in ("revolute", "continuous"):
        t = t @ transform(rot=axis_angle_matrix(joint.axis, q))
    elif joint.type == "prismatic":
        a = np.asarray(joint.axis, dtype=float)
        t = t @ transform(xyz=q * a / np.linalg.norm(a))
    elif joint.type != "fixed":
        raise AssertionError(f"unexpected joint type {joint.type} of {joint.name}")
    return t


def link_poses(model, q):
    """Pose (4x4) of every link relative to the root link, q: name -> value."""
    c2j = model.child_to_joint
    poses = {}

    def pose(link):
        if link not in poses:
            j = c2j.get(link)
            if j is None:
                poses[link] = np.eye(4)
            else:
                poses[link] = pose(j.parent) @ joint_transform(j, q.get(j.name, 0.0))
        return poses[link]

    for name in model.links:
        pose(name)
    return poses


def relative_pose(model, q, frame, link):
    p = link_poses(model, q)
    return np.linalg.inv(p[frame]) @ p[link]


def random_configuration(model, rng):
    q = {}
    for j in model.movable():
        lo, hi = j.limit["lower"], j.limit["upper"]
        q[j.name] = float(rng.uniform(lo, hi))
    return q


def max_pose_difference(model_a, model_b, q, links):
    pa, pb = link_poses(model_a, q), link_poses(model_b, q)
    return max(float(np.abs(pa[l] - pb[l]).max()) for l in links)


# --------------------------------------------------------------------------
# Expansion fixtures
# --------------------------------------------------------------------------

def xacro_command():
    exe = shutil.which("xacro")
    if exe is None:
        candidate = Path(sys.executable).parent / "xacro"
        if candidate.is_file():
            exe = str(candidate)
    if exe is not None:
        return [exe]
    try:
        import xacro  # noqa: F401
    except ImportError:
        pytest.fail("the ROS 1 xacro (xacro==1.13.3) is not installed")
    return [sys.executable, "-c", "import sys, xacro; sys.argv[0] = 'xacro'; xacro.main()"]


def expand(xacro_file, out_file, *args):
    cmd = xacro_command() + [str(xacro_file), *args, "-o", str(out_file)]
    res = subprocess.run(cmd, capture_output=True, text=True, env=os.environ.copy(), timeout=120)
    assert res.returncode == 0, f"xacro failed ({' '.join(cmd)}):\n{res.stdout}\n{res.stderr}"
    assert out_file.is_file() and out_file.stat().st_size > 0
    return out_file


@pytest.fixture(scope="session")
def expanded(tmp_path_factory):
    cache = {}
    out_dir = tmp_path_factory.mktemp("cells")

    def get(cell, use_meshes):
        key = (cell, use_meshes)
        if key not in cache:
            flag = "true" if use_meshes else "false"
            path = expand(CELLS[cell].xacro, out_dir / f"{cell}_meshes_{flag}.urdf", f"use_meshes:={flag}")
            cache[key] = (path, parse_urdf(path))
        return cache[key]

    return get


@pytest.fixture(scope="session")
def support(tmp_path_factory):
    cache = {}
    out_dir = tmp_path_factory.mktemp("support")

    def get(cell):
        if not ROS_INDUSTRIAL.is_dir():
            pytest.skip("../shared is absent")
        if cell not in cache:
            spec = CELLS[cell]
            path = expand(ROS_INDUSTRIAL / spec.support_xacro, out_dir / f"{cell}_support.urdf")
            cache[cell] = parse_urdf(path)
        return cache[cell]

    return get


def load_yaml(path):
    with open(path) as f:
        return yaml.safe_load(f)


def cell_grasp_data(cell):
    return load_yaml(ROBOTS / cell / "config" / "grasp_data.yaml")


def cell_joint_names(cell):
    return load_yaml(ROBOTS / cell / "config" / "joint_names.yaml")["controller_joint_names"]


# --------------------------------------------------------------------------
# FK self-checks (the helper itself must be right for the comparisons to mean anything)
# --------------------------------------------------------------------------

def test_rpy_convention_is_fixed_axis_xyz():
    r, p, y = 0.3, -0.7, 1.1
    m = rpy_matrix((r, p, y))
    expected = axis_angle_matrix((0, 0, 1), y) @ axis_angle_matrix((0, 1, 0), p) @ axis_angle_matrix((1, 0, 0), r)
    assert np.allclose(m, expected, atol=1e-12)
    # rotating x by a pure yaw of 90 deg gives y
    assert np.allclose(rpy_matrix((0, 0, math.pi / 2)) @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    # pitch +90 deg turns z into x
    assert np.allclose(rpy_matrix((0, math.pi / 2, 0)) @ [0, 0, 1], [1, 0, 0], atol=1e-12)


# --------------------------------------------------------------------------
# Package and files
# --------------------------------------------------------------------------

def test_package_manifest():
    root = ET.parse(str(ROBOTS / "package.xml")).getroot()
    assert root.get("format") == "2"
    assert root.findtext("name") == "lfd_robots"
    assert root.findtext("version") == "0.1.0"
    assert root.findtext("license") == "BSD-3-Clause"
    m = root.find("maintainer")
    assert m.text.strip() == "LfD stack maintainers" and m.get("email") == "maintainers@example.com"
    assert [e.text for e in root.findall("buildtool_depend")] == ["catkin"]
    assert "xacro" in [e.text for e in root.findall("exec_depend")]


def test_robot_files_reference_nothing_outside_the_repository():
    for path in ROBOTS.rglob("*"):
        if path.is_file() and path.suffix in (".xacro", ".urdf", ".yaml", ".xml", ".md"):
            text = path.read_text()
            for bad in ("/work/", "../shared", "file://", "/opt/ros", "/home/"):
                assert bad not in text, f"{path.relative_to(REPO_ROOT)} mentions {bad!r}"


# --------------------------------------------------------------------------
# Expansion and structure
# --------------------------------------------------------------------------

@pytest.mark.parametrize("use_meshes", [False, True], ids=["primitives", "meshes"])
@pytest.mark.parametrize("cell", CELL_NAMES)
def test_check_urdf_accepts_cell(expanded, cell, use_meshes):
    path, model = expanded(cell, use_meshes)
    check = shutil.which("check_urdf") or ("/usr/bin/check_urdf" if os.path.exists("/usr/bin/check_urdf") else None)
    assert check, "check_urdf not found (Debian package liburdfdom-tools)"
    res = subprocess.run([check, str(path)], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "root Link: base_link" in res.stdout, res.stdout
    assert model.name == f"{cell}_cell"


@pytest.mark.parametrize("cell", CELL_NAMES)
def test_cell_frames_and_arm_joints(expanded, cell):
    spec = CELLS[cell]
    _, model = expanded(cell, False)
    for link in ("base_link", "base", "flange", "tool0") + spec.arm_links + GRIPPER_LINKS:
        assert link in model.links, f"{cell}: link {link} missing"
    assert list(model.links).count("base_link") == 1

    names = cell_joint_names(cell)
    assert tuple(names) == spec.arm_joints
    for n in names:
        j = model.joints[n]
        assert j.type == "revolute"
        assert j.limit["lower"] < j.limit["upper"] and j.limit["velocity"] > 0
    # the arm is a serial chain base_link -> ... -> link_6 in controller order
    chain = [model.joints[n] for n in names]
    assert chain[0].parent == "base_link"
    for a, b in zip(chain, chain[1:]):
        assert a.child == b.parent
    c2j = model.child_to_joint
    assert c2j["flange"].parent == chain[-1].child and c2j["flange"].type == "fixed"
    assert c2j["tool0"].parent == "flange" and c2j["tool0"].type == "fixed"
    assert c2j["base"].parent == "base_link" and c2j["base"].type == "fixed"

    mount = c2j["gripper_base"]
    assert mount.parent == "flange" and mount.type == "fixed"
    assert mount.xyz == (0.0, 0.0, 0.0)
    assert np.allclose(mount.rpy, (0.0, math.pi / 2, 0.0), atol=1e-15)
    assert c2j["tcp"].type == "fixed"


@pytest.mark.parametrize("cell", CELL_NAMES)
def test_known_poses_at_zero(expanded, cell):
    spec = CELLS[cell]
    _, model = expanded(cell, False)
    poses = link_poses(model, {})
    tool0 = poses["tool0"]
    assert np.allclose(tool0[:3, 3], spec.tool0_at_zero, atol=1e-12)
    # ROS-I: tool0 z and flange x both point out of the tool plate (+x of base_link at zero)
    assert np.allclose(tool0[:3, 2], (1, 0, 0), atol=1e-6)
    assert np.allclose(poses["flange"][:3, 0], (1, 0, 0), atol=1e-12)
    assert np.allclose(poses["flange"][:3, 3], spec.tool0_at_zero, atol=1e-12)

    tcp_in_flange = np.linalg.inv(poses["flange"]) @ poses["tcp"]
    assert np.allclose(tcp_in_flange[:3, 3], TCP_IN_FLANGE, atol=1e-12)
    # tcp: z = approach = flange x, y = closing direction = flange y
    assert np.allclose(tcp_in_flange[:3, 2], (1, 0, 0), atol=1e-12)
    assert np.allclose(tcp_in_flange[:3, 1], (0, 1, 0), atol=1e-12)
    tcp_in_tool0 = np.linalg.inv(tool0) @ poses["tcp"]
    assert np.allclose(tcp_in_tool0[:3, 3], (0, 0, TCP_IN_FLANGE[0]), atol=1e-6)


@pytest.mark.parametrize("cell", CELL_NAMES)
def test_every_arm_joint_moves_the_tool(expanded, cell):
    """Sanity: the FK reacts to each joint, so a wrong number cannot hide."""
    spec = CELLS[cell]
    _, model = expanded(cell, False)
    q0 = {n: 0.1 for n in spec.arm_joints}
    base = link_poses(model, q0)["tcp"]
    for n in spec.arm_joints:
        moved = link_poses(model, dict(q0, **{n: q0[n] + 0.2}))["tcp"]
        assert np.abs(moved - base).max() > 1e-3, f"{cell}: moving {n} did not move tcp"


# --------------------------------------------------------------------------
# Gripper
# --------------------------------------------------------------------------

def _collision_boxes(model, link):
    out = []
    for c in model.links[link].findall("collision"):
        box = c.find("geometry/box")
        assert box is not None, f"{link}: collision is not a box"
        origin = c.find("origin")
        xyz = _floats(origin.get("xyz") if origin is not None else None, (0, 0, 0))
        rpy = _floats(origin.get("rpy") if origin is not None else None, (0, 0, 0))
        out.append((transform(xyz, rpy_matrix(rpy)), np.array(_floats(box.get("size"), ()))))
    assert out, f"{link}: no collision geometry"
    return out


def _box_corners_in(model, q, frame, link):
    corners = []
    t_link = relative_pose(model, q, frame, link)
    for t_box, size in _collision_boxes(model, link):
        for sx in (-0.5, 0.5):
            for sy in (-0.5, 0.5):
                for sz in (-0.5, 0.5):
                    p = np.array([sx * size[0], sy * size[1], sz * size[2], 1.0])
                    corners.append((t_link @ t_box @ p)[:3])
    return np.array(corners)


def finger_geometry(model, q):
    """Inner-face gap, finger thicknesses and z range of the fingers, in the tcp frame."""
    left = _box_corners_in(model, q, "tcp", "left_finger")
    right = _box_corners_in(model, q, "tcp", "right_finger")
    return {
        "gap": left[:, 1].min() - right[:, 1].max(),
        "left_thickness": np.ptp(left[:, 1]),
        "right_thickness": np.ptp(right[:, 1]),
        "centre_y": (left[:, 1].min() + right[:, 1].max()) / 2,
        "tip_z": min(left[:, 2].max(), right[:, 2].max()),
        "root_z": max(left[:, 2].min(), right[:, 2].min()),
    }


@pytest.mark.parametrize("cell", CELL_NAMES)
def test_finger_joints(expanded, cell):
    _, model = expanded(cell, False)
    left, right = model.joints["joint_left_finger"], model.joints["joint_right_finger"]
    for j in (left, right):
        assert j.type == "prismatic"
        assert j.parent == "gripper_base"
        assert np.allclose(j.axis, (0, 1, 0), atol=0)
        assert j.limit["velocity"] > 0 and j.limit["effort"] > 0
    assert (left.child, right.child) == ("left_finger", "right_finger")
    assert (left.limit["lower"], left.limit["upper"]) == (0.0, FINGER_TRAVEL)
    assert (right.limit["lower"], right.limit["upper"]) == (-FINGER_TRAVEL, 0.0)
    assert abs(MIN_FINGER_WIDTH + 2 * FINGER_TRAVEL - MAX_FINGER_WIDTH) < 1e-12


@pytest.mark.parametrize("cell", CELL_NAMES)
def test_finger_gap_matches_grasp_data(expanded, cell):
    _, model = expanded(cell, False)
    hand = cell_grasp_data(cell)["hand"]
    jl, jr = hand["joints"]

    closed = finger_geometry(model, {jl: 0.0, jr: 0.0})
    opened = finger_geometry(model, {jl: FINGER_TRAVEL, jr: -FINGER_TRAVEL})
    assert closed["gap"] == pytest.approx(hand["min_finger_width"], abs=1e-12)
    assert opened["gap"] == pytest.approx(hand["max_finger_width"], abs=1e-12)
    assert closed["gap"] == pytest.approx(MIN_FINGER_WIDTH, abs=1e-12)
    assert opened["gap"] == pytest.approx(MAX_FINGER_WIDTH, abs=1e-12)
    assert MIN_FINGER_WIDTH <= hand["max_grasp_width"] <= opened["gap"]

    pre = finger_geometry(model, dict(zip(hand["joints"], hand["pregrasp_posture"])))
    grasp = finger_geometry(model, dict(zip(hand["joints"], hand["grasp_posture"])))
    assert pre["gap"] == pytest.approx(hand["max_finger_width"], abs=1e-12)
    assert grasp["gap"] == pytest.approx(hand["min_finger_width"], abs=1e-12)

    for g in (closed, opened):
        assert g["left_thickness"] == pytest.approx(hand["gripper_finger_width"], abs=1e-12)
        assert g["right_thickness"] == pytest.approx(hand["gripper_finger_width"], abs=1e-12)
        # tcp centred between the finger pads, grasp_max_depth inside the tips
        assert g["centre_y"] == pytest.approx(0.0, abs=1e-12)
        assert g["tip_z"] == pytest.approx(hand["grasp_max_depth"], abs=1e-12)
        assert g["root_z"] < 0 and g["tip_z"] - g["root_z"] == pytest.approx(0.05, abs=1e-3)

    # gap = min width + q_left - q_right anywhere in range
    rng = np.random.default_rng(7)
    for _ in range(10):
        ql, qr = rng.uniform(0, FINGER_TRAVEL), rng.uniform(-FINGER_TRAVEL, 0)
        g = finger_geometry(model, {jl: ql, jr: qr})["gap"]
        assert g == pytest.approx(MIN_FINGER_WIDTH + ql - qr, abs=1e-12)
    # and the helper notices a moved finger
    assert finger_geometry(model, {jl: 0.001})["gap"] == pytest.approx(MIN_FINGER_WIDTH + 0.001, abs=1e-12)


@pytest.mark.parametrize("cell", CELL_NAMES)
def test_palm_is_a_box_about_three_centimetres_tall(expanded, cell):
    _, model = expanded(cell, False)
    corners = _box_corners_in(model, {}, "gripper_base", "gripper_base")
    assert corners[:, 2].min() == pytest.approx(0.0, abs=1e-12)
    assert corners[:, 2].max() == pytest.approx(0.03, abs=1e-12)
    # wide enough to carry the fingers when fully open
    opened = {"joint_left_finger": FINGER_TRAVEL, "joint_right_finger": -FINGER_TRAVEL}
    left = _box_corners_in(model, opened, "gripper_base", "left_finger")
    right = _box_corners_in(model, opened, "gripper_base", "right_finger")
    assert corners[:, 1].max() >= left[:, 1].max() and corners[:, 1].min() <= right[:, 1].min()
    # fingers start on top of the palm
    assert left[:, 2].min() == pytest.approx(0.03, abs=1e-12)


# --------------------------------------------------------------------------
# Config files
# --------------------------------------------------------------------------

@pytest.mark.parametrize("cell", CELL_NAMES)
def test_grasp_data(expanded, cell):
    _, model = expanded(cell, False)
    data = cell_grasp_data(cell)
    assert set(data) == {"base_link", "hand"}
    assert data["base_link"] == "base_link" and data["base_link"] in model.links
    hand = data["hand"]
    assert set(hand) == set(APPENDIX_B_HAND) | {"tcp_link", "eef_parent_link"}
    for key, value in APPENDIX_B_HAND.items():
        if key == "pregrasp_posture":
            continue
        assert hand[key] == value, key
    assert hand["pregrasp_posture"] == [FINGER_TRAVEL, -FINGER_TRAVEL]
    assert hand["grasp_posture"] == [0.0, 0.0]
    assert hand["tcp_to_eef_mount_transform"] == [0, 0, 0, 0, 0, 0]
    assert hand["tcp_link"] == "tcp" and hand["tcp_link"] in model.links
    assert hand["eef_parent_link"] == "flange" and hand["eef_parent_link"] in model.links

    for posture in ("pregrasp_posture", "grasp_posture"):
        assert len(hand[posture]) == len(hand["joints"])
        for name, value in zip(hand["joints"], hand[posture]):
            j = model.joints[name]
            assert j.type == "prismatic"
            assert j.limit["lower"] <= value <= j.limit["upper"], (posture, name, value)


@pytest.mark.skipif(not SHARED_GRASP_DATA.is_file(), reason="../shared is absent")
@pytest.mark.parametrize("cell", CELL_NAMES)
def test_grasp_data_follows_appendix_b(cell):
    ref = load_yaml(SHARED_GRASP_DATA)
    ours = cell_grasp_data(cell)
    assert set(ours) == set(ref)
    ref_hand, hand = ref["hand"], ours["hand"]
    assert set(hand) == set(ref_hand) | {"tcp_link", "eef_parent_link"}
    for key in ref_hand:
        if key != "pregrasp_posture":
            assert hand[key] == ref_hand[key], key
    assert ref_hand == APPENDIX_B_HAND


@needs_shared
@pytest.mark.parametrize("cell", CELL_NAMES)
def test_joint_names_match_support_package(cell):
    ref = load_yaml(ROS_INDUSTRIAL / CELLS[cell].support_joint_names)["controller_joint_names"]
    assert cell_joint_names(cell) == ref


# --------------------------------------------------------------------------
# Against the ROS-Industrial support packages
# --------------------------------------------------------------------------

@needs_shared
@pytest.mark.parametrize("use_meshes", [False, True], ids=["primitives", "meshes"])
@pytest.mark.parametrize("cell", CELL_NAMES)
def test_joints_match_support_package(expanded, support, cell, use_meshes):
    spec = CELLS[cell]
    ref = support(cell)
    _, model = expanded(cell, use_meshes)
    for link in ref.links:
        assert link in model.links, f"{cell}: support link {link} missing"
    missing = {n for n in ref.joints if n not in model.joints}
    assert missing == set(spec.support_joints_not_kept)
    for name, rj in ref.joints.items():
        if name in missing:
            continue
        j = model.joints[name]
        assert j.type == rj.type, name
        assert (j.parent, j.child) == (rj.parent, rj.child), name
        assert j.axis == rj.axis, name
        assert j.xyz == rj.xyz, name
        assert j.rpy == rj.rpy, name
        assert j.limit == rj.limit, name


@needs_shared
@pytest.mark.parametrize("use_meshes", [False, True], ids=["primitives", "meshes"])
@pytest.mark.parametrize("cell", CELL_NAMES)
def test_forward_kinematics_match_support_package(expanded, support, cell, use_meshes):
    ref = support(cell)
    _, model = expanded(cell, use_meshes)
    common = sorted(set(ref.links) & set(model.links))
    assert {"base_link", "tool0", "base"} <= set(common)
    rng = np.random.default_rng(20240601)
    configs = [random_configuration(model, rng) for _ in range(50)]
    for q in configs:
        diff = max_pose_difference(model, ref, q, common)
        assert diff < 1e-9, f"{cell}: poses differ by {diff} at {q}"

    # sanity: the comparison sees a wrong number ...
    j = model.joints[CELLS[cell].arm_joints[1]]
    bad = Model(model.name, model.root, model.links, dict(model.joints))
    bad.joints[j.name] = replace(j, xyz=(j.xyz[0] + 1e-6, j.xyz[1], j.xyz[2]))
    assert max_pose_difference(bad, ref, configs[0], common) > 1e-7
    # ... and different configurations give different poses
    q_moved = dict(configs[0], **{j.name: configs[0][j.name] + 0.01})
    pa = link_poses(ref, configs[0])["tool0"]
    pb = link_poses(ref, q_moved)["tool0"]
    assert np.abs(pa - pb).max() > 1e-4


def _mesh_uris(model):
    out = {}
    for name, link in model.links.items():
        for kind in ("visual", "collision"):
            for m in link.findall(f"{kind}/geometry/mesh"):
                out.setdefault(name, {}).setdefault(kind, []).append(m.get("filename"))
    return out


@pytest.mark.parametrize("cell", CELL_NAMES)
def test_primitive_cells_use_no_support_package_meshes(expanded, cell):
    """The default cells need no support package: the only meshes are the project's own
    padded hulls (robots/<cell>/meshes/collision/*_hull.stl)."""
    _, model = expanded(cell, False)
    for link, kinds in _mesh_uris(model).items():
        for uri in kinds.get("visual", []) + kinds.get("collision", []):
            assert uri.startswith(f"package://lfd_robots/{cell}/meshes/collision/") and uri.endswith("_hull.stl"), uri
            assert (REPO_ROOT / "robots" / uri[len("package://lfd_robots/"):]).is_file(), uri
    for link in CELLS[cell].arm_links + ("gripper_base", "left_finger", "right_finger"):
        assert model.links[link].find("visual/geometry") is not None, link
        assert model.links[link].find("collision/geometry") is not None, link


@pytest.mark.parametrize("cell", CELL_NAMES)
def test_use_meshes_changes_geometry_only(expanded, cell):
    spec = CELLS[cell]
    _, prim = expanded(cell, False)
    _, mesh = expanded(cell, True)
    assert prim.joints == mesh.joints
    assert set(prim.links) == set(mesh.links)
    uris = _mesh_uris(mesh)
    assert set(uris) == set(spec.arm_links)
    prefix = f"package://{spec.mesh_package}/meshes/"
    for link, kinds in uris.items():
        assert len(kinds["visual"]) == 1 and len(kinds["collision"]) == 1, link
        assert kinds["visual"][0].startswith(prefix) and "/visual/" in kinds["visual"][0]
        assert kinds["collision"][0].startswith(prefix) and "/collision/" in kinds["collision"][0]


@needs_shared
@pytest.mark.parametrize("cell", CELL_NAMES)
def test_mesh_uris_resolve_to_support_files(expanded, support, cell):
    spec = CELLS[cell]
    _, model = expanded(cell, True)
    uris = _mesh_uris(model)
    assert uris
    for link, kinds in uris.items():
        for uri in kinds["visual"] + kinds["collision"]:
            assert uri.startswith("package://"), uri
            package, _, rel = uri[len("package://"):].partition("/")
            assert package == spec.mesh_package
            pkg_dir = ROS_INDUSTRIAL / package
            assert ET.parse(str(pkg_dir / "package.xml")).getroot().findtext("name") == package
            assert (pkg_dir / rel).is_file(), f"{uri} does not resolve under {ROS_INDUSTRIAL}"
    # the same mesh per link as the support package
    assert uris == _mesh_uris(support(cell))


def _primitives(link_element):
    """[(transform, shape element)] of every collision element of a link."""
    out = []
    for c in link_element.findall("collision"):
        origin = c.find("origin")
        xyz = _floats(origin.get("xyz") if origin is not None else None, (0, 0, 0))
        rpy = _floats(origin.get("rpy") if origin is not None else None, (0, 0, 0))
        (shape,) = list(c.find("geometry"))
        out.append((transform(xyz, rpy_matrix(rpy)), shape))
    return out


@needs_shared
@pytest.mark.parametrize("cell", CELL_NAMES)
def test_primitives_cover_support_collision_meshes(expanded, support, cell):
    trimesh = pytest.importorskip("trimesh")
    _, prim = expanded(cell, False)
    ref_uris = _mesh_uris(support(cell))
    # 20 micrometres: STL vertices are float32, the tool plates end exactly at the
    # flange face, and the GP8 base mesh dips 15 um below z = 0 while the base box
    # deliberately stands on the mounting plane.
    tol = 2e-5
    for link in CELLS[cell].arm_links:
        uri = ref_uris[link]["collision"][0]
        package, _, rel = uri[len("package://"):].partition("/")
        mesh = trimesh.load(str(ROS_INDUSTRIAL / package / rel), force="mesh")
        covered = np.zeros(len(mesh.vertices), dtype=bool)
        volume = 0.0
        for t, shape in _primitives(prim.links[link]):
            local = (np.linalg.inv(t) @ np.c_[mesh.vertices, np.ones(len(mesh.vertices))].T).T[:, :3]
            if shape.tag == "box":
                half = np.array(_floats(shape.get("size"), ())) / 2
                covered |= (np.abs(local) <= half + tol).all(axis=1)
                volume += float(np.prod(2 * half))
            elif shape.tag == "cylinder":
                r, length = float(shape.get("radius")), float(shape.get("length"))
                covered |= (np.hypot(local[:, 0], local[:, 1]) <= r + tol) & (np.abs(local[:, 2]) <= length / 2 + tol)
                volume += math.pi * r * r * length
            elif shape.tag == "mesh":                               # a convex hull: inside every face plane
                hull = trimesh.load(str(REPO_ROOT / "robots" / shape.get("filename")[len("package://lfd_robots/"):]),
                                    force="mesh")
                assert hull.is_convex, shape.get("filename")
                side = np.einsum("fk,nfk->nf", hull.face_normals, local[:, None, :] - hull.triangles[None, :, 0, :])
                covered |= (side <= tol).all(axis=1)
                volume += float(hull.volume)
            else:
                raise AssertionError(f"{cell}/{link}: unexpected primitive {shape.tag}")
        assert covered.all(), f"{cell}/{link}: {int((~covered).sum())} mesh vertices outside its primitives"
        aabb = float(np.prod(mesh.bounds[1] - mesh.bounds[0]))
        assert volume <= 2.0 * aabb, f"{cell}/{link}: primitive {volume:.2e} vs mesh box {aabb:.2e}"
