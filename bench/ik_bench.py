#!/usr/bin/env python3
"""IK / FK / collision / compute_ik benchmark for the robot cells (gp8, irb1600).

    cd /work/main && source scripts/env.sh && python bench/ik_bench.py

Options: --poses N (10000), --slow-poses N (2000), --cells gp8,irb1600, --skip-ros,
--skip-collision, --budget-ms (5), --seed (1).

What is measured (see bench/README.md for the reasoning):
 1. IK on poses made by FK from random configurations within limits (numpy
    default_rng(seed) per cell, the same poses for every solver), seed = zero configuration
    clipped into the limits, for: this project's analytic (OPW) IK, this project's numeric
    IK, PyKDL ChainIkSolverPos_NR_JL and ChainIkSolverPos_LMA (both with random restarts
    within the budget) and TRAC-IK (pytracik). The slow solvers get the first --slow-poses.
 2. Batched throughput: chain.fk_batch, OpwSolver.nearest_batch, single-call FK.
 3. Collision checks per second (lfd_task_planner.collision, when present).
 4. compute_ik round trip through rospy against a rosrun kinematics_node.
 5. Targets: pass/fail.
"""
import argparse
import math
import os
import platform
import subprocess
import sys
import time
import traceback
from pathlib import Path

import numpy as np

from markdown import out, table

REPO = Path(__file__).resolve().parents[1]
CELLS = {"gp8": REPO / "robots/gp8/urdf/gp8_cell.xacro",
         "irb1600": REPO / "robots/irb1600/urdf/irb1600_cell.xacro"}
BASE, TIP = "base_link", "tool0"
POS_TOL = 1e-5          # m: success threshold on the position error
ROT_TOL = 1e-4          # rad: success threshold on the orientation error
LIMIT_TOL = 1e-9        # rad: slack on the joint limits
TWO_PI = 2.0 * math.pi
KDL_MAXITER, KDL_EPS = 100, 1e-6
TRACIK_EPS = 1e-6


# ------------------------------------------------------------------------------- helpers
def pose_errors(t_got, t_want):
    """Position (m) and orientation (rad) errors of (M,4,4) against (M,4,4); the angle
    from atan2(|sin|, cos) so that it stays accurate near zero."""
    t_got, t_want = np.asarray(t_got).reshape(-1, 4, 4), np.asarray(t_want).reshape(-1, 4, 4)
    pos = np.linalg.norm(t_got[:, :3, 3] - t_want[:, :3, 3], axis=1)
    r = np.einsum("nji,njk->nik", t_got[:, :3, :3], t_want[:, :3, :3])
    s = 0.5 * np.linalg.norm(np.stack([r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0],
                                       r[:, 1, 0] - r[:, 0, 1]], axis=1), axis=1)
    c = 0.5 * (np.trace(r, axis1=1, axis2=2) - 1.0)
    return pos, np.arctan2(s, c)


def within_limits(q, lower, upper):
    q = np.atleast_2d(q)
    return np.all((q >= lower - LIMIT_TOL) & (q <= upper + LIMIT_TOL), axis=1)


def wrap_into_limits(q, lower, upper, revolute):
    """Revolute joints shifted by multiples of 2*pi into [lower, upper] where possible."""
    q = np.array(q, dtype=float)
    for i in np.nonzero(revolute)[0]:
        if q[i] < lower[i]:
            q[i] += math.ceil((lower[i] - q[i]) / TWO_PI) * TWO_PI
        elif q[i] > upper[i]:
            q[i] -= math.ceil((q[i] - upper[i]) / TWO_PI) * TWO_PI
    return q


def fmt_us(x):
    return "-" if x is None or not np.isfinite(x) else (f"{x:.1f}" if x < 1000 else f"{x:.0f}")


def fmt_err(x):
    return "-" if x is None or not np.isfinite(x) else f"{x:.1e}"


def fmt_rate(x):
    return "-" if x is None or not np.isfinite(x) else f"{x:,.0f}"


class Result:
    """Per-pose outcome of one solver on a pose set."""

    def __init__(self, name, n):
        self.name, self.n = name, n
        self.times = np.zeros(n)                 # seconds per solve call
        self.sol = np.full((n, 6), np.nan)       # the returned solution (NaN: none)
        self.returned = np.zeros(n, bool)
        self.success = np.zeros(n, bool)
        self.pos_err = np.full(n, np.nan)
        self.rot_err = np.full(n, np.nan)
        self.note = ""

    def evaluate(self, chain, targets, wrap=False):
        revolute = np.array([t != "prismatic" for t in chain.types])
        idx = np.nonzero(self.returned)[0]
        if wrap:
            for i in idx:
                self.sol[i] = wrap_into_limits(self.sol[i], chain.lower, chain.upper, revolute)
        if len(idx):
            pe, re = pose_errors(chain.fk_batch(self.sol[idx]), targets[idx])
            self.pos_err[idx], self.rot_err[idx] = pe, re
            inl = within_limits(self.sol[idx], chain.lower, chain.upper)
            self.success[idx] = inl & (pe < POS_TOL) & (re < ROT_TOL)
        return self

    def row(self):
        us = self.times * 1e6
        ok = self.success
        return [self.name, self.n, f"{100.0 * ok.mean():.2f}", fmt_us(np.median(us)),
                fmt_us(np.percentile(us, 99)), fmt_us(us.max()),
                fmt_err(self.pos_err[ok].max() if ok.any() else np.nan),
                fmt_err(self.rot_err[ok].max() if ok.any() else np.nan),
                int((self.returned & ~ok).sum())]

    @property
    def median_us(self):
        return float(np.median(self.times) * 1e6)


IK_HEADERS = ["solver", "N", "success %", "median µs", "p99 µs", "max µs",
              "max pos err (m)", "max rot err (rad)", "rejected"]


# ----------------------------------------------------------------------------- the cells
class Cell:
    def __init__(self, name, n_poses, seed):
        from lfd_task_planner.description.model import RobotModel, expand_xacro
        from lfd_task_planner.kinematics import ArmKinematics
        self.name = name
        self.xml = expand_xacro(CELLS[name])
        self.model = RobotModel.from_xml(self.xml)
        self.chain = self.model.chain(BASE, TIP)
        t0 = time.perf_counter()
        self.analytic = ArmKinematics(self.model)
        self.analytic_setup_s = time.perf_counter() - t0
        if self.analytic.method != "analytic":
            raise RuntimeError(f"{name}: no analytic IK ({self.analytic.reason})")
        t0 = time.perf_counter()
        self.numeric = ArmKinematics(self.model, method="numeric")
        self.numeric_setup_s = time.perf_counter() - t0
        lo, hi = self.chain.lower, self.chain.upper
        self.seed = np.clip(np.zeros(self.chain.dof), lo, hi)
        rng = np.random.default_rng(seed)
        self.q = rng.uniform(lo, hi, (n_poses, self.chain.dof))
        self.targets = self.chain.fk_batch(self.q)


# --------------------------------------------------------------------------- IK solvers
def run_ours_analytic(cell, n):
    kin, res = cell.analytic, Result("ours analytic (OPW, nearest seed)", n)
    pc = time.perf_counter
    for i in range(min(n, 50)):                                  # warm-up (numba dispatch)
        kin.ik(cell.targets[i], seed=cell.seed)
    for i in range(n):
        t = cell.targets[i]
        t0 = pc()
        sols = kin.ik(t, seed=cell.seed)
        res.times[i] = pc() - t0
        if sols:
            res.returned[i] = True
            res.sol[i] = sols[0]
    return res.evaluate(cell.chain, cell.targets[:n])


def run_ours_analytic_all(cell, n):
    """all_solutions mode: timing per call, errors over every returned solution."""
    kin, res = cell.analytic, Result("ours analytic, all_solutions", n)
    chain = cell.chain
    pc = time.perf_counter
    all_sols, owner = [], []
    for i in range(n):
        t = cell.targets[i]
        t0 = pc()
        sols = kin.ik(t, seed=cell.seed, all_solutions=True)
        res.times[i] = pc() - t0
        if sols:
            res.returned[i] = True
            all_sols.extend(sols)
            owner.extend([i] * len(sols))
    sols, owner = np.array(all_sols).reshape(-1, 6), np.array(owner, dtype=int)
    pe = np.empty(len(sols))
    re = np.empty(len(sols))
    for a in range(0, len(sols), 20000):
        b = a + 20000
        pe[a:b], re[a:b] = pose_errors(chain.fk_batch(sols[a:b]), cell.targets[owner[a:b]])
    inl = within_limits(sols, chain.lower, chain.upper)
    good = inl & (pe < POS_TOL) & (re < ROT_TOL)
    # a pose succeeds when it has a solution and every returned solution is good
    bad_pose = np.zeros(n, bool)
    np.logical_or.at(bad_pose, owner, ~good)
    res.success = res.returned & ~bad_pose
    if len(sols):                # per pose: the worst of its solutions
        np.fmax.at(res.pos_err, owner, pe)
        np.fmax.at(res.rot_err, owner, re)
    stats = dict(total=len(sols), per_pose=len(sols) / max(1, res.returned.sum()),
                 max_pos=float(pe.max()) if len(pe) else np.nan,
                 max_rot=float(re.max()) if len(re) else np.nan,
                 out_of_limits=int((~inl).sum()), bad=int((~good).sum()),
                 max_per_pose=int(np.bincount(owner).max()) if len(owner) else 0)
    return res, stats


def run_ours_numeric(cell, n, budget):
    kin, res = cell.numeric, Result(f"ours numeric (KDL LMA + restarts, {budget * 1e3:g} ms)", n)
    pc = time.perf_counter
    for i in range(n):
        t = cell.targets[i]
        t0 = pc()
        sols = kin.ik(t, seed=cell.seed, timeout=budget)
        res.times[i] = pc() - t0
        if sols:
            res.returned[i] = True
            res.sol[i] = sols[0]
    return res.evaluate(cell.chain, cell.targets[:n])


def run_kdl(cell, n, budget, kind, rng_seed=12345):
    """PyKDL NR_JL or LMA from the seed, then random restarts (uniform within limits)
    until a converged in-limits answer or the budget is spent."""
    import PyKDL as kdl
    from lfd_task_planner.kinematics.kdl_ik import to_frame, to_jnt_array
    chain = cell.chain
    dof = chain.dof
    lo, hi = chain.lower, chain.upper
    revolute = np.array([t != "prismatic" for t in chain.types])
    # every object the solvers reference stays alive in these locals for the whole run
    kdl_chain = cell_kdl_chain(cell)
    q_min, q_max = to_jnt_array(lo), to_jnt_array(hi)
    fk_solver = kdl.ChainFkSolverPos_recursive(kdl_chain)
    vel_solver = kdl.ChainIkSolverVel_pinv(kdl_chain)
    if kind == "nr_jl":
        solver = kdl.ChainIkSolverPos_NR_JL(kdl_chain, q_min, q_max, fk_solver, vel_solver,
                                           KDL_MAXITER, KDL_EPS)
        name = f"KDL NR_JL (pinv, {KDL_MAXITER} it, eps {KDL_EPS:g}) + restarts, {budget * 1e3:g} ms"
    else:
        solver = kdl.ChainIkSolverPos_LMA(kdl_chain, KDL_EPS, KDL_MAXITER)
        name = f"KDL LMA ({KDL_MAXITER} it, eps {KDL_EPS:g}) + restarts, {budget * 1e3:g} ms"
    res = Result(name, n)
    rng = np.random.default_rng(rng_seed)
    frames = [to_frame(cell.targets[i]) for i in range(n)]
    seed = to_jnt_array(cell.seed)
    q_out = kdl.JntArray(dof)
    restarts = np.zeros(n, int)
    pc = time.perf_counter
    for i in range(n):
        frame = frames[i]
        t0 = pc()
        deadline = t0 + budget
        start = seed
        found = None
        while True:
            rc = solver.CartToJnt(start, frame, q_out)
            q = np.array([q_out[j] for j in range(dof)])
            if kind == "lma":
                q = wrap_into_limits(q, lo, hi, revolute)
            if rc >= 0 and np.all(q >= lo - LIMIT_TOL) and np.all(q <= hi + LIMIT_TOL):
                found = q
                break
            if pc() >= deadline:
                break
            restarts[i] += 1
            start = to_jnt_array(rng.uniform(lo, hi))
        res.times[i] = pc() - t0
        if found is not None:
            res.returned[i] = True
            res.sol[i] = found
    res.restarts = restarts
    return res.evaluate(chain, cell.targets[:n])


_KDL_CHAINS = {}


def cell_kdl_chain(cell):
    """One KDL chain per cell, kept alive for the process (solvers hold C++ references)."""
    from lfd_task_planner.kinematics.kdl_ik import to_kdl_chain
    if cell.name not in _KDL_CHAINS:
        _KDL_CHAINS[cell.name] = to_kdl_chain(cell.chain)
    return _KDL_CHAINS[cell.name]


def run_tracik(cell, n, budget):
    import pytracik
    from scipy.spatial.transform import Rotation
    chain = cell.chain
    solver = pytracik.TRAC_IK(BASE, TIP, cell.xml, budget, TRACIK_EPS, pytracik.SolveType.Speed)
    if pytracik.get_num_joints(solver) != chain.dof:
        raise RuntimeError(f"TRAC-IK chain has {pytracik.get_num_joints(solver)} joints")
    # the URDF limits as TRAC-IK parsed them are float32-rounded: give it the exact ones
    pytracik.set_joint_limits(solver, [float(v) for v in chain.lower], [float(v) for v in chain.upper])
    q0 = cell.q[0]
    fk_diff = np.abs(np.asarray(pytracik.fk(solver, q0)) - chain.fk(q0)).max()
    if fk_diff > 1e-9:
        raise RuntimeError(f"TRAC-IK FK differs from the project's FK by {fk_diff:.2e}")
    res = Result(f"TRAC-IK (pytracik, Speed, eps {TRACIK_EPS:g}, {budget * 1e3:g} ms)", n)
    quats = Rotation.from_matrix(cell.targets[:n, :3, :3]).as_quat()       # xyzw
    pos = cell.targets[:n, :3, 3]
    seed = np.ascontiguousarray(cell.seed, dtype=np.float64)
    ik = pytracik.ik
    pc = time.perf_counter
    for i in range(n):
        x, y, z = pos[i]
        qx, qy, qz, qw = quats[i]
        t0 = pc()
        r = ik(solver, seed, x, y, z, qx, qy, qz, qw)
        res.times[i] = pc() - t0
        if r[0] >= 0:
            res.returned[i] = True
            res.sol[i] = r[1:]
    return res.evaluate(chain, cell.targets[:n])


def guarded(label, fn, *args):
    """Run one solver; a Python exception becomes a reported failure, not an abort."""
    try:
        return fn(*args), None
    except Exception as exc:  # noqa: BLE001 - the benchmark reports and continues
        msg = f"{label}: {type(exc).__name__}: {exc}"
        out(f"  !! {msg}")
        traceback.print_exc(limit=3, file=sys.stdout)
        return None, msg


# ------------------------------------------------------------------------------ sections
def section_ik(cells, args, failures):
    out("## 1. IK on poses from FK of random configurations within limits")
    out()
    out(f"Success: a solution within the joint limits (slack {LIMIT_TOL:g} rad) with position error "
        f"< {POS_TOL:g} m and orientation error < {ROT_TOL:g} rad (errors by this project's FK).")
    out(f"Poses: numpy default_rng({args.seed}) per cell, uniform in the joint limits, the same for every "
        "solver; slow solvers on the first --slow-poses of them.")
    out("Seed for every solver and every pose: the zero configuration clipped into the limits "
        "(both cells: all zeros, a wrist-singular pose with joint 5 = 0).")
    out(f"Numeric budget: {args.budget_ms:g} ms per solve. KDL NR_JL / LMA: one attempt from the seed, then "
        "random restarts (uniform within limits, default_rng(12345)) until an answer converged within "
        "limits or the budget is spent (as in the TRAC-IK paper's KDL baseline); an attempt already "
        "running finishes, so 'max µs' may exceed the budget. KDL LMA ignores limits: its answer is "
        "wrapped by 2*pi per revolute joint into the limits and counts only when it then lies within them.")
    out("Timing: wall clock of the solve call (Python call included; inputs already in each solver's "
        "native type: 4x4 numpy for ours, KDL Frame, position + quaternion for TRAC-IK), over all N "
        "poses (failures included). 'max pos/rot err' over the successful solutions; 'rejected' = "
        "answers returned but failing the success test.")
    out()
    budget = args.budget_ms * 1e-3
    results = {}
    for cell in cells:
        n, ns = len(cell.q), min(args.slow_poses, len(cell.q))
        out(f"### {cell.name}  (joints {', '.join(cell.chain.joint_names)})")
        out()
        rows, res = [], {}
        t_start = time.perf_counter()
        r, _ = guarded(f"{cell.name} ours analytic", run_ours_analytic, cell, n)
        if r is not None:
            res["analytic"] = r
            rows.append(r.row())
        ra = None
        r2, _ = guarded(f"{cell.name} ours analytic all", run_ours_analytic_all, cell, n)
        if r2 is not None:
            ra, stats = r2
            res["analytic_all"] = ra
            res["analytic_all_stats"] = stats
            rows.append(ra.row())
        specs = [("numeric", "ours numeric", run_ours_numeric, (cell, ns, budget)),
                 ("nr_jl", "KDL NR_JL", run_kdl, (cell, ns, budget, "nr_jl")),
                 ("lma", "KDL LMA", run_kdl, (cell, ns, budget, "lma")),
                 ("tracik", "TRAC-IK", run_tracik, (cell, ns, budget))]
        for key, label, fn, fargs in specs:
            r, err = guarded(f"{cell.name} {label}", fn, *fargs)
            if r is None:
                failures.append(err)
                rows.append([label + " (FAILED, see above)", fargs[1]] + ["-"] * (len(IK_HEADERS) - 2))
            else:
                res[key] = r
                rows.append(r.row())
        table(IK_HEADERS, rows)
        out()
        if ra is not None:
            s = res["analytic_all_stats"]
            out(f"all_solutions mode: {s['total']} solutions for {int(ra.returned.sum())} poses "
                f"({s['per_pose']:.2f} per pose, at most {s['max_per_pose']}); over ALL of them: max position "
                f"error {s['max_pos']:.2e} m, max orientation error {s['max_rot']:.2e} rad, "
                f"{s['out_of_limits']} outside the limits, {s['bad']} failing the success test.")
        if "analytic" in res:
            a = res["analytic"]
            back = np.abs(a.sol - cell.q).max(axis=1) < 1e-6
            out(f"analytic nearest-seed answer equals the generating configuration for "
                f"{100 * back.mean():.1f} % of the poses (others: another branch or a 2*pi turn "
                "nearer the seed).")
        for key in ("nr_jl", "lma"):
            if key in res and hasattr(res[key], "restarts"):
                rs = res[key].restarts
                out(f"{res[key].name.split(' (')[0]}: restarts per pose median {np.median(rs):.0f}, "
                    f"max {rs.max()}, poses solved on the first attempt "
                    f"{100 * np.mean((rs == 0) & res[key].success):.1f} %")
        out(f"(section time for {cell.name}: {time.perf_counter() - t_start:.1f} s; solver set-up: analytic "
            f"{cell.analytic_setup_s * 1e3:.0f} ms incl. FK->IK verification, numeric "
            f"{cell.numeric_setup_s * 1e3:.0f} ms)")
        out()
        results[cell.name] = res
    return results


def best_of(fn, repeats=5):
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def section_throughput(cells, args):
    import PyKDL as kdl
    from lfd_task_planner.kinematics.kdl_ik import to_jnt_array
    import numba
    out("## 2. Throughput (poses/s; best of 5 repeats)")
    out()
    out(f"numba threads: {numba.get_num_threads()} (nearest_batch is a parallel prange kernel); "
        "fk_batch is vectorised numpy (one thread).")
    out()
    rows, rates = [], {}
    for cell in cells:
        chain, n = cell.chain, len(cell.q)
        q, t = cell.q, cell.targets
        r = {}
        chain.fk_batch(q[:10])
        dt = best_of(lambda: chain.fk_batch(q))
        r["fk_batch"] = n / dt
        diff = np.abs(chain.fk_batch(q[:200]) - np.array([chain.fk(x) for x in q[:200]])).max()
        m = min(n, 2000)
        dt = best_of(lambda: [chain.fk(x) for x in q[:m]], 3)
        r["fk_single"] = m / dt
        kdl_chain = cell_kdl_chain(cell)
        fk_solver = kdl.ChainFkSolverPos_recursive(kdl_chain)
        jnts = [to_jnt_array(x) for x in q[:m]]
        frame = kdl.Frame()
        dt = best_of(lambda: [fk_solver.JntToCart(j, frame) for j in jnts], 3)
        r["kdl_fk"] = m / dt
        solver = cell.analytic.analytic
        pos = np.ascontiguousarray(t[:, :3, 3])
        rot = np.ascontiguousarray(t[:, :3, :3])
        seeds = np.tile(cell.seed, (n, 1))
        solver.nearest_batch(pos[:10], rot[:10], seeds[:10])                 # compile / load cache
        dt = best_of(lambda: solver.nearest_batch(pos, rot, seeds))
        r["ik_batch"] = n / dt
        sols, ok = solver.nearest_batch(pos, rot, seeds)
        pe, re = pose_errors(chain.fk_batch(sols[ok]), t[ok])
        dt = best_of(lambda: [solver.solve(pos[i], rot[i], cell.seed) for i in range(m)], 3)
        r["ik_single"] = m / dt
        rates[cell.name] = r
        rows.append([cell.name, fmt_rate(r["fk_batch"]), fmt_rate(r["fk_single"]), fmt_rate(r["kdl_fk"]),
                     fmt_rate(r["ik_batch"]), fmt_rate(r["ik_single"]),
                     f"{100 * ok.mean():.2f}", fmt_err(pe.max() if len(pe) else np.nan),
                     fmt_err(diff)])
    table(["cell", f"fk_batch ({len(cells[0].q)})", "fk single", "KDL FK single",
           f"nearest_batch ({len(cells[0].q)})", "OpwSolver.solve single", "batch IK found %",
           "batch IK max pos err (m)", "fk vs fk_batch"], rows)
    out()
    out("fk single = chain.fk(q) in a Python loop; KDL FK single = ChainFkSolverPos_recursive.JntToCart; "
        "OpwSolver.solve single = all solutions of one pose per call (what ArmKinematics.ik uses).")
    out()
    return rates


# -------------------------------------------------------------------------- collision



def make_boxes(cell, rng):
    """Ten boxes around the robot: on a ring of radius 0.35-0.85 m around the base, at
    0.05-1.0 m height, 0.08-0.30 m sides; random arm configurations hit some of them."""
    boxes = []
    for i in range(10):
        ang = TWO_PI * i / 10 + rng.uniform(-0.2, 0.2)
        rad = rng.uniform(0.35, 0.85)
        size = tuple(float(v) for v in rng.uniform(0.08, 0.30, 3))
        z = rng.uniform(0.05, 1.0)
        t = np.eye(4)
        c, s = math.cos(rng.uniform(0, math.pi)), math.sin(rng.uniform(0, math.pi))
        t[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
        t[:3, 3] = (rad * math.cos(ang), rad * math.sin(ang), z)
        boxes.append((f"box_{i}", size, t))
    return boxes


def section_collision(cells, args):
    """Configuration checks per second for each cell among ten boxes (the cell's SRDF
    allowed pairs applied), one configuration per call and in batches."""
    from lfd_task_planner.collision import CollisionChecker
    from lfd_task_planner.description import srdf
    out("## 3. Collision checks per second (robot among ten boxes, SRDF pairs disabled)")
    out()
    rows, rates, errors = [], {}, []
    for cell in cells:
        semantic = srdf.parse((REPO / f"robots/{cell.name}/config/{cell.name}.srdf").read_text())
        checker = CollisionChecker(cell.model, semantic.disabled_collisions)
        for name, size, t in make_boxes(cell, np.random.default_rng(7)):
            checker.add_box(name, size, t)
        arm, full = cell.chain.joint_names, cell.model.joint_names
        q_full = np.zeros((len(cell.q), len(full)))
        for j, nm in enumerate(arm):
            q_full[:, full.index(nm)] = cell.q[:, j]
        m = min(len(q_full), args.slow_poses)
        for i in range(20):
            checker.in_collision(q_full[i])
        single = np.zeros(m, bool)
        t0 = time.perf_counter()
        for i in range(m):
            single[i] = checker.in_collision(q_full[i])
        single_rate = m / (time.perf_counter() - t0)
        t0 = time.perf_counter()
        batch = checker.in_collision_batch(q_full)
        batch_rate = len(q_full) / (time.perf_counter() - t0)
        disagree = int((batch[:m] != single).sum())
        if disagree:
            errors.append(f"collision {cell.name}: single and batch disagree on {disagree}")
        rates[cell.name] = dict(single=single_rate, batch=batch_rate)
        rows.append([cell.name, m, f"{100 * single.mean():.1f}", fmt_rate(single_rate), len(q_full),
                     f"{100 * batch.mean():.1f}", fmt_rate(batch_rate), disagree])
    table(["cell", "N single", "colliding %", "single checks/s", "N batch", "colliding %",
           "batch checks/s", "single/batch disagree"], rows, align=["l"] + ["r"] * 7)
    out()
    return rates, "; ".join(errors) or None


# ---------------------------------------------------------------------------------- ROS
def section_ros(cells, args):
    """compute_ik round trip: gp8 on /compute_ik (root namespace, /robot_description),
    irb1600 (if asked for) on /irb1600/compute_ik."""
    from lfd_demo.processes import Node, RosMaster
    out("## 4. compute_ik round trip through rospy (kinematics_node started with rosrun)")
    out()
    master, nodes, results, errors = None, [], {}, []
    try:
        master = RosMaster().start()
        os.environ.update({k: v for k, v in master.env().items()
                           if k in ("ROS_MASTER_URI", "ROS_HOME", "ROS_LOG_DIR", "ROS_IP")})
        os.environ.pop("ROS_HOSTNAME", None)
        import rospy
        from lfd_msgs.msg import MoveItErrorCodes
        from lfd_msgs.srv import GetPositionIK, GetPositionIKRequest
        rospy.init_node("ik_bench", anonymous=True, disable_signals=True)
        out(f"rosmaster on {master.uri} (logs {master.log_dir})")
        for cell in cells:
            ns = "" if cell.name == "gp8" else f"/{cell.name}"
            rospy.set_param(f"{ns}/robot_description", cell.xml)
            srdf = REPO / f"robots/{cell.name}/config/{cell.name}.srdf"
            if srdf.exists():
                rospy.set_param(f"{ns}/robot_description_semantic", srdf.read_text())
            node_args = [f"__ns:={ns}"] if ns else []
            node = Node(master, "lfd_task_planner", "kinematics_node", node_args, name=f"kin_{cell.name}")
            t0 = time.perf_counter()
            node.start()
            nodes.append(node)
            service = f"{ns}/compute_ik"
            try:
                node.wait_for_service(service, timeout=90)
            except Exception as exc:  # noqa: BLE001
                errors.append(f"{cell.name}: kinematics_node did not offer {service}: {exc}")
                out(f"!! {cell.name}: kinematics_node did not offer {service}:")
                out(str(exc))
                continue
            up_s = time.perf_counter() - t0
            n = min(args.ros_calls, len(cell.q))
            reqs = []
            for i in range(n):
                from lfd_task_planner.transforms import matrix_to_pose
                p, qt = matrix_to_pose(cell.targets[i])
                req = GetPositionIKRequest()
                r = req.ik_request
                r.group_name, r.ik_link_name = "manipulator", TIP
                r.pose_stamped.header.frame_id = BASE
                pp, oo = r.pose_stamped.pose.position, r.pose_stamped.pose.orientation
                pp.x, pp.y, pp.z = (float(v) for v in p)
                oo.x, oo.y, oo.z, oo.w = (float(v) for v in qt)
                r.robot_state.joint_state.name = list(cell.chain.joint_names)
                r.robot_state.joint_state.position = [float(v) for v in cell.seed]
                r.timeout = rospy.Duration(args.budget_ms * 1e-3)
                reqs.append(req)
            res = {"up_s": up_s, "n": n}
            for mode, persistent in (("persistent", True), ("non-persistent", False)):
                proxy = rospy.ServiceProxy(service, GetPositionIK, persistent=persistent)
                try:
                    for req in reqs[:20]:
                        proxy(req)
                    times, ok, worst = np.zeros(n), 0, 0.0
                    for i, req in enumerate(reqs):
                        t0 = time.perf_counter()
                        resp = proxy(req)
                        times[i] = time.perf_counter() - t0
                        if resp.error_code.val == MoveItErrorCodes.SUCCESS:
                            names = list(resp.solution.joint_state.name)
                            q = np.array([resp.solution.joint_state.position[names.index(j)]
                                          for j in cell.chain.joint_names])
                            pe, re = pose_errors(cell.chain.fk(q), cell.targets[i])
                            if pe[0] < POS_TOL and re[0] < ROT_TOL and cell.chain.within_limits(q):
                                ok += 1
                            worst = max(worst, float(pe[0]))
                    res[mode] = dict(median=np.median(times) * 1e3, p99=np.percentile(times, 99) * 1e3,
                                     max=times.max() * 1e3, ok=ok, worst=worst)
                finally:
                    proxy.close()
            results[cell.name] = res
        rows = []
        for name, r in results.items():
            for mode in ("persistent", "non-persistent"):
                if mode in r:
                    m = r[mode]
                    rows.append([name, mode, r["n"], f"{100 * m['ok'] / r['n']:.2f}", f"{m['median']:.3f}",
                                 f"{m['p99']:.3f}", f"{m['max']:.3f}", fmt_err(m["worst"])])
        out()
        table(["cell", "ServiceProxy", "calls", "success %", "median ms", "p99 ms", "max ms",
               "max pos err (m)"], rows, align=["l", "l"] + ["r"] * 6)
        out()
        for name, r in results.items():
            out(f"- {name}: node start to service up {r['up_s']:.1f} s")
        out("- request: group 'manipulator', ik_link_name 'tool0', frame 'base_link', seed = zeros, "
            f"timeout {args.budget_ms:g} ms; poses = the first N of section 1; 20 warm-up calls per mode.")
        out()
    except Exception as exc:  # noqa: BLE001
        errors.append(f"ROS section: {type(exc).__name__}: {exc}")
        out(f"!! ROS section failed: {type(exc).__name__}: {exc}")
        traceback.print_exc(limit=5, file=sys.stdout)
    finally:
        for node in nodes:
            if node.proc is not None and node.proc.poll() is not None and node.proc.returncode not in (0, None):
                out(f"!! {node.name} had exited with {node.proc.returncode}; log tail:\n{node.log_text(2000)}")
            node.stop()
        if master is not None:
            master.stop()
        try:
            import rospy
            if rospy.core.is_initialized():
                rospy.signal_shutdown("benchmark done")
        except Exception:  # noqa: BLE001
            pass
    return results, errors


# ------------------------------------------------------------------------------ targets
def section_targets(cells, ik, rates, coll, ros, args):
    out("## 5. Targets")
    out()
    rows = []

    def add(target, cell, ok, value):
        rows.append([target, cell, "-" if ok is None else ("PASS" if ok else "FAIL"), value])

    for cell in cells:
        res = ik.get(cell.name, {})
        a = res.get("analytic")
        if a is None:
            add("analytic IK 100.00 % with pos err < 1e-6 m", cell.name, False, "analytic run failed")
        else:
            mp = a.pos_err[a.success].max() if a.success.any() else np.nan
            ok = bool(a.success.all() and mp < 1e-6)
            add("analytic IK 100.00 % with pos err < 1e-6 m", cell.name, ok,
                f"{100 * a.success.mean():.2f} %, max {mp:.1e} m (N={a.n})")
        nr = res.get("nr_jl")
        if a is None or nr is None:
            add("analytic >= 10x faster (median) than KDL NR_JL, >= success", cell.name, False,
                "a run failed")
        else:
            speed = nr.median_us / a.median_us
            sa = a.success[:nr.n].mean()
            add("analytic >= 10x faster (median) than KDL NR_JL, >= success", cell.name,
                bool(speed >= 10 and sa >= nr.success.mean()),
                f"{speed:.1f}x ({a.median_us:.1f} vs {nr.median_us:.1f} µs); success on the same "
                f"{nr.n} poses {100 * sa:.2f} vs {100 * nr.success.mean():.2f} %")
    for cell in cells:
        if args.skip_collision:
            add(">= 20,000 collision checks/s", cell.name, None, "skipped (--skip-collision)")
        elif coll is None or cell.name not in coll:
            add(">= 20,000 collision checks/s", cell.name, None, "not measured (collision.py not available)"
                if coll is None else "not measured (failed)")
        else:
            c = coll[cell.name]
            for kind in ("batch", "single"):
                v = c.get(kind)
                add(f">= 20,000 collision checks/s ({kind})", cell.name, None if v is None else v >= 20000,
                    "no batch call" if v is None else f"{v:,.0f} /s")
    if args.skip_ros:
        add("compute_ik median round trip < 2 ms", "-", None, "skipped (--skip-ros)")
    else:
        for cell in cells:
            r = ros.get(cell.name) if ros else None
            if not r or "persistent" not in r:
                add("compute_ik median round trip < 2 ms", cell.name, False, "not measured (failed)")
                continue
            for mode in ("persistent", "non-persistent"):
                m = r[mode]
                add(f"compute_ik median round trip < 2 ms ({mode})", cell.name, m["median"] < 2.0,
                    f"{m['median']:.3f} ms")
    table(["target", "cell", "result", "measured"], rows, align=["l", "l", "l", "l"])
    out()


# --------------------------------------------------------------------------------- main
def header(args):
    cpu = "?"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        nproc = subprocess.run(["nproc"], capture_output=True, text=True).stdout.strip()
    except OSError:
        nproc = str(os.cpu_count())
    try:
        rev = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"],
                             capture_output=True, text=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True).stdout.strip()
        rev += " (+ uncommitted changes)" if dirty else ""
    except OSError:
        rev = "?"
    import numba
    versions = [f"numpy {np.__version__}", f"numba {numba.__version__}"]
    try:
        from importlib.metadata import version
        versions.append(f"pytracik {version('pytracik')}")
    except Exception:  # noqa: BLE001
        versions.append("pytracik not installed")
    out("# IK benchmark (bench/ik_bench.py)")
    out()
    out(f"- machine: nproc {nproc}, CPU {cpu}, {platform.system()} {platform.release()}")
    out(f"- Python {platform.python_version()} ({sys.executable}); {', '.join(versions)}")
    out(f"- repository {REPO} at {rev}; started {time.strftime('%Y-%m-%d %H:%M:%S')}")
    out(f"- options: --poses {args.poses} --slow-poses {args.slow_poses} --cells {args.cells} "
        f"--budget-ms {args.budget_ms:g} --seed {args.seed}"
        f"{' --skip-ros' if args.skip_ros else ''}{' --skip-collision' if args.skip_collision else ''}")
    out(f"- thresholds: success = within limits, position error < {POS_TOL:g} m, "
        f"orientation error < {ROT_TOL:g} rad")
    out()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--poses", type=int, default=10000)
    ap.add_argument("--slow-poses", type=int, default=2000)
    ap.add_argument("--cells", default="gp8,irb1600")
    ap.add_argument("--skip-ros", action="store_true")
    ap.add_argument("--skip-collision", action="store_true")
    ap.add_argument("--budget-ms", type=float, default=5.0, help="numeric IK budget per solve")
    ap.add_argument("--ros-calls", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    names = [c.strip() for c in args.cells.split(",") if c.strip()]
    for n in names:
        if n not in CELLS:
            ap.error(f"unknown cell '{n}' (known: {', '.join(CELLS)})")
    t_all = time.perf_counter()
    header(args)
    cells = [Cell(n, args.poses, args.seed) for n in names]
    failures = []
    ik = section_ik(cells, args, failures)
    rates = section_throughput(cells, args)
    coll = None
    if args.skip_collision:
        out("## 3. Collision checks per second: skipped (--skip-collision)")
        out()
    else:
        coll, err = section_collision(cells, args)
        if err:
            failures.append(err)
    ros = None
    if args.skip_ros:
        out("## 4. compute_ik round trip: skipped (--skip-ros)")
        out()
    else:
        ros, errs = section_ros(cells, args)
        failures.extend(errs)
    section_targets(cells, ik, rates, coll, ros, args)
    if failures:
        out("Problems during the run:")
        for f in failures:
            out(f"- {f.splitlines()[0]}")
        out()
    out(f"total run time {time.perf_counter() - t_all:.0f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
