"""The main job end to end: one demonstration, two robots. Starts a ROS graph per robot
cell (/gp8, /irb1600), acts as the recorder over each cell's TCP bridge (uploads the
workcell with the synchronizer, replays the recorded grabs and releases through the
recording service, asks the planner), executes each plan on the cell's control server,
checks from the executed joint states where every box ended, prints a summary per robot,
writes a report folder, and stops everything it started (also on Ctrl-C or failure).

Run through scripts/demo.sh, which sets up the machine first.
"""
import argparse
import json
import os
import shutil
import signal
import sys
import threading
import time
from pathlib import Path

import numpy as np
import yaml

from . import report
from .hosts import LOCAL
from .processes import RosMaster, free_port, stop_all
from .usecase import CELLS, REPO, WORKCELL, cell_paths

EVENTS = REPO / "src/lfd_demo/data/usecase_demonstration.jsonl"


def progress(msg):
    print(f"[demo] {msg}", flush=True)


class Failure(RuntimeError):
    """A step of the demo failed; the message says which and why."""


class _SceneSource:
    """A workcell object as the synchronizer reads it (a recorder's object wrapper)."""

    def __init__(self, obj, color):
        self.obj, self.color = obj, color

    def scene_object(self):
        return self.obj


def workcell_sources(path=WORKCELL):
    from lfd_scene_sync import scene_file
    loaded = scene_file.load(str(path))
    colors = {oid: rgba for oid, rgba, _ in loaded.diff.colors}
    from lfd_scene_sync.scene import SceneObject
    return [_SceneSource(SceneObject(op.id, op.pose, op.shapes, type=op.type), colors.get(op.id))
            for op in loaded.diff.objects]


def read_events(path=EVENTS):
    """The recorded demonstration: events (dicts) in the order they happened."""
    from lfd_bridge import event_log
    return [event for _, event in event_log.parse(path.read_text())]


class Cell:
    """One robot cell's ROS nodes and the demo's view of it."""

    def __init__(self, name, index, master, log_dir, controller="simulated", hosts=None, web=False):
        self.name, self.ns = name, f"/{name}"
        self.controller = controller
        self.web = web                          # also start the cell's web twin (--web)
        self.web_url = None
        self.hosts = hosts or LOCAL             # where each node runs (lfd_demo.hosts)
        self.port = free_port()
        self.master, self.log_dir = master, log_dir
        self.xacro, self.srdf, self.grasp = cell_paths(name) if name in CELLS else _generated_paths(name)
        self.nodes = []
        self.result = {}

    def start(self):
        import rospy
        from lfd_task_planner.description.model import expand_xacro, RobotModel
        self.urdf = expand_xacro(self.xacro)
        self.model = RobotModel.from_xml(self.urdf)
        rospy.set_param(f"{self.ns}/robot_description", self.urdf)
        rospy.set_param(f"{self.ns}/robot_description_semantic", self.srdf.read_text())
        config = self.xacro.parents[1] / "config"
        for yaml_file in ("joint_names.yaml", "controller.yaml"):
            for key, value in yaml.safe_load((config / yaml_file).read_text()).items():
                rospy.set_param(f"{self.ns}/{key}", value)
        if (config / "joint_limits.yaml").exists():       # where MoveIt loads it; the planner reads it there
            rospy.set_param(f"{self.ns}/robot_description_planning",
                            yaml.safe_load((config / "joint_limits.yaml").read_text()))
        self.protocol = rospy.get_param(f"{self.ns}/controller_protocol")
        ns = f"__ns:={self.ns}"
        tf = ["/tf:=" + self.ns + "/tf", "/tf_static:=" + self.ns + "/tf_static"]
        control = [ns, "_backend:=simulated"]
        if self.controller == "simple_message":
            self.start_controller(ns)
            control = [ns, "_backend:=simple_message", f"_motion_port:={self.ports[0]}",
                       f"_state_port:={self.ports[1]}"]
        specs = [("lfd_scene_sync", "scene_server_node", [ns]),
                 ("lfd_scene_sync", "scene_follower_node", [ns]),
                 ("lfd_task_planner", "kinematics_node", [ns]),
                 ("lfd_task_planner", "task_planner_node", [ns, f"_grasp_data:={self.grasp}"]),
                 ("lfd_robot_control", "control_server_node", control),
                 ("robot_state_publisher", "robot_state_publisher", [ns] + tf),
                 ("lfd_bridge", "tcp_bridge_node", [ns, f"_tcp_port:={self.port}",
                                                   f"_task_library:={self.log_dir / ('tasks_' + self.name)}"]
                  + self.hosts.bridge_args())]
        for pkg, exe, args in specs:
            node = self.hosts.node(self.master, pkg, exe, args, name=f"{exe}_{self.name}").start()
            self.nodes.append(node)
        servers = [n for n in self.nodes if n.executable != "sim_controller_node"]
        for node, service in zip(servers, ["get_planning_scene", "scene_follower_node/ready", "compute_ik",
                                           "compute_motion_plan_from_task",
                                              "joint_path_command", None, "start_recording"]):
            if service:
                node.wait_for_service(f"{self.ns}/{service}", timeout=180)
        if self.controller == "simple_message":
            self.start_rsi()
            self.enable()
        if self.web:
            self.start_web_twin()
        w = self.hosts.where
        progress(f"{self.ns}: scene server and its follower, kinematics, task planner{w('task_planner_node')}, "
                 f"control server "
                 f"({self.describe()}){w('control_server_node')}, bridge on {self.hosts.bridge_ip}:{self.port}"
                 f"{w('tcp_bridge_node')}")

    def start_web_twin(self):
        """The cell's web twin (lfd_bridge web_twin_node) on a free port of 127.0.0.1, with
        the operator profile (its Execute button) and the workcell's task origin; it records
        through this cell's bridge. It draws the robot with the vendor's visual meshes when
        the support package is on ROS_PACKAGE_PATH (the cell's xacro with use_meshes:=true),
        else the primitives the planner has; the second line says which."""
        import rospy
        node = self.hosts.node(self.master, "lfd_bridge", "web_twin_node",
                               [f"__ns:={self.ns}", f"_port:={free_port()}", "_profile:=operator",
                                f"_scene_file:={WORKCELL}"], name=f"web_twin_{self.name}").start()
        self.nodes.append(node)
        node.wait_for_service(f"{self.ns}/web_twin/ready", timeout=60)
        self.web_url = rospy.get_param(f"{self.ns}/web_twin/url")
        progress(f"{self.ns}: web twin at {self.web_url} (open it in a browser; profile operator)")
        progress(f"{self.ns}: web twin: {rospy.get_param(f'{self.ns}/web_twin/display', 'robot_description')}")

    def describe(self):
        if self.controller == "simulated":
            return "simulated"
        if self.protocol == "kuka_rsi":
            return f"kuka_rsi from the simulated KRC4, listening on UDP 127.0.0.1:{self.ports[0]}"
        return (f"{self.protocol} to the simulated {self.protocol} controller on "
                f"127.0.0.1:{self.ports[0]}/{self.ports[1]}")

    def start_controller(self, ns):
        """The cell's controller, simulated, speaking the cell's protocol on free ports."""
        self.ports = (free_port(), free_port(), free_port())
        args = [ns, f"_motion_port:={self.ports[0]}", f"_state_port:={self.ports[1]}"]
        if self.protocol == "motoros":
            args.append(f"_io_port:={self.ports[2]}")
        if self.protocol == "kuka_rsi":       # the control server listens (rsi/listen_port), the KRC4 sends
            import rospy
            rospy.set_param(f"{self.ns}/rsi/listen_address", "127.0.0.1")
            rospy.set_param(f"{self.ns}/rsi/listen_port", self.ports[0])
            # as with kuka_rsi_hw_interface, the RSI program starts once the ROS side listens:
            # start_rsi() runs it after the control server is up
            # RSI's 12 ms IPO mode (a KRC4 also runs 4 ms, IPO_FAST): a demo shares its cores with
            # every node of the stack, and the simulated KRC4 stops RSI after 100 late answers
            self.rsi_args = [ns, "_protocol:=kuka_rsi", f"_port:={self.ports[0]}", "_cycle:=0.012"]
            return
        self._start_sim(args)

    def start_rsi(self):
        """The simulated KRC4's RSI program, started once the control server listens."""
        if getattr(self, "rsi_args", None):
            self._start_sim(self.rsi_args)

    def _start_sim(self, args):
        node = self.hosts.node(self.master, "lfd_robot_control", "sim_controller_node", args,
                               name=f"sim_controller_{self.name}").start()
        self.nodes.append(node)
        node.wait_for_service(f"{self.ns}/sim_controller_node/ready", timeout=60)

    def enable(self):
        """robot_enable (MotoROS: START_TRAJ_MODE; the others need none), once the control
        server is connected."""
        import rospy
        from sensor_msgs.msg import JointState
        from std_srvs.srv import Trigger
        try:                            # joint_states flow once the controller's position is known
            rospy.wait_for_message(f"{self.ns}/joint_states", JointState, timeout=30.0)
        except rospy.ROSException:
            raise Failure(f"{self.ns}: no joint_states from the control server: is the controller reachable?")
        enable = rospy.ServiceProxy(f"{self.ns}/robot_enable", Trigger)
        deadline = time.monotonic() + 30.0
        while True:
            res = enable()
            if res.success:
                return
            if time.monotonic() > deadline:
                raise Failure(f"{self.ns}: robot_enable failed: {res.message}")
            time.sleep(0.2)

    def stop(self):
        stop_all(self.nodes)


class AddedCell(Cell):
    """A cell added while the demo runs, as a recorder would add it (--add-robot FILE): sent
    to the cell manager over the operator bridge (lfd_demo.added_cell), which generates it and
    starts its nodes in /NAME; the demo adds the cell's recorder bridge there. Simulated
    controller."""

    def __init__(self, name, path, master, log_dir, stack, hosts=None):
        self.name, self.ns = name, f"/{name}"
        self.controller, self.web, self.web_url, self.protocol = "simulated", False, None, ""
        self.hosts = hosts or LOCAL
        self.port = free_port()
        self.master, self.log_dir = master, log_dir
        self.path, self.stack = Path(path), stack
        self.nodes, self.result = [], {}

    def start(self):
        import rospy
        res, wall = self.stack.add(self.name, self.path, progress)
        if not res.success:
            raise Failure(f"{self.ns}: add_robot_cell {self.path.name}: {res.message}")
        progress(f"{self.ns}: {res.message} (the call {wall:.1f} s)")
        folder = self.stack.library / self.name
        parts = [p for p in os.environ.get("ROS_PACKAGE_PATH", "").split(os.pathsep) if p]
        if str(self.stack.library) not in parts:          # the cell is the package NAME_cell of the library
            os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join([str(self.stack.library)] + parts)
        _CELL_REFS[self.name] = str(folder)
        self.xacro, self.srdf, self.grasp = _generated_paths(self.name)
        self.protocol = rospy.get_param(f"{self.ns}/controller_protocol", "")
        node = self.hosts.node(self.master, "lfd_bridge", "tcp_bridge_node",
                               [f"__ns:={self.ns}", f"_tcp_port:={self.port}",
                                f"_task_library:={self.log_dir / ('tasks_' + self.name)}"] + self.hosts.bridge_args(),
                               name=f"tcp_bridge_node_{self.name}").start()
        self.nodes.append(node)
        node.wait_for_service(f"{self.ns}/start_recording", timeout=60)
        progress(f"{self.ns}: bridge on {self.hosts.bridge_ip}:{self.port} (the cell's nodes are the cell manager's)")


def record_and_plan(cell, events, sources):
    """As the recorder would: over the cell's TCP bridge, sync the workcell, record the
    demonstration, plan it. Returns (MTDF text, TaskPlanning-like response)."""
    from lfd_bridge.client import ConnectorClient, RecorderClient
    from lfd_scene_sync.synchronizer import SceneSynchronizer

    with ConnectorClient(host=cell.hosts.bridge_ip, port=cell.port, token=cell.hosts.token) as client:
        def send(request):
            return bool(client.call(f"{cell.ns}/apply_planning_scene", "moveit_msgs/ApplyPlanningScene",
                                    request, timeout=20).success)

        sync = SceneSynchronizer(send, frame_id="base_link")
        for source in sources:
            sync.register(source)
        first = sync.sync()
        if not first.success:
            raise Failure(f"{cell.ns}: the scene server refused the workcell")
        again = sync.sync()
        progress(f"{cell.ns}: workcell uploaded over the bridge ({len(first.added)} objects, "
                 f"{first.bytes} bytes; a second sync sent {again.bytes} bytes)")
        rec = RecorderClient(client, namespace=cell.ns)
        for ev in events:
            kind = ev["event"]
            unity = ev.get("frame", events[0].get("frame", "ros")) == "unity"
            pose = (ev.get("position"), ev.get("orientation"))
            if kind == "start":
                o = ev["origin"]
                res = rec.start(ev["task_name"], (o["position"], o["orientation"]), unity_frame=unity,
                                overwrite=True)
            elif kind == "grab":
                res = rec.grab(ev["object"], pose, unity_frame=unity)
            elif kind == "release":
                res = rec.release(ev["object"], pose, unity_frame=unity)
            elif kind == "complete":
                res = rec.complete()
            else:
                continue
            if not res.success:
                raise Failure(f"{cell.ns}: recording refused the {kind} event: {res.message}")
        name = events[0]["task_name"]
        mtdf_text = rec.get_task(name).mtdf
        progress(f"{cell.ns}: demonstration recorded through the recording service as task '{name}'")
        t0 = time.perf_counter()
        res = rec.plan(name, use_recorded_origin=True, planning_time=30.0, timeout=120)
        wall = time.perf_counter() - t0
    return mtdf_text, res, wall


def execute(cell, trajectory, timeout_margin=30.0):
    """joint_path_command on the cell's control server; records joint_states until the
    robot has reached the last point. Returns (times, positions (N, dof), names)."""
    import rospy
    from lfd_msgs.srv import CmdJointTrajectory
    from sensor_msgs.msg import JointState

    samples, lock = [], threading.Lock()

    def on_state(msg):
        with lock:
            samples.append((msg.header.stamp.to_sec() or time.time(), list(msg.name), list(msg.position)))

    sub = rospy.Subscriber(f"{cell.ns}/joint_states", JointState, on_state, queue_size=200)
    try:
        time.sleep(0.3)
        cmd = rospy.ServiceProxy(f"{cell.ns}/joint_path_command", CmdJointTrajectory)
        reply = cmd(trajectory)
        if reply.code.val != 1:
            raise Failure(f"{cell.ns}: joint_path_command refused the trajectory (code {reply.code.val})")
        duration = trajectory.points[-1].time_from_start.to_sec()
        goal = np.array(trajectory.points[-1].positions)
        deadline = time.monotonic() + duration + timeout_margin
        while time.monotonic() < deadline:
            time.sleep(0.1)
            with lock:
                if not samples:
                    continue
                t, names, pos = samples[-1]
            order = [names.index(n) for n in trajectory.joint_names]
            if np.abs(np.array(pos)[order] - goal).max() < 1e-4 and len(samples) > 10:
                break
        else:
            raise Failure(f"{cell.ns}: the robot did not reach the trajectory's end in time")
        time.sleep(0.3)
    finally:
        sub.unregister()
    with lock:
        names = samples[0][1]
        order = [names.index(n) for n in trajectory.joint_names]
        times = np.array([s[0] for s in samples])
        positions = np.array([np.array(s[2])[order] for s in samples])
    return times, positions, list(trajectory.joint_names)


def scene_placements(cell, targets, timeout=10.0):
    """Where the cell's scene server shows each box once scene_follower_node has applied the
    execution (nothing attached, every box near its place pose; waits up to `timeout` s):
    object -> (position error m, rotation error rad)."""
    import rospy
    from lfd_msgs.msg import PlanningSceneComponents as C
    from lfd_msgs.srv import GetPlanningScene
    from lfd_task_planner.task.scene_messages import pose_matrix
    from lfd_task_planner.transforms import rotation_angle_between
    get = rospy.ServiceProxy(f"{cell.ns}/get_planning_scene", GetPlanningScene)
    deadline = time.monotonic() + timeout
    while True:
        s = get(components=C(components=C.WORLD_OBJECT_GEOMETRY | C.ROBOT_STATE_ATTACHED_OBJECTS)).scene
        world = {o.id: pose_matrix(o.pose) for o in s.world.collision_objects}
        held = [a.object.id for a in s.robot_state.attached_collision_objects]
        errors = {k: (float(np.linalg.norm(world[k][:3, 3] - t[:3, 3])), rotation_angle_between(world[k][:3, :3], t[:3, :3]))
                  for k, t in targets.items() if k in world}
        if not held and len(errors) == len(targets) and all(e[0] <= 1e-3 for e in errors.values()):
            return errors
        if time.monotonic() > deadline:
            raise Failure(f"{cell.ns}: the planning scene did not follow the execution within {timeout:.0f} s: "
                          + (f"still attached {held}; " if held else "")
                          + ", ".join(f"{k} {e[0] * 1000:.1f} mm from its place" for k, e in errors.items()))
        time.sleep(0.1)


def placements_from_execution(model, tcp, trajectory, segments, ex_times, ex_positions, objects):
    """Where each box ended, from the executed joint states: the hand takes a box at the end
    of its 'close' stage and lets go at the end of 'release' (found in the executed motion
    by matching the planned point's configuration)."""
    from lfd_task_planner.transforms import invert
    poses = {k: v.pose.copy() for k, v in objects.items()}
    names = list(trajectory.joint_names)
    held = None

    def executed_state(point):
        target = np.array(trajectory.points[point].positions)
        k = int(np.argmin(np.abs(ex_positions - target).max(axis=1)))
        return dict(zip(names, ex_positions[k]))

    for seg in segments:
        if seg.stage not in ("close", "release"):
            continue
        t_tcp = model.link_transforms(executed_state(seg.last_point))[tcp]
        if seg.stage == "close":
            held = (seg.object_id, invert(t_tcp) @ poses[seg.object_id])
        elif held is not None:
            poses[held[0]] = t_tcp @ held[1]
            held = None
    return poses


def run(cells, keep=False, report_dir=None, controller="simulated", hosts=None, web=False, add_robots=()):
    from lfd_task_planner import mtdf
    from lfd_task_planner.transforms import pose_to_matrix, rotation_angle_between
    from .usecase import planner as core_planner
    from .usecase import workcell

    report_dir = Path(report_dir or REPO / "reports/demo")
    if report_dir.exists():
        shutil.rmtree(report_dir)
    report_dir.mkdir(parents=True)
    t_start = time.perf_counter()
    hosts = hosts or LOCAL
    master = RosMaster(host=hosts.master_host).start()
    ros_env = master.env()
    os.environ.update(ros_env)
    for key in ("ROS_IP", "ROS_HOSTNAME"):        # the one the master's host does not use
        if key not in ros_env:
            os.environ.pop(key, None)
    started, extra_nodes = [], []
    interrupted = {"flag": False}

    def on_sigint(signum, frame):
        interrupted["flag"] = True
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGINT, on_sigint)
    try:
        import rospy
        progress(f"rosmaster on {master.uri}")
        rospy.init_node("lfd_demo", anonymous=True, disable_signals=True)
        for i, name in enumerate(cells):
            cell = Cell(name, i, master, master.log_dir, controller, hosts, web)
            started.append(cell)
            cell.start()
        if add_robots:                   # --add-robot: through the cell manager, as a recorder would
            from .added_cell import CellManagerStack, cell_name
            stack = CellManagerStack(master, master.log_dir, report_dir / "cell_library", hosts, WORKCELL)
            extra_nodes.extend(stack.nodes)
            progress(f"cell manager (library {stack.library}) and the operator bridge on "
                     f"{hosts.bridge_ip}:{stack.port}")
            taken = set(cells)
            for path in add_robots:
                name = cell_name(path, taken)
                taken.add(name)
                cell = AddedCell(name, path, master, master.log_dir, stack, hosts)
                started.append(cell)
                cell.start()
        if hosts.distributed:
            check_hosts(hosts, master)
        events = read_events()
        sources = workcell_sources()
        objects, origin = workcell()
        for cell in started:
            text, res, wall = record_and_plan(cell, events, sources)
            if res.error_code.val != 1:
                raise Failure(f"{cell.ns}: planning failed: {res.message}")
            cell.result.update(mtdf=text, plan=res, wall=wall)
            progress(f"{cell.ns}: planned {len(res.trajectory.points)} points "
                     f"({res.trajectory.points[-1].time_from_start.to_sec():.1f} s) in {res.planning_seconds:.2f} s")
        progress("executing the plans through joint_path_command on "
                 + ("the simulated controllers" if controller == "simulated" else
                    ", ".join(f"{c.ns}: {c.protocol}" for c in started)))
        errors = []

        def run_cell(cell):
            try:
                cell.result["executed"] = execute(cell, cell.result["plan"].trajectory)
            except Exception as exc:  # noqa: BLE001 - reported below
                errors.append(exc)

        threads = [threading.Thread(target=run_cell, args=(c,), daemon=True) for c in started]
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        if errors:
            raise errors[0]
        task = mtdf.parse(started[0].result["mtdf"])
        rows = []
        for cell in started:
            planner = core_planner(cell.name) if cell.name in CELLS else _generated_planner(cell.name)
            plan = cell.result["plan"]
            ex_t, ex_q, names = cell.result["executed"]
            final = placements_from_execution(planner.model, planner.tcp, plan.trajectory, plan.segments,
                                              ex_t, ex_q, objects)
            worst_p, worst_r = 0.0, 0.0
            for kf in task.keyframes[1::2]:
                target = origin @ pose_to_matrix(kf.position, kf.orientation)
                worst_p = max(worst_p, float(np.linalg.norm(final[kf.object][:3, 3] - target[:3, 3])))
                worst_r = max(worst_r, rotation_angle_between(final[kf.object][:3, :3], target[:3, :3]))
            events_at = [(s.last_point, "attach" if s.stage == "close" else "detach", s.object_id,
                          planner.attach_link) for s in plan.segments if s.stage in ("close", "release")]
            planned_q = np.array([p.positions for p in plan.trajectory.points])
            clearance, pair = report.arm_clearance(planner.model, planner.checker.checker._allowed, objects,
                                                   names, planned_q, events_at, planner.gripper_links)
            in_scene = scene_placements(cell, {kf.object: origin @ pose_to_matrix(kf.position, kf.orientation)
                                               for kf in task.keyframes[1::2]})
            progress(f"{cell.ns}: the planning scene followed the execution: every box where it was set down "
                     f"(at most {max(e[0] for e in in_scene.values()) * 1000:.3f} mm from its place pose), "
                     f"nothing attached")
            settled = physics_check(planner, plan, events_at, objects, task, origin)
            progress(f"{cell.ns}: {settled.message}")
            cell.result.update(final=final, placement=(worst_p, worst_r), clearance=(clearance, pair),
                               physics=settled)
            rows.append((cell.name, plan.planning_seconds, plan.trajectory.points[-1].time_from_start.to_sec(),
                         len(plan.trajectory.points), clearance, worst_p, worst_r))
            write_report(report_dir, cell, planner, final, names, ex_t, ex_q)
        print("\n| robot | planning time (s) | trajectory duration (s) | points | min clearance to obstacles (m) "
              "| final placement error (mm / rad) |")
        print("|---|---:|---:|---:|---:|---:|")
        for name, plan_s, dur, n, clr, ep, er in rows:
            print(f"| {name} | {plan_s:.3f} | {dur:.2f} | {n} | {clr:.3f} | {ep * 1000:.3f} / {er:.4f} |")
        print()
        for name, _, _, _, _, ep, er in rows:
            if ep > 1e-3 or er > 0.01:
                raise Failure(f"/{name}: a box ended {ep * 1000:.2f} mm / {er:.4f} rad from its place pose")
        (report_dir / "task.mtdf.yaml").write_text(started[0].result["mtdf"])
        if hosts.distributed:
            for letter, dev, rx, tx in hosts.traffic():
                progress(f"host {letter} {dev}: received {rx} bytes, sent {tx} bytes" if dev else
                         f"host {letter}: interface counters not readable")
        progress(f"report written to {report_dir} ({time.perf_counter() - t_start:.1f} s in all)")
        if web:
            for cell in started:
                progress(f"{cell.ns}: web twin at {cell.web_url}: demonstrate with the mouse, Plan, Execute")
        if keep or web:
            progress("running for inspection; in another shell: source scripts/env.sh && "
                     f"{hosts.shell_prefix()}ROS_MASTER_URI={master.uri} rosrun rviz rviz -d src/lfd_demo/rviz/cell.rviz "
                     f"__ns:=/{cells[0]} /tf:=/{cells[0]}/tf /tf_static:=/{cells[0]}/tf_static ; Ctrl-C stops")
            while True:
                time.sleep(1.0)
        return 0
    except KeyboardInterrupt:
        progress("interrupted")
        return 130
    except Failure as exc:
        progress(f"FAILED: {exc}")
        return 1
    finally:
        signal.signal(signal.SIGINT, previous)
        stop_all([node for cell in started for node in cell.nodes] + extra_nodes)
        master.stop()
        progress("stopped every process it started")


def check_hosts(hosts, master):
    """Every node's URI (where its peers connect to it) names the host it should run on."""
    for h in sorted(hosts.hosts.values(), key=lambda h: h.letter):
        progress(h.describe())
    wrong = []
    for name, uri, found, expected in hosts.graph(master.uri):
        progress(f"  node {name} at {uri} (host {found or '?'})")
        if found != expected:
            wrong.append(f"{name} at {uri} (expected host {expected})")
    if wrong:
        raise Failure("nodes on the wrong host: " + "; ".join(wrong))


def physics_check(planner, plan, events, objects, task, origin):
    """The plan played in MuJoCo (lfd_task_planner.physics): does the stack stand."""
    from lfd_task_planner.physics import check_plan
    from lfd_task_planner.physics.check import place_targets
    from lfd_task_planner.task.trajectory import Segment, Trajectory
    pts = plan.trajectory.points
    q = np.array([p.positions for p in pts])
    traj = Trajectory(list(plan.trajectory.joint_names), np.array([p.time_from_start.to_sec() for p in pts]), q,
                      np.array([p.velocities for p in pts]), np.zeros_like(q),
                      [Segment(s.keyframe_index, s.keyframe_type, s.object_id, s.stage, s.first_point, s.last_point)
                       for s in plan.segments])
    return check_plan(planner.model, objects, traj, events, place_targets(task, origin))


def write_report(folder, cell, planner, final, names, ex_t, ex_q):
    """Pictures, the joint plot and the trajectories (planned and executed) of one cell."""
    plan = cell.result["plan"]
    last = dict(zip(names, ex_q[-1]))
    report.render(folder / f"{cell.name}_final.png", f"{cell.name}: final state (executed)",
                  report.robot_meshes(planner.model, last) + report.object_meshes(
                      {k: _with_pose(v, final[k]) for k, v in _objects().items()}))
    stack = {k: _with_pose(v, final[k]) for k, v in _objects().items() if k != "table"}
    centre = np.mean([p.pose[:3, 3] for p in stack.values()], axis=0)
    report.render(folder / f"{cell.name}_stack.png", f"{cell.name}: the stack", report.object_meshes(stack),
                  focus=centre, elev=12)
    settled = cell.result.get("physics")
    if settled is not None:
        poses = {k: (o.final if o.final is not None else final[k]) for k, o in settled.objects.items()}
        shown = {k: _with_pose(v, poses.get(k, final[k])) for k, v in _objects().items() if k != "table"}
        report.render(folder / f"{cell.name}_settled.png",
                      f"{cell.name}: after the task and 2 s of settling (MuJoCo): "
                      + ("everything stands" if settled.ok else "; ".join(o.verdict for o in settled.problems)),
                      report.object_meshes(shown), focus=centre, elev=12)
    report.plot_joints(folder / f"{cell.name}_joints.png", f"{cell.name}: executed joint positions",
                       ex_t - ex_t[0], ex_q, names)
    pts = plan.trajectory.points
    report.write_yaml(folder / f"{cell.name}_planned_trajectory.yaml", {
        "segments": [{"keyframe": s.keyframe_index, "type": s.keyframe_type, "object": s.object_id,
                      "stage": s.stage, "points": [s.first_point, s.last_point]} for s in plan.segments],
        **report.trajectory_dict(plan.trajectory.joint_names, [p.time_from_start.to_sec() for p in pts],
                                 np.array([p.positions for p in pts]), np.array([p.velocities for p in pts]))})
    report.write_yaml(folder / f"{cell.name}_executed_joint_states.yaml",
                      report.trajectory_dict(names, ex_t - ex_t[0], ex_q))
    export_native_program(folder, cell, planner)
    (folder / f"{cell.name}_summary.json").write_text(json.dumps({
        "planning_seconds": plan.planning_seconds, "points": len(pts),
        "duration": pts[-1].time_from_start.to_sec(), "clearance_m": cell.result["clearance"][0],
        "placement_error_m": cell.result["placement"][0], "placement_error_rad": cell.result["placement"][1],
        "physics": None if cell.result.get("physics") is None else {
            "stands": cell.result["physics"].ok, "message": cell.result["physics"].message,
            "objects": {k: {"verdict": o.verdict, "error_m": o.error, "slip_m": o.slip}
                        for k, o in cell.result["physics"].objects.items()}}},
        indent=2))


NATIVE_PROGRAMS = {"gp8": ("inform", "gp8.JBI"), "irb1600": ("rapid", "irb1600.mod")}
NATIVE_SUFFIX = {"rapid": ".mod", "inform": ".JBI", "krl": ".src", "tp": ".ls"}
_CELL_REFS = {}                 # cell name -> how --robots named it (a folder, package:// or a name)


#: --robots' help, the local demo's and the multi-host demo's (lfd_demo.multihost)
ROBOTS_HELP = ("comma-separated cells (default: both): names (robots/NAME, or a package NAME_cell on "
               "ROS_PACKAGE_PATH, as generate_cell makes), folders or package:// URIs")


def cells_from(robots):
    """The cell names of a --robots value (comma-separated folders, package:// URIs or names),
    each found with lfd_task_planner.description.cell.locate and remembered for run() (its
    files, and its planner from the SRDF's chain for a cell not of lfd_robots). CellError
    when one is not found or a cell is named twice."""
    from lfd_task_planner.description.cell import CellError, locate
    cells = []
    for ref in (c.strip() for c in robots.split(",") if c.strip()):
        files = locate(ref)
        if files.name in cells:
            raise CellError(f"cell '{files.name}' given twice")
        _CELL_REFS[files.name] = ref
        cells.append(files.name)
    if not cells:
        raise CellError("no cell given: name one or more, e.g. --robots " + ",".join(CELLS))
    return cells


def _cell_files(name):
    from lfd_task_planner.description.cell import locate
    return locate(_CELL_REFS.get(name, name))


def _generated_paths(name):
    """(xacro, srdf, grasp_data) of a cell that is not one of lfd_robots' own (a generated cell
    anywhere on ROS_PACKAGE_PATH, or a folder)."""
    files = _cell_files(name)
    return files.xacro, files.srdf, files.grasp_data


def _generated_planner(name):
    from .compare import make_planner
    return make_planner(_cell_files(name))[0]


def export_native_program(folder, cell, planner):
    """The cell's plan as the program its controller runs without ROS (docs/export.md):
    reduced to joint moves, each checked against the scene again before it is written."""
    from lfd_task_planner.export import ExportError, export_program
    if cell.name in NATIVE_PROGRAMS:
        fmt, filename = NATIVE_PROGRAMS[cell.name]
        where = cell.name
    else:                                   # a generated cell: its vendor's format, when it has one
        from lfd_task_planner.export import vendor_formats
        where = _cell_files(cell.name).root
        formats = vendor_formats(where)[0]
        if len(formats) != 1 or not (where / "config" / "export.yaml").is_file():
            return
        fmt, filename = formats[0], f"{cell.name}{NATIVE_SUFFIX[formats[0]]}"
    try:
        exported = export_program(folder / f"{cell.name}_planned_trajectory.yaml", where, fmt,
                                  folder / filename, objects=_objects(), planner=planner)
    except ExportError as exc:
        raise Failure(f"/{cell.name}: program export refused: {exc}") from None
    progress(exported.summary())
    for warning in exported.warnings:          # gp8: its pulse ratios are examples
        progress(f"warning: {warning}")


_OBJECTS = {}


def _objects():
    if not _OBJECTS:
        from .usecase import workcell
        _OBJECTS.update(workcell()[0])
    return _OBJECTS


def _with_pose(obj, pose):
    import dataclasses
    return dataclasses.replace(obj, pose=pose)        # keeps type and colour


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--robots", default=",".join(CELLS), help=ROBOTS_HELP)
    parser.add_argument("--keep", action="store_true", help="keep everything running for inspection")
    parser.add_argument("--report", default=None, help="report folder (default reports/demo)")
    parser.add_argument("--web", action="store_true",
                        help="also start each cell's web twin (a browser page to demonstrate, plan and watch), "
                             "print its URL and stay up afterwards (as --keep)")
    parser.add_argument("--controller", choices=("simulated", "simple_message"), default="simulated",
                        help="simulated: in-process robots; simple_message: each cell's vendor protocol "
                             "(robots/*/config/controller.yaml) to a simulated controller of that protocol")
    parser.add_argument("--add-robot", action="append", default=[], metavar="XACRO|URDF",
                        help="also add this robot (its robot xacro or a URDF; its support package on "
                             "ROS_PACKAGE_PATH) through the cell manager, as a recorder would: URDF text and "
                             "meshes over the operator bridge; repeatable; simulated controller")
    args = parser.parse_args(argv)
    for path in args.add_robot:
        if not Path(path).is_file():
            parser.error(f"--add-robot {path}: no such file (give the robot's xacro or a URDF)")
    from lfd_task_planner.description.cell import CellError
    try:
        cells = cells_from(args.robots)
    except CellError as exc:
        parser.error(f"--robots: {exc}")
    return run(cells, args.keep, args.report, args.controller, web=args.web,
               add_robots=[Path(p).resolve() for p in args.add_robot])


if __name__ == "__main__":
    sys.exit(main())
