"""One demonstration, many robots (thesis 2.2.3: choosing a robot for a line): the same MTDF
task planned on every cell, each at its best placement of the workcell (or a given one),
with the figures that tell them apart, as a table, YAML and a plot."""
import math
import os
import time
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
import yaml


def cell_files(ref):
    """The files of a cell (a folder such as robots/gp8 or what generate_cell wrote, a
    package:// URI or an lfd_robots cell name): lfd_task_planner.description.cell.CellFiles."""
    from lfd_task_planner.description import cell
    return cell.locate(ref)


def make_planner(files, velocity_scaling=0.5):
    """(TaskPlanner, start) for a cell: the arm group of its SRDF (base -> the cell's tip;
    base_link -> tool0 without one), its grasp data, its joint_limits.yaml where it has one,
    and its default start (the SRDF's home)."""
    from lfd_task_planner.description import cell
    from lfd_task_planner.kinematics import ArmKinematics
    from lfd_task_planner.task import PlannerConfig, TaskPlanner
    from lfd_task_planner.task.grasps import GraspData

    from lfd_task_planner.task.joint_limits import read_joint_limits

    robot, grasp_text = files.load()
    base, tip = robot.groups.get("manipulator", ("base_link", "tool0"))
    # each arm with its own limits (the cell's joint_limits.yaml), not one made-up acceleration
    limits_file = files.config / "joint_limits.yaml"
    limits = read_joint_limits(limits_file) if limits_file.is_file() else None
    planner = TaskPlanner(robot.model, ArmKinematics(robot.model, base, tip), GraspData.from_yaml(grasp_text),
                          robot.disabled_pairs, PlannerConfig(velocity_scaling=velocity_scaling, joint_limits=limits))
    return planner, cell.default_start(robot)


@dataclass
class Row:
    robot: str
    ok: bool
    cause: str = ""
    placement: tuple = (0.0, 0.0, 0.0)        # workcell offset (dx m, dy m, yaw deg)
    planning_s: float = math.nan              # the chosen placement's plan
    search_s: float = math.nan                # the whole placement search
    cycle_50: float = math.nan                # s at velocity scaling 0.5
    cycle_100: float = math.nan               # s at 1.0
    min_clearance: float = math.nan           # m, moving arm links to the scene
    clearance_pair: tuple = ()
    joint_travel: float = math.nan            # rad
    peak_wrist: float = math.nan              # rad
    reach_margin: float = math.nan            # m
    executed_s: float = math.nan              # s, on the simulated controller (with --execute)
    placements_tried: int = 0
    reach: float = math.nan                   # m, the arm's reach (shoulder to wrist centre) it was judged by
    transform: object = field(default=None, repr=False)   # 4x4 the workcell was moved by (the placement)
    trajectory: object = field(default=None, repr=False)


def compare_cell(files, task_text, objects, origin, search=True, span=0.3, step=0.15, budget=5.0,
                 search_budget=600.0):
    """The Row of one cell: placement search (or the given placement), then the figures.
    `budget`: planning seconds per placement; `search_budget`: seconds for the cell's whole
    search, counted from here (no placement is started after it)."""
    deadline = time.perf_counter() + search_budget
    from lfd_task_planner import error_codes as ec
    from lfd_task_planner import mtdf
    from lfd_task_planner.task import figures as fig
    from lfd_task_planner.task import workcell_placement as wp

    planner, start = make_planner(files, 0.5)
    task = mtdf.parse(task_text, scene_objects=set(objects))
    row = Row(files.name, False)
    row.reach = fig.arm_reach(planner.arm)
    t0 = time.perf_counter()
    if search:
        report = wp.search(planner, task, objects, origin, start=start, span=span, step=step, budget=budget,
                           deadline=deadline)
        row.search_s, row.placements_tried = time.perf_counter() - t0, len(report.tried)
        if report.best is None:
            timed_out = any(c.result is not None and c.result.code == ec.TIMED_OUT for c in report.tried)
            row.cause = (report.message + (budget_hint(budget) if timed_out else "")
                         + (search_hint(search_budget) if report.stopped == "deadline" else "")
                         + (" (give a larger --step or a smaller --span)" if report.stopped == "max_plans" else ""))
            return row
        best = report.best
        row.placement, result, row.planning_s = best.offset, best.result, best.seconds
        row.transform = best.transform
        objs, org = wp.moved(objects, origin, best.transform)
    else:
        objs, org = objects, origin
        result = planner.plan(task, objs, org, start, budget=budget * 4)
        row.planning_s = row.search_s = time.perf_counter() - t0
        row.placements_tried = 1
        row.transform = np.eye(4)
        if result.code != 1:
            row.cause = result.message + (budget_hint(budget, search=False) if result.code == ec.TIMED_OUT else "")
            return row
    f = fig.figures(planner, result, objs)
    row.ok, row.trajectory = True, (planner, result)
    row.cycle_50, row.joint_travel, row.peak_wrist = f.cycle_time, f.joint_travel, f.peak_wrist
    row.min_clearance, row.clearance_pair, row.reach_margin = f.min_clearance, f.clearance_pair, f.reach_margin
    fast, _ = make_planner(files, 1.0)
    again = fast.plan(task, objs, org, start, budget=budget * 4)
    row.cycle_100 = again.trajectory.duration if again.code == 1 else math.nan
    return row


def budget_hint(budget, search=True):
    """What to do when planning ran out of time: the budget it had, and the option."""
    had = f"{budget:g} s per placement" if search else f"{4 * budget:g} s (4 x --budget {budget:g}, no search)"
    return f" (planning budget {had}: give more with --budget, e.g. --budget {max(20.0, 4 * budget):g})"


def search_hint(search_budget):
    """What to do when the placement search stopped at its own time limit."""
    return (f" (search budget {search_budget:g} s: give more with --search-budget, e.g. --search-budget "
            f"{max(600.0, 4 * search_budget):g})")


def table(rows):
    """Markdown table of the rows."""
    lines = ["| robot | result | placement (dx, dy m, yaw deg) | planning s | cycle s at 50 % | at 100 % | "
             "min clearance mm | joint travel rad | peak wrist rad | reach margin mm |"
             + (" executed s |" if any(not math.isnan(r.executed_s) for r in rows) else ""),
             "|---|---|---|---:|---:|---:|---:|---:|---:|---:|"
             + ("---:|" if any(not math.isnan(r.executed_s) for r in rows) else "")]
    for r in rows:
        ex = f" {r.executed_s:.1f} |" if any(not math.isnan(x.executed_s) for x in rows) else ""
        if not r.ok:
            cause = " ".join(str(r.cause).split()).replace("|", "/")
            lines.append(f"| {r.robot} | fails: {cause} | | {r.search_s:.1f} | | | | | | |"
                         + (" |" if ex else ""))
            continue
        where = f"{r.placement[0]:+.3f}, {r.placement[1]:+.3f}, {r.placement[2]:+.0f}"
        clear = f"{1000 * r.min_clearance:.0f} ({' - '.join(r.clearance_pair)})" if r.clearance_pair else "-"
        lines.append(f"| {r.robot} | plans | {where} | {r.planning_s:.2f} | {r.cycle_50:.1f} | {r.cycle_100:.1f} | "
                     f"{clear} | {r.joint_travel:.1f} | {r.peak_wrist:.2f} | {1000 * r.reach_margin:.0f} |" + ex)
    return "\n".join(lines)


def plot(rows, path):
    """Bar chart: cycle time at 50 % and 100 % speed per robot; failures marked."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(1.6 + 1.3 * len(rows), 3.6))
    x = np.arange(len(rows))
    slow = [r.cycle_50 if r.ok else 0.0 for r in rows]
    fast = [r.cycle_100 if r.ok and not math.isnan(r.cycle_100) else 0.0 for r in rows]
    ax.bar(x - 0.2, slow, 0.4, label="50 % speed", color="#4c72b0")
    ax.bar(x + 0.2, fast, 0.4, label="100 % speed", color="#55a868")
    for i, r in enumerate(rows):
        if not r.ok:
            ax.text(i, 0.5, "does not\nplan", ha="center", va="bottom", fontsize=8, color="#c44e52")
    ax.set_xticks(x, [r.robot for r in rows], fontsize=8)
    ax.set_ylabel("cycle time (s)")
    ax.set_title("one demonstration, every robot", fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_report(rows, folder):
    """compare.md, compare.yaml, compare.png in folder."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "compare.md").write_text(table(rows) + "\n")
    data = []
    for r in rows:
        d = {f.name: getattr(r, f.name) for f in fields(r) if f.name not in ("trajectory", "transform")}
        data.append({k: (None if isinstance(v, float) and math.isnan(v) else
                         [float(x) if isinstance(x, (float, np.floating)) else x for x in v]
                         if isinstance(v, tuple) else float(v) if isinstance(v, np.floating) else v)
                     for k, v in d.items()})
    (folder / "compare.yaml").write_text(yaml.safe_dump(data, sort_keys=False))
    plot(rows, folder / "compare.png")
    return folder


def add_package_path(dirs):
    """Prepend folders (support packages, generated cells) to ROS_PACKAGE_PATH."""
    if dirs:
        os.environ["ROS_PACKAGE_PATH"] = ":".join([str(Path(d).resolve()) for d in dirs]
                                                  + [os.environ.get("ROS_PACKAGE_PATH", "")]).rstrip(":")


def write_scene(scene_path, transform, out, note=""):
    """The scene file with the workcell where the comparison put it: every world object and
    the task origin moved by `transform` (4x4, the placement found); written to `out` and
    read back through the scene server's reader. Returns the path."""
    from lfd_scene_sync import scene_file
    from lfd_task_planner.transforms import matrix_to_pose, pose_to_matrix
    src = scene_file.resolve_path(str(scene_path))
    data = yaml.safe_load(Path(src).read_text())
    frame = data.get("frame")

    def moved(node):
        node = node or {}
        if "rpy" in node:
            q = scene_file._rpy_quaternion(*node["rpy"])
        else:
            q = node.get("orientation", [0.0, 0.0, 0.0, 1.0])
        position, orientation = matrix_to_pose(transform @ pose_to_matrix(node.get("position", [0, 0, 0]), q))
        return {"position": [round(float(v), 6) for v in position],
                "orientation": [round(float(v), 9) for v in orientation]}

    if data.get("task_origin") is not None:
        data["task_origin"] = moved(data["task_origin"])
    for obj in data.get("objects") or []:
        if obj.get("frame", frame) == frame:
            obj["pose"] = moved(obj.get("pose"))
    header = (f"# {Path(src).name} with the workcell (objects and task origin) where compare_robots placed it"
              f"{': ' + note if note else ''}.\n")
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(header + yaml.safe_dump(data, sort_keys=False, default_flow_style=None))
    scene_file.load(str(out))                  # the scene server reads it
    return out
