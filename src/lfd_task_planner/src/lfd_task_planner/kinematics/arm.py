"""IK and FK for a robot's manipulator chain: the analytic OPW solver when the chain's
derived geometry passes an FK check, the numeric KDL solver otherwise; IK for any link
rigidly attached to the chain tip (e.g. a gripper's TCP)."""
import math
import time

import numpy as np

from . import opw
from .kdl_ik import NumericIk
from ..description.model import RobotModelError
from ..transforms import invert


class IkLinkError(RobotModelError):
    """The IK link does not move rigidly with the chain tip."""


def verify_analytic(solver, chain, samples=100, seed=1, tol=1e-9):
    """Reason (str) why the derived geometry is wrong, or None when FK -> IK reproduces
    random configurations within limits (the original among the solutions, every solution
    on the pose)."""
    rng = np.random.default_rng(seed)
    lo, hi = chain.lower.copy(), chain.upper.copy()
    lo[~np.isfinite(lo)], hi[~np.isfinite(hi)] = -math.pi, math.pi
    for _ in range(samples):
        q = rng.uniform(lo, hi)
        t = chain.fk(q)
        sols = solver.solve(t[:3, 3], t[:3, :3], q)
        if not any(np.abs(np.asarray(s) - q).max() < 1e-6 for s in sols):
            return f"configuration {np.round(q, 4).tolist()} not recovered"
        for s in sols:
            if np.abs(chain.fk(s) - t).max() > tol:
                return f"solution {np.round(s, 4).tolist()} misses the pose"
    return None


class ArmKinematics:
    """Kinematics of the chain base -> tip of a RobotModel."""

    def __init__(self, model, base="base_link", tip="tool0", method="auto", verify_samples=100):
        self.model, self.base, self.tip = model, base, tip
        self.chain = model.chain(base, tip)
        self.joint_names = self.chain.joint_names
        self.numeric = NumericIk(self.chain)
        self.analytic, self.reason = None, ""
        if method in ("auto", "analytic"):
            try:
                solver = opw.OpwSolver(opw.derive(self.chain), self.chain.lower, self.chain.upper)
                self.reason = verify_analytic(solver, self.chain, verify_samples) or ""
                if not self.reason:
                    self.analytic = solver
            except opw.NotOpwError as exc:
                self.reason = str(exc)
            if method == "analytic" and self.analytic is None:
                raise opw.NotOpwError(self.reason)
        self.method = "analytic" if self.analytic is not None else "numeric"
        self._tip_moving, self._tip_offset = model.rigidly_attached(tip)
        self._link_offsets = {}

    # frames -------------------------------------------------------------------------
    def tip_from_link(self, link):
        """Fixed transform T such that T_tip = T_link @ T for a link rigid with the tip."""
        if link not in self._link_offsets:
            if link not in self.model.links:
                raise IkLinkError(f"unknown link '{link}'")
            moving, offset = self.model.rigidly_attached(link)
            if moving != self._tip_moving:
                raise IkLinkError(f"link '{link}' does not move rigidly with '{self.tip}'")
            self._link_offsets[link] = invert(offset) @ self._tip_offset
        return self._link_offsets[link]

    def fk(self, q, link=None):
        t = self.chain.fk(q)
        return t if link in (None, self.tip) else t @ invert(self.tip_from_link(link))

    # IK ----------------------------------------------------------------------------------
    def ik(self, target, link=None, seed=None, timeout=0.05, accept=None, all_solutions=False):
        """Solutions (within limits, nearest the seed first) for the pose of `link` (default
        the tip) given as a 4x4 matrix in the base frame. `accept(q)` filters, e.g. for
        collisions. One solution unless all_solutions; [] when there is none."""
        t_tip = target if link in (None, self.tip) else target @ self.tip_from_link(link)
        seed = None if seed is None else np.asarray(seed, dtype=float)
        if self.analytic is not None:
            sols = self.analytic.solve(t_tip[:3, 3], t_tip[:3, :3], seed)
            if accept is None:
                return list(sols) if all_solutions else list(sols[:1])
            out = []
            for s in sols:
                if accept(s):
                    out.append(s)
                    if not all_solutions:
                        break
            return out
        found = []
        deadline = time.perf_counter() + timeout
        while True:
            q = self.numeric.solve(t_tip, seed, max(0.0, deadline - time.perf_counter()), accept)
            if q is None:
                break
            if not any(np.abs(q - f).max() < 1e-4 for f in found):
                found.append(q)
            if not all_solutions or time.perf_counter() >= deadline:
                break
            seed = None
        if seed is not None:
            found.sort(key=lambda q: float(np.sum((q - seed) ** 2)))
        return found
