#!/usr/bin/env python3
"""Adding a robot cell through the cell manager (issue 27; target < 15 s): a rosmaster,
`rosrun lfd_cells cell_manager_node` with a library in a temporary folder, and per run
add_robot_cell with the KR 6 R900 sixx of ../shared as a recorder sends it (the xacro
expanded to URDF text, its 14 meshes as bytes, 4.2 MB), then remove_robot_cell. The table
gives, per run and as the median: the generation (write_cell: arm, collision pairs, home,
kinematics, config files), the start (parameters set, 6 nodes started with rosrun until each
serves), the whole call as the client waits for it, and the removal. Then the manager is
restarted with the cell in its library: manager start until its ~ready service answers with
the cell running again.

Run: source scripts/env.sh && python bench/cell_manager_bench.py [--runs 3] [--samples 300000]
     [--shared ../shared/ros-industrial]   (~1.5 min)
"""
import argparse
import os
import re
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))
from markdown import out, table  # noqa: E402


def upload(shared):
    from lfd_msgs.msg import CellFile
    from lfd_task_planner.description.model import expand_xacro, resolve_uri
    saved = os.environ.get("ROS_PACKAGE_PATH", "")
    os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join([str(shared), saved])
    try:
        urdf = expand_xacro(shared / "kuka_kr6_support/urdf/kr6r900sixx.xacro")
        names = sorted(set(re.findall(r'filename="(package://[^"]+)"', urdf)))
        return urdf, [CellFile(n, Path(resolve_uri(n)).read_bytes()) for n in names]
    finally:
        os.environ["ROS_PACKAGE_PATH"] = saved


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--samples", type=int, default=300000, help="the manager's ~samples (its default)")
    ap.add_argument("--shared", default=str(REPO.parent / "shared/ros-industrial"))
    args = ap.parse_args()
    shared = Path(args.shared)
    if not (shared / "kuka_kr6_support").is_dir():
        sys.exit(f"cell_manager_bench: {shared}/kuka_kr6_support is absent (give --shared)")
    from lfd_demo.processes import Node, RosMaster
    tmp = Path(tempfile.mkdtemp(prefix="lfd_cell_manager_bench_"))
    (tmp / "ros").mkdir()
    master = RosMaster(log_dir=tmp / "ros").start()
    os.environ.update({k: v for k, v in master.env().items() if k.startswith("ROS_")})
    import rospy
    from lfd_msgs.srv import AddRobotCell, AddRobotCellRequest, RemoveRobotCell
    urdf, meshes = upload(shared)
    size = len(urdf) + sum(len(m.data) for m in meshes)
    node_args = [f"_library:={tmp / 'library'}", f"_samples:={args.samples}",
                 f"_scene_file:={REPO / 'src/lfd_scene_sync/scenes/usecase_workcell.yaml'}"]
    manager = Node(master, "lfd_cells", "cell_manager_node", node_args, name="cell_manager").start()
    rows, totals = [], []
    try:
        manager.wait_for_service("/cell_manager/ready", timeout=120)
        rospy.init_node("cell_manager_bench", anonymous=True, disable_signals=True)
        add = rospy.ServiceProxy("/add_robot_cell", AddRobotCell)
        remove = rospy.ServiceProxy("/remove_robot_cell", RemoveRobotCell)
        out(f"KR 6 R900 sixx: URDF {len(urdf)} characters, {len(meshes)} meshes, {size / 1e6:.1f} MB; "
            f"~samples {args.samples}; {os.cpu_count()} cores")
        for run in range(args.runs + 2):
            t0 = time.perf_counter()
            res = add(AddRobotCellRequest(name="kr6", urdf=urdf, meshes=meshes))
            wall = time.perf_counter() - t0
            if not res.success:
                sys.exit(f"cell_manager_bench: {res.message}\n{manager.log_text()}")
            if run == args.runs + 1:      # the last one stays for the restart
                break
            t1 = time.perf_counter()
            gone = remove("kr6")
            removal = time.perf_counter() - t1
            assert gone.success, gone.message
            label = "first (cold caches)" if run == 0 else f"run {run}"
            rows.append([label, f"{res.generation_seconds:.2f}", f"{res.start_seconds:.2f}", f"{wall:.2f}",
                         f"{removal:.2f}"])
            if run:
                totals.append((res.generation_seconds, res.start_seconds, wall, removal))
        if totals:
            med = [statistics.median(t[i] for t in totals) for i in range(4)]
            rows.append([f"median of runs 1-{len(totals)}"] + [f"{v:.2f}" for v in med])
        manager.stop()
        t0 = time.perf_counter()
        manager = Node(master, "lfd_cells", "cell_manager_node", node_args, name="cell_manager_again").start()
        manager.wait_for_service("/cell_manager/ready", timeout=240)
        restart = time.perf_counter() - t0
    finally:
        manager.stop()
        master.stop()
    out()
    table(["add_robot_cell", "generation s", "start s (6 nodes serving)", "call s", "remove s"], rows)
    out()
    out(f"manager restart with the cell in its library, until ~ready (the cell running): {restart:.2f} s")


if __name__ == "__main__":
    main()
