#!/usr/bin/env python3
"""Soak benchmark of the task planner node (issue 24.4): one task_planner_node (rosrun, with
its scene server, on a master of its own) answers the use case over and over through
compute_motion_plan_from_task; the node's resident memory (VmRSS of its process) is printed
every --every plans, and the growth after the warm-up plans is the figure (target: < 10 MB
over 10,000 plans). Every answer must be SUCCESS. Prints Markdown.

Run: source scripts/env.sh && python bench/soak_bench.py [--plans 10000] [--every 1000]
     [--warmup 100] [--cell gp8]
     python bench/soak_bench.py --quick        # 1,000 plans, memory every 100 (~5 min)
"""
import argparse
import os
import statistics
import sys
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ORIGIN = (0.309, 0.534, -0.001)


def rss_mb(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise RuntimeError(f"no VmRSS for process {pid}")


def python_pid(pid):
    """The process running the node: rosrun execs it, but a wrapper may stay in between."""
    for _ in range(50):
        try:
            cmd = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            break
        if any(b"task_planner_node" in c for c in cmd) and any(b"python" in c for c in cmd):
            return pid
        children = [int(p) for p in os.listdir("/proc") if p.isdigit() and _ppid(int(p)) == pid]
        if not children:
            time.sleep(0.1)
            continue
        pid = children[0]
    return pid


def _ppid(pid):
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return -1


def main():
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--plans", type=int, default=10000)
    parser.add_argument("--every", type=int, default=1000)
    parser.add_argument("--warmup", type=int, default=100, help="plans before the reference reading")
    parser.add_argument("--cell", default="gp8")
    parser.add_argument("--quick", action="store_true", help="--plans 1000 --every 100")
    args = parser.parse_args()
    if args.quick:
        args.plans, args.every = 1000, 100
    from lfd_demo import usecase
    from lfd_demo.processes import Node, RosMaster
    from lfd_task_planner.description.model import expand_xacro

    xacro, srdf, grasp = usecase.cell_paths(args.cell)
    ns = f"/{args.cell}"
    master, nodes = RosMaster().start(), []
    try:
        os.environ.update({k: v for k, v in master.env().items()
                           if k in ("ROS_MASTER_URI", "ROS_HOME", "ROS_LOG_DIR", "ROS_IP")})
        os.environ.pop("ROS_HOSTNAME", None)
        import rospy
        from geometry_msgs.msg import Pose
        from lfd_msgs.srv import TaskPlanning
        rospy.init_node("soak_bench", anonymous=True, disable_signals=True)
        rospy.set_param(f"{ns}/robot_description", expand_xacro(str(xacro)))
        rospy.set_param(f"{ns}/robot_description_semantic", srdf.read_text())
        scene = Node(master, "lfd_scene_sync", "scene_server_node",
                     [f"__ns:={ns}", f"_scene_file:={usecase.WORKCELL}"], name="soak_scene").start()
        nodes.append(scene)
        t0 = time.perf_counter()
        planner = Node(master, "lfd_task_planner", "task_planner_node",
                       [f"__ns:={ns}", f"_grasp_data:={grasp}"], name="soak_planner").start()
        nodes.append(planner)
        scene.wait_for_service(f"{ns}/get_planning_scene", timeout=120)
        planner.wait_for_service(f"{ns}/compute_motion_plan_from_task", timeout=300)
        up = time.perf_counter() - t0
        pid = python_pid(planner.proc.pid)
        call = rospy.ServiceProxy(f"{ns}/compute_motion_plan_from_task", TaskPlanning, persistent=True)
        text = (REPO / "tests/data/usecase_task.mtdf.yaml").read_text()
        origin = Pose()
        origin.position.x, origin.position.y, origin.position.z = ORIGIN
        origin.orientation.w = 1.0
        cpu = os.cpu_count()
        load = os.getloadavg()
        print("# Soak benchmark (bench/soak_bench.py)\n")
        print(f"- {args.cell}: task_planner_node up in {up:.1f} s (pid {pid}); {args.plans} plans of the use case "
              f"through compute_motion_plan_from_task, resident memory every {args.every}; {cpu} cores, "
              f"load average at the start {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f}\n")
        print("| plans | resident MB | growth since the warm-up MB | median s per plan (last stretch) |")
        print("|---:|---:|---:|---:|")
        print(f"| 0 | {rss_mb(pid):.1f} | | |")
        sys.stdout.flush()
        ref, times, failures = None, [], 0
        for i in range(1, args.plans + 1):
            t = time.perf_counter()
            res = call(text, origin, 30.0)
            times.append(time.perf_counter() - t)
            if res.error_code.val != 1:
                failures += 1
                if failures <= 3:
                    print(f"|   plan {i} failed: {res.message[:120]} |")
            if i == args.warmup:
                ref = rss_mb(pid)
                print(f"| {i} (warm-up done) | {ref:.1f} | 0.0 | {statistics.median(times):.3f} |")
                times = []
            if i % args.every == 0 and i != args.warmup:
                now = rss_mb(pid)
                growth = "" if ref is None else f"{now - ref:+.1f}"
                print(f"| {i} | {now:.1f} | {growth} | {statistics.median(times) if times else float('nan'):.3f} |")
                times = []
                sys.stdout.flush()
        end = rss_mb(pid)
        load = os.getloadavg()
        print(f"\n- growth after the warm-up ({args.warmup} plans): {end - ref:+.1f} MB over "
              f"{args.plans - args.warmup} plans ({1024 * (end - ref) / max(1, args.plans - args.warmup):+.2f} KB "
              f"per plan); failures: {failures}; load average at the end {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f}")
        print(f"- target growth < 10 MB: {'met' if end - ref < 10 and not failures else 'NOT met'}")
    finally:
        for node in reversed(nodes):
            node.stop()
        master.stop()


if __name__ == "__main__":
    main()
