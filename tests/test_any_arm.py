"""Issue 23, any arm for real: cells made with generate_cell for the five arms of
../shared/ros-industrial with a tip other than tool0 (the flange, link_6, link_6_t), found
by name on ROS_PACKAGE_PATH, then exported (only the vendor's format unless --any-vendor),
compared (the placement written back as a scene file) and planned through the real nodes
(plan_mtdf taking the task origin from the scene server's scene file). Each refusal met on
the way names the fix that works: the test follows it and the command then succeeds. The
KR 6 cell runs the use case through kuka_rsi against the simulated KRC4 (demo.sh).

Skipped without ../shared. Real commands (rosrun, a real master), no mocks."""
import os
import re
import shlex
import subprocess
from pathlib import Path

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]
SHARED_RI = REPO.parent / "shared" / "ros-industrial"
pytestmark = pytest.mark.skipif(not SHARED_RI.is_dir(), reason="../shared is absent")
TASK = REPO / "tests/data/usecase_task.mtdf.yaml"
SCENE = REPO / "src/lfd_scene_sync/scenes/usecase_workcell.yaml"

# cell name: (support file, the non-tool0 tip, the program format of its vendor)
ARMS = {
    "agp8": ("motoman_gp8_support/urdf/gp8.xacro", "link_6_t", ".JBI"),
    "airb1600": ("abb_irb1600_support/urdf/irb1600_6_12_macro.xacro", "flange", ".mod"),
    "airb2400": ("abb_irb2400_support/urdf/irb2400.urdf", "link_6", ".mod"),
    "akr6": ("kuka_kr6_support/urdf/kr6r900sixx_macro.xacro", "flange", ".src"),
    "alrmate": ("fanuc_lrmate200ic_support/urdf/lrmate200ic.xacro", "flange", ".ls"),
}
# the GP8's support package has no tool-plate frame but tool0: link_6_t is its wrist centre,
# 80 mm inside the plate, so the gripper mounted there hits what it grasps (the planner says so)
INSIDE_THE_WRIST = {"agp8"}
PLANS = [n for n in ARMS if n not in INSIDE_THE_WRIST]


def run(cmd, env, timeout=600):
    return subprocess.run([str(c) for c in cmd], capture_output=True, text=True, timeout=timeout, env=env)


def one_line(proc, prefix):
    lines = proc.stderr.strip().splitlines()
    assert proc.returncode != 0 and len(lines) == 1 and lines[0].startswith(prefix), (proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    return lines[0]


@pytest.fixture(scope="module")
def env(tmp_path_factory):
    """The environment of every command: the generated cells' folder and ../shared on
    ROS_PACKAGE_PATH, no master unless a test starts one."""
    root = tmp_path_factory.mktemp("cells")
    e = {k: v for k, v in os.environ.items() if k != "ROS_MASTER_URI"}
    e["ROS_PACKAGE_PATH"] = os.pathsep.join([str(root), str(SHARED_RI), e.get("ROS_PACKAGE_PATH", "")])
    e["LFD_TEST_CELLS"] = str(root)
    return e


@pytest.fixture(scope="module")
def cells(env):
    """Each arm's cell with its non-tool0 tip: the first try without --gripper-rpy is refused
    naming the --gripper-rpy that turns the gripper onto the tool axis; with it, the cell is
    made. name -> cell folder."""
    root = Path(env["LFD_TEST_CELLS"])
    out = {}
    for name, (source, tip, _) in ARMS.items():
        base = ["rosrun", "lfd_task_planner", "generate_cell", SHARED_RI / source, "--name", name,
                "--out", root / name, "--tip", tip, "--samples", "50000"]
        line = one_line(run(base, env), "generate_cell: ")
        fix = re.search(r"give (--gripper-rpy [-0-9.]+ [-0-9.]+ [-0-9.]+)", line)
        assert fix, line
        made = run(base + shlex.split(fix.group(1)), env)
        assert made.returncode == 0, made.stderr
        assert (root / name / "config/export.yaml").is_file()
        out[name] = root / name
    return out


def test_cells_mount_on_the_tip_and_carry_their_vendors_settings(cells):
    for name, folder in cells.items():
        srdf = (folder / f"config/{name}.srdf").read_text()
        assert f'tip_link="{ARMS[name][1]}"' in srdf, name
        export = yaml.safe_load((folder / "config/export.yaml").read_text())
        assert {"gripper", "tool"} <= set(export["examples"]), name       # marked as examples
        controller = yaml.safe_load((folder / "config/controller.yaml").read_text())
        if name == "akr6":
            assert controller["controller_protocol"] == "kuka_rsi"
            assert controller["rsi"]["listen_port"] == 49152 and controller["controller_vendor"] == "KUKA"


@pytest.mark.parametrize("name", list(ARMS))
def test_export_follows_the_tip_and_writes_the_vendors_format(cells, env, name, tmp_path):
    """By name (found on ROS_PACKAGE_PATH), --format all: only the vendor's format."""
    out = tmp_path / "programs"
    proc = run(["rosrun", "lfd_task_planner", "export_program", "--cell", name, "--task", TASK, "--out", out], env)
    if name in INSIDE_THE_WRIST:          # the input cannot be used, and the one line says why
        line = one_line(proc, "export_program: planning failed: ")
        assert "collision" in line or "reach" in line, line
        return
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr
    written = {p.suffix for p in out.iterdir()}
    expected = {ARMS[name][2]} | ({".dat"} if ARMS[name][2] == ".src" else set())
    assert written == expected, (written, proc.stdout)
    assert "are examples" in proc.stderr                  # the example outputs and tool load are flagged


def test_a_format_of_another_vendor_needs_the_flag(cells, env, tmp_path):
    """KUKA: --format rapid is refused naming --format krl and --any-vendor; both work."""
    plan = ["rosrun", "lfd_task_planner", "export_program", "--cell", "akr6", "--task", TASK]
    line = one_line(run(plan + ["--format", "rapid", "--out", tmp_path / "a"], env), "export_program: ")
    assert "KUKA" in line and "--format krl" in line and "--any-vendor" in line
    ok = run(plan + ["--format", "krl", "--out", tmp_path / "b"], env)
    assert ok.returncode == 0, ok.stderr
    assert {p.suffix for p in (tmp_path / "b").iterdir()} == {".src", ".dat"}
    ok = run(plan + ["--format", "rapid", "--any-vendor", "--out", tmp_path / "c"], env)
    assert ok.returncode == 0, ok.stderr
    assert {p.suffix for p in (tmp_path / "c").iterdir()} == {".mod"}


def test_compare_plans_every_cell_and_writes_the_placement(cells, env, tmp_path):
    scene = tmp_path / "placed.yaml"
    proc = run(["rosrun", "lfd_demo", "compare_robots", "--cells", *PLANS, "--task", TASK, "--scene", SCENE,
                "--write-scene", scene, "--report", tmp_path / "report"], env, timeout=1800)
    assert proc.returncode == 0, proc.stderr
    rows = yaml.safe_load((tmp_path / "report/compare.yaml").read_text())
    assert [r["robot"] for r in rows] == PLANS
    assert all(r["ok"] for r in rows), [(r["robot"], r["cause"]) for r in rows]
    base = yaml.safe_load(SCENE.read_text())["task_origin"]["position"]
    for r in rows:
        written = scene.with_name(f"placed_{r['robot']}.yaml")
        data = yaml.safe_load(written.read_text())
        dx, dy, _ = r["placement"]
        assert np.allclose(data["task_origin"]["position"], [base[0] + dx, base[1] + dy, base[2]], atol=1e-6)
        assert r["reach"] and r["reach"] > 0.5                # the arm's own reach, m


def test_plan_mtdf_takes_the_scene_servers_task_origin(cells, env, ros_master, rospy_client, rosrun, monkeypatch):
    """The real nodes for the KR 6 cell: scene server with the workcell, task planner; plan_mtdf
    without --origin plans at the scene's task origin and says where it came from."""
    from lfd_task_planner.description.cell import CellFiles
    monkeypatch.setenv("ROS_PACKAGE_PATH", env["ROS_PACKAGE_PATH"])
    files = CellFiles(cells["akr6"], "akr6")
    for key, value in files.parameters().items():
        rospy_client.set_param(f"/akr6/{key}", value)
    node_env = dict(env, **ros_master.env())
    scene = rosrun("lfd_scene_sync", "scene_server_node", "__ns:=/akr6", f"_scene_file:={SCENE}", env=node_env)
    planner = rosrun("lfd_task_planner", "task_planner_node", "__ns:=/akr6", f"_grasp_data:={files.grasp_data}",
                     env=node_env)
    scene.wait_for_service("/akr6/get_planning_scene", timeout=120)       # its ~scene_file is known then
    planner.wait_for_service("/akr6/compute_motion_plan_from_task", timeout=180)
    proc = run(["rosrun", "lfd_task_planner", "plan_mtdf", TASK, "--ns", "/akr6", "--time", "30"], node_env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    assert "task origin 0.309 0.534 -0.001 0 0 0 1 (the task_origin of" in proc.stdout
    assert "error_code: 1" in proc.stdout


def test_refusals_name_the_fix_that_works(env, tmp_path, monkeypatch):
    """Each message, then its fix: the command succeeds (or the message says why the input
    cannot be used at all)."""
    gen = ["rosrun", "lfd_task_planner", "generate_cell"]
    kr6 = SHARED_RI / "kuka_kr6_support/urdf/kr6r900sixx_macro.xacro"
    # a tip with the arm still moving below it: the end of the arm
    line = one_line(run(gen + [kr6, "--name", "k4", "--out", tmp_path / "k4", "--tip", "link_4",
                               "--samples", "2000"], env), "generate_cell: ")
    assert "not the end of the arm" in line and "--gripper none" not in line
    fix = re.search(r"give (--tip \S+)", line).group(1)
    assert run(gen + [kr6, "--name", "k4", "--out", tmp_path / "k4", *shlex.split(fix), "--samples", "2000"],
               env).returncode == 0
    # no tool0 (as the MH5): the link the chain ends at, and the rotation it needs
    from lfd_task_planner.description.model import expand_xacro
    monkeypatch.setenv("ROS_PACKAGE_PATH", env["ROS_PACKAGE_PATH"])
    urdf = expand_xacro(SHARED_RI / "kuka_kr6_support/urdf/kr6r900sixx.xacro")
    urdf = re.sub(r'<link name="tool0"\s*/>|<link name="tool0">.*?</link>', "", urdf, flags=re.S)
    urdf = re.sub(r'<joint name="flange-tool0".*?</joint>', "", urdf, flags=re.S)
    bare = tmp_path / "kr6_without_tool0.urdf"
    bare.write_text(urdf)
    args = [bare, "--name", "nt", "--out", tmp_path / "nt", "--samples", "2000"]
    line = one_line(run(gen + args, env), "generate_cell: ")
    assert "has no link 'tool0'" in line
    fix = re.search(r"give (--tip .*)$", line).group(1)
    made = run(gen + args + shlex.split(fix), env)
    assert made.returncode == 0, made.stderr
    exported = run(["rosrun", "lfd_task_planner", "export_program", "--cell", tmp_path / "nt", "--task", TASK,
                    "--out", tmp_path / "nt_programs"], env)
    assert exported.returncode == 0, exported.stderr            # was: a traceback, unknown link 'tool0'
    assert "flange_link: flange" in (tmp_path / "nt/config/export.yaml").read_text()
    # a start that cannot keep the clearance: the --clearance that works
    args = [kr6, "--name", "cl", "--out", tmp_path / "cl", "--samples", "2000", "--clearance", "0.45"]
    line = one_line(run(gen + args, env), "generate_cell: ")
    fix = re.search(r"give (--clearance [0-9.]+)", line).group(1)
    assert run(gen + args + shlex.split(fix), env).returncode == 0
    # a wheeled cart: not an arm, and why
    cart = tmp_path / "cart.urdf"
    wheels = "".join(f'<link name="wheel_{i}"/><joint name="wheel_{i}_joint" type="continuous"><parent link="base_link"/>'
                     f'<child link="wheel_{i}"/><origin xyz="{x} {y} 0.1"/><axis xyz="0 1 0"/></joint>'
                     for i, (x, y) in enumerate([(0.2, 0.2), (0.2, -0.2), (-0.2, 0.2), (-0.2, -0.2)]))
    cart.write_text(f'<robot name="cart"><link name="base_link"/>{wheels}</robot>')
    line = one_line(run(gen + [cart, "--name", "cart", "--out", tmp_path / "cart"], env), "generate_cell: ")
    assert "is not an arm" in line and "tool0" not in line
    # a cell name that is nowhere: where it was looked for and how to add it
    line = one_line(run(["rosrun", "lfd_task_planner", "export_program", "--cell", "nosuchcell", "--task", TASK],
                        env), "export_program: ")
    assert "ROS_PACKAGE_PATH" in line and "Traceback" not in line


def test_compare_budget_message_is_whole_and_names_the_option(env, tmp_path):
    cmd = ["rosrun", "lfd_demo", "compare_robots", "--cells", "gp8", "--task", TASK, "--scene", SCENE, "--no-search"]
    proc = run(cmd + ["--budget", "0.01"], env)
    assert proc.returncode == 1
    line = next(l for l in proc.stdout.splitlines() if l.startswith("[compare] gp8: fails"))
    assert "planning budget" in line and line.endswith(")") and "--budget" in line
    fix = re.search(r"e\.g\. (--budget \S+?)\)", line).group(1)
    assert run(cmd + shlex.split(fix), env).returncode == 0


def test_demo_runs_the_kr6_cell_through_kuka_rsi(cells, env, tmp_path):
    """demo.sh --robots akr6 --controller simple_message: the generated KR 6 R900 sixx cell
    (its controller.yaml names kuka_rsi), the control server's RSI back-end against the
    simulated KRC4, every box where it belongs."""
    proc = run(["bash", REPO / "scripts/demo.sh", "--robots", "akr6", "--controller", "simple_message",
                "--report", tmp_path / "report"], env, timeout=1200)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert "kuka_rsi from the simulated KRC4" in proc.stdout
    assert (tmp_path / "report/akr6.src").is_file()
