"""The demo across three hosts made with Linux network namespaces (scripts/demo_hosts.sh,
docs/multihost.md): host A runs the rosmaster, the TCP bridge and the recorder, host B the
planning nodes, host C the robot nodes. Every node's URI must name its host, the traffic
must cross the hosts' interfaces, the boxes must end where the demo says, and nothing
(namespaces, links, the bridge, hosts files, processes) may be left afterwards, also after
a SIGTERM or a failure. Needs root and iproute2; skipped with the reason otherwise."""
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from test_demo import processes_with

REPO = Path(__file__).resolve().parents[1]
SCRIPT = REPO / "scripts/demo_hosts.sh"
SUBNET = "10.213.0"
EXPECTED = {"scene_server_node": "B", "kinematics_node": "B", "task_planner_node": "B",
            "control_server_node": "C", "sim_controller_node": "C", "robot_state_publisher": "C",
            "tcp_bridge_node": "A"}


@pytest.fixture(scope="module")
def netns_possible():
    if sys.platform != "linux":
        pytest.skip("network namespaces are Linux only")
    out = subprocess.run(["bash", str(SCRIPT), "--check"], capture_output=True, text=True, timeout=60)
    if out.returncode != 0:
        pytest.skip(out.stderr.strip() or out.stdout.strip() or f"demo_hosts.sh --check: {out.returncode}")


def root_links():
    """Names of this machine's own network interfaces."""
    out = subprocess.run(["ip", "-o", "link", "show"], capture_output=True, text=True, check=True).stdout
    return sorted(line.split(":")[1].strip() for line in out.splitlines() if line.strip())


def run_id(text):
    m = re.search(r"network namespaces (lfd-demo-\d+-[0-9a-f]+)-\{a,b,c\}", text)
    assert m, text
    return m.group(1)


def nodes(text):
    """node name -> (host in its URI, host letter the demo found)."""
    return {m.group(1): (m.group(2), m.group(3)) for m in
            re.finditer(r"node (\S+) at http://([^:/]+):\d+/ \(host (\S)\)", text)}


def traffic(text):
    return {m.group(1): (int(m.group(2)), int(m.group(3))) for m in
            re.finditer(r"host (\S) eth0: received (\d+) bytes, sent (\d+) bytes", text)}


def assert_gone(rid, uri):
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True, check=True).stdout
    assert rid not in listed, listed
    for h in ("a", "b", "c", "sw"):
        assert not Path(f"/run/netns/{rid}-{h}").exists()
        assert not Path(f"/etc/netns/{rid}-{h}").exists()
    if uri:
        assert not processes_with(f"ROS_MASTER_URI={uri}"), uri


def test_demo_across_three_hosts(tmp_path, netns_possible):
    """Both robots, nodes announced by address (ROS_IP): recorded and planned through the
    bridge on A with the planner on B, executed on C, boxes within 1 mm."""
    links = root_links()
    t0 = time.monotonic()
    out = subprocess.run(["bash", str(SCRIPT), "--report", str(tmp_path / "report")],
                         capture_output=True, text=True, timeout=400, env=os.environ)
    text = out.stdout + out.stderr
    assert out.returncode == 0, text[-6000:]
    assert time.monotonic() - t0 < 180, text
    found = nodes(text)
    uri = re.search(r"rosmaster on (\S+)", text).group(1)
    assert uri.startswith(f"http://{SUBNET}.1:"), uri
    for robot in ("gp8", "irb1600"):
        for exe, letter in EXPECTED.items():
            if exe == "sim_controller_node":
                continue                                 # simple_message only
            host, seen = found[f"/{robot}/{exe}"]
            assert host == f"{SUBNET}.{'ABC'.index(letter) + 1}" and seen == letter, (exe, host, seen)
    demo_node = [n for n in found if n.startswith("/lfd_demo")]
    assert demo_node and found[demo_node[0]][0] == f"{SUBNET}.1"
    assert f"bridge on {SUBNET}.1:" in text                 # a non-loopback bind through ~tcp_ip
    # the planner on B sent the trajectories, C received them and sent joint_states back
    counters = traffic(text)
    assert counters["B"][1] > 200_000 and counters["C"][0] > 200_000 and counters["C"][1] > 200_000, counters
    rows = [l for l in text.splitlines() if l.startswith("| gp8 ") or l.startswith("| irb1600 ")]
    assert len(rows) == 2, text
    for row in rows:
        error_mm, error_rad = (float(v) for v in row.split("|")[6].split("/"))
        assert error_mm < 1.0 and error_rad < 0.01, row
    assert (tmp_path / "report/gp8_summary.json").exists()
    assert "stopped every process it started" in text
    assert_gone(run_id(text), uri)
    assert root_links() == links                        # nothing added to this machine's network


def test_sigterm_while_executing_tears_down(tmp_path, netns_possible):
    """By name (ROS_HOSTNAME through the namespaces' hosts files), the MotoROS controller
    on C; SIGTERM to the script while the robot moves: the demo stops its nodes, the
    namespaces go, and the script exits 143."""
    proc = subprocess.Popen(["bash", str(SCRIPT), "--hostnames", "--robots", "gp8", "--controller",
                             "simple_message", "--report", str(tmp_path / "r")],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=os.environ)
    lines = []
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            assert line, "".join(lines)
            lines.append(line)
            if "executing" in line:
                break
        time.sleep(1.0)
        proc.send_signal(signal.SIGTERM)
        rest, _ = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = "".join(lines) + rest
    assert proc.returncode == 143, text
    found = nodes(text)
    assert found["/gp8/task_planner_node"] == ("lfd-host-b", "B"), found
    assert found["/gp8/sim_controller_node"] == ("lfd-host-c", "C"), found
    assert found["/gp8/tcp_bridge_node"] == ("lfd-host-a", "A"), found
    assert "interrupted" in text and "stopped every process it started" in text, text
    assert_gone(run_id(text), re.search(r"rosmaster on (\S+)", text).group(1))


def test_failure_tears_down(netns_possible):
    """A demo that fails at once (an unknown robot) still removes its namespaces."""
    out = subprocess.run(["bash", str(SCRIPT), "--robots", "nosuch"], capture_output=True, text=True,
                         timeout=120, env=os.environ)
    text = out.stdout + out.stderr
    assert out.returncode == 2 and "--robots: cell 'nosuch' is neither" in text, text
    assert "removed namespaces" in text
    assert_gone(run_id(text), None)
