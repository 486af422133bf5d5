"""The demo: brings up a ROS graph per robot cell (namespaced /gp8, /irb1600), exercises
what the stack serves so far, prints a summary per robot and stops everything it started.

Run through scripts/demo.sh, which sets up the machine first.
"""
import argparse
import os
import sys
import time
from pathlib import Path

from .processes import Node, RosMaster

REPO = Path(__file__).resolve().parents[4]
CELLS = {"gp8": REPO / "robots/gp8/urdf/gp8_cell.xacro",
         "irb1600": REPO / "robots/irb1600/urdf/irb1600_cell.xacro"}


def progress(msg):
    print(f"[demo] {msg}", flush=True)


def run(cells, keep=False):
    from lfd_task_planner.robot_model import RobotModel, expand_xacro
    master = RosMaster().start()
    os.environ.update(master.env())
    nodes = []
    try:
        import rospy
        from lfd_msgs.srv import GetPositionFK, GetPositionFKRequest, GetPositionIK, GetPositionIKRequest
        progress(f"rosmaster on {master.uri}")
        rospy.init_node("lfd_demo", anonymous=True, disable_signals=True)
        for cell in cells:
            srdf = REPO / f"robots/{cell}/config/{cell}.srdf"
            rospy.set_param(f"/{cell}/robot_description", expand_xacro(CELLS[cell]))
            rospy.set_param(f"/{cell}/robot_description_semantic", srdf.read_text() if srdf.exists() else "")
            node = Node(master, "lfd_task_planner", "kinematics_node", [f"__ns:=/{cell}"],
                        name=f"kinematics_{cell}").start()
            nodes.append(node)
            node.wait_for_service(f"/{cell}/compute_ik", timeout=120)
            progress(f"/{cell}: kinematics_node serving compute_ik and compute_fk")
        print(f"\n| robot | FK of tool0 at a bent pose (m) | IK back (max joint error, rad) | IK round trip (ms) |")
        print("|---|---|---|---|")
        for cell in cells:
            fk = rospy.ServiceProxy(f"/{cell}/compute_fk", GetPositionFK)
            ik = rospy.ServiceProxy(f"/{cell}/compute_ik", GetPositionIK)
            q = [0.4, 0.3, -0.2, 0.5, -0.7, 0.3]
            req = GetPositionFKRequest(fk_link_names=["tool0"])
            req.header.frame_id = "base_link"
            model = RobotModel.from_file(CELLS[cell])
            arm = model.chain("base_link", "tool0").joint_names
            req.robot_state.joint_state.name, req.robot_state.joint_state.position = arm, q
            pose = fk(req).pose_stamped[0]
            ireq = GetPositionIKRequest()
            ireq.ik_request.group_name, ireq.ik_request.ik_link_name = "manipulator", "tool0"
            ireq.ik_request.pose_stamped = pose
            ireq.ik_request.robot_state.joint_state.name = arm
            ireq.ik_request.robot_state.joint_state.position = [v + 0.05 for v in q]
            t0 = time.perf_counter()
            res = ik(ireq)
            ms = (time.perf_counter() - t0) * 1e3
            sol = dict(zip(res.solution.joint_state.name, res.solution.joint_state.position))
            err = max(abs(sol[n] - v) for n, v in zip(arm, q))
            p = pose.pose.position
            print(f"| {cell} | ({p.x:.4f}, {p.y:.4f}, {p.z:.4f}) | {err:.2e} | {ms:.2f} |")
        print()
        if keep:
            progress("running; Ctrl-C stops everything")
            while True:
                time.sleep(1.0)
        return 0
    except KeyboardInterrupt:
        return 130
    finally:
        for node in reversed(nodes):
            node.stop()
        master.stop()
        progress("stopped every process it started")


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--robots", default=",".join(CELLS), help="comma-separated cells")
    parser.add_argument("--keep", action="store_true", help="keep running for inspection")
    args = parser.parse_args(argv)
    cells = [c for c in args.robots.split(",") if c]
    unknown = [c for c in cells if c not in CELLS]
    if unknown:
        parser.error(f"unknown robot(s) {unknown}; known: {sorted(CELLS)}")
    return run(cells, args.keep)


if __name__ == "__main__":
    sys.exit(main())
