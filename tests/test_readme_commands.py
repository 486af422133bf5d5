"""The parameter commands the READMEs and docs tell a user to type (`rosparam set`,
`rosparam load`, with their `xacro` step) run as written against a real master, and the
robot description they set is the cell's URDF."""
import os
import re
import subprocess
from pathlib import Path

import pytest

from lfd_task_planner.description.model import RobotModel, expand_xacro

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted(REPO.glob("src/*/README.md")), REPO / "robots/README.md",
        *sorted(REPO.glob("docs/*.md"))]


def param_commands():
    """(file, line number, command) for every rosparam line inside a ```bash block."""
    found = []
    for path in DOCS:
        if not path.exists():
            continue
        in_bash = False
        for no, line in enumerate(path.read_text().splitlines(), 1):
            if line.startswith("```"):
                in_bash = line.strip() in ("```bash", "```sh")
                continue
            cmd = line.split("  #")[0].strip()
            if in_bash and re.match(r"^(xacro \S+ > \S+ && )?rosparam (set|load) ", cmd):
                found.append((path.relative_to(REPO).as_posix(), no, cmd))
    return found


COMMANDS = param_commands()


def test_the_docs_have_such_commands():
    assert any("robot_description" in c for _, _, c in COMMANDS)


@pytest.mark.parametrize("where,no,cmd", COMMANDS, ids=[f"{w}:{n}" for w, n, _ in COMMANDS])
def test_a_documented_rosparam_command_works(ros_master, rospy_client, where, no, cmd):
    out = subprocess.run(["bash", "-c", f"source scripts/env.sh >/dev/null && {cmd}"], cwd=REPO, env=os.environ,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, f"{where}:{no}: {cmd}\n{out.stdout}{out.stderr}"
    m = re.search(r"(\S+/robot_description)\s*$", cmd) or re.search(r"rosparam set (\S+/robot_description) ", cmd)
    if m:
        cell = re.search(r"robots/(\w+)/urdf/(\w+)\.xacro", cmd)
        got = RobotModel.from_xml(rospy_client.get_param(m.group(1)))
        want = RobotModel.from_xml(expand_xacro(REPO / cell.group(0)))
        assert got.joint_names == want.joint_names and got.name == want.name


@pytest.mark.parametrize("cell", ["gp8", "irb1600"])
def test_the_cells_can_be_set_from_a_shell_substitution(ros_master, rospy_client, cell):
    """`rosparam set NAME "$(xacro ...)"` parses its value as YAML: the cell descriptions hold
    nothing YAML would take for a mapping (the ': ' a comment once had)."""
    cmd = f'rosparam set /readme_{cell}/robot_description "$(xacro robots/{cell}/urdf/{cell}_cell.xacro)"'
    out = subprocess.run(["bash", "-c", f"source scripts/env.sh >/dev/null && {cmd}"], cwd=REPO, env=os.environ,
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stdout + out.stderr
    got = RobotModel.from_xml(rospy_client.get_param(f"/readme_{cell}/robot_description"))
    assert got.joint_names == RobotModel.from_xml(expand_xacro(REPO / f"robots/{cell}/urdf/{cell}_cell.xacro")).joint_names
