"""The multi-host demo's --robots takes what the local demo takes (issue 23.4): a generated
cell by name on ROS_PACKAGE_PATH (the package NAME_cell), a folder or a package:// URI, each
planned from its SRDF's chain, through the one function both demos resolve --robots with
(lfd_demo.demo.cells_from); before, lfd_demo.multihost refused every name but gp8 and
irb1600. The cell is made here with generate_cell from the GP8 arm of robots/ (no ../shared).
The run across network namespaces needs root and iproute2 and is skipped with the reason
otherwise, as in test_multihost.py; the resolution runs everywhere."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from lfd_demo import demo
from lfd_task_planner.description import srdf
from lfd_task_planner.description.cell import CellError
from test_multihost import SUBNET, assert_gone, netns_possible, nodes, run_id  # noqa: F401 (fixture)

REPO = Path(__file__).resolve().parents[1]
NAME = "mhgp8"


@pytest.fixture(scope="module")
def cell(tmp_path_factory):
    """A generated cell outside robots/: DIR/mhgp8_cell, the package mhgp8_cell once DIR is on
    ROS_PACKAGE_PATH. (folder, environment with DIR on ROS_PACKAGE_PATH)."""
    root = tmp_path_factory.mktemp("cells")
    folder = root / f"{NAME}_cell"
    made = subprocess.run(["rosrun", "lfd_task_planner", "generate_cell", str(REPO / "robots/gp8/urdf/gp8_macro.xacro"),
                           "--name", NAME, "--out", str(folder), "--samples", "2000"],
                          capture_output=True, text=True, timeout=300)
    assert made.returncode == 0, made.stdout + made.stderr
    env = dict(os.environ)
    env["ROS_PACKAGE_PATH"] = os.pathsep.join([str(root), env.get("ROS_PACKAGE_PATH", "")])
    return folder, env


def test_cells_from_resolves_a_generated_cell_as_the_local_demo(cell, monkeypatch):
    folder, env = cell
    monkeypatch.setenv("ROS_PACKAGE_PATH", env["ROS_PACKAGE_PATH"])
    assert demo.cells_from(f"gp8,{NAME}") == ["gp8", NAME]
    for ref in (str(folder), f"package://{NAME}_cell", NAME):
        assert demo.cells_from(ref) == [NAME]
        # what the demo's Cell loads and plans with: the generated cell's files
        assert demo._generated_paths(NAME) == (folder / f"urdf/{NAME}_cell.xacro", folder / f"config/{NAME}.srdf",
                                               folder / "config/grasp_data.yaml")
    planner = demo._generated_planner(NAME)
    chain = next(g for g in srdf.parse((folder / f"config/{NAME}.srdf").read_text()).groups
                 if g.name == "manipulator").chains[0]
    assert (planner.arm.base, planner.arm.tip) == tuple(chain)
    with pytest.raises(CellError, match="given twice"):
        demo.cells_from(f"{NAME},{folder}")
    with pytest.raises(CellError, match="ROS_PACKAGE_PATH"):
        demo.cells_from("nosuch")


def _multihost(robots, env, a_ip="127.0.0.1"):
    hosts = ["--host", f"A::{a_ip}", "--host", "B::127.0.0.2", "--host", "C::127.0.0.3"]
    return subprocess.run([sys.executable, "-m", "lfd_demo.multihost", *hosts, "--robots", robots, "--report",
                           "/nonexistent"], capture_output=True, text=True, timeout=120, env=env)


def test_multihost_command_takes_and_refuses_what_the_local_demo_does(cell):
    folder, env = cell
    # a generated cell by name: accepted; the run then stops at the next check (host A's address
    # 192.0.2.1, TEST-NET-1, is not this machine's), before any node starts
    for ref in (NAME, str(folder)):
        out = _multihost(ref, env, a_ip="192.0.2.1")
        assert out.returncode == 1, out.stdout + out.stderr
        assert "FAILED: host A's address 192.0.2.1 is not on this machine" in out.stdout + out.stderr
        assert "--robots" not in out.stderr
    # an unknown cell: the local demo's one-line refusal, word for word
    refused = _multihost("nosuch", env)
    local = subprocess.run([sys.executable, "-m", "lfd_demo.demo", "--robots", "nosuch"], capture_output=True,
                           text=True, timeout=120, env=env)
    assert refused.returncode == local.returncode == 2
    why = refused.stderr.strip().splitlines()[-1].split(" error: ", 1)[1]
    assert why.startswith("--robots: cell 'nosuch' is neither a folder") and "ROS_PACKAGE_PATH" in why, why
    assert why == local.stderr.strip().splitlines()[-1].split(" error: ", 1)[1]


def test_demo_hosts_runs_a_generated_cell_by_name(cell, tmp_path, netns_possible):  # noqa: F811
    """demo.sh --hosts netns --robots mhgp8, the cell found on the caller's ROS_PACKAGE_PATH
    (demo_hosts.sh keeps it past env.sh, as demo.sh does): planned on B, executed on C, every
    box within 1 mm, the program in its vendor's format, nothing left behind."""
    _, env = cell
    out = subprocess.run(["bash", str(REPO / "scripts/demo.sh"), "--hosts", "netns", "--robots", NAME,
                          "--report", str(tmp_path / "report")], capture_output=True, text=True, timeout=400, env=env)
    text = out.stdout + out.stderr
    assert out.returncode == 0, text[-6000:]
    found = nodes(text)
    for exe, letter in (("task_planner_node", "B"), ("kinematics_node", "B"), ("control_server_node", "C"),
                        ("tcp_bridge_node", "A")):
        host, seen = found[f"/{NAME}/{exe}"]
        assert host == f"{SUBNET}.{'ABC'.index(letter) + 1}" and seen == letter, (exe, host, seen)
    rows = [l for l in text.splitlines() if l.startswith(f"| {NAME} ")]
    assert len(rows) == 1, text
    error_mm, error_rad = (float(v) for v in rows[0].split("|")[6].split("/"))
    assert error_mm < 1.0 and error_rad < 0.01, rows[0]
    assert (tmp_path / f"report/{NAME}_summary.json").is_file()
    assert (tmp_path / f"report/{NAME}.JBI").is_file()          # the generated GP8 cell's vendor: INFORM
    assert_gone(run_id(text), None)
