"""Scene server benchmark (not a test): a real rosmaster and scene_server_node (GP8 cell),
driven over rospy. Prints a table: 1,000 objects in one apply, a 100-object MOVE diff
(until the reply, and until the diff arrives on monitored_planning_scene), get_planning_scene
of the 1,000-object scene, and request bytes of a full vs a diff sync.

    source scripts/env.sh && python bench/scene_bench.py [--runs 50]
"""
import argparse
import os
import statistics
import sys
import threading
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TARGETS = {"apply 1,000 objects (one request)": 0.5, "100-object MOVE diff, reply + diff received": 0.020}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=50, help="MOVE diffs to time (median)")
    ap.add_argument("--big-runs", type=int, default=5, help="1,000-object applies to time (median)")
    args = ap.parse_args()

    from lfd_demo.processes import Node, RosMaster
    from lfd_task_planner.description.model import expand_xacro

    master = RosMaster().start()
    os.environ.update({k: v for k, v in master.env().items() if k.startswith("ROS_")})
    node = None
    try:
        import rospy
        from geometry_msgs.msg import Pose
        from lfd_msgs.msg import CollisionObject, PlanningScene, PlanningSceneComponents
        from lfd_msgs.srv import ApplyPlanningScene, ApplyPlanningSceneRequest, GetPlanningScene
        from shape_msgs.msg import SolidPrimitive

        from lfd_scene_sync.synchronizer import SceneSynchronizer, request_size
        from lfd_scene_sync.unity import BoxCollider, UnityObject

        rospy.init_node("scene_bench", disable_signals=True)
        rospy.set_param("/gp8/robot_description", expand_xacro(REPO / "robots/gp8/urdf/gp8_cell.xacro"))
        node = Node(master, "lfd_scene_sync", "scene_server_node", ["__ns:=/gp8"], name="bench_server").start()
        node.wait_for_service("/gp8/apply_planning_scene", timeout=60)
        apply = rospy.ServiceProxy("/gp8/apply_planning_scene", ApplyPlanningScene, persistent=True)
        get = rospy.ServiceProxy("/gp8/get_planning_scene", GetPlanningScene, persistent=True)

        received = {"event": threading.Event(), "t": 0.0, "want": None}

        def on_scene(msg):
            objs = msg.world.collision_objects
            if received["want"] is not None and objs and objs[0].id == received["want"][0] \
                    and objs[0].pose.position.z == received["want"][1]:
                received["t"] = time.perf_counter()
                received["event"].set()

        rospy.Subscriber("/gp8/monitored_planning_scene", PlanningScene, on_scene, tcp_nodelay=True)

        def pose(x, y, z):
            p = Pose()
            p.position.x, p.position.y, p.position.z = x, y, z
            p.orientation.w = 1.0
            return p

        def objects(n, prefix, op=CollisionObject.ADD, z=0.1):
            out = []
            for i in range(n):
                co = CollisionObject(id=f"{prefix}{i}", operation=op)
                co.header.frame_id = "base_link"
                co.pose = pose(0.3 + 0.001 * i, 0.0, z)
                if op == CollisionObject.ADD:
                    co.primitives = [SolidPrimitive(type=SolidPrimitive.BOX, dimensions=[0.02, 0.02, 0.02])]
                    co.primitive_poses = [pose(0.0, 0.0, 0.0)]
                out.append(co)
            return out

        def request(objs, is_diff=True):
            req = ApplyPlanningSceneRequest()
            req.scene.is_diff = is_diff
            req.scene.robot_state.is_diff = True
            req.scene.world.collision_objects = objs
            return req

        def timed(req, want):
            received["event"].clear()
            received["want"] = want
            t0 = time.perf_counter()
            ok = apply(req).success
            t1 = time.perf_counter()
            received["event"].wait(5.0)
            assert ok and received["event"].is_set(), "apply failed or no diff"
            return t1 - t0, received["t"] - t0

        time.sleep(0.5)                     # let the subscriber connect
        rows = []
        # 1,000 objects in one request (fresh ids each run; the scene is cleared in between)
        big_reply, big_diff = [], []
        for run in range(args.big_runs):
            apply(request([], is_diff=False))
            req = request(objects(1000, f"r{run}_"))
            r, d = timed(req, (f"r{run}_0", 0.1))
            big_reply.append(r)
            big_diff.append(d)
        big_bytes = request_size(req)
        rows.append(("apply 1,000 objects (one request)", statistics.median(big_reply),
                     statistics.median(big_diff), f"{big_bytes:,} B"))
        # get_planning_scene of the 1,000-object scene
        comps = PlanningSceneComponents(components=PlanningSceneComponents.WORLD_OBJECT_GEOMETRY)
        gets = []
        for _ in range(10):
            t0 = time.perf_counter()
            n = len(get(comps).scene.world.collision_objects)
            gets.append(time.perf_counter() - t0)
        rows.append((f"get_planning_scene, {n} objects with geometry", statistics.median(gets), None, ""))
        # 100-object MOVE diffs
        apply(request(objects(100, "m"), is_diff=False))
        move_reply, move_diff = [], []
        for run in range(args.runs):
            z = 0.2 + 0.001 * run
            r, d = timed(request(objects(100, "m", CollisionObject.MOVE, z)), ("m0", z))
            move_reply.append(r)
            move_diff.append(d)
        move_bytes = request_size(request(objects(100, "m", CollisionObject.MOVE)))
        rows.append(("100-object MOVE diff, reply + diff received", statistics.median(move_reply),
                     statistics.median(move_diff), f"{move_bytes:,} B"))

        # bytes of a full vs a diff sync (synchronizer, 100 Unity boxes, one moves)
        sent = []
        sync = SceneSynchronizer(lambda req: sent.append(req) or True)
        boxes = [UnityObject(f"b{i}", position=(0.01 * i, 0.05, 0.4), colliders=[BoxCollider(size=(0.04, 0.05, 0.06))])
                 for i in range(100)]
        for b in boxes:
            sync.register(b)
        full = sync.sync().bytes
        boxes[50].position = (0.2, 0.2, 0.2)
        one = sync.sync().bytes
        for b in boxes:
            b.position = (b.position[0], 0.1, 0.4)
        hundred = sync.sync().bytes

        print(f"\nscene_server_node, GP8 cell, rospy client; medians ({args.big_runs} big applies, "
              f"{args.runs} MOVE diffs)\n")
        print(f"| {'measurement':<46} | {'until reply':>11} | {'until diff received':>19} "
              f"| {'target':>8} | {'result':>6} | {'request':>10} |")
        print(f"|{'-' * 48}|{'-' * 12}:|{'-' * 20}:|{'-' * 9}:|{'-' * 7}:|{'-' * 11}:|")
        for name, reply, diff_t, note in rows:
            target = TARGETS.get(name)
            worst = max(reply, diff_t or 0.0)
            verdict = "" if target is None else ("met" if worst < target else "MISSED")
            tgt = "" if target is None else f"< {target * 1000:.0f} ms"
            dt = "" if diff_t is None else f"{diff_t * 1000:.2f} ms"
            print(f"| {name:<46} | {reply * 1000:8.2f} ms | {dt:>19} | {tgt:>8} | {verdict:>6} | {note:>10} |")
        print("\n| synchronizer request (100 Unity boxes) |   bytes | of the full sync |")
        print("|----------------------------------------|--------:|-----------------:|")
        for label, b in (("first sync (full upload, ADD)", full), ("one box moved (MOVE)", one),
                         ("all 100 moved (MOVE)", hundred)):
            print(f"| {label:<38} | {b:>7,} | {100 * b / full:14.1f} % |")
        return 0
    finally:
        if node is not None:
            node.stop()
        master.stop()


if __name__ == "__main__":
    sys.exit(main())
