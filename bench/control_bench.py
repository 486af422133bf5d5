#!/usr/bin/env python3
"""Robot control server benchmark (not a test): a real rosmaster, control_server_node for the
GP8 cell with joint_states at 250 Hz, for each back-end (simulated; simple_message against
sim_controller_node over loopback). Prints a Markdown table:

- joint_path_command -> first motion: from calling the service until the first joint_states
  message whose positions differ from the start (a 2-point linear trajectory from the current
  position, 0.05 rad on joint 1 in 0.5 s);
- stop_motion -> standstill: from calling stop_motion (mid-way through a 2 s trajectory) until
  the first joint_states message from which the positions no longer change (checked 0.3 s on);
- joint_states rate: messages received per second and the largest gap between two of them,
  over --seconds (default 60) while the robot follows a slow sinusoid.

Then, per controller protocol over loopback (ROS-free: the back-end in this process, the
protocol's strict simulated controller on 127.0.0.1; clocks read in this one process):

- call -> first point at the controller: from ControlServer.execute() (what the
  joint_path_command handler calls) until the controller received the first point
  (MotoROS: the start point, after CHECK_MOTION_READY);
- ABB: the time to download 1,000 points (RAPID's MAX_TRAJ_LENGTH raised to 1,000) until the
  END is at the controller; and what the default 100-point buffer makes of the same path;
- MotoROS: a 1,000-point stream at 100 Hz (10 s): how often the increment queue ran empty
  (underruns), BUSY replies, and how far ahead of the motion the last point was accepted;
- stop -> standstill: from stop() until the controller's commanded position stops changing.

    source scripts/env.sh && python bench/control_bench.py [--seconds 60] [--runs 20]
        [--skip-ros] [--skip-protocols]
"""
import argparse
import os
import statistics
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import yaml

REPO = Path(__file__).resolve().parents[1]
RATE = 250.0


def pct(values, q):
    return float(np.percentile(values, q)) if values else float("nan")


class Probe:
    def __init__(self, rospy, ns):
        from sensor_msgs.msg import JointState
        from lfd_msgs.srv import CmdJointTrajectory, StopMotion
        self.rospy = rospy
        self.lock = threading.Lock()
        self.msgs = []                      # (receive time, positions tuple)
        self.sub = rospy.Subscriber(f"{ns}/joint_states", JointState, self.on_state, tcp_nodelay=True,
                                    queue_size=1000)
        self.cmd = rospy.ServiceProxy(f"{ns}/joint_path_command", CmdJointTrajectory, persistent=True)
        self.stop = rospy.ServiceProxy(f"{ns}/stop_motion", StopMotion, persistent=True)
        self.names = None

    def on_state(self, msg):
        t = time.perf_counter()
        with self.lock:
            self.msgs.append((t, msg.position))
            if self.names is None:
                self.names = list(msg.name)

    def since(self, t0):
        with self.lock:
            return [m for m in self.msgs if m[0] >= t0]

    def position(self):
        with self.lock:
            return np.array(self.msgs[-1][1])

    def wait_states(self, timeout=30.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if len(self.msgs) > 10:
                    return
            time.sleep(0.05)
        raise RuntimeError("no joint_states")

    def send(self, times, positions):
        from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint
        traj = JointTrajectory(joint_names=self.names)
        for t, p in zip(times, positions):
            pt = JointTrajectoryPoint(positions=list(p))
            pt.time_from_start = self.rospy.Duration.from_sec(float(t))
            traj.points.append(pt)
        res = self.cmd(traj)
        if res.code.val != 1:
            raise RuntimeError("trajectory rejected (see the node log)")

    def idle(self, seconds=0.3):
        """Wait until the positions have not changed for `seconds`."""
        deadline = time.monotonic() + 10.0
        while time.monotonic() < deadline:
            time.sleep(seconds)
            recent = self.since(time.perf_counter() - seconds)
            if recent and all(p == recent[0][1] for _, p in recent):
                return
        raise RuntimeError("the robot does not come to rest")


def first_motion_latency(probe, sign):
    start = probe.position()
    goal = start.copy()
    goal[0] += 0.05 * sign
    t0 = time.perf_counter()
    probe.send([0.0, 0.5], [start, goal])
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        for t, p in probe.since(t0):
            if np.any(np.abs(np.array(p) - start) > 1e-9):
                return t - t0
        time.sleep(0.001)
    raise RuntimeError("no motion seen")


def stop_latency(probe, sign):
    start = probe.position()
    goal = start.copy()
    goal[0] += 0.3 * sign
    probe.send([0.0, 2.0], [start, goal])
    time.sleep(0.4)
    t0 = time.perf_counter()
    probe.stop()
    t_reply = time.perf_counter() - t0
    time.sleep(0.4)
    msgs = probe.since(t0 - 0.1)
    final = msgs[-1][1]
    k = len(msgs) - 1
    while k > 0 and msgs[k - 1][1] == final:
        k -= 1
    return max(0.0, msgs[k][0] - t0), t_reply


BASELINE = """
import sys, time
period, seconds = 1.0 / float(sys.argv[1]), float(sys.argv[2])
nxt = last = t0 = time.monotonic(); ticks = 0; worst = 0.0
while last - t0 < seconds:
    now = time.monotonic(); worst = max(worst, now - last) if ticks else 0.0; last = now; ticks += 1
    nxt += period
    if nxt - time.monotonic() > 0:
        time.sleep(nxt - time.monotonic())
    elif time.monotonic() - nxt > period:
        nxt = time.monotonic()
print(ticks / (last - t0), worst)
"""


def baseline(seconds):
    """The same fixed-rate loop in a plain Python process without ROS, run meanwhile: what the
    machine's scheduling alone allows (ticks per second and the largest gap)."""
    return subprocess.Popen([sys.executable, "-c", BASELINE, str(RATE), str(seconds)],
                            stdout=subprocess.PIPE, text=True)


def rate_run(probe, seconds):
    """A slow sinusoid on joint 1 (10 points/s) for `seconds`, joint_states recorded meanwhile."""
    start = probe.position()
    n = int(seconds * 10) + 1
    times = np.linspace(0.0, seconds, n)
    pos = np.repeat(start[None, :], n, axis=0)
    pos[:, 0] += 0.1 * np.sin(2 * np.pi * times / 10.0)
    t0 = time.perf_counter()
    probe.send(times, pos)
    base = baseline(seconds)
    time.sleep(seconds)
    t1 = time.perf_counter()
    base_hz, base_gap = (float(v) for v in base.communicate()[0].split())
    stamps = [t for t, _ in probe.since(t0) if t <= t1]
    gaps = np.diff(stamps)
    probe.idle()
    return len(stamps) / (stamps[-1] - stamps[0]), float(gaps.max()), len(stamps), base_hz, base_gap


# --- per protocol, ROS-free ---------------------------------------------------------------------

def gp8_joints():
    from lfd_robot_control.joints import JointSet
    from lfd_task_planner.description.model import RobotModel, expand_xacro
    model = RobotModel.from_xml(expand_xacro(REPO / "robots/gp8/urdf/gp8_cell.xacro"))
    names = yaml.safe_load((REPO / "robots/gp8/config/joint_names.yaml").read_text())["controller_joint_names"]
    return JointSet.from_model(model, names)


def protocol_pair(protocol, joints, **ctl_kw):
    """(controller, back-end, server, clock of the controller's records) on loopback."""
    from lfd_robot_control.protocols import PROTOCOLS
    from lfd_robot_control.server import ControlServer
    from lfd_robot_control.simulated.abb_rapid import AbbController
    from lfd_robot_control.simulated.motoros import MotorosController
    from lfd_robot_control.simulated.ros_industrial import SimController
    be_kw = ctl_kw.pop("backend", {})
    if protocol in ("ros_industrial", "ros_industrial_download"):
        ctl, clock = SimController(6, motion_port=0, state_port=0, rate=RATE, **ctl_kw).start(), time.time
    elif protocol == "abb_rapid":
        ctl, clock = AbbController(6, motion_port=0, state_port=0, state_period=0.02, **ctl_kw).start(), time.monotonic
    else:
        ctl, clock = MotorosController(6, motion_port=0, state_port=0, io_port=0, **ctl_kw).start(), time.monotonic
    backend = PROTOCOLS[protocol].backend(joints, motion_port=ctl.motion_port, state_port=ctl.state_port, **be_kw)
    deadline = time.monotonic() + 10.0
    while not backend.ready()[0]:
        if time.monotonic() > deadline:
            raise RuntimeError(f"{protocol}: {backend.ready()[1]}")
        time.sleep(0.01)
    if protocol == "motoros":
        ok, msg = backend.enable()
        if not ok:
            raise RuntimeError(msg)
    return ctl, backend, ControlServer(joints, backend), clock


def controller_positions(ctl):
    return ctl.snapshot()[0] if hasattr(ctl, "snapshot") else ctl.motion.snapshot()[0]


def execute(server, joints, times, positions, velocities=None):
    vel = [[] for _ in times] if velocities is None else [list(v) for v in velocities]
    res = server.execute(joints.names, [list(p) for p in positions], vel, list(times))
    if not res.ok:
        raise RuntimeError(res.message)


def settle(backend, timeout=15.0):
    deadline = time.monotonic() + timeout
    while backend.busy():
        if time.monotonic() > deadline:
            raise RuntimeError("the robot does not come to rest")
        time.sleep(0.01)
    time.sleep(0.1)


def first_point_latency(ctl, backend, server, clock, joints, sign):
    start = backend.state().positions
    goal = start.copy()
    goal[0] += 0.05 * sign
    n0 = len(ctl.received)
    t0 = clock()
    execute(server, joints, [0.0, 0.3], [start, goal])
    while len(ctl.received) <= n0:
        time.sleep(0.0005)
    first = next(r for r in ctl.received[n0:] if r.get("msg_type", 11) in (11, 14))
    return first["t"] - t0


def standstill_latency(ctl, backend, server, joints, sign):
    start = backend.state().positions
    goal = start.copy()
    goal[0] += 0.3 * sign
    execute(server, joints, np.linspace(0.0, 2.0, 21), np.linspace(start, goal, 21))
    time.sleep(0.5)
    samples = []
    t0 = time.monotonic()
    done = threading.Event()

    def watch():
        while not done.is_set():
            samples.append((time.monotonic(), controller_positions(ctl).copy()))
            time.sleep(0.0005)

    w = threading.Thread(target=watch, daemon=True)
    w.start()
    ok = server.stop().ok
    time.sleep(0.3)
    done.set()
    w.join()
    if not ok:
        raise RuntimeError("stop not confirmed")
    final = samples[-1][1]
    k = len(samples) - 1
    while k > 0 and np.array_equal(samples[k - 1][1], final):
        k -= 1
    return max(0.0, samples[k][0] - t0)


def wave(start, n, seconds, amplitude=0.1, periods=10):
    t = np.linspace(0.0, seconds, n)
    pos = np.repeat(np.asarray(start, float)[None, :], n, axis=0)
    pos[:, :6] += amplitude * np.sin(2 * np.pi * periods * t / seconds)[:, None]
    return t, pos, np.gradient(pos, t, axis=0)


def protocol_rows(runs):
    joints = gp8_joints()
    rows, extras = [], []
    for protocol in ("ros_industrial", "ros_industrial_download", "abb_rapid", "motoros"):
        ctl, backend, server, clock = protocol_pair(protocol, joints)
        try:
            first, stops = [], []
            for i in range(runs):
                first.append(first_point_latency(ctl, backend, server, clock, joints, 1 if i % 2 == 0 else -1))
                settle(backend)
            for i in range(runs):
                stops.append(standstill_latency(ctl, backend, server, joints, 1 if i % 2 == 0 else -1))
                settle(backend)
            rows.append((protocol, first, stops))
        finally:
            backend.close()
            ctl.close()
        print(f"{protocol}: done", file=sys.stderr, flush=True)
    # ABB: 1,000 points in one download (MAX_TRAJ_LENGTH raised), and with the default buffer
    ctl, backend, server, clock = protocol_pair("abb_rapid", joints, max_points=1000,
                                                backend={"max_points": 1000})
    try:
        t, pos, vel = wave(backend.state().positions, 1000, 10.0)
        t0 = clock()
        execute(server, joints, t, pos, vel)
        while not ctl.activations:
            time.sleep(0.0005)
        end = next(r for r in ctl.received if r["sequence"] == -3)
        extras.append(f"ABB: 1,000 points downloaded in {1000 * (end['t'] - t0):.1f} ms "
                      f"(call -> END at the controller; {len(ctl.activations[0])} points activated)")
        server.stop()
    finally:
        backend.close()
        ctl.close()
    ctl, backend, server, clock = protocol_pair("abb_rapid", joints)
    try:
        t, pos, vel = wave(backend.state().positions, 1000, 10.0)
        t0 = time.monotonic()
        execute(server, joints, t, pos, vel)
        settle(backend, 30.0)
        given, kept, parts, dev = backend.last_reduction
        extras.append(f"ABB, default 100-point buffer: the same 1,000 points as {kept} via points "
                      f"(largest deviation {dev:.2g} rad) in {parts} downloads, executed in "
                      f"{time.monotonic() - t0:.2f} s for a {t[-1]:.1f} s trajectory")
    finally:
        backend.close()
        ctl.close()
    # MotoROS: 1,000 points at 100 Hz
    ctl, backend, server, clock = protocol_pair("motoros", joints)
    try:
        t, pos, vel = wave(backend.state().positions, 1001, 10.0, amplitude=0.05, periods=2)
        vel[0] = vel[-1] = 0.0
        t0 = time.monotonic()
        execute(server, joints, t, pos, vel)
        deadline = time.monotonic() + 30.0
        while not any(r.get("msg_type") == 14 and r["sequence"] == len(t) - 1 and r.get("reply") == (0, 0)
                      for r in ctl.received[-3:]):
            if time.monotonic() > deadline or not backend.busy():
                raise RuntimeError("the MotoROS stream did not complete")
            time.sleep(0.005)
        last_ok = max(r["t"] for r in ctl.received if r.get("msg_type") == 14 and r.get("reply") == (0, 0))
        settle(backend, 30.0)
        extras.append(f"MotoROS: 1,000 points at 100 Hz: {ctl.underruns} underruns (the increment queue "
                      f"never ran empty when 0), {backend.busy_replies} BUSY replies retried, last point "
                      f"accepted {t0 + t[-1] - last_ok:.2f} s before the trajectory's end")
    finally:
        backend.close()
        ctl.close()
    return rows, extras


def print_protocols(rows, extras, runs):
    print(f"\nper protocol over loopback, GP8 joints, {runs} runs each\n")
    print("| protocol | call -> first point at the controller, median / p95 / max ms "
          "| stop -> standstill, median / p95 / max ms |")
    print("|:--|--:|--:|")
    for protocol, first, stops in rows:
        f = [1000 * x for x in first]
        s = [1000 * x for x in stops]
        print(f"| {protocol} | {statistics.median(f):.2f} / {pct(f, 95):.2f} / {max(f):.2f} "
              f"| {statistics.median(s):.2f} / {pct(s, 95):.2f} / {max(s):.2f} |")
    print()
    for line in extras:
        print(f"- {line}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="length of the joint_states rate run")
    ap.add_argument("--runs", type=int, default=20, help="latency measurements per back-end")
    ap.add_argument("--backends", default="simulated,simple_message")
    ap.add_argument("--skip-ros", action="store_true", help="only the per-protocol part")
    ap.add_argument("--skip-protocols", action="store_true", help="only the ROS part")
    args = ap.parse_args()
    if not args.skip_protocols:
        print_protocols(*protocol_rows(args.runs), args.runs)
    if args.skip_ros:
        return

    from lfd_demo.processes import Node, RosMaster, free_port
    from lfd_task_planner.description.model import expand_xacro

    master = RosMaster().start()
    os.environ.update({k: v for k, v in master.env().items() if k.startswith("ROS_")})
    nodes = []
    rows = []
    try:
        import rospy
        rospy.init_node("control_bench", disable_signals=True)
        rospy.set_param("/gp8/robot_description", expand_xacro(REPO / "robots/gp8/urdf/gp8_cell.xacro"))
        rospy.set_param("/gp8/controller_joint_names", yaml.safe_load(
            (REPO / "robots/gp8/config/joint_names.yaml").read_text())["controller_joint_names"])
        for backend in args.backends.split(","):
            ns = f"/gp8/{backend}"
            rospy.set_param(f"{ns}/robot_description", rospy.get_param("/gp8/robot_description"))
            rospy.set_param(f"{ns}/controller_joint_names", rospy.get_param("/gp8/controller_joint_names"))
            extra = []
            if backend == "simple_message":
                mp, sp = free_port(), free_port()
                ctl = Node(master, "lfd_robot_control", "sim_controller_node",
                           [f"__ns:={ns}", f"_motion_port:={mp}", f"_state_port:={sp}", f"_rate:={RATE}"],
                           name="bench_sim_controller").start()
                nodes.append(ctl)
                ctl.wait_for_service(f"{ns}/sim_controller_node/ready")
                extra = ["_backend:=simple_message", f"_motion_port:={mp}", f"_state_port:={sp}"]
            node = Node(master, "lfd_robot_control", "control_server_node",
                        [f"__ns:={ns}", f"_rate:={RATE}", *extra], name=f"bench_{backend}").start()
            nodes.append(node)
            node.wait_for_service(f"{ns}/joint_path_command", timeout=60)
            probe = Probe(rospy, ns)
            probe.wait_states()
            probe.idle()
            motion = []
            for i in range(args.runs):
                motion.append(first_motion_latency(probe, 1 if i % 2 == 0 else -1))
                probe.idle(0.2)
            stops, replies = [], []
            for i in range(args.runs):
                s, rep = stop_latency(probe, 1 if i % 2 == 0 else -1)
                stops.append(s)
                replies.append(rep)
                probe.idle(0.2)
            hz, gap, count, base_hz, base_gap = rate_run(probe, args.seconds)
            rows.append((backend, motion, stops, replies, hz, gap, count, base_hz, base_gap))
            probe.sub.unregister()
            print(f"{backend}: done", file=sys.stderr, flush=True)
    finally:
        for n in reversed(nodes):
            n.stop()
        master.stop()

    print(f"\ncontrol_server_node, GP8 cell, joint_states at {RATE:.0f} Hz; {args.runs} runs per latency; "
          f"rate over {args.seconds:.0f} s\n")
    print("| back-end | command -> first motion, median / p95 / max ms | stop_motion -> standstill, "
          "median / p95 / max ms | stop_motion reply, median ms | joint_states received Hz | max gap ms "
          "| messages | baseline loop Hz / max gap ms |")
    print("|:--|--:|--:|--:|--:|--:|--:|--:|")
    for backend, motion, stops, replies, hz, gap, count, base_hz, base_gap in rows:
        m = [1000 * x for x in motion]
        s = [1000 * x for x in stops]
        print(f"| {backend} | {statistics.median(m):.1f} / {pct(m, 95):.1f} / {max(m):.1f} "
              f"| {statistics.median(s):.1f} / {pct(s, 95):.1f} / {max(s):.1f} "
              f"| {1000 * statistics.median(replies):.1f} | {hz:.1f} | {1000 * gap:.1f} | {count} "
              f"| {base_hz:.1f} / {1000 * base_gap:.1f} |")

if __name__ == "__main__":
    main()
