"""The real control_server_node (rosrun, real master) driven over rospy and once over
rosservice: topics and services, bad trajectories rejected with a logged reason and the
robot untouched, execution to the last point, stop_motion, pre-emption, 100,000 points,
the planner's use case on the simulated back-end, and the simple_message back-end end to
end against the simulated controller (rosrun node and plain Python entry point),
including the controller being killed mid-trajectory and restarted."""
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from pathlib import Path

import numpy as np
import pytest
from polling import wait_for
import yaml

from lfd_demo.processes import free_port
from lfd_task_planner.description.model import expand_xacro

REPO = Path(__file__).resolve().parents[1]
CONTROLLER_JOINTS = yaml.safe_load((REPO / "robots/gp8/config/joint_names.yaml").read_text())["controller_joint_names"]
JOINTS = CONTROLLER_JOINTS + ["joint_left_finger", "joint_right_finger"]


@pytest.fixture(scope="module")
def gp8_urdf():
    return expand_xacro(REPO / "robots/gp8/urdf/gp8_cell.xacro")




class Robot:
    """rospy client of one control server: proxies, and what its topics delivered."""

    def __init__(self, rospy, ns, node):
        from lfd_msgs.msg import FollowJointTrajectoryFeedback, RobotStatus
        from lfd_msgs.srv import CmdJointTrajectory, GetRobotInfo, StopMotion
        from rosgraph_msgs.msg import Log
        from sensor_msgs.msg import JointState

        self.rospy, self.ns, self.node = rospy, ns, node
        self.cmd = rospy.ServiceProxy(f"{ns}/joint_path_command", CmdJointTrajectory, persistent=True)
        self.stop = rospy.ServiceProxy(f"{ns}/stop_motion", StopMotion)
        self.info = rospy.ServiceProxy(f"{ns}/get_robot_info", GetRobotInfo)
        self.states = deque(maxlen=200_000)            # (receive time, JointState)
        self.status = deque(maxlen=10_000)
        self.feedback = deque(maxlen=100)
        self.logs = deque(maxlen=1000)
        self.subs = [
            rospy.Subscriber(f"{ns}/joint_states", JointState, lambda m: self.states.append((time.monotonic(), m)),
                             tcp_nodelay=True),
            rospy.Subscriber(f"{ns}/robot_status", RobotStatus, self.status.append),
            rospy.Subscriber(f"{ns}/feedback_states", FollowJointTrajectoryFeedback, self.feedback.append),
            rospy.Subscriber("/rosout", Log, lambda m: self.logs.append(m) if m.name.startswith(ns + "/") else None),
        ]

    def close(self):
        for s in self.subs:
            s.unregister()
        self.cmd.close()

    def wait_states(self, timeout=10.0):
        assert wait_for(lambda: len(self.states) > 2 and self.status, timeout), self.node.log_text()

    def position(self):
        msg = self.states[-1][1]
        return np.array([dict(zip(msg.name, msg.position))[n] for n in JOINTS])

    def last_status(self):
        s = self.status[-1]
        return (s.in_motion.val, s.motion_possible.val, s.in_error.val, s.error_code, s.e_stopped.val,
                s.drives_powered.val, s.mode.val)

    def wait_log(self, text, timeout=3.0):
        return wait_for(lambda: any(text in m.msg for m in self.logs), timeout)

    def send(self, names, times, positions, velocities=None):
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
        traj = JointTrajectory(joint_names=list(names))
        for i, t in enumerate(times):
            p = JointTrajectoryPoint(positions=list(positions[i]),
                                     velocities=[] if velocities is None else list(velocities[i]))
            p.time_from_start = self.rospy.Duration.from_sec(float(t))
            traj.points.append(p)
        return self.cmd(traj).code.val

    def since(self, t0):
        return [(t, m) for t, m in list(self.states) if t >= t0]


@pytest.fixture
def control_server(rosrun, rospy_client, gp8_urdf):
    started = []

    def start(ns, *params, controller_joints=True, name=None):
        rospy_client.set_param(f"{ns}/robot_description", gp8_urdf)
        if controller_joints:
            rospy_client.set_param(f"{ns}/controller_joint_names", CONTROLLER_JOINTS)
        node = rosrun("lfd_robot_control", "control_server_node", f"__ns:={ns}", *params,
                      name=name or f"control_{ns.strip('/')}")
        node.wait_for_service(f"{ns}/get_robot_info", timeout=60)
        robot = Robot(rospy_client, ns, node)
        started.append(robot)
        return robot

    yield start
    for r in started:
        r.close()


def ramp(start, delta, seconds, n, joints=slice(0, 6)):
    t = np.linspace(0.0, seconds, n)
    pos = np.repeat(np.asarray(start, float)[None, :], n, axis=0)
    pos[:, joints] += np.outer(t / seconds, np.ones(pos[:, joints].shape[1]) * delta)
    return t, pos


# --- simulated back-end --------------------------------------------------------------------

def test_interface_and_bad_trajectories_leave_the_robot_untouched(control_server):
    from lfd_msgs.msg import RobotMode, ServiceReturnCode as Code

    r = control_server("/rc_a", "_rate:=100")
    r.wait_states()
    time.sleep(2.0)
    t_now = time.monotonic()
    recent = r.since(t_now - 2.0)
    assert 150 <= len(recent) <= 215                                     # ~rate 100 Hz (VM stalls cost some)
    msg = recent[-1][1]
    assert msg.name == JOINTS and msg.position == (0.0,) * 8 and len(msg.velocity) == 8
    assert abs((r.rospy.Time.now() - msg.header.stamp).to_sec()) < 0.5
    assert r.last_status() == (0, 1, 0, 0, 0, 1, RobotMode.AUTO)
    fb = r.feedback[-1]
    assert fb.joint_names == JOINTS and fb.actual.positions == msg.position and fb.error.positions == (0.0,) * 8
    info = r.info()
    assert info.code.val == Code.SUCCESS and info.robots[0].model and "simulated" in info.controller.model
    out = subprocess.run(["rosservice", "call", "/rc_a/get_robot_info"], capture_output=True, text=True,
                         timeout=30, env=os.environ)
    assert out.returncode == 0 and "simulated controller" in out.stdout, out.stderr
    assert "val: 1" in out.stdout

    zero = np.zeros(8)
    t, good = ramp(zero, 0.1, 0.5, 6)
    nan = good.copy(); nan[4, 2] = np.nan
    jump = good.copy(); jump[3:, 1] = 1.0
    beyond = good.copy(); beyond[5, 6] = 0.02
    late = t.copy(); late[2] = late[1]
    far = good.copy(); far[:, 0] += 0.05
    cases = [
        (JOINTS, t, nan, "point 4, joint 'joint_3_u': position nan is not finite"),
        (JOINTS[:-1] + ["joint_7_x"], t, good, "joint 'joint_7_x': not a movable joint of the robot"),
        (JOINTS[1:], t, good[:, 1:], "joint 'joint_1_s': controller joint missing"),
        (JOINTS, t, jump, "point 3, joint 'joint_2_l': moving +0.960000 rad from point 2"),
        (JOINTS, t, beyond, "point 5, joint 'joint_left_finger': position 0.020000 above the upper limit"),
        (JOINTS, late, good, "point 2: time_from_start 0.100000 s is not after point 1"),
        (JOINTS, t, far, "point 0, joint 'joint_1_s': position 0.050000 is 0.050000 rad from the current"),
    ]
    for names, times, pos, reason in cases:
        assert r.send(names, times, pos) == Code.FAILURE, reason
        assert r.wait_log(reason), (reason, [m.msg for m in r.logs])
    warn = [m for m in r.logs if "joint_path_command: trajectory rejected" in m.msg]
    assert len(warn) == len(cases) and all(m.level == m.WARN for m in warn)
    # an empty trajectory = stop (industrial_robot_client); accepted
    assert r.send(JOINTS, [], []) == Code.SUCCESS
    time.sleep(0.1)
    assert np.array_equal(r.position(), zero) and r.last_status()[0] == 0         # never moved
    assert all(m.position == (0.0,) * 8 for _, m in r.states)


def test_execution_reordering_stop_and_preemption(control_server):
    from lfd_msgs.msg import ServiceReturnCode as Code
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    r = control_server("/rc_b", "_rate:=250", "_start_tolerance:=0.03")
    r.wait_states()
    period = 1 / 250
    # 1. shuffled names, fingers included, Hermite (velocities given): ends on the last point
    names = [JOINTS[i] for i in (7, 3, 0, 5, 1, 6, 2, 4)]
    t = np.linspace(0, 0.8, 9)
    target = np.array([0.3, -0.2, 0.25, 0.1, -0.1, 0.2, 0.009, -0.009])
    s = (t / 0.8)[:, None]
    pos = (3 * s ** 2 - 2 * s ** 3) * target                    # smooth step, zero end velocities
    vel = (6 * s - 6 * s ** 2) / 0.8 * target
    idx = [JOINTS.index(n) for n in names]
    t0 = time.monotonic()
    assert r.send(names, t, pos[:, idx], vel[:, idx]) == Code.SUCCESS
    assert wait_for(lambda: any(m.in_motion.val == 1 for m in r.status), 1.0)
    assert wait_for(lambda: r.states and np.allclose(r.position(), target, atol=1e-12), 3.0)
    assert time.monotonic() - t0 > 0.7
    assert wait_for(lambda: r.last_status()[0] == 0, 1.0)
    moving = [m for tt, m in r.since(t0)]
    assert any(0 < m.position[0] < 0.3 for m in moving)                   # it moved in between
    assert wait_for(lambda: np.allclose(r.feedback[-1].actual.positions, target, atol=1e-12), 1.0)
    assert np.allclose(r.feedback[-1].desired.positions, target, atol=1e-12)

    # 2. stop_motion mid-trajectory: standstill within one period, then constant
    start = r.position()
    t, pos = ramp(start, -0.5, 2.0, 21)
    assert r.send(JOINTS, t, pos) == Code.SUCCESS
    assert wait_for(lambda: r.position()[0] < start[0] - 0.05, 3.0)          # under way
    t_stop = time.monotonic()
    assert r.stop().code.val == Code.SUCCESS
    t_done = time.monotonic()
    assert wait_for(lambda: len(r.since(t_done + period)) > 50, 5.0)
    after = [m for tt, m in r.since(t_done + period)]
    assert all(m.position == after[0].position for m in after)
    assert all(m.velocity == (0.0,) * 8 for m in after)
    assert t_done - t_stop < 0.5
    held = np.array(after[0].position)
    assert -0.45 < held[0] - start[0] < -0.05 and r.last_status()[0] == 0     # stopped on the way

    # 3. a new trajectory while one runs: a bad one is rejected and the running one goes on;
    #    a good one from where the robot is stops the running one and runs to its end
    #    (0.1 rad/s, so that the position the test last saw is within the start tolerance)
    start = r.position()
    t, pos = ramp(start, 0.15, 1.5, 16)
    assert r.send(JOINTS, t, pos) == Code.SUCCESS
    assert wait_for(lambda: r.position()[0] > start[0] + 0.02, 3.0)
    now = r.position()
    far_t, far = ramp(now + np.r_[0.3, np.zeros(7)], 0.1, 0.5, 3)
    assert r.send(JOINTS, far_t, far) == Code.FAILURE
    assert wait_for(lambda: r.position()[0] > now[0], 2.0) and r.last_status()[0] == 1   # still going
    now = r.position()
    t2, pos2 = ramp(now, -0.1, 0.5, 6)
    assert r.send(JOINTS[:6], t2, pos2[:, :6]) == Code.SUCCESS             # fingers not named: held
    assert r.wait_log("the running trajectory was stopped first")
    assert wait_for(lambda: np.allclose(r.position(), pos2[-1], atol=1e-12), 2.0)
    time.sleep(1.0)
    assert np.allclose(r.position(), pos2[-1], atol=1e-12)                  # the first one is gone
    # 4. the topic form (industrial_robot_client subscribes joint_path_command too)
    pub = r.rospy.Publisher("/rc_b/joint_path_command", JointTrajectory, queue_size=1, latch=True)
    try:
        traj = JointTrajectory(joint_names=JOINTS)
        here = r.position()
        for tt, dq in ((0.0, 0.0), (0.3, 0.05)):
            pt = JointTrajectoryPoint(positions=list(here + np.r_[dq, np.zeros(7)]))
            pt.time_from_start = r.rospy.Duration.from_sec(tt)
            traj.points.append(pt)
        pub.publish(traj)
        assert wait_for(lambda: np.isclose(r.position()[0], here[0] + 0.05, atol=1e-12), 3.0)
    finally:
        pub.unregister()


def test_use_case_trajectory_from_the_planner(control_server):
    from lfd_demo import usecase
    from lfd_msgs.msg import ServiceReturnCode as Code
    from lfd_task_planner import mtdf

    planner = usecase.planner("gp8")
    objs, origin = usecase.workcell()
    task = mtdf.parse((REPO / "tests/data/usecase_task.mtdf.yaml").read_text())
    traj = planner.plan(task, objs, origin, {}).trajectory
    assert list(traj.joint_names) == JOINTS
    r = control_server("/rc_uc", "_rate:=50")
    r.wait_states()
    t0 = time.monotonic()
    assert r.send(traj.joint_names, traj.times, traj.positions, traj.velocities) == Code.SUCCESS
    end = np.asarray(traj.positions[-1])
    assert wait_for(lambda: np.allclose(r.position(), end, atol=1e-9), traj.times[-1] + 5.0, step=0.05)
    took = time.monotonic() - t0
    assert traj.times[-1] - 0.1 < took < traj.times[-1] + 1.0                # real time
    from lfd_task_planner.description.model import RobotModel
    model = RobotModel.from_xml(r.rospy.get_param("/rc_uc/robot_description"))
    lo = np.array([model.joints[n].lower for n in JOINTS]) - 1e-9
    hi = np.array([model.joints[n].upper for n in JOINTS]) + 1e-9
    run = np.array([m.position for _, m in r.since(t0)])
    assert len(run) > 35 * traj.times[-1] and np.all(run >= lo) and np.all(run <= hi)
    # fingers closed on the object at some point, open at the end
    assert run[:, 6].min() < 0.005 and np.isclose(run[-1, 6], end[6])
    assert wait_for(lambda: r.last_status()[0] == 0, 1.0)


def test_100000_points_do_not_hang_the_node(control_server):
    from lfd_msgs.msg import ServiceReturnCode as Code

    r = control_server("/rc_big", "_rate:=100")
    r.wait_states()
    n = 100_000
    t, pos = ramp(np.zeros(8), 0.5, 100.0, n)
    t_call = time.monotonic()
    code = r.send(JOINTS, t, pos)
    took = time.monotonic() - t_call
    assert code == Code.SUCCESS and took < 60.0         # a hang guard: 2-4 s here, 24 s at load 11
    assert r.wait_log("executing 100000 points over 100.000 s")
    assert wait_for(lambda: r.position()[0] > 0.0, 2.0)
    stamps = [tt for tt, _ in r.since(t_call - 0.5)]
    # joint_states kept flowing while the node took the 100,000 points: no gap near the whole
    # call (a CPU-time guard, generous for a loaded machine; bench/ measures the rate)
    assert max(np.diff(stamps)) < max(2.0, 0.5 * took), (max(np.diff(stamps)), took)
    assert r.stop().code.val == Code.SUCCESS
    # and over the limit: rejected with the reason
    r2 = control_server("/rc_big2", "_max_points:=1000")
    r2.wait_states()
    t, pos = ramp(np.zeros(8), 0.01, 10.0, 1001)
    assert r2.send(JOINTS, t, pos) == Code.FAILURE
    assert r2.wait_log("1001 points; at most 1000 are accepted")


# --- simple_message back-end -----------------------------------------------------------------

def read_record(path):
    if not Path(path).exists():
        return []
    return [json.loads(line) for line in Path(path).read_text().splitlines() if line.strip()]


def test_simple_message_backend_end_to_end(control_server, rosrun, tmp_path):
    from lfd_msgs.msg import ServiceReturnCode as Code
    from std_srvs.srv import Trigger

    mp, sp = free_port(), free_port()
    record = tmp_path / "received.jsonl"
    ctl = rosrun("lfd_robot_control", "sim_controller_node", "__ns:=/rc_sm", f"_motion_port:={mp}",
                 f"_state_port:={sp}", "_byte_order:=big", "_float_width:=8", "_feedback:=true",
                 "_rate:=250", f"_record:={record}", name="sim_ctl_sm")
    ctl.wait_for_service("/rc_sm/sim_controller_node/ready")
    r = control_server("/rc_sm", "_backend:=simple_message", f"_motion_port:={mp}", f"_state_port:={sp}",
                       "_byte_order:=big", "_float_width:=8", "_rate:=250")
    ready = r.rospy.ServiceProxy("/rc_sm/sim_controller_node/ready", Trigger)()
    assert ready.success and f"motion {mp}" in ready.message
    r.wait_states()
    assert wait_for(lambda: r.last_status() == (0, 1, 0, 0, 0, 1, 2), 2.0)
    info = r.info()
    assert info.controller.model == "ROS-Industrial simple_message controller (streaming)" and str(mp) in info.controller.address
    t = np.linspace(0, 0.6, 13)
    pos = np.zeros((13, 8))
    pos[:, 0] = np.linspace(0, 0.3, 13)
    pos[:, 2] = np.linspace(0, -0.2, 13)
    pos[:, 6] = np.linspace(0, 0.008, 13)
    pos[:, 7] = -pos[:, 6]
    names = list(reversed(JOINTS))
    assert r.send(names, t, pos[:, ::-1]) == Code.SUCCESS
    assert wait_for(lambda: any(m.in_motion.val == 1 for m in r.status), 1.0)
    assert wait_for(lambda: np.allclose(r.position(), pos[-1], atol=1e-9), 3.0)
    assert wait_for(lambda: r.last_status()[0] == 0, 1.0)
    recs = read_record(record)
    assert [x["sequence"] for x in recs] == list(range(13))
    assert np.allclose([x["joints"] for x in recs], pos[:, :6], atol=1e-12)        # float64 on the wire
    assert np.allclose([x["duration"] for x in recs[1:]], 0.05)
    assert len(r.states[-1][1].velocity) == 8                                         # JOINT_FEEDBACK
    # stop_motion mid-trajectory: the STOP point goes out, the robot stands still
    t, pos = ramp(r.position(), 0.4, 2.0, 41)
    assert r.send(JOINTS, t, pos) == Code.SUCCESS
    assert wait_for(lambda: r.position()[0] > pos[0][0] + 0.05, 3.0)          # under way
    assert r.stop().code.val == Code.SUCCESS
    t_done = time.monotonic()
    assert wait_for(lambda: len(r.since(t_done + 0.05)) > 40, 5.0)
    after = [m.position for tt, m in r.since(t_done + 0.05)]
    assert all(p == after[0] for p in after)
    assert 0.05 < after[0][0] - pos[0][0] < 0.35                              # stopped on the way
    seqs = [x["sequence"] for x in read_record(record)][13:]
    assert seqs[-1] == -4 and seqs[:-1] == list(range(len(seqs) - 1))


def start_controller(mp, sp, record):
    proc = subprocess.Popen([sys.executable, "-m", "lfd_robot_control.simulated.ros_industrial", "--motion-port", str(mp),
                             "--state-port", str(sp), "--rate", "200", "--buffer", "4", "--record", str(record)],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True)
    lines = []
    while not (lines and lines[-1].startswith("listening")):
        lines.append(proc.stdout.readline())
        assert lines[-1], "".join(lines)                   # EOF: it exited
    threading.Thread(target=proc.stdout.read, daemon=True).start()          # keep draining its log
    return proc


def diagnostics_of(rospy_client, ns):
    """(subscriber, deque of this control server's DiagnosticStatus messages)."""
    from diagnostic_msgs.msg import DiagnosticArray
    diags = deque(maxlen=50)
    sub = rospy_client.Subscriber("/diagnostics", DiagnosticArray,
                                  lambda m: diags.extend(s for s in m.status if s.name.startswith(f"{ns}/")))
    return sub, diags


def diag_value(d, key):
    return dict((v.key, v.value) for v in d.values).get(key)


def test_controller_killed_mid_trajectory_then_restarted(control_server, rospy_client, tmp_path):
    """robot_status says what the controller says (unknown while it is gone); the client's own
    faults (connection down, the trajectory it cut) are in /diagnostics."""
    from lfd_msgs.msg import ServiceReturnCode as Code

    mp, sp = free_port(), free_port()
    rec1, rec2 = tmp_path / "first.jsonl", tmp_path / "second.jsonl"
    procs = [start_controller(mp, sp, rec1)]
    sub, diags = diagnostics_of(rospy_client, "/rc_kill")
    try:
        r = control_server("/rc_kill", "_backend:=simple_message", f"_motion_port:={mp}", f"_state_port:={sp}",
                           "_reconnect_max_delay:=0.5", "_rate:=100")
        r.wait_states()
        t, pos = ramp(r.position(), 0.6, 3.0, 61)
        assert r.send(JOINTS, t, pos) == Code.SUCCESS
        time.sleep(0.8)
        os.killpg(procs[0].pid, signal.SIGKILL)                              # the controller dies
        procs[0].wait(5)
        t_kill = time.monotonic()
        assert wait_for(lambda: r.last_status()[1:3] == (-1, -1), 1.0)        # the controller's state: unknown
        assert time.monotonic() - t_kill < 1.0
        assert wait_for(lambda: diags and diags[-1].level == 2 and diag_value(diags[-1], "error_code") == "-1001"
                        and "not connected" in diags[-1].message, 3.0)
        assert r.wait_log("trajectory aborted (the motion connection dropped)")
        sent = read_record(rec1)
        assert 5 < len(sent) < 61 and [x["sequence"] for x in sent] == list(range(len(sent)))
        assert r.send(JOINTS, t, pos) == Code.FAILURE
        assert r.wait_log("not connected to the controller's")
        time.sleep(0.5)
        procs.append(start_controller(mp, sp, rec2))                          # back again
        t_up = time.monotonic()
        assert wait_for(lambda: r.last_status()[1] == 1, 3.0)                 # motion possible again
        assert time.monotonic() - t_up < 1.5                                  # back-off capped at 0.5 s
        assert r.last_status()[2:4] == (0, 0)         # the controller reports no error ...
        # ... the cut trajectory stays in /diagnostics until the next one
        assert wait_for(lambda: diags and diag_value(diags[-1], "error_code") == "-1002", 3.0)
        time.sleep(0.5)
        assert read_record(rec2) == []                                        # no stale points
        here = r.position()
        assert np.allclose(here[:6], 0.0)                                     # the restarted controller
        t, pos = ramp(here, -0.1, 0.4, 9)
        assert r.send(JOINTS, t, pos) == Code.SUCCESS
        assert wait_for(lambda: diags and diags[-1].level == 0, 3.0)          # accepted: the fault clears
        assert wait_for(lambda: np.allclose(r.position(), pos[-1], atol=1e-6), 3.0)
        got = read_record(rec2)
        assert [x["sequence"] for x in got] == list(range(9))
        assert np.allclose([x["joints"] for x in got], pos[:, :6], atol=1e-6)
    finally:
        sub.unregister()
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(5)


# --- vendor protocols: the real nodes, each cell's protocol from its controller.yaml -----------

def load_controller_config(rospy_client, ns, cell):
    for key, value in yaml.safe_load((REPO / f"robots/{cell}/config/controller.yaml").read_text()).items():
        rospy_client.set_param(f"{ns}/{key}", value)


@pytest.mark.parametrize("cell,protocol,model", [
    ("gp8", "motoros", "Yaskawa Motoman controller with MotoROS"),
    ("irb1600", "abb_rapid", "ABB IRC5 RAPID server (abb_driver)")])
def test_vendor_protocol_nodes_end_to_end(control_server, rosrun, rospy_client, cell, protocol, model):
    """sim_controller_node and control_server_node both take the protocol from the cell's
    controller.yaml; MotoROS refuses motion until robot_enable (called with the rosservice
    command line), and the refusal shows in robot_status and /diagnostics with its reason."""
    from diagnostic_msgs.msg import DiagnosticArray
    from lfd_msgs.msg import ServiceReturnCode as Code

    ns = f"/vp_{cell}"
    load_controller_config(rospy_client, ns, cell)
    rospy_client.set_param(f"{ns}/controller_joint_names", CONTROLLER_JOINTS)
    mp, sp, io = free_port(), free_port(), free_port()
    ctl = rosrun("lfd_robot_control", "sim_controller_node", f"__ns:={ns}", f"_motion_port:={mp}",
                 f"_state_port:={sp}", f"_io_port:={io}", name=f"sim_{cell}")
    ctl.wait_for_service(f"{ns}/sim_controller_node/ready")
    diags = deque(maxlen=50)
    sub = rospy_client.Subscriber("/diagnostics", DiagnosticArray,
                                  lambda m: diags.extend(s for s in m.status if s.name.startswith(f"{ns}/")))
    try:
        r = control_server(ns, "_backend:=simple_message", f"_motion_port:={mp}", f"_state_port:={sp}", "_rate:=100")
        r.wait_states()
        info = r.info()
        assert info.controller.model == model and str(mp) in info.controller.address
        t, pos = ramp(r.position(), 0.2, 1.0, 26)
        if protocol == "motoros":
            assert r.send(JOINTS, t, pos) == Code.FAILURE                    # servos off, no trajectory mode
            assert r.wait_log("not ready for motion")
            assert r.last_status()[2:4] == (0, 0)                            # no alarm at the controller
            assert wait_for(lambda: any(d.level == 2 and "robot_enable" in d.message
                                        and diag_value(d, "error_code") == "5006" for d in diags), 3.0)
            out = subprocess.run(["rosservice", "call", f"{ns}/robot_enable"], capture_output=True, text=True,
                                 timeout=30, env=os.environ)
            assert "success: True" in out.stdout and "START_TRAJ_MODE" in out.stdout, out.stdout + out.stderr
        assert r.send(JOINTS, t, pos) == Code.SUCCESS
        assert wait_for(lambda: r.last_status()[2:4] == (0, 0), 2.0)
        assert wait_for(lambda: np.allclose(r.position(), pos[-1], atol=1e-5), 5.0)
        assert wait_for(lambda: r.last_status()[0] == 0, 2.0)
        assert wait_for(lambda: diags and diags[-1].level == 0, 3.0)
        assert dict((v.key, v.value) for v in diags[-1].values)["protocol"] == protocol
        # stop_motion during motion
        start = r.position()
        t, pos = ramp(start, -0.3, 2.0, 41)
        assert r.send(JOINTS, t, pos) == Code.SUCCESS
        assert wait_for(lambda: r.position()[0] < start[0] - 0.03, 3.0)       # under way
        assert r.stop().code.val == Code.SUCCESS

        def standing():              # the controller says so, and joint_states over its last 0.3 s agree
            recent = [m.position for _, m in r.since(time.monotonic() - 0.3)]   # (its STATE every 0.1 s)
            return (r.last_status()[0] == 0 and len(recent) > 5
                    and all(np.allclose(p, recent[0], atol=1e-9) for p in recent))
        assert wait_for(standing, 5.0)
        held = r.position()
        assert not wait_for(lambda: not np.allclose(r.position(), held, atol=1e-9), 0.3)   # and stays
        assert not np.allclose(held, pos[-1], atol=1e-3)
    finally:
        sub.unregister()


def test_the_simulated_robot_starts_at_the_cells_home(control_server, rospy_client):
    """Without ~initial_positions the robot stands at the SRDF's `home` group state (the
    cell's default start), so a plan from home is accepted at once; ~initial_positions wins."""
    srdf = (REPO / "robots/gp8/config/gp8.srdf").read_text()
    home = re.search(r'<group_state name="home" group="manipulator">.*?</group_state>', srdf, re.S).group(0)
    moved = re.sub(r'(<joint name="joint_1_s" value=")[^"]*(")', r'\g<1>0.3\g<2>', home)
    rospy_client.set_param("/rc_home/robot_description_semantic", srdf.replace(home, moved))
    robot = control_server("/rc_home")
    robot.wait_states()
    assert robot.position()[0] == pytest.approx(0.3) and np.allclose(robot.position()[1:6], 0.0)
    rospy_client.set_param("/rc_home2/robot_description_semantic", srdf.replace(home, moved))
    other = control_server("/rc_home2", "_initial_positions:={joint_1_s: -0.2}")
    other.wait_states()
    assert other.position()[0] == pytest.approx(-0.2)


def test_executing_names_what_runs_and_is_empty_after_a_stop(control_server, rospy_client):
    """`executing` (latched): the trajectory as started, the approach included, then empty."""
    from lfd_msgs.msg import ServiceReturnCode as Code
    from trajectory_msgs.msg import JointTrajectory
    got = deque(maxlen=10)
    r = control_server("/rc_exec")
    sub = rospy_client.Subscriber("/rc_exec/executing", JointTrajectory, got.append)
    try:
        r.wait_states()
        t, pos = ramp(r.position(), 0.3, 2.0, 21)
        pos[:, 0] += 0.005                                  # a first point 0.005 rad away: approached
        assert r.send(JOINTS, t, pos) == Code.SUCCESS
        assert wait_for(lambda: got and got[-1].points, 3.0)
        msg = got[-1]
        order = [msg.joint_names.index(n) for n in JOINTS]
        sent = np.array([[p.positions[k] for k in order] for p in msg.points])
        times = np.array([p.time_from_start.to_sec() for p in msg.points])
        assert np.allclose(sent, pos, atol=1e-9) and times[0] > 0 and np.allclose(np.diff(times), np.diff(t))
        assert r.stop().code.val == Code.SUCCESS
        assert wait_for(lambda: got and not got[-1].points, 3.0)
    finally:
        sub.unregister()
