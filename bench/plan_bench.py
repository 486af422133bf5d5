#!/usr/bin/env python3
"""Task planning benchmark: the thesis use case on both cells over many seeds, and the
scaling of planning time with the number of boxes moved. Prints Markdown tables.

Also: the program the use case gives (cycle time, joint travel, peak |joint 6|), and a
workspace table: the use case with its stack spot moved over a grid of the table at several
yaws, on both cells, with the success rate and, for each failure, its cause as the planner
names it.

Also the first plan of a fresh process, with and without the start-up warm-up.

Run: source scripts/env.sh && python bench/plan_bench.py [--seeds 20] [--boxes 1,2,5,10,20]
     [--grid 5] [--yaws 4] [--skip-scaling] [--skip-workspace] [--first-plan-runs 3]
"""
import re
import argparse
import math
import os
import platform
import statistics
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]


def seed_everything(seed, planner):
    """Seeds the numeric IK's restarts; OMPL's sampler (seedable once per process) keeps
    drawing from one stream, so every run also sees different samples there."""
    planner.arm.numeric.rng = np.random.default_rng(seed)


def rearrangement(n, spacing=0.09):
    """A table with n boxes (4 cm cubes) and a task moving each to a free spot: spots on
    arcs 0.50 / 0.58 / 0.66 m from the base (both arms reach them from above)."""
    from lfd_task_planner import mtdf
    from lfd_task_planner.task import WorldObject

    spots = []
    for r in (0.50, 0.58, 0.66):
        span = math.radians(100)
        k = int(2 * span * r // spacing)
        for i in range(k + 1):
            a = -span + i * (2 * span / k)
            spots.append((r * math.cos(a), r * math.sin(a)))
    if 2 * n > len(spots):
        raise SystemExit(f"{n} boxes need {2 * n} spots, only {len(spots)}")
    order = list(range(0, len(spots), 2)) + list(range(1, len(spots), 2))
    picks, places = order[:n], order[n:2 * n]
    table = np.eye(4)
    table[:3, 3] = (0.2, 0.0, -0.376)
    objects = {"table": WorldObject("table", table, [("box", (1.4, 1.6, 0.75), np.eye(4))])}
    lines = ["object_descriptors: [%s]" % ", ".join(f"box{i}" for i in range(n)), "keyframes:"]
    for i in range(n):
        t = np.eye(4)
        t[:3, 3] = (*spots[picks[i]], 0.019)
        objects[f"box{i}"] = WorldObject(f"box{i}", t, [("box", (0.04, 0.04, 0.04), np.eye(4))])
        x, y = spots[places[i]]
        lines.append(f"- {{type: pick, object_descriptor: box{i}}}")
        lines.append(f"- {{type: place, object_descriptor: box{i}, place_pose: "
                     f"{{position: [{x:.4f}, {y:.4f}, 0.019], orientation: [0, 0, 0, 1]}}}}")
    return objects, mtdf.parse("\n".join(lines) + "\n", scene_objects=set(objects))


def run(planner, task, objects, origin, seeds, budget):
    times, ok, durations, failures = [], 0, [], []
    for seed in seeds:
        seed_everything(seed, planner)
        start = {j: 0.0 for j in planner.model.joint_names}
        t0 = time.perf_counter()
        result = planner.plan(task, objects, origin, start, budget=budget)
        times.append(time.perf_counter() - t0)
        if result.code == 1:
            ok += 1
            durations.append(result.trajectory.duration)
        else:
            failures.append(result.message)
    return times, ok, durations, failures


CAUSES = [   # (pattern in the planner's message, cause)
    (r"mm into '([^']+)'", "place overlaps an object"),
    (r"resting on nothing", "place has no support"),
    (r"place pose unreachable", "place out of reach (no IK)"),
    (r"no collision-free IK solution for the grasp", "pick out of reach (no IK)"),
    (r"transport path", "no transport path"),
    (r"path to the pre-grasp", "no path to the pre-grasp"),
    (r"no straight (approach|lift|descent|retreat)", "no straight approach/lift/descent/retreat"),
    (r"failed verification", "verification"),
    (r"budget exhausted", "budget exhausted"),
]


def cause(message):
    """The failure's cause as the planner names it, with what blocks (a collision pair with
    the gripper and arm links grouped, a joint jump, out of reach) where it says so."""
    for pattern, name in CAUSES:
        if re.search(pattern, message):
            detail = re.search(r"\(([a-z_0-9]+ - [a-z_0-9]+)[,)]| ([a-z_0-9]+ - [a-z_0-9]+)[ ,]", message)
            if detail:
                pair = detail.group(1) or detail.group(2)
                return f"{name}: {pair}"
            if "joint would jump" in message:
                return f"{name}: a joint jump (singularity)"
            if "out of reach" in message or "leaves the reachable" in message:
                return f"{name}: out of reach"
            return name
    return "other: " + message[:60]


def stack_origin(task, x, y, yaw):
    """A task origin that puts the first place (the stack's base) at (x, y), turned by yaw."""
    p = np.asarray(task.keyframes[1].position, float)
    c, s_ = math.cos(yaw), math.sin(yaw)
    rot = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
    origin = np.eye(4)
    origin[:3, :3] = rot
    origin[:3, 3] = np.array([x, y, -0.001]) - rot @ np.array([p[0], p[1], 0.0])
    return origin


def program_figures(planner, task, objects, origin):
    result = planner.plan(task, objects, origin, {}, budget=30.0)
    if result.code != 1:
        return None
    q = result.trajectory.positions[:, :len(planner.arm_joints)]
    return (result.trajectory.duration, float(np.abs(np.diff(q, axis=0)).sum()), float(np.abs(q[:, 5]).max()),
            float(np.abs(result.trajectory.accelerations[:, :6]).max()))


CYCLE_SETTINGS = [   # (label, PlannerConfig keywords)
    ("4 rad/s^2 every joint (the old setting)", dict(acceleration=4.0)),
    ("joint_limits.yaml", dict()),
    ("joint_limits.yaml, blend", dict(blend=True)),
    ("joint_limits.yaml, 100 % speed", dict(velocity_scaling=1.0)),
    ("joint_limits.yaml, 100 % speed, blend", dict(velocity_scaling=1.0, blend=True)),
]


def cycle_table(cells):
    """The use case's program against its lower bound (blending.cycle_figures: per stretch
    between gripper actions the slowest joint's minimum time for its travel on the same
    path, within the same limits, plus the gripper actions' minimum times)."""
    from lfd_demo import usecase
    from lfd_task_planner import mtdf
    from lfd_task_planner.task import PlannerConfig, blending
    print("\n## Cycle time against its lower bound (the use case; velocity scaling 0.5 unless said)\n")
    print("| robot | limits | cycle s | lower bound s | cycle / bound | standing s | gripper s | arm moves | stops |")
    print("|---|---|---:|---:|---:|---:|---:|---:|---:|")
    for cell in cells:
        for label, kw in CYCLE_SETTINGS:
            planner = usecase.planner(cell, PlannerConfig(**kw))
            objects, origin = usecase.workcell()
            task = mtdf.parse((REPO / "tests/data/usecase_task.mtdf.yaml").read_text(), set(objects))
            r = planner.plan(task, objects, origin, {}, budget=30.0)
            if r.code != 1:
                print(f"| {cell} | {label} | failed: {r.message[:80]} |")
                continue
            f = blending.cycle_figures(r.trajectory, planner.arm_cols, planner.vmax_arm, planner.amax_arm,
                                       planner.finger_cols, planner.vmax_fingers, planner.amax_fingers)
            print(f"| {cell} | {label} | {f.duration:.2f} | {f.lower_bound:.2f} | {f.ratio:.2f} | {f.standing:.2f} | "
                  f"{f.gripper_time:.2f} | {f.arm_moves} | {f.stops} |")
        sys.stdout.flush()


def mesh_planner(cell, support_dir):
    """The cell's planner with the support package's own collision meshes (use_meshes:=true;
    `support_dir` holds the ROS-Industrial support packages): the geometric truth a
    failure is checked against."""
    from lfd_demo import usecase
    from lfd_task_planner.description import srdf
    from lfd_task_planner.task.grasps import GraspData
    from lfd_task_planner.kinematics import ArmKinematics
    from lfd_task_planner.description.model import RobotModel
    from lfd_task_planner.task import TaskPlanner
    os.environ["ROS_PACKAGE_PATH"] = f"{support_dir}:{os.environ.get('ROS_PACKAGE_PATH', '')}"
    xacro, srdf_path, grasp = usecase.cell_paths(cell)
    model = RobotModel.from_file(xacro, use_meshes="true")
    return TaskPlanner(model, ArmKinematics(model), GraspData.from_yaml(grasp.read_text()),
                       srdf.parse(srdf_path.read_text()).disabled_collisions)


def workspace(planners, cells, grid, yaws, budget=10.0, support_dir=None):
    from lfd_demo import usecase
    from lfd_task_planner import mtdf
    xs = np.linspace(0.30, 0.70, grid)
    ys = np.linspace(-0.40, 0.40, grid)
    angles = [2 * math.pi * k / yaws for k in range(yaws)]
    print(f"\n## Workspace: the use case with its stack spot on a {grid} x {grid} grid "
          f"(x {xs[0]:.2f}..{xs[-1]:.2f} m, y {ys[0]:.2f}..{ys[-1]:.2f} m) at {yaws} yaws\n")
    print("| robot | tasks | success | median planning s | failures by cause |"
          + (" failures that the real meshes do not have |" if support_dir else ""))
    print("|---|---:|---:|---:|---|" + ("---:|" if support_dir else ""))
    for cell in cells:
        truth = mesh_planner(cell, support_dir) if support_dir else None
        artefacts = 0
        objects, _ = usecase.workcell()
        task = mtdf.parse((REPO / "tests/data/usecase_task.mtdf.yaml").read_text(), set(objects))
        ok, times, causes, examples = 0, [], {}, {}
        for x in xs:
            for y in ys:
                for yaw in angles:
                    objects, _ = usecase.workcell()
                    t0 = time.perf_counter()
                    r = planners[cell].plan(task, objects, stack_origin(task, x, y, yaw), {}, budget=budget)
                    times.append(time.perf_counter() - t0)
                    if r.code == 1:
                        ok += 1
                        continue
                    c = cause(r.message)
                    causes[c] = causes.get(c, 0) + 1
                    if truth is not None:
                        objects, _ = usecase.workcell()
                        if truth.plan(task, objects, stack_origin(task, x, y, yaw), {}, budget=budget).code == 1:
                            artefacts += 1
                            examples.setdefault("ARTEFACT " + c, f"({x:.2f}, {y:.2f}): {r.message[:120]}")
                    examples.setdefault(c, f"({x:.2f}, {y:.2f}, {math.degrees(yaw):.0f} deg): {r.message[:160]}")
        n = len(times)
        summary = ", ".join(f"{k} {v}" for k, v in sorted(causes.items(), key=lambda kv: -kv[1]))
        print(f"| {cell} | {n} | {ok}/{n} | {statistics.median(times):.3f} | {summary or '-'} |"
              + (f" {artefacts} |" if support_dir else ""))
        for c, ex in examples.items():
            print(f"|   e.g. {c} | | | | {ex} |")
        sys.stdout.flush()


FIRST_PLAN = """
import sys, time
t0 = time.perf_counter()
from lfd_demo import usecase
from lfd_task_planner import mtdf
from lfd_task_planner.task.warm_up import warm_up
planner = usecase.planner(sys.argv[1])
t1 = time.perf_counter()
warmed = warm_up(planner) if sys.argv[2] == "1" else None
t2 = time.perf_counter()
objects, origin = usecase.workcell()
task = mtdf.parse(open(sys.argv[3]).read(), set(objects))
t3 = time.perf_counter()
first = planner.plan(task, objects, origin, {}, budget=30)
t4 = time.perf_counter()
second = planner.plan(task, objects, origin, {}, budget=30)
t5 = time.perf_counter()
print(t1 - t0, t2 - t1, t4 - t3, t5 - t4, first.code, second.code, int(warmed.planned) if warmed else -1)
"""


def first_plans(cells, runs):
    """The first plan of a fresh process (as a node's first request), with and without the
    start-up warm-up (task/warm_up.py, what task_planner_node runs before it is ready);
    numba's kernels come from its on-disk cache (__pycache__) after the first run."""
    import subprocess
    print("\n## The first plan after start-up (a fresh process per run; the use case)\n")
    print("| robot | warm-up | runs | set-up s | warm-up s | first plan s (median) | second plan s | ok |")
    print("|---|---|---:|---:|---:|---:|---:|---|")
    for cell in cells:
        for warm in ("1", "0"):
            rows = []
            for _ in range(runs):
                out = subprocess.run([sys.executable, "-c", FIRST_PLAN, cell, warm,
                                      str(REPO / "tests/data/usecase_task.mtdf.yaml")],
                                     capture_output=True, text=True, check=True).stdout.split()
                rows.append([float(v) for v in out])
            col = list(zip(*rows))
            ok = all(c == 1 for c in col[4] + col[5]) and (warm == "0" or all(c == 1 for c in col[6]))
            print(f"| {cell} | {'yes' if warm == '1' else 'no'} | {runs} | {statistics.median(col[0]):.2f} | "
                  f"{statistics.median(col[1]):.2f} | {statistics.median(col[2]):.3f} | "
                  f"{statistics.median(col[3]):.3f} | {'yes' if ok else 'NO'} |")
            sys.stdout.flush()


PATH_EXAMPLES = [   # (label, MTDF v2 example, scene, held object, its tip below its origin (m), held stage)
    ("marker: 10 cm square, 50 mm/s", "draw_square_v2.mtdf.yaml", "drawing_scene.yaml", "marker", 0.06, "trajectory"),
    ("glue: top box edges, 20 mm/s", "glue_edges_v2.mtdf.yaml", "glue_scene.yaml", "glue_nozzle", 0.04, "trajectory"),
    ("valve: lever 90 deg, 0.5 rad/s", "turn_valve_v2.mtdf.yaml", "valve_scene.yaml", "valve_lever", 0.0, "articulate"),
    ("peg: 4 cm insert, 10 mm/s", "insert_peg_v2.mtdf.yaml", "peg_scene.yaml", "peg", 0.0, "insert"),
]


def path_table(cells, runs=5):
    """The MTDF v2 examples (tests/data): planning time, the held stage's time, and how far the
    held object's tip strays from the path asked (the straight lines between the MTDF's
    poses; for the valve the circle about its axis), from the plan's own FK."""
    from lfd_demo import usecase
    from lfd_task_planner import mtdf
    from lfd_task_planner.transforms import invert
    data = REPO / "tests/data"
    print("\n## Path keyframes (MTDF v2 examples): planning, path time and deviation\n")
    print("| robot | example | keyframes | median planning s | held stage s | max deviation mm | speed on straight parts |")
    print("|---|---|---:|---:|---:|---:|---|")
    for cell in cells:
        planner = usecase.planner(cell)
        for label, example, scene, obj, tip, stage in PATH_EXAMPLES:
            objects, origin = usecase.workcell(data / scene)
            task = mtdf.parse((data / example).read_text(), set(objects))
            times, r = [], None
            for _ in range(runs):
                t0 = time.perf_counter()
                r = planner.plan(task, objects, origin, {}, budget=60.0)
                times.append(time.perf_counter() - t0)
            if r.code != 1:
                print(f"| {cell} | {label} | {len(task.keyframes)} | failed: {r.message[:80]} |")
                continue
            tr = r.trajectory
            seg = next(s_ for s_ in tr.segments if s_.stage == stage)
            k0, kind, _, link = next(e for e in r.events if e[2] == obj and e[1] == "attach")
            tf = planner.model.link_transforms_batch(tr.joint_names, tr.positions)[link]
            to_obj = invert(tf[k0]) @ objects[obj].pose
            ks = np.arange(seg.first_point - 1, seg.last_point + 1)
            pts = np.array([(tf[k] @ to_obj @ np.array([0.0, 0.0, -tip, 1.0]))[:3] for k in ks])
            kf = next(k for k in task.keyframes if k.type == stage)
            speed = "-"
            if stage == "trajectory":
                corners = np.array([origin[:3, :3] @ p[:3] + origin[:3, 3] for p in np.asarray(kf.poses)])
                corners[:, 2] -= tip
                on = pts[:, 2] < corners[0, 2] + 5e-5                  # on the path, not its approach
                dev = _polyline_distance(pts[on], corners).max()
                v = np.linalg.norm(np.diff(pts, axis=0), axis=1) / np.diff(tr.times[ks])
                mid = (pts[1:] + pts[:-1]) / 2
                far = on[1:] & on[:-1] & (np.min(np.linalg.norm(mid[:, None] - corners[None], axis=2), axis=1) > 0.01)
                if far.any():
                    speed = f"{1000 * v[far].min():.1f} - {1000 * v[far].max():.1f} mm/s (asked {1000 * kf.speed:.0f})"
            elif stage == "articulate":
                centre = origin[:3, :3] @ kf.axis_point + origin[:3, 3]
                r0 = np.linalg.norm((pts[0] - centre)[:2])
                dev = np.abs(np.linalg.norm((pts - centre)[:, :2], axis=1) - r0).max()
            else:
                d = origin[:3, :3] @ kf.direction
                rel = pts - pts[0]
                dev = np.linalg.norm(rel - np.outer(rel @ d, d), axis=1).max()
            print(f"| {cell} | {label} | {len(task.keyframes)} | {statistics.median(times):.3f} | "
                  f"{tr.times[seg.last_point] - tr.times[seg.first_point - 1]:.2f} | {1000 * dev:.3f} | {speed} |")
        sys.stdout.flush()


def _polyline_distance(points, corners):
    best = np.full(len(points), np.inf)
    for a, b in zip(corners[:-1], corners[1:]):
        u = b - a
        t = np.clip((points - a) @ u / (u @ u), 0.0, 1.0)
        best = np.minimum(best, np.linalg.norm(points - (a + t[:, None] * u), axis=1))
    return best


def main():
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--boxes", default="1,2,5,10,20")
    parser.add_argument("--scaling-seeds", type=int, default=3)
    parser.add_argument("--cells", default="gp8,irb1600")
    parser.add_argument("--grid", type=int, default=5)
    parser.add_argument("--yaws", type=int, default=4)
    parser.add_argument("--skip-scaling", action="store_true")
    parser.add_argument("--skip-workspace", action="store_true")
    parser.add_argument("--path-runs", type=int, default=5, help="plans per MTDF v2 path example (0: skip)")
    parser.add_argument("--only-paths", action="store_true", help="only the path keyframe table")
    parser.add_argument("--first-plan-runs", type=int, default=3, help="fresh processes per cell (0: skip)")
    parser.add_argument("--check-meshes", default=None, metavar="DIR",
                        help="re-plan each workspace failure with the support packages' meshes found in DIR "
                             "(e.g. ../shared/ros-industrial) and count those that then succeed")
    args = parser.parse_args()
    from lfd_demo import usecase
    from lfd_task_planner import mtdf

    cells = args.cells.split(",")
    if args.only_paths:
        path_table(cells, max(1, args.path_runs))
        return
    print("# Task planning benchmark (bench/plan_bench.py)\n")
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), "?")
    print(f"- machine: {os.cpu_count()} cores, {cpu}; Python {platform.python_version()}")
    print("- planner: default PlannerConfig (velocity scaling 0.5) with the cell's joint_limits.yaml, verification on;"
          " each plan starts from the zero configuration\n")
    load = os.getloadavg()
    print(f"- load average at the start: {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} (1 / 5 / 15 min)\n")
    if args.first_plan_runs:
        first_plans(cells, args.first_plan_runs)
        print()
    planners = {}
    for cell in cells:
        t0 = time.perf_counter()
        planners[cell] = usecase.planner(cell)
        objects, origin = usecase.workcell()
        task = mtdf.parse((REPO / "tests/data/usecase_task.mtdf.yaml").read_text(), set(objects))
        planners[cell].plan(task, objects, origin, {}, budget=30)      # warm-up (numba, caches)
        print(f"- {cell}: planner set-up and warm-up {time.perf_counter() - t0:.2f} s")
    print("\n## The use case (appendix C task, 8 keyframes), over seeds\n")
    print("| robot | seeds | success | median s | max s | trajectory duration s |")
    print("|---|---:|---:|---:|---:|---:|")
    for cell in cells:
        objects, origin = usecase.workcell()
        task = mtdf.parse((REPO / "tests/data/usecase_task.mtdf.yaml").read_text(), set(objects))
        times, ok, durs, fails = run(planners[cell], task, objects, origin, range(args.seeds), 30.0)
        print(f"| {cell} | {args.seeds} | {100.0 * ok / args.seeds:.0f} % | {statistics.median(times):.3f} | "
              f"{max(times):.3f} | {statistics.median(durs) if durs else float('nan'):.1f} |")
        for f in fails[:3]:
            print(f"|   failure: {f} |")
    print("\n## The program (the use case, default settings)\n")
    print("| robot | cycle time s | joint travel rad (arm, sum) | peak abs(joint 6) rad | peak acceleration rad/s^2 |")
    print("|---|---:|---:|---:|---:|")
    for cell in cells:
        objects, origin = usecase.workcell()
        task = mtdf.parse((REPO / "tests/data/usecase_task.mtdf.yaml").read_text(), set(objects))
        fig = program_figures(planners[cell], task, objects, origin)
        if fig:
            print(f"| {cell} | {fig[0]:.2f} | {fig[1]:.2f} | {fig[2]:.2f} | {fig[3]:.2f} |")
    cycle_table(cells)
    if args.path_runs:
        path_table(cells, args.path_runs)
    if not args.skip_workspace:
        workspace(planners, cells, args.grid, args.yaws, support_dir=args.check_meshes)
    if args.skip_scaling:
        return
    print("\n## Scaling: n boxes each moved to a free spot (2n keyframes)\n")
    print("| robot | boxes | seeds | success | median s | max s | s per box |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    for cell in cells:
        for n in [int(b) for b in args.boxes.split(",")]:
            objects, task = rearrangement(n)
            times, ok, durs, fails = run(planners[cell], task, objects, np.eye(4),
                                         range(args.scaling_seeds), 120.0)
            med = statistics.median(times)
            print(f"| {cell} | {n} | {args.scaling_seeds} | {100.0 * ok / args.scaling_seeds:.0f} % | "
                  f"{med:.3f} | {max(times):.3f} | {med / n:.3f} |")
            for f in fails[:2]:
                print(f"|   failure: {f} |")
            sys.stdout.flush()


if __name__ == "__main__":
    main()
    end = os.getloadavg()
    print(f"\n- load average at the end: {end[0]:.2f} / {end[1]:.2f} / {end[2]:.2f}")
