"""Xacro compatibility (issue 13.2): descriptions using what current support packages use
(xacro.load_yaml with !degrees / !radians, plain load_yaml, xacro.arg, $(eval), $(dirname),
math. and python. namespaces, dotted YAML access, len, xacro.message) expand with the pinned
xacro 1.13.3 and PyYAML 6 through description.model.expand_xacro; failures are one line with the
fix. The fixture package is tests/data/xacro_packages/lfd_xacro_fixture. No ROS master."""
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from lfd_task_planner.description import xacro_compat
from lfd_task_planner.description.model import RobotModel, RobotModelError, expand_xacro

REPO = Path(__file__).resolve().parents[1]
PACKAGES = REPO / "tests/data/xacro_packages"
FIXTURE = PACKAGES / "lfd_xacro_fixture/urdf/fixture.xacro"


@pytest.fixture(autouse=True)
def fixture_on_package_path(monkeypatch):
    """$(find lfd_xacro_fixture) resolves through ROS_PACKAGE_PATH (rospkg reads it anew)."""
    monkeypatch.setenv("ROS_PACKAGE_PATH", os.pathsep.join([str(PACKAGES), os.environ.get("ROS_PACKAGE_PATH", "")]))


def test_pinned_versions():
    import xacro  # noqa: F401
    import yaml
    from importlib.metadata import version
    assert version("xacro") == "1.13.3" and yaml.__version__.startswith("6.")


def test_the_pinned_xacro_alone_fails_on_the_fixture(tmp_path):
    """The cause: xacro 1.13.3 has no xacro. namespace and its load_yaml calls yaml.load
    without a Loader, which PyYAML 6 refuses."""
    import xacro
    with pytest.raises(Exception):
        xacro.process_file(str(FIXTURE), mappings={})
    (tmp_path / "v.yaml").write_text("a: 1\n")
    plain = tmp_path / "plain.xacro"
    plain.write_text('<robot name="r" xmlns:xacro="http://ros.org/wiki/xacro">'
                     '<xacro:property name="v" value="${load_yaml(\'v.yaml\')}"/><link name="l${v[\'a\']}"/></robot>')
    with pytest.raises(xacro.XacroException, match="Loader"):
        xacro.process_file(str(plain), mappings={})
    dotted = tmp_path / "dotted.xacro"
    dotted.write_text('<robot name="r" xmlns:xacro="http://ros.org/wiki/xacro">'
                      '<xacro:property name="v" value="${xacro.load_yaml(\'v.yaml\')}"/><link name="l${v.a}"/></robot>')
    with pytest.raises(xacro.XacroException, match="xacro"):
        xacro.process_file(str(dotted), mappings={})
    # and through the project both expand
    assert 'name="l1"' in expand_xacro(plain)
    assert 'name="l1"' in expand_xacro(dotted)


def test_fixture_expands_with_every_feature():
    model = RobotModel.from_file(FIXTURE)
    assert model.name == "lfd_xacro_fixture"
    assert model.joint_names == ["joint_1", "joint_2", "joint_3"]
    j1, j2, j3 = (model.joints[n] for n in model.joint_names)
    # xacro.load_yaml with dotted access, $(find)
    assert np.allclose(j1.origin[:3, 3], [0, 0, 0.3]) and np.allclose(j3.origin[:3, 3], [0, 0, 0.4])
    # !radians pi/2 in the kinematics file
    assert np.allclose(j3.origin[:3, :3], [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-12)
    # plain load_yaml through $(dirname), !degrees
    assert (j1.lower, j1.upper) == pytest.approx((math.radians(-170), math.radians(170)))
    assert (j3.lower, j3.upper, j3.velocity) == pytest.approx(
        (math.radians(-120.5), math.radians(120.5), math.radians(225)))
    # xacro.arg, python.abs, math.pi: tool0 = 0.35 + |0.1| beyond joint 3, turned by pi about z
    tool = model.joints["joint_3-tool0"]
    assert np.allclose(tool.origin[:3, 3], [0, 0, 0.45])
    assert np.allclose(tool.origin[:3, :3], np.diag([-1, -1, 1]), atol=1e-12)
    # $(eval) of the default arguments, macro default parameter (radius 0.04)
    assert np.allclose(model.joints["tool0-marker"].origin[:3, 3], [0, 0, 0.1])
    assert model.links["link_2"].collisions[0].dims == pytest.approx((0.04, 0.04, 0.4))


def test_fixture_arguments():
    model = RobotModel.from_file(FIXTURE, tool_length="-0.05", double_marker="true")
    assert np.allclose(model.joints["joint_3-tool0"].origin[:3, 3], [0, 0, 0.4])
    assert np.allclose(model.joints["tool0-marker"].origin[:3, 3], [0, 0, -0.1])


def test_xacro_state_is_restored():
    import xacro
    before = dict(xacro.global_symbols)
    expand_xacro(FIXTURE)
    assert xacro.global_symbols == before
    assert xacro.load_yaml is not xacro_compat.load_yaml
    assert xacro.substitution_args_context.get("arg") == {}


@pytest.mark.parametrize("body, expected", [
    ('<xacro:include filename="$(find lfd_robots)/gripper/urdf/two_finger_gripper.xacro"/>'
     '<link name="flange"/><xacro:two_finger_gripper prefix="" parent="flange"/>',
     "lfd_two_finger_gripper"),
    ('<xacro:include filename="$(find no_such_support)/urdf/arm.xacro"/>',
     "package 'no_such_support' is not on ROS_PACKAGE_PATH"),
    ('<link name="$(arg side)"/>', "pass side:=VALUE"),
    ('<xacro:include filename="missing_macro.xacro"/>', "missing_macro.xacro does not exist"),
    ('<link name="${undefined_length * 2}"/>', "'undefined_length' is neither a property"),
    ('<xacro:property name="c" value="${xacro.load_yaml(\'absent.yaml\')}"/><link name="${c}"/>',
     "cannot read"),
    ('<link name="a">', "not well-formed XML"),
])
def test_errors_are_one_line_with_the_fix(tmp_path, body, expected):
    path = tmp_path / "cell.xacro"
    path.write_text(f'<robot name="c" xmlns:xacro="http://ros.org/wiki/xacro">{body}</robot>')
    with pytest.raises(RobotModelError) as info:
        RobotModel.from_file(path)
    message = str(info.value)
    assert "\n" not in message and expected in message and str(path) in message


def test_command_line(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "lfd_task_planner.description.xacro_compat", str(FIXTURE), "tool_length:=0.2"],
                          capture_output=True, text=True, timeout=60, env=os.environ.copy())
    assert proc.returncode == 0, proc.stderr
    assert RobotModel.from_xml(proc.stdout).joints["joint_3-tool0"].origin[2, 3] == pytest.approx(0.55)
    proc = subprocess.run([sys.executable, "-m", "lfd_task_planner.description.xacro_compat", str(tmp_path / "none.xacro")],
                          capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1 and "no such file" in proc.stderr
