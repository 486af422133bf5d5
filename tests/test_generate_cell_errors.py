"""generate_cell on the project's own arm macros (no ../shared needed): the generated GP8
cell (gripper on tool0) puts the TCP exactly where the hand-made cell (gripper on the x-out
flange) does; and every refusal is one line on stderr naming the problem and the fix."""
import contextlib
import importlib.machinery
import importlib.util
import io
from pathlib import Path

import numpy as np
import pytest
import yaml

from lfd_task_planner.description import cell
from lfd_task_planner.description.model import RobotModel

REPO = Path(__file__).resolve().parents[1]
GP8_MACRO = REPO / "robots/gp8/urdf/gp8_macro.xacro"


@pytest.fixture(scope="module")
def generate():
    path = REPO / "src/lfd_task_planner/nodes/generate_cell"
    loader = importlib.machinery.SourceFileLoader("generate_cell_node_errors", str(path))
    module = importlib.util.module_from_spec(importlib.util.spec_from_loader(loader.name, loader))
    loader.exec_module(module)

    def run(*args):
        out, err = io.StringIO(), io.StringIO()
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = module.main([str(a) for a in args])
            except SystemExit as exc:      # argparse
                code = exc.code
        return code, out.getvalue(), err.getvalue()
    return run


def test_cell_from_the_project_gp8_macro_matches_the_hand_made_cell(generate, tmp_path):
    """Same TCP and approach axis; the GP8's tool0 is its flange turned by (pi, -pi/2, 0), not
    (0, pi/2, 0), so on tool0 the gripper is turned half a turn about its approach axis
    (the fingers swap sides), which a symmetric two-finger gripper does not notice."""
    code, out, err = generate(GP8_MACRO, "--name", "mygp8", "--out", tmp_path / "mygp8", "--samples", "20000")
    assert code == 0, err
    files = cell.locate(tmp_path / "mygp8")
    text = files.xacro.read_text()
    assert "$(find lfd_robots)/gp8/urdf/gp8_macro.xacro" in text and '<xacro:lfd_motoman_gp8 prefix=""/>' in text
    assert not (tmp_path / "mygp8/package.xml").exists() or "mygp8_cell" in (tmp_path / "mygp8/package.xml").read_text()
    mine = RobotModel.from_file(files.xacro)
    theirs = RobotModel.from_file(REPO / "robots/gp8/urdf/gp8_cell.xacro")
    rng = np.random.default_rng(3)
    lo, hi = theirs.limits()
    for _ in range(20):
        q = dict(zip(theirs.joint_names, rng.uniform(lo, hi)))
        q["joint_left_finger"] = q["joint_right_finger"] = 0.0       # closed: the pads swap sides
        a, b = mine.link_transforms(q), theirs.link_transforms(q)
        half_turn = np.diag([-1.0, -1.0, 1.0])
        for link in ("tcp", "gripper_base"):
            assert np.abs(a[link][:3, 3] - b[link][:3, 3]).max() < 1e-6      # tool0 rpy 3.1415926 -1.570796
            assert np.abs(b[link][:3, :3].T @ a[link][:3, :3] - half_turn).max() < 1e-6
        assert np.abs(a["left_finger"][:3, 3] - b["right_finger"][:3, 3]).max() < 1e-6
    assert yaml.safe_load(files.controller.read_text())["controller_protocol"] == "motoros"
    assert "home [0, 0, 0, 0, 0, 0]" in out


def _urdf_without_tool0(path):
    path.write_text("""<robot name="two"><link name="base_link"/><link name="link_1"/><link name="link_2"/>
      <joint name="j1" type="revolute"><parent link="base_link"/><child link="link_1"/><axis xyz="0 0 1"/>
        <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <joint name="j2" type="revolute"><parent link="link_1"/><child link="link_2"/><origin xyz="0 0 0.3"/>
        <axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>""")
    return path


@pytest.mark.parametrize("case, expected", [
    ("tip_flange", "like an x-out ROS-I flange"),
    ("tip_missing", "has no link 'tool9'"),
    ("already_a_cell", "already carries a tool with joints"),
    ("unknown_gripper", "unknown gripper 'vacuum'"),
    ("no_tool0", "is not an arm that generate_cell can use"),
    ("not_on_path", "is not on ROS_PACKAGE_PATH"),
    ("unknown_macro", "the project's gripper macro is lfd_two_finger_gripper"),
    ("wrong_macro", "macro 'gp8' is not defined"),
    ("home_collides", "is not a valid start"),
    ("overwrite", "was not written by generate_cell"),
    ("missing_file", "no such file"),
    ("bad_name", "a cell name is a letter"),
])
def test_errors_are_one_line_with_the_fix(generate, tmp_path, case, expected):
    out = tmp_path / "cell"
    args = [GP8_MACRO, "--name", "c", "--out", out, "--samples", "2000"]
    if case == "tip_flange":
        args += ["--tip", "flange"]
    elif case == "tip_missing":
        args += ["--tip", "tool9"]
    elif case == "already_a_cell":
        args[0] = REPO / "robots/gp8/urdf/gp8_cell.xacro"
    elif case == "unknown_gripper":
        args += ["--gripper", "vacuum"]
    elif case == "no_tool0":
        args[0] = _urdf_without_tool0(tmp_path / "two.urdf")
    elif case == "not_on_path":
        pkg = tmp_path / "hidden_support"
        (pkg / "urdf").mkdir(parents=True)
        (pkg / "package.xml").write_text("<package format='2'><name>hidden_support</name></package>")
        args[0] = _urdf_without_tool0(pkg / "urdf/two.urdf")
    elif case == "unknown_macro":
        bad = tmp_path / "arm.xacro"
        bad.write_text(f'<robot name="a" xmlns:xacro="http://ros.org/wiki/xacro">'
                       f'<xacro:include filename="{GP8_MACRO}"/><xacro:lfd_motoman_gp8 prefix=""/>'
                       f'<xacro:two_finger_gripper prefix="" parent="flange"/></robot>')
        args[0] = bad
    elif case == "wrong_macro":
        args += ["--macro", "gp8"]
    elif case == "home_collides":
        args += ["--home", "0 1.5 -1.0 0 -1.5 0"]
    elif case == "overwrite":
        (out / "urdf").mkdir(parents=True)
        (out / "urdf/c_cell.xacro").write_text("<robot name='hand made'/>")
    elif case == "missing_file":
        args[0] = tmp_path / "nothing.xacro"
    elif case == "bad_name":
        args[2] = "my cell"
    code, stdout, stderr = generate(*args)
    assert code == 1, (stdout, stderr)
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("generate_cell: ") and expected in lines[0], stderr
