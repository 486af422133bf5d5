#!/usr/bin/env python3
"""Physics check benchmark (issue 26): the thesis use case planned per robot cell, then checked
in MuJoCo (lfd_task_planner.physics): the check's wall-clock seconds (best and median of
--repeats, the model built and compiled each time), the steps simulated, and per box its
error after settling against the MTDF place and its slip in the fingers. Target: < 5 s per
robot on this 2-core machine. Prints Markdown.

Run: source scripts/env.sh && python bench/physics_bench.py [--cells gp8,irb1600] [--repeats 3]
"""
import argparse
import os
import platform
import statistics
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))

from markdown import out, table  # noqa: E402

TARGET = 5.0        # s per robot


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", default="gp8,irb1600")
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    import mujoco
    from lfd_demo import usecase
    from lfd_task_planner import mtdf
    from lfd_task_planner.physics import PhysicsConfig, check_task

    cfg = PhysicsConfig()
    out(f"physics check of the use case: MuJoCo {mujoco.__version__}, timestep {1000 * cfg.timestep:g} ms, "
        f"{cfg.settle_time:g} s settling; {os.cpu_count()} cores, Python {platform.python_version()}, "
        f"load {os.getloadavg()[0]:.1f}")
    out()
    text = (REPO / "tests/data/usecase_task.mtdf.yaml").read_text()
    rows, boxes, ok = [], [], True
    for cell in args.cells.split(","):
        planner = usecase.planner(cell)
        objects, origin = usecase.workcell()
        task = mtdf.parse(text, scene_objects=set(objects))
        result = planner.plan(task, objects, origin, {j: 0.0 for j in planner.model.joint_names}, budget=30.0)
        if result.trajectory is None:
            raise SystemExit(f"{cell}: {result.message}")
        runs = [check_task(planner, result, task, objects, origin, cfg) for _ in range(args.repeats)]
        secs = [r.seconds for r in runs]
        last = runs[-1]
        ok &= last.ok and min(secs) < TARGET
        rows.append([cell, f"{result.trajectory.duration:.2f}", f"{last.simulated:.2f}", last.steps,
                     f"{min(secs):.2f}", f"{statistics.median(secs):.2f}",
                     f"{1000 * last.tracking:.2f}", "yes" if last.ok else "NO: " + last.message])
        for o in last.objects.values():
            boxes.append([cell, o.id, o.verdict, f"{1000 * o.error:.2f}", f"{1000 * o.drop:.2f}",
                          f"{o.angle * 57.29578:.2f}", f"{1000 * o.slip:.2f}"])
    table(["cell", "trajectory s", "simulated s", "steps", "check s (best)", "check s (median)",
           "arm tracking mrad", "stands"], rows)
    out()
    table(["cell", "box", "verdict", "error mm", "below place mm", "turned deg", "slip mm"], boxes)
    out()
    out(f"target: the check < {TARGET:g} s per robot and every box standing: {'met' if ok else 'NOT met'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
