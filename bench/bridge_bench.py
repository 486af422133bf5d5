"""TCP bridge benchmark (not a test): a real rosmaster, the gp8 kinematics_node and the
tcp_bridge_node (both started with rosrun), and the connector-side client of lfd_bridge
acting as Unity. Prints Markdown tables:

1. service round trip: compute_fk through the bridge against direct rospy calls;
2. joint_states at 100 Hz fanned out to 10 clients (messages lost, latency);
3. throughput of 10 MB messages: std_msgs/UInt8MultiArray both ways, and a
   CollisionObject with a 10 MB mesh from the client into ROS;
4. the bridge process's memory (VmRSS and its peak VmHWM from /proc/<pid>/status) after
   each part, and with 31 connections that each announce a 64 MiB frame and send 28 bytes.

    source scripts/env.sh && python bench/bridge_bench.py [--seconds 60] [--calls 1000]
"""
import argparse
import io
import multiprocessing
import os
import statistics
import struct
import sys
import threading
import time
from pathlib import Path

from markdown import out, table

REPO = Path(__file__).resolve().parents[1]
MB = 1e6


def pct(values, q):
    values = sorted(values)
    if not values:
        return float("nan")
    return values[min(len(values) - 1, int(round(q / 100.0 * (len(values) - 1))))]


def serialized(msg):
    b = io.BytesIO()
    msg.serialize(b)
    return b.getvalue()


# ---- 2. fan-out clients run in their own process (no GIL shared with the publisher) ----------
def fanout_worker(port, clients, topic, expected, seconds, conn):
    from lfd_bridge.client import ConnectorClient
    from sensor_msgs.msg import JointState
    latencies = [[] for _ in range(clients)]
    counts = [0] * clients
    seqs = [[] for _ in range(clients)]

    def make_cb(i):
        def cb(raw):
            now = time.time()
            msg = JointState().deserialize(raw)
            latencies[i].append(now - msg.header.stamp.to_sec())
            seqs[i].append(msg.header.seq)
            counts[i] += 1
        return cb
    # a direct rospy subscriber in the same process, for reference
    import rospy
    rospy.init_node("bridge_bench_reference", anonymous=True, disable_signals=True)
    ref = {"lat": [], "seqs": []}

    def on_ref(msg):
        ref["lat"].append(time.time() - msg.header.stamp.to_sec())
        ref["seqs"].append(msg.header.seq)
    rospy.Subscriber(topic, JointState, on_ref, queue_size=1000, tcp_nodelay=True)
    cs = []
    for i in range(clients):
        c = ConnectorClient(port=port)
        c.subscribe(topic, "sensor_msgs/JointState", callback=make_cb(i), raw=True)
        c.ping()
        cs.append(c)
    conn.send("ready")
    conn.recv()                                  # the publisher is done
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and min(counts) < expected.value:
        time.sleep(0.05)
    for c in cs:
        c.close()
    conn.send({"counts": counts, "latencies": latencies, "seqs": seqs, "ref": ref})


def memory(pid):
    """(VmRSS, VmHWM) of the process in MiB."""
    values = {}
    for line in open(f"/proc/{pid}/status"):
        key, _, rest = line.partition(":")
        if key in ("VmRSS", "VmHWM"):
            values[key] = int(rest.split()[0]) / 1024.0
    return values["VmRSS"], values["VmHWM"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=60.0, help="duration of the joint_states fan-out (60)")
    ap.add_argument("--clients", type=int, default=10, help="fan-out clients (10)")
    ap.add_argument("--rate", type=float, default=100.0, help="joint_states rate in Hz (100)")
    ap.add_argument("--calls", type=int, default=1000, help="service calls per mode (1000)")
    ap.add_argument("--blob-mb", type=float, default=10.0, help="size of the large messages in MB (10)")
    ap.add_argument("--blobs", type=int, default=20, help="large messages per direction (20)")
    args = ap.parse_args()

    from lfd_demo import usecase
    from lfd_demo.processes import Node, RosMaster
    from lfd_task_planner.description.model import expand_xacro

    master = RosMaster().start()
    os.environ.update({k: v for k, v in master.env().items()
                       if k in ("ROS_MASTER_URI", "ROS_HOME", "ROS_LOG_DIR", "ROS_IP")})
    os.environ.pop("ROS_HOSTNAME", None)
    nodes = []
    try:
        import rospy
        from lfd_bridge.client import ConnectorClient
        from lfd_msgs.msg import MoveItErrorCodes
        from lfd_msgs.srv import GetPositionFK, GetPositionFKRequest
        from sensor_msgs.msg import JointState

        rospy.init_node("bridge_bench", anonymous=True, disable_signals=True)
        xacro, srdf, _ = usecase.cell_paths("gp8")
        rospy.set_param("/gp8/robot_description", expand_xacro(xacro))
        rospy.set_param("/gp8/robot_description_semantic", srdf.read_text())
        kin = Node(master, "lfd_task_planner", "kinematics_node", ["__ns:=/gp8"], name="bench_kin").start()
        bridge = Node(master, "lfd_bridge", "tcp_bridge_node",
                      ["__name:=bench_bridge", "_tcp_port:=0", "_extra_subscribe:=[/bench/**]",
                       "_extra_publish:=[/bench/**]",
                       "_recording_services:=false", f"_max_frame_bytes:={int(4 * args.blob_mb * MB)}"],
                      name="bench_bridge").start()
        nodes += [kin, bridge]
        kin.wait_for_service("/gp8/compute_fk", timeout=90)
        bridge.wait_for_service("/bench_bridge/ready", timeout=30)
        while not rospy.has_param("/bench_bridge/bound_port"):
            time.sleep(0.05)
        port = rospy.get_param("/bench_bridge/bound_port")
        out(f"# TCP bridge benchmark\n\nrosmaster {master.uri}, bridge 127.0.0.1:{port}, "
            f"{os.cpu_count()} cores, Python {sys.version.split()[0]}\n")
        mem_rows = [["after start"] + [f"{v:.1f}" for v in memory(bridge.proc.pid)]]

        # ---- 1. service round trip ---------------------------------------------------------
        req = GetPositionFKRequest()
        req.header.frame_id = "base_link"
        req.fk_link_names = ["tool0"]
        req.robot_state.joint_state.name = ["joint_1_s", "joint_2_l", "joint_3_u", "joint_4_r", "joint_5_b",
                                            "joint_6_t"]
        req.robot_state.joint_state.position = [0.1, 0.2, -0.3, 0.4, 0.5, 0.6]
        rows = []

        def timed(label, fn):
            for _ in range(20):
                fn()
            times, ok = [], 0
            for _ in range(args.calls):
                t0 = time.perf_counter()
                res = fn()
                times.append(time.perf_counter() - t0)
                ok += res.error_code.val == MoveItErrorCodes.SUCCESS
            rows.append([label, args.calls, f"{100.0 * ok / args.calls:.1f}",
                         f"{statistics.median(times) * 1e3:.3f}", f"{pct(times, 99) * 1e3:.3f}",
                         f"{max(times) * 1e3:.3f}"])

        for persistent in (True, False):
            proxy = rospy.ServiceProxy("/gp8/compute_fk", GetPositionFK, persistent=persistent)
            timed(f"direct rospy ServiceProxy ({'persistent' if persistent else 'non-persistent'})",
                  lambda: proxy(req))
            proxy.close()
        with ConnectorClient(port=port) as c:
            c.register_service("/gp8/compute_fk", "moveit_msgs/GetPositionFK")
            timed("through the bridge (connector client, moveit_msgs/GetPositionFK)",
                  lambda: c.call("/gp8/compute_fk", "moveit_msgs/GetPositionFK", req, register=False))
        mem_rows.append([f"after {args.calls} calls"] + [f"{v:.1f}" for v in memory(bridge.proc.pid)])
        out("## 1. Service round trip: compute_fk (gp8 kinematics_node)\n")
        table(["path", "calls", "success %", "median ms", "p99 ms", "max ms"], rows, ["l"] + ["r"] * 5)

        # ---- 2. joint_states fan-out ---------------------------------------------------------
        topic = "/gp8/joint_states"
        pub = rospy.Publisher(topic, JointState, queue_size=100, tcp_nodelay=True)
        ctx = multiprocessing.get_context("spawn")
        expected = ctx.Value("i", 1 << 30)
        here, there = ctx.Pipe()
        worker = ctx.Process(target=fanout_worker, args=(port, args.clients, topic, expected, args.seconds, there))
        worker.start()
        assert here.recv() == "ready"
        deadline = time.monotonic() + 10
        while pub.get_num_connections() < 2 and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(0.3)
        msg = JointState(name=["joint_1_s", "joint_2_l", "joint_3_u", "joint_4_r", "joint_5_b", "joint_6_t"],
                         position=[0.0] * 6, velocity=[0.0] * 6, effort=[0.0] * 6)
        period, n = 1.0 / args.rate, int(round(args.seconds * args.rate))
        start = time.monotonic()
        for i in range(n):
            target = start + i * period
            delay = target - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            msg.header.stamp = rospy.Time.from_sec(time.time())
            msg.position = [0.001 * i] * 6
            pub.publish(msg)
        published_s = time.monotonic() - start
        expected.value = n
        here.send("done")
        result = here.recv()
        worker.join(10)
        pub.unregister()
        counts = result["counts"]
        lat = [x for per in result["latencies"] for x in per]
        in_order = all(s == sorted(s) and len(set(s)) == len(s) for s in result["seqs"])
        ref = result["ref"]
        ref_in_order = ref["seqs"] == sorted(ref["seqs"])
        out(f"## 2. joint_states at {args.rate:g} Hz to {args.clients} clients for {args.seconds:g} s "
            f"(published at {n / published_s:.1f} Hz)\n")
        table(["subscribers", "published", "received (min per subscriber)", "received (all)", "lost", "in order",
               "latency median ms", "p99 ms", "max ms"],
              [[f"{args.clients} bridge clients", n, min(counts), sum(counts), n * args.clients - sum(counts),
                "yes" if in_order else "NO", f"{pct(lat, 50) * 1e3:.2f}", f"{pct(lat, 99) * 1e3:.2f}",
                f"{max(lat) * 1e3:.2f}"],
               ["1 direct rospy subscriber (reference, same process as the clients)", n, len(ref["lat"]),
                len(ref["lat"]), n - len(ref["lat"]), "yes" if ref_in_order else "NO",
                f"{pct(ref['lat'], 50) * 1e3:.2f}", f"{pct(ref['lat'], 99) * 1e3:.2f}",
                f"{max(ref['lat'] or [0]) * 1e3:.2f}"]])
        lost = n * args.clients - sum(counts)
        out(f"target: 0 messages lost -> {'met' if lost == 0 and in_order else f'NOT met ({lost} lost)'}\n")
        mem_rows.append([f"after the fan-out ({args.clients} clients)"] + [f"{v:.1f}" for v in memory(bridge.proc.pid)])

        # ---- 3. large messages ------------------------------------------------------------------
        size = int(args.blob_mb * MB)
        rows = []
        from std_msgs.msg import UInt8MultiArray
        blob = UInt8MultiArray(data=bytes(size))
        blob_body = serialized(blob)

        def measure_into_ros(label, topic, type_name, body, count):
            got, done = [], threading.Event()

            def cb(m):
                got.append((time.perf_counter(), len(m._buff)))
                if len(got) >= count:
                    done.set()
            sub = rospy.Subscriber(topic, rospy.AnyMsg, cb, buff_size=1 << 24, tcp_nodelay=True)
            with ConnectorClient(port=port, timeout=30) as c:
                c.advertise(topic, type_name, queue_size=count)
                c.ping()
                deadline = time.monotonic() + 10
                while sub.get_num_connections() < 1 and time.monotonic() < deadline:
                    time.sleep(0.05)
                time.sleep(0.3)         # the publisher side adds the connection a moment later
                t0 = time.perf_counter()
                for _ in range(count):
                    c.publish(topic, body)
                done.wait(60)
            sub.unregister()
            if got:
                secs = got[-1][0] - t0
                rows.append([label, f"{len(body) / MB:.1f}", count, len(got),
                             f"{sum(n for _, n in got) / MB / secs:.1f}", f"{secs / len(got) * 1e3:.0f}"])

        def measure_to_client(label, topic, type_name, msg, count):
            pub = rospy.Publisher(topic, type(msg), queue_size=count, tcp_nodelay=True)
            with ConnectorClient(port=port, timeout=30) as c:
                got, done = [], threading.Event()

                def cb(raw):
                    got.append((time.perf_counter(), len(raw)))
                    if len(got) >= count:
                        done.set()
                c.subscribe(topic, type_name, callback=cb, raw=True)
                c.ping()
                deadline = time.monotonic() + 10
                while pub.get_num_connections() < 1 and time.monotonic() < deadline:
                    time.sleep(0.05)
                t0 = time.perf_counter()
                for _ in range(count):
                    pub.publish(msg)
                done.wait(60)
            pub.unregister()
            if got:
                secs = got[-1][0] - t0
                rows.append([label, f"{got[0][1] / MB:.1f}", count, len(got),
                             f"{sum(n for _, n in got) / MB / secs:.1f}", f"{secs / len(got) * 1e3:.0f}"])

        def measure_direct(label, topic, msg, count):
            got, done = [], threading.Event()

            def cb(m):
                got.append((time.perf_counter(), len(m._buff)))
                if len(got) >= count:
                    done.set()
            sub = rospy.Subscriber(topic, rospy.AnyMsg, cb, buff_size=1 << 24, tcp_nodelay=True)
            pub = rospy.Publisher(topic, type(msg), queue_size=count, tcp_nodelay=True)
            deadline = time.monotonic() + 10
            while pub.get_num_connections() < 1 and time.monotonic() < deadline:
                time.sleep(0.05)
            t0 = time.perf_counter()
            for _ in range(count):
                pub.publish(msg)
            done.wait(60)
            sub.unregister()
            pub.unregister()
            if got:
                secs = got[-1][0] - t0
                rows.append([label, f"{got[0][1] / MB:.1f}", count, len(got),
                             f"{sum(n for _, n in got) / MB / secs:.1f}", f"{secs / len(got) * 1e3:.0f}"])

        measure_direct("UInt8MultiArray, rospy -> rospy (no bridge, reference)", "/bench/direct", blob, args.blobs)
        measure_into_ros("UInt8MultiArray, client -> bridge -> ROS", "/bench/blob_in", "std_msgs/UInt8MultiArray",
                         blob_body, args.blobs)
        measure_to_client("UInt8MultiArray, ROS -> bridge -> client", "/bench/blob_out", "std_msgs/UInt8MultiArray",
                          blob, args.blobs)
        mesh_body = big_mesh_object(size)
        measure_into_ros("CollisionObject (mesh), client -> bridge -> ROS", "/bench/collision_object",
                         "moveit_msgs/CollisionObject", mesh_body, args.blobs)
        out(f"## 3. Large messages ({args.blob_mb:g} MB) through the bridge\n")
        table(["message, path", "MB each", "sent", "received", "MB/s", "ms per message"], rows,
              ["l"] + ["r"] * 5)
        time.sleep(1.0)
        mem_rows.append(["after the large messages"] + [f"{v:.1f}" for v in memory(bridge.proc.pid)])

        # ---- 4. memory -----------------------------------------------------------------------
        import socket
        hangers = []
        for _ in range(31):                     # ~max_clients 32, less the one below
            s = socket.create_connection(("127.0.0.1", port))
            s.sendall(bytes(8) + struct.pack("<I", 11) + b"/bench/hang" + struct.pack("<I", 40 * 1000 * 1000) +
                      b"x" * 28)
            hangers.append(s)
        with ConnectorClient(port=port) as c:   # the 32nd connection is still served
            c.ping()
        time.sleep(1.0)
        hang_rss = memory(bridge.proc.pid)
        for s in hangers:
            s.close()
        mem_rows.append(["31 connections announcing 40 MB (the frame limit here) and sending 28 bytes",
                         f"{hang_rss[0]:.1f}", f"{hang_rss[1]:.1f}"])
        out("## 4. Bridge process memory\n")
        table(["when", "VmRSS MiB", "VmHWM (peak) MiB"], mem_rows, ["l", "r", "r"])
    finally:
        for n in reversed(nodes):
            n.stop()
        master.stop()


def mesh_object_body(vertices, triangles):
    """Serialized CollisionObject 'big_mesh' with one mesh, the mesh arrays written with
    numpy (genpy would take seconds for a 10 MB mesh)."""
    import numpy as np
    from geometry_msgs.msg import Pose
    from lfd_msgs.msg import CollisionObject
    head = CollisionObject(id="big_mesh", operation=CollisionObject.ADD)
    head.header.frame_id, head.pose.orientation.w = "base_link", 1.0
    head.mesh_poses = [Pose()]
    without = serialized(head)
    # the fields from the meshes count on: 6 empty arrays' counts and the operation byte,
    # with one mesh pose (56 bytes) in the mesh_poses array
    prefix = without[:len(without) - (6 * 4 + 1 + 56)]
    rest = without[len(prefix) + 4:]
    mesh = struct.pack("<I", len(triangles)) + np.ascontiguousarray(triangles, "<u4").tobytes() + \
        struct.pack("<I", len(vertices)) + np.ascontiguousarray(vertices, "<f8").tobytes()
    return prefix + struct.pack("<I", 1) + mesh + rest


def big_mesh_object(size):
    """About `size` bytes: vertices and triangles in equal numbers (36 bytes each);
    the numpy writer is checked against genpy on a small mesh first."""
    import numpy as np
    from geometry_msgs.msg import Point
    from lfd_bridge.wire import check
    from lfd_msgs.msg import CollisionObject
    from shape_msgs.msg import Mesh, MeshTriangle
    rng = np.random.default_rng(1)
    v, t = rng.random((5, 3)), rng.integers(0, 5, (5, 3))
    small = CollisionObject(id="big_mesh", operation=CollisionObject.ADD)
    small.header.frame_id, small.pose.orientation.w = "base_link", 1.0
    small.meshes = [Mesh(triangles=[MeshTriangle([int(i) for i in row]) for row in t],
                         vertices=[Point(*row) for row in v])]
    from geometry_msgs.msg import Pose
    small.mesh_poses = [Pose()]
    assert mesh_object_body(v, t) == serialized(small)
    n = size // 36
    body = mesh_object_body(rng.random((n, 3)), np.arange(3 * n).reshape(n, 3) % n)
    check(CollisionObject, body)
    return body


if __name__ == "__main__":
    main()
