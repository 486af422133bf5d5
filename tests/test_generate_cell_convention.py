"""generate_cell writes the arm's joint convention into the cell's controller.yaml and says
where it came from (issue 20 item 1): from the support package's robot_interface_*.launch
defaults when the package has them (J23_factor for Fanuc, J23_coupled for ABB), else from the
built-in per-model table (the copies in ../shared have no launch files), with the known stale
IRB 1600 default overridden; --joint-convention replaces it. Support packages are copied
from ../shared into a temporary folder and given launch files written here.

Skipped without ../shared."""
import contextlib
import importlib.machinery
import importlib.util
import io
import os
import shutil
from pathlib import Path

import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
ROS_INDUSTRIAL = REPO.parent / "shared" / "ros-industrial"
pytestmark = pytest.mark.skipif(not ROS_INDUSTRIAL.is_dir(), reason="../shared is absent")
SAMPLES = "3000"                # the pairs do not matter here


def _main():
    path = REPO / "src/lfd_task_planner/nodes/generate_cell"
    loader = importlib.machinery.SourceFileLoader("generate_cell_node_jc", str(path))
    module = importlib.util.module_from_spec(importlib.util.spec_from_loader(loader.name, loader))
    loader.exec_module(module)
    return module.main


def _launch(arg, default):
    return (f'<?xml version="1.0"?>\n<launch>\n  <arg name="robot_ip"/>\n'
            f'  <arg name="{arg}" default="{default}"/>\n</launch>\n')


@pytest.fixture
def packages(tmp_path):
    """A writable package folder ahead of ../shared on ROS_PACKAGE_PATH; copy(name) copies a
    support package there (urdf, config, manifest; meshes linked). Copy before generating:
    the package crawl is cached per ROS_PACKAGE_PATH."""
    root = tmp_path / "pkgs"
    root.mkdir()
    saved = os.environ.get("ROS_PACKAGE_PATH", "")
    os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join(p for p in (str(root), str(ROS_INDUSTRIAL), saved) if p)

    def copy(name):
        src, dst = ROS_INDUSTRIAL / name, root / name
        dst.mkdir()
        for sub in ("urdf", "config"):
            shutil.copytree(src / sub, dst / sub)
        shutil.copy(src / "package.xml", dst / "package.xml")
        (dst / "meshes").symlink_to(src / "meshes")
        (dst / "launch").mkdir()
        return dst
    yield copy
    os.environ["ROS_PACKAGE_PATH"] = saved


def generate(source, name, out, *extra):
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        code = _main()([str(source), "--name", name, "--out", str(out), "--samples", SAMPLES, *extra])
    assert code == 0, buf.getvalue()
    return yaml.safe_load((Path(out) / "config/controller.yaml").read_text()), buf.getvalue()


def convention(controller):
    from lfd_task_planner.description.joint_convention import from_controller_yaml
    return from_controller_yaml(controller)


def test_fanuc_from_the_built_in_table(tmp_path, packages):
    ctrl, printed = generate(ROS_INDUSTRIAL / "fanuc_lrmate200ic_support/urdf/lrmate200ic.xacro", "lrmate",
                             tmp_path / "lrmate")
    assert ctrl["joint_convention"]["couplings"] == [{"axis": 3, "from": 2, "factor": -1.0}]
    c = convention(ctrl)
    assert c.to_controller([0, 0.5, 0.2, 0, 0, 0])[2] == pytest.approx(0.2 - 0.5)
    assert "J23_factor 1" in c.source and "robot_interface_streaming_lrmate200ic.launch" in c.source
    assert "joint convention: J3 = J3_urdf - 1*J2_urdf" in printed
    assert "joint convention from the built-in table" in printed and "no launch file" in printed


def test_fanuc_launch_file_wins_over_the_table(tmp_path, packages):
    pkg = packages("fanuc_lrmate200ic_support")
    (pkg / "launch/robot_interface_streaming_lrmate200ic.launch").write_text(_launch("J23_factor", "-1"))
    (pkg / "launch/robot_interface_streaming_lrmate200ic5l.launch").write_text(_launch("J23_factor", "1"))
    ctrl, printed = generate(pkg / "urdf/lrmate200ic.xacro", "lrmate", tmp_path / "lrmate")
    c = convention(ctrl)
    assert c.couplings == ((2, 1, 1.0),)              # J3_controller = J3_urdf - (-1) * J2_urdf
    where = "fanuc_lrmate200ic_support/launch/robot_interface_streaming_lrmate200ic.launch"
    assert where in c.source and f"joint convention from the support package's {where}" in printed
    assert str(ROS_INDUSTRIAL) not in (tmp_path / "lrmate/config/controller.yaml").read_text()


def test_abb_irb2400_coupled_from_the_table(tmp_path, packages):
    ctrl, printed = generate(ROS_INDUSTRIAL / "abb_irb2400_support/urdf/irb2400.urdf", "irb2400",
                             tmp_path / "table")
    c = convention(ctrl)
    assert c.couplings == ((2, 1, 1.0),) and "J23_coupled true" in c.source
    assert c.to_controller([0, 0.5, 0.2, 0, 0, 0])[2] == pytest.approx(0.7)
    assert "joint convention: J3 = J3_urdf + 1*J2_urdf" in printed


def test_abb_launch_file_wins_over_the_table(tmp_path, packages):
    pkg = packages("abb_irb2400_support")
    (pkg / "launch/robot_interface_download_irb2400.launch").write_text(_launch("J23_coupled", "false"))
    ctrl, printed = generate(pkg / "urdf/irb2400.urdf", "irb2400", tmp_path / "launch")
    c = convention(ctrl)
    assert c.is_identity and "robot_interface_download_irb2400.launch" in c.source


def test_irb1600_stays_identity_even_where_its_launch_file_says_coupled(tmp_path, packages):
    pkg = packages("abb_irb1600_support")
    (pkg / "launch/robot_interface_download_irb1600_6_12.launch").write_text(_launch("J23_coupled", "true"))
    ctrl, printed = generate(pkg / "urdf/irb1600_6_12_macro.xacro", "irb1600", tmp_path / "irb1600")
    c = convention(ctrl)
    assert c.is_identity and "abb_experimental#155" in c.source
    assert ("joint convention from the built-in table, not "
            "abb_irb1600_support/launch/robot_interface_download_irb1600_6_12.launch") in printed


@pytest.mark.parametrize("source, name", [("motoman_gp8_support/urdf/gp8.xacro", "gp8"),
                                          ("kuka_kr6_support/urdf/kr6r900sixx_macro.xacro", "kr6")])
def test_identity_vendors_say_why(tmp_path, packages, source, name):
    ctrl, printed = generate(ROS_INDUSTRIAL / source, name, tmp_path / name)
    c = convention(ctrl)
    assert c.is_identity and ("MotoROS" in c.source or "kuka_rsi_hw_interface" in c.source)
    assert "joint convention from the vendor" in printed


def test_given_convention_and_a_bad_file(tmp_path, packages):
    given = tmp_path / "jc.yaml"
    given.write_text("joint_convention:\n  source: measured on the robot\n"
                     "  couplings: [{axis: 3, from: 2, factor: -0.5}]\n  offsets: [0, 0, 0, 0, 0, 0.1]\n")
    ctrl, printed = generate(ROS_INDUSTRIAL / "fanuc_lrmate200ic_support/urdf/lrmate200ic.xacro", "lrmate",
                             tmp_path / "lrmate", "--joint-convention", str(given))
    c = convention(ctrl)
    assert c.couplings == ((2, 1, -0.5),) and c.offsets[5] == 0.1 and c.source == "measured on the robot"
    assert f"joint convention from --joint-convention {given}" in printed
    bad = tmp_path / "bad.yaml"
    bad.write_text("couplings: [{axis: 3, from: 2}]\n")
    buf = io.StringIO()
    with contextlib.redirect_stderr(buf):
        code = _main()([str(ROS_INDUSTRIAL / "fanuc_lrmate200ic_support/urdf/lrmate200ic.xacro"), "--name", "x",
                        "--out", str(tmp_path / "x"), "--samples", SAMPLES, "--joint-convention", str(bad)])
    assert code == 1 and f"{bad}.couplings[0].factor: missing" in buf.getvalue()


def test_a_bad_launch_default_is_refused(tmp_path, packages):
    pkg = packages("fanuc_lrmate200ic_support")
    (pkg / "launch/robot_interface_streaming_lrmate200ic.launch").write_text(_launch("J23_factor", "one"))
    buf = io.StringIO()
    with contextlib.redirect_stderr(buf):
        code = _main()([str(pkg / "urdf/lrmate200ic.xacro"), "--name", "y", "--out", str(tmp_path / "y"),
                        "--samples", SAMPLES])
    assert code == 1 and "robot_interface_streaming_lrmate200ic.launch: J23_factor default 'one'" in buf.getvalue()
