"""The README's demo: from the recorded demonstration to both robots executing it, headless,
with its summary table and report folder, and nothing left running afterwards; on the
simulated robots, and through each cell's vendor protocol (MotoROS, ABB RAPID server) to
the simulated controllers."""
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

REPO = Path(__file__).resolve().parents[1]


@pytest.mark.parametrize("controller", ["simulated", "simple_message"])
def test_demo_end_to_end(tmp_path, controller):
    report = tmp_path / "report"
    out = subprocess.run([sys.executable, "-m", "lfd_demo.demo", "--report", str(report),
                          "--controller", controller], capture_output=True, text=True, timeout=600, env=os.environ)
    assert out.returncode == 0, out.stdout[-4000:] + out.stderr[-4000:]
    if controller == "simple_message":
        assert "/gp8: motoros, /irb1600: abb_rapid" in out.stdout, out.stdout
        assert "motoros to the simulated motoros controller" in out.stdout
    rows = {l.split("|")[1].strip(): l for l in out.stdout.splitlines()
            if l.startswith("| gp8 ") or l.startswith("| irb1600 ")}
    assert set(rows) == {"gp8", "irb1600"}, out.stdout
    for robot, row in rows.items():
        cols = [c.strip() for c in row.split("|")[1:-1]]
        planning, duration, points, clearance = float(cols[1]), float(cols[2]), int(cols[3]), float(cols[4])
        error_mm, error_rad = (float(v) for v in cols[5].split("/"))
        assert 0 < planning < 30 and duration > 1 and points > 10, row
        assert clearance > 0.0, row
        assert error_mm < 1.0 and error_rad < 0.01, row            # from the executed joint states
    assert "stopped every process it started" in out.stdout
    for robot in ("gp8", "irb1600"):
        for name in ("final.png", "stack.png", "settled.png", "joints.png", "planned_trajectory.yaml",
                     "executed_joint_states.yaml", "summary.json"):
            assert (report / f"{robot}_{name}").stat().st_size > 1000 or name == "summary.json", name
        # the physics line: the plan played in MuJoCo, the stack stands
        summary = __import__("json").loads((report / f"{robot}_summary.json").read_text())
        assert summary["physics"]["stands"] is True, summary["physics"]
        assert all(o["error_m"] < 0.002 for o in summary["physics"]["objects"].values()), summary["physics"]
        assert f"/{robot}: physics: 4 placed objects stand" in out.stdout
        executed = yaml.safe_load((report / f"{robot}_executed_joint_states.yaml").read_text())
        assert len(executed["points"]) > 100
        # the cell's joint_limits.yaml is in effect (loaded into robot_description_planning):
        # the arm accelerates beyond the 4 rad/s^2 a planner without it assumes, within the file
        planned = yaml.safe_load((report / f"{robot}_planned_trajectory.yaml").read_text())
        limits = yaml.safe_load((REPO / f"robots/{robot}/config/joint_limits.yaml").read_text())["joint_limits"]
        t = np.array([p["time_from_start"] for p in planned["points"]])
        v = np.array([p["velocities"] for p in planned["points"]])
        acc = np.abs(np.diff(v, axis=0) / np.diff(t)[:, None]).max(axis=0)
        arm = [i for i, n in enumerate(planned["joint_names"]) if n in limits]
        assert max(acc[i] for i in arm) > 4.5, acc
        for i in arm:
            assert acc[i] <= 1.05 * limits[planned["joint_names"][i]]["max_acceleration"], (planned["joint_names"][i], acc)
    # the native programs, checked before they were written (a syntax and target check of
    # each format is in test_export_program.py)
    jbi = (report / "gp8.JBI").read_text()
    assert jbi.startswith("/JOB") and "//NAME GP8" in jbi and "DOUT OT#(1)" in jbi
    mod = (report / "irb1600.mod").read_text()
    assert "MODULE irb1600" in mod and mod.count("MoveAbsJ") >= 10 and "SetDO" in mod
    task = yaml.safe_load((report / "task.mtdf.yaml").read_text())
    assert [k["type"] for k in task["keyframes"]] == ["pick", "place"] * 4
    # every process is gone: none runs with the demo's master in its environment
    uri = next(l.split("rosmaster on ")[1].strip() for l in out.stdout.splitlines() if "rosmaster on " in l)
    assert not processes_with(f"ROS_MASTER_URI={uri}"), uri


def processes_with(entry):
    found = []
    for proc in os.listdir("/proc"):
        if proc.isdigit():
            try:
                with open(f"/proc/{proc}/environ", "rb") as f:
                    if entry.encode() in f.read().split(b"\0"):
                        found.append(int(proc))
            except OSError:
                continue
    return found


def test_demo_ctrl_c_stops_everything(tmp_path):
    """Ctrl-C while the robots move: the demo exits with 130 and leaves no process behind."""
    import signal
    import time
    proc = subprocess.Popen([sys.executable, "-m", "lfd_demo.demo", "--robots", "gp8", "--report",
                             str(tmp_path / "r")], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                            text=True, env=os.environ)
    lines, uri = [], None
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        assert line, "".join(lines)
        lines.append(line)
        if "rosmaster on " in line:
            uri = line.split("rosmaster on ")[1].strip()
        if "executing" in line:
            break
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    rest, _ = proc.communicate(timeout=60)
    assert proc.returncode == 130, "".join(lines) + rest
    assert "stopped every process it started" in rest
    assert uri and not processes_with(f"ROS_MASTER_URI={uri}")
