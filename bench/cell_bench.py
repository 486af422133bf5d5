#!/usr/bin/env python3
"""Cell generation time per arm: `rosrun lfd_task_planner generate_cell` on the five
ROS-Industrial support packages of ../shared/ros-industrial, with the arm's geometry as
primitives and as the packages' real collision meshes. Prints a Markdown table.

- meshes: the support package's own xacro (or URDF) as generate_cell's input.
- primitives: the package's robot description with every collision mesh replaced by its
  bounding box grown by 5 mm (a URDF written here, in a temporary folder), which is how the
  project's gp8 and irb1600 cells describe their arms by default.

Each cell is made `--runs` times after a warm-up run (numba compiles its kernels once and
caches them on disk); the table gives the median wall time of the whole command (process
start included) and the time the command reports for itself, the pairs it disabled, how
many of its samples skipped FCL (certified free), and FK / IK checks of the cell: the
largest FK difference to the package's own URDF over 200 random configurations and the IK
success on 2000 random poses.

Run: source scripts/env.sh && python bench/cell_bench.py [--runs 3] [--arms gp8,kr6]
     [--shared ../shared/ros-industrial]
"""
import argparse
import os
import re
import statistics
import subprocess
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO / "bench"))
from markdown import out, table  # noqa: E402

ARMS = {   # name: (generate_cell input, the package's robot description)
    "gp8": ("motoman_gp8_support/urdf/gp8.xacro", "motoman_gp8_support/urdf/gp8.xacro"),
    "irb1600": ("abb_irb1600_support/urdf/irb1600_6_12_macro.xacro", "abb_irb1600_support/urdf/irb1600_6_12.xacro"),
    "irb2400": ("abb_irb2400_support/urdf/irb2400.urdf", "abb_irb2400_support/urdf/irb2400.xacro"),
    "kr6": ("kuka_kr6_support/urdf/kr6r900sixx_macro.xacro", "kuka_kr6_support/urdf/kr6r900sixx.xacro"),
    "lrmate": ("fanuc_lrmate200ic_support/urdf/lrmate200ic.xacro", "fanuc_lrmate200ic_support/urdf/lrmate200ic.xacro"),
}
PAD = 0.005


def primitive_urdf(source, target):
    """The arm's URDF with each collision mesh replaced by its padded bounding box."""
    from lfd_task_planner.description.model import RobotModel, expand_xacro, resolve_uri
    import trimesh
    text = source.read_text() if source.suffix == ".urdf" else expand_xacro(source)
    root = ET.fromstring(text)
    for link in root.findall("link"):
        for col in link.findall("collision"):
            geom = col.find("geometry")
            mesh = geom.find("mesh") if geom is not None else None
            if mesh is None:
                continue
            m = trimesh.load(resolve_uri(mesh.get("filename")), force="mesh")
            scale = [float(v) for v in mesh.get("scale", "1 1 1").split()]
            m.apply_scale(scale)
            lo, hi = m.bounds
            size, centre = hi - lo + 2 * PAD, (lo + hi) / 2
            origin = col.find("origin")
            rpy = origin.get("rpy", "0 0 0") if origin is not None else "0 0 0"
            xyz = np.array([float(v) for v in (origin.get("xyz", "0 0 0") if origin is not None else "0 0 0").split()])
            from lfd_task_planner.transforms import rpy_matrix
            r = rpy_matrix(*[float(v) for v in rpy.split()])
            if origin is None:
                origin = ET.SubElement(col, "origin")
            origin.set("xyz", " ".join(repr(float(v)) for v in xyz + r @ centre))
            origin.set("rpy", rpy)
            geom.remove(mesh)
            ET.SubElement(geom, "box", size=" ".join(repr(float(v)) for v in size))
    target.write_text(ET.tostring(root, encoding="unicode"))
    RobotModel.from_file(target)          # it loads
    return target


def run_command(source, name, out_dir, env):
    t0 = time.perf_counter()
    proc = subprocess.run(["rosrun", "lfd_task_planner", "generate_cell", str(source), "--name", name,
                           "--out", str(out_dir)], capture_output=True, text=True, timeout=300, env=env)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"{name}: {proc.stderr.strip()}")
    own = float(re.search(r" in ([0-9.]+) s", proc.stdout).group(1))
    pairs = re.search(r"disabled pairs (\d+)", proc.stdout).group(1)
    return wall, own, pairs, proc.stdout


def certified_fraction(folder):
    """Share of the pair tests that the certified regions answered (one in-process run)."""
    from lfd_task_planner.collision import CollisionChecker
    from lfd_task_planner.description import cell, cell_setup
    files = cell.locate(folder)
    robot, _ = files.load()
    stats = {}
    cell_setup.classify_pairs(CollisionChecker(robot.model), robot.model, cell_setup.DEFAULT_SAMPLES, 0, stats=stats)
    total = stats["tested"] + stats["certified"]
    return stats["certified"] / total if total else 0.0


def fk_ik(folder, reference_urdf, rng):
    """(largest FK difference to the reference URDF, IK successes of 2000)."""
    from lfd_task_planner.description import cell
    from lfd_task_planner.description.model import RobotModel
    from lfd_task_planner.kinematics import ArmKinematics
    robot, _ = cell.locate(folder).load()
    ref = RobotModel.from_xml(reference_urdf)
    lo, hi = ref.limits()
    worst = 0.0
    for _ in range(200):
        q = dict(zip(ref.joint_names, rng.uniform(lo, hi)))
        a, b = robot.model.link_transforms(q), ref.link_transforms(q)
        worst = max(worst, max(float(np.abs(a[k] - b[k]).max()) for k in b))
    arm = ArmKinematics(robot.model, "base_link", "tool0")
    ok = 0
    for _ in range(2000):
        q = rng.uniform(arm.chain.lower, arm.chain.upper)
        t = arm.fk(q)
        sols = arm.ik(t, seed=np.zeros(len(q)))
        ok += bool(sols) and float(np.abs(arm.fk(sols[0]) - t).max()) < 1e-6 and arm.chain.within_limits(sols[0])
    return worst, ok, arm.method


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--arms", default=",".join(ARMS))
    ap.add_argument("--shared", default=str(REPO.parent / "shared" / "ros-industrial"))
    args = ap.parse_args(argv)
    shared = Path(args.shared)
    if not shared.is_dir():
        out(f"cell_bench: {shared} is absent (the ROS-Industrial support packages); nothing to measure")
        return 1
    os.environ["ROS_PACKAGE_PATH"] = os.pathsep.join(p for p in (str(shared), os.environ.get("ROS_PACKAGE_PATH", ""))
                                                     if p)
    env = dict(os.environ)
    rng = np.random.default_rng(1)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name in [a for a in args.arms.split(",") if a]:
            source, reference = ARMS[name]
            inputs = {"meshes": shared / source,
                      "primitives": primitive_urdf(shared / reference, tmp / f"{name}_primitives.urdf")}
            result = {}
            for kind, path in inputs.items():
                folder = tmp / f"{name}_{kind}"
                run_command(path, name, folder, env)                  # warm-up (numba, page cache)
                runs = [run_command(path, name, folder, env) for _ in range(args.runs)]
                result[kind] = (statistics.median(r[0] for r in runs), statistics.median(r[1] for r in runs),
                                runs[0][2], certified_fraction(folder))
                out(f"{name} {kind}: wall {', '.join(f'{r[0]:.2f}' for r in runs)} s; own "
                    f"{', '.join(f'{r[1]:.1f}' for r in runs)} s")
            ref_text = subprocess.run(["xacro", str(shared / reference)], capture_output=True, text=True,
                                      env=env, check=True).stdout if reference.endswith(".xacro") \
                else (shared / reference).read_text()
            worst, ok, method = fk_ik(tmp / f"{name}_meshes", ref_text, rng)
            p, m = result["primitives"], result["meshes"]
            rows.append((name, f"{p[0]:.2f}", f"{p[1]:.1f}", p[2], f"{m[0]:.2f}", f"{m[1]:.1f}", m[2],
                         f"{100 * m[3]:.0f} %", f"{worst:.1e}", f"{ok / 20:.2f} % ({method})"))
    out("")
    table(["arm", "primitives: command s", "own s", "pairs", "meshes: command s", "own s", "pairs",
           "samples certified (meshes)", "FK max diff", "IK success of 2000"], rows)
    out("")
    out(f"median of {args.runs} runs after a warm-up; 'command' is the wall time of rosrun generate_cell "
        f"(process start, xacro, meshes, pairs, home, kinematics, files), 'own' what it prints")
    return 0


if __name__ == "__main__":
    sys.exit(main())
