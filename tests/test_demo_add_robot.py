"""demo.sh --add-robot (issue 27.3): the KR 6 R900 sixx's robot xacro of ../shared, its support
package on the caller's ROS_PACKAGE_PATH, added through the cell manager over the operator
bridge as a recorder would (URDF text and meshes), then the use case recorded, planned and
executed on it beside the GP8: every box where it belongs, the KUKA program written, and
nothing left running. Skipped without ../shared."""
import os
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SUPPORT = REPO.parent / "shared/ros-industrial"
KR6 = SUPPORT / "kuka_kr6_support/urdf/kr6r900sixx.xacro"
pytestmark = pytest.mark.skipif(not KR6.is_file(), reason=f"needs ../shared ({KR6} is absent)")


def test_demo_adds_a_robot_as_a_recorder_would_and_runs_the_use_case_on_it(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "ROS_MASTER_URI"}
    env["ROS_PACKAGE_PATH"] = os.pathsep.join([str(SUPPORT), env.get("ROS_PACKAGE_PATH", "")])
    report = tmp_path / "report"
    proc = subprocess.run(["bash", str(REPO / "scripts/demo.sh"), "--robots", "gp8", "--add-robot", str(KR6),
                           "--report", str(report)], capture_output=True, text=True, timeout=900, env=env)
    out = proc.stdout
    assert proc.returncode == 0, out[-4000:] + proc.stderr[-2000:]
    assert "/kr6r900sixx: sending kr6r900sixx.xacro to the cell manager over the operator bridge" in out
    assert "14 meshes" in out and "cell 'kr6r900sixx' (kuka_kr6r900sixx, analytic IK, controller kuka_rsi)" in out
    rows = {line.split("|")[1].strip(): line for line in out.splitlines() if line.startswith("| ")}
    assert {"gp8", "kr6r900sixx"} <= set(rows), out[-3000:]
    assert "/kr6r900sixx: the planning scene followed the execution" in out
    assert (report / "kr6r900sixx.src").is_file() and (report / "gp8.JBI").is_file()
    library = report / "cell_library/kr6r900sixx"
    assert (library / "cell_manager.yaml").is_file() and (library / "meshes/kuka_kr6_support").is_dir()
    assert out.rstrip().endswith("stopped every process it started")
