"""Collision-free joint-space motions: the straight joint line when it is free (most moves
in an open cell), otherwise OMPL's RRTConnect with path simplification."""
import math
import time

import numpy as np

_OMPL_QUIET = False


def _quiet_ompl():
    """OMPL prints to stderr by itself (a failing plan once wrote 787,050 lines); the
    planner reports every failure in its own words, so OMPL stays silent."""
    global _OMPL_QUIET
    if not _OMPL_QUIET:
        from ompl import util as ou
        ou.setLogLevel(ou.LOG_NONE)
        _OMPL_QUIET = True


def densify(path, max_step):
    """Insert joint-space points so no joint moves more than max_step between neighbours."""
    path = np.asarray(path, dtype=float)
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:]):
        n = max(1, int(np.ceil(np.abs(b - a).max() / max_step)))
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.concatenate(out)


def segment_free(a, b, is_valid, max_step, valid_batch=None):
    """True when every configuration on the joint line a -> b (at max_step) is valid;
    all at once through valid_batch(Q) -> bool array when given, otherwise one by one
    from the middle out, where collisions are likeliest to show."""
    pts = densify([a, b], max_step)[1:-1]
    if not len(pts):
        return True
    if valid_batch is not None:
        return bool(np.all(valid_batch(pts)))
    order = np.argsort(np.abs(np.arange(len(pts)) - (len(pts) - 1) / 2.0))
    return all(is_valid(pts[i]) for i in order)


_VALIDATOR_CLASS = None


def _motion_validator(si, space, dof, valid_batch):
    """OMPL's DiscreteMotionValidator with the same states checked (the end state and the
    interior points k/n of the joint line, n = ceil(|b - a| / longest valid segment), the
    start taken as valid), but in two batched calls of valid_batch instead of one Python
    callback per state: a coarse pass (every stride-th state and the end) that finds most
    collisions, then the rest. One class for the process (OMPL's bindings register it)."""
    global _VALIDATOR_CLASS
    if _VALIDATOR_CLASS is None:
        from ompl import base as ob

        class BatchMotionValidator(ob.MotionValidator):
            def __init__(self, si, space, dof, valid_batch):
                super().__init__(si)
                self.space, self.dof, self.valid_batch, self.segment = space, dof, valid_batch, None

            def checkMotion(self, s1, s2, *last_valid):
                if last_valid:       # the (state, fraction) form: the planners used here do not call it
                    raise NotImplementedError("checkMotion with lastValid")
                if self.segment is None:     # known once OMPL has set the space up
                    self.segment = self.space.getLongestValidSegmentLength()
                dof = self.dof
                a = np.array([s1[i] for i in range(dof)])
                b = np.array([s2[i] for i in range(dof)])
                d = b - a
                nd = max(1, int(math.ceil(math.sqrt(float(np.dot(d, d))) / self.segment)))
                k = np.arange(1, nd + 1)
                stride = max(1, nd // 32)
                coarse = (k % stride == 0) | (k == nd)
                for sel in (coarse, ~coarse):
                    if sel.any():
                        pts = a + d * (k[sel] / nd)[:, None]
                        if sel[-1]:
                            pts[-1] = b          # the end state exactly, as OMPL checks it
                        if not np.all(self.valid_batch(pts)):
                            return False
                return True

        _VALIDATOR_CLASS = BatchMotionValidator
    return _VALIDATOR_CLASS(si, space, dof, valid_batch)


def plan(q_start, q_goal, is_valid, lower, upper, budget=1.0, max_step=0.05, simplify=True,
         cancelled=None, slice_s=0.1, valid_batch=None):
    """Joint path (K, dof) from q_start to q_goal whose every max_step-spaced configuration
    is valid, or None when none was found within `budget` seconds or `cancelled()` turned
    true (checked every slice_s seconds; the planner keeps its tree between slices)."""
    q_start, q_goal = np.asarray(q_start, float), np.asarray(q_goal, float)
    if not (is_valid(q_start) and is_valid(q_goal)):
        return None                     # no search can help (OMPL would spin on it)
    if segment_free(q_start, q_goal, is_valid, max_step, valid_batch):
        return np.array([q_start, q_goal])
    _quiet_ompl()
    from ompl import base as ob
    from ompl import geometric as og

    dof = len(q_start)
    space = ob.RealVectorStateSpace(dof)
    bounds = ob.RealVectorBounds(dof)
    for i in range(dof):
        bounds.setLow(i, float(lower[i]))
        bounds.setHigh(i, float(upper[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(lambda s: bool(is_valid(np.array([s[i] for i in range(dof)]))))
    si = setup.getSpaceInformation()
    # OMPL's resolution is a fraction of the space's extent; convert max_step to it
    si.setStateValidityCheckingResolution(max(1e-4, max_step / space.getMaximumExtent()))
    if valid_batch is not None:
        validator = _motion_validator(si, space, dof, valid_batch)
        si.setMotionValidator(validator)
    start, goal = space.allocState(), space.allocState()
    for i in range(dof):
        start[i], goal[i] = float(q_start[i]), float(q_goal[i])
    setup.setStartAndGoalStates(start, goal)
    setup.setPlanner(og.RRTConnect(si))
    t0 = time.perf_counter()
    while not setup.haveExactSolutionPath():
        left = budget - (time.perf_counter() - t0)
        if left <= 0 or (cancelled is not None and cancelled()):
            return None
        setup.solve(float(min(slice_s, left)))
    path = setup.getSolutionPath()
    if simplify:
        # a fixed amount of shortening rather than SimpleSetup.simplifySolution's time limit
        # (0.2 s per motion, spent in full: its B-spline and shortcut rounds repeat until the
        # time is up): the rope shortcut (deterministic), then random vertex reduction
        simplifier = setup.getPathSimplifier()
        simplifier.ropeShortcutPath(path)
        simplifier.reduceVertices(path)
    pts = np.array([[path.getState(k)[i] for i in range(dof)] for k in range(path.getStateCount())])
    pts[0], pts[-1] = q_start, q_goal
    return pts
