"""The real nodes (rosrun control_server_node and sim_controller_node, a real master) in the
cases where a real controller differs from the normal one (issue 20): a Fanuc-style J2/J3
joint convention through the streaming client, an e-stop or a stop the STATUS does not show
inside a split ABB download, RAPID's first-point tolerance, MotoROS's whole-millisecond times
and its start check, and a trajectory that replaces a moving one on MotoROS and ABB."""
import json
import os
import subprocess
import time

import numpy as np
import pytest
from polling import wait_for

from lfd_demo.processes import free_port
from lfd_robot_control.ros_industrial import message as sm
from lfd_msgs.msg import ServiceReturnCode as Code
from test_control_server import (CONTROLLER_JOINTS, JOINTS, control_server, diag_value,  # noqa: F401
                                 diagnostics_of, gp8_urdf, load_controller_config, ramp, read_record)


def sim_controller(rosrun, ns, protocol, *params):
    mp, sp, io = free_port(), free_port(), free_port()
    ctl = rosrun("lfd_robot_control", "sim_controller_node", f"__ns:={ns}", f"_protocol:={protocol}",
                 f"_motion_port:={mp}", f"_state_port:={sp}", f"_io_port:={io}", *params,
                 name=f"sim_{ns.strip('/')}")
    ctl.wait_for_service(f"{ns}/sim_controller_node/ready")
    return ctl, mp, sp


def test_fanuc_joint_convention_round_trips_through_the_streaming_client(control_server, rosrun, rospy_client,
                                                                         tmp_path):
    """fanuc_driver's J23_factor 1: the controller gets J3 - J2 and reports it; joint_states
    and the plan stay in URDF values."""
    ns = "/vc_fanuc"
    record = tmp_path / "points.jsonl"
    rospy_client.set_param(f"{ns}/controller_joint_names", CONTROLLER_JOINTS)
    rospy_client.set_param(f"{ns}/joint_convention", {
        "source": "test: fanuc_driver J23_factor 1", "couplings": [{"axis": 3, "from": 2, "factor": -1.0}]})
    _, mp, sp = sim_controller(rosrun, ns, "ros_industrial", f"_record:={record}", "_rate:=200")
    r = control_server(ns, "_backend:=simple_message", "_protocol:=ros_industrial", f"_motion_port:={mp}",
                       f"_state_port:={sp}", "_rate:=100")
    r.wait_states()
    t, pos = ramp(r.position(), 0.2, 0.6, 7)
    assert r.send(JOINTS, t, pos) == Code.SUCCESS
    assert wait_for(lambda: np.allclose(r.position()[:6], pos[-1, :6], atol=1e-5), 5.0)
    got = [json.loads(line) for line in record.read_text().splitlines()]
    sent = np.array([g["joints"][:6] for g in got if g["sequence"] >= 0])
    assert len(sent) == len(t)
    assert np.allclose(sent[:, 2], pos[:, 2] - pos[:, 1], atol=1e-6)       # J3 = J3_urdf - J2_urdf on the wire
    assert np.allclose(np.delete(sent, 2, axis=1), np.delete(pos[:, :6], 2, axis=1), atol=1e-6)


def running_split_download(control_server, ns, mp, sp):
    """The ABB control server on the simulated RAPID server at mp/sp, running a wave that
    needs 3 downloads; returns (robot, t, pos, send time) once the controller moves it."""
    r = control_server(ns, "_backend:=simple_message", "_protocol:=abb_rapid", f"_motion_port:={mp}",
                       f"_state_port:={sp}", "_rate:=100")
    r.wait_states()
    start = r.position()
    t = np.linspace(0.0, 3.0, 1500)
    pos = np.repeat(start[None, :], len(t), axis=0)
    pos[:, :6] += 0.1 * np.sin(2 * np.pi * 10 * t / 3.0)[:, None]
    t_send = time.monotonic()
    assert r.send(JOINTS, t, pos) == Code.SUCCESS
    assert r.wait_log("the robot stops 2 times at download boundaries")
    assert wait_for(lambda: r.last_status()[0] == 1, 2.0)                    # the controller moves it
    return r, t, pos, t_send


def test_abb_estop_inside_a_split_download_stops_the_rest(control_server, rosrun, rospy_client):
    """The wave needs 3 RAPID downloads; an e-stop in the first: the rest is never sent (RAPID
    would run it from wherever the robot stands), /diagnostics says why, robot_status shows
    the controller's e-stop and then its clean state."""
    from std_srvs.srv import SetBool
    ns = "/vc_abb"
    rospy_client.set_param(f"{ns}/controller_joint_names", CONTROLLER_JOINTS)
    _, mp, sp = sim_controller(rosrun, ns, "abb_rapid", "_state_period:=0.02")
    sub, diags = diagnostics_of(rospy_client, ns)
    estop = rospy_client.ServiceProxy(f"{ns}/sim_controller_node/set_estop", SetBool)
    try:
        r, t, pos, t_send = running_split_download(control_server, ns, mp, sp)
        assert estop(True).success
        assert wait_for(lambda: r.last_status()[4] == 1, 1.0)                # e_stopped, as RAPID says
        assert estop(False).success
        assert wait_for(lambda: r.last_status()[4] == 0, 1.0)
        assert wait_for(lambda: any(d.level == 2 and "emergency stop" in d.message for d in diags), 3.0)
        held = r.position()
        # nothing more moves it, not even once the whole trajectory's time is over
        assert not wait_for(lambda: not np.allclose(r.position(), held, atol=1e-6),
                            t_send + t[-1] + 0.5 - time.monotonic())
        assert not np.allclose(held[:6], pos[-1, :6], atol=1e-3)
        assert r.last_status()[2:4] == (0, 0)                                # no error at the controller
    finally:
        sub.unregister()


@pytest.mark.parametrize("cell,protocol,period", [("gp8", "motoros", "0.01"), ("irb1600", "abb_rapid", "0.02")])
def test_replacing_a_moving_trajectory(control_server, rosrun, rospy_client, cell, protocol, period):
    """A new trajectory from where joint_states showed the robot, sent while it moves: stop,
    standstill, then the new one from where the controller stopped (MotoROS used to refuse it
    3011; RAPID got its first point with a \\T of 0: a full-speed reversal)."""
    ns = f"/vc_{protocol}"
    load_controller_config(rospy_client, ns, cell)
    rospy_client.set_param(f"{ns}/controller_joint_names", CONTROLLER_JOINTS)
    _, mp, sp = sim_controller(rosrun, ns, protocol, f"_state_period:={period}")
    # ~start_tolerance 0.1 rad: the caller's stale view (0.004 rad and however long this
    # machine takes to send) stays accepted; the gap at the stop is what the controller checks
    r = control_server(ns, "_backend:=simple_message", f"_protocol:={protocol}", f"_motion_port:={mp}",
                       f"_state_port:={sp}", "_rate:=100", "_start_tolerance:=0.1")
    r.wait_states()
    if protocol == "motoros":
        out = subprocess.run(["rosservice", "call", f"{ns}/robot_enable"], capture_output=True, text=True,
                             timeout=30, env=os.environ)
        assert "success: True" in out.stdout, out.stdout + out.stderr
    t, pos = ramp(r.position(), 0.6, 3.0, 61)
    assert r.send(JOINTS, t, pos) == Code.SUCCESS
    assert wait_for(lambda: r.position()[0] > pos[0, 0] + 0.1, 3.0)
    seen = r.position()
    assert wait_for(lambda: r.position()[0] > seen[0] + 0.004, 1.0)          # the caller's view is stale
    t2, pos2 = ramp(seen, -0.2, 1.0, 21)
    assert r.send(JOINTS, t2, pos2) == Code.SUCCESS
    assert r.wait_log("starts where the robot stopped")
    assert wait_for(lambda: np.allclose(r.position()[:6], pos2[-1, :6], atol=1e-4), 4.0)


def joint_speed_limits(urdf, names):
    """The URDF's velocity limits of the named joints (what the approach speed is a fraction of)."""
    import xml.etree.ElementTree as ET
    joints = {j.get("name"): j for j in ET.fromstring(urdf).iter("joint")}
    return np.array([float(joints[n].find("limit").get("velocity")) for n in names])


def recorded(path, **match):
    return [r for r in read_record(path) if all(r.get(k) == v for k, v in match.items())]


def test_abb_first_point_through_the_nodes(control_server, rosrun, rospy_client, gp8_urdf, tmp_path):
    """RAPID skips point 1 only within 0.1 deg: 0.3 deg off, time 0, goes out with the approach
    time (0.1 x the joint's limit), not as a full-speed \\T; 0.05 deg off keeps its time 0."""
    ns = "/vc_abb_first"
    record = tmp_path / "rapid.jsonl"
    rospy_client.set_param(f"{ns}/controller_joint_names", CONTROLLER_JOINTS)
    _, mp, sp = sim_controller(rosrun, ns, "abb_rapid", "_state_period:=0.02", f"_record:={record}")
    r = control_server(ns, "_backend:=simple_message", "_protocol:=abb_rapid", f"_motion_port:={mp}",
                       f"_state_port:={sp}", "_rate:=100")
    r.wait_states()
    vmax = joint_speed_limits(gp8_urdf, CONTROLLER_JOINTS)
    for k, (off_deg, approached) in enumerate([(0.3, True), (0.05, False)]):
        here = r.position()
        t, pos = ramp(here, 0.05, 0.5, 6)
        pos[:, 0] += np.radians(off_deg)
        assert r.send(JOINTS, t, pos) == Code.SUCCESS
        assert wait_for(lambda: len(recorded(record, sequence=sm.END_TRAJECTORY)) == k + 1, 5.0)
        first = recorded(record, sequence=sm.START_TRAJECTORY_DOWNLOAD)[k]
        if approached:
            assert first["duration"] == pytest.approx(np.radians(off_deg) / (0.1 * vmax[0]), rel=1e-3)
            assert r.wait_log("approached")
        else:
            assert first["duration"] < 1e-3
        assert wait_for(lambda: np.allclose(r.position()[:6], pos[-1, :6], atol=1e-5), 5.0)


def test_motoros_times_and_start_check_through_the_nodes(control_server, rosrun, rospy_client, gp8_urdf, tmp_path):
    """Times with sub-millisecond parts go out in whole ms (MotoROS truncates them); a first
    point 0.005 rad off (beyond MotoROS's 30 pulses) is approached: the start point is where
    the robot stands, which MotoROS's start check takes, and the first point follows in the
    approach time."""
    ns = "/vc_moto_first"
    record = tmp_path / "motoros.jsonl"
    load_controller_config(rospy_client, ns, "gp8")
    rospy_client.set_param(f"{ns}/controller_joint_names", CONTROLLER_JOINTS)
    _, mp, sp = sim_controller(rosrun, ns, "motoros", "_state_period:=0.01", f"_record:={record}")
    r = control_server(ns, "_backend:=simple_message", "_protocol:=motoros", f"_motion_port:={mp}",
                       f"_state_port:={sp}", "_rate:=100")
    r.wait_states()
    out = subprocess.run(["rosservice", "call", f"{ns}/robot_enable"], capture_output=True, text=True,
                         timeout=30, env=os.environ)
    assert "success: True" in out.stdout, out.stdout + out.stderr
    points = lambda: recorded(record, msg_type=14)                             # noqa: E731 JOINT_TRAJ_PT_FULL
    t, pos = ramp(r.position(), 0.05, 0.3, 7)
    t = t + np.array([0, 0.00037, -0.00041, 0.00049, 0.0002, -0.0003, 0.0])
    assert r.send(JOINTS, t, pos) == Code.SUCCESS
    assert wait_for(lambda: len([p for p in points() if p["reply"] == [0, 0]]) == 7, 5.0)
    sent = [p["time"] for p in points() if p["reply"] == [0, 0]]
    assert np.allclose(sent, np.round(t, 3), atol=1e-6)
    assert wait_for(lambda: np.allclose(r.position()[:6], pos[-1, :6], atol=1e-5), 5.0)
    assert wait_for(lambda: r.last_status()[0] == 0, 2.0)
    here = r.position()
    n = len(points())
    t, pos = ramp(here, 0.1, 0.5, 6)
    pos[:, 0] += 0.005
    assert r.send(JOINTS, t, pos) == Code.SUCCESS
    assert r.wait_log("approached")
    assert wait_for(lambda: np.allclose(r.position()[:6], pos[-1, :6], atol=1e-5), 5.0)
    new = [p for p in points()[n:] if p["reply"] == [0, 0]]
    assert new[0]["sequence"] == 0 and new[0]["time"] == 0.0
    assert np.allclose(new[0]["positions"][:6], here[:6], atol=1e-6)            # the start check took it
    assert np.allclose(new[1]["positions"][:6], pos[0, :6], atol=1e-6)
    approach = 0.005 / (0.1 * joint_speed_limits(gp8_urdf, CONTROLLER_JOINTS)[0])
    assert new[1]["time"] == pytest.approx(approach, abs=1e-3) and new[1]["time"] >= 0.002     # not "at once"
    assert all(p["reply"] == [0, 0] or p["reply"][0] == 1 for p in points()[n:])   # only BUSY re-sends


def test_abb_stop_the_status_does_not_show_inside_a_split_download(control_server, rosrun, rospy_client, tmp_path):
    """The robot stops mid-part with a clean STATUS (the path cleared): the next download is
    not sent, because the part did not reach its end; the service had answered SUCCESS, so
    /diagnostics says why."""
    from std_srvs.srv import Trigger
    ns = "/vc_abb_hidden"
    record = tmp_path / "rapid.jsonl"
    rospy_client.set_param(f"{ns}/controller_joint_names", CONTROLLER_JOINTS)
    _, mp, sp = sim_controller(rosrun, ns, "abb_rapid", "_state_period:=0.02", f"_record:={record}")
    sub, diags = diagnostics_of(rospy_client, ns)
    stop = rospy_client.ServiceProxy(f"{ns}/sim_controller_node/stop_unreported", Trigger)
    try:
        r, t, pos, _ = running_split_download(control_server, ns, mp, sp)
        assert stop().success
        assert wait_for(lambda: any(d.level == 2 and "download 1 of 3 did not reach its end" in d.message
                                    for d in diags), 8.0)
        assert len(recorded(record, sequence=sm.END_TRAJECTORY)) == 1                               # one END: one download
        assert len(recorded(record, sequence=sm.START_TRAJECTORY_DOWNLOAD)) == 1
        assert r.last_status()[2:5] == (0, 0, 0)                                     # the controller says nothing
        assert not np.allclose(r.position()[:6], pos[-1, :6], atol=1e-3)
    finally:
        sub.unregister()
