"""The planner's time-optimal parameterisation (task/topp.py) against toppra, an independent
implementation of the same algorithm (TOPP-RA, interpolation discretisation, constant
acceleration between grid points): same durations on random joint paths; and what the
planner keeps from it (timing._parameterize_smooth) stays within every limit."""
import numpy as np
import pytest
from hypothesis import example, given, settings, strategies as st
from scipy.interpolate import CubicSpline

from lfd_task_planner.task import timing, topp


def random_path(seed, n_points, dof=6, scale=1.0):
    rng = np.random.default_rng(seed)
    steps = rng.normal(0.0, scale / n_points, (n_points - 1, dof)) + rng.normal(0.0, scale / n_points, dof)
    return np.vstack([np.zeros(dof), np.cumsum(steps, axis=0)]) + rng.uniform(-1, 1, dof)


def spline_of(path):
    chord = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))])
    return chord / chord[-1]


def toppra_duration(path, vmax, amax, grid):
    import toppra as ta
    import toppra.algorithm as algo
    import toppra.constraint as constraint
    sp = ta.SplineInterpolator(spline_of(path), path, bc_type="clamped")
    cons = [constraint.JointVelocityConstraint(np.stack([-vmax, vmax], axis=1)),
            constraint.JointAccelerationConstraint(np.stack([-amax, amax], axis=1))]
    traj = algo.TOPPRA(cons, sp, gridpoints=grid, parametrizer="ParametrizeConstAccel").compute_trajectory(0.0, 0.0)
    return None if traj is None else traj.duration


def within_limits(path, vmax, amax):
    t, q, qd, qdd = timing._parameterize_smooth(path, vmax, amax, 0.01)
    return (np.all(np.abs(qd) <= vmax * (1 + 1e-6)) and np.all(np.abs(qdd) <= amax * (1 + 1e-6))
            and np.allclose(q[[0, -1]], path[[0, -1]]))


# the same examples on every run (derandomize): the suite passes or fails on merit
@settings(max_examples=60, deadline=None, derandomize=True)
@given(seed=st.integers(0, 2 ** 31), n_points=st.integers(3, 40), scale=st.floats(0.01, 3.0))
@example(seed=573, n_points=3, scale=0.01)
def test_same_durations_as_toppra(seed, n_points, scale):
    path = random_path(seed, n_points, scale=scale)
    rng = np.random.default_rng(seed + 1)
    vmax, amax = rng.uniform(0.5, 10.0, 6), rng.uniform(1.0, 30.0, 6)
    grid = np.linspace(0.0, 1.0, max(50, min(1000, 4 * len(path))) + 1)
    expected = toppra_duration(path, vmax, amax, grid)
    got = topp.profile(CubicSpline(spline_of(path), path, bc_type="clamped"), grid, vmax, amax)
    assert got is not None
    if expected is None:
        # toppra's solver gives up on some very short paths (seed 573, 3 points, 0.01 rad):
        # the profile here must still time them within every limit
        assert within_limits(path, vmax, amax)
        return
    assert got.duration == pytest.approx(expected, rel=1e-3)         # toppra solves each stage numerically


@pytest.mark.parametrize("seed", range(8))
def test_the_timed_stretch_keeps_every_limit_and_the_path(seed):
    path = random_path(seed, 12, scale=0.5)
    rng = np.random.default_rng(seed)
    vmax, amax = rng.uniform(1.0, 8.0, 6), rng.uniform(2.0, 20.0, 6)
    t, q, qd, qdd = timing._parameterize_smooth(path, vmax, amax, 0.01)
    assert np.all(np.diff(t) > 0) and np.allclose(q[[0, -1]], path[[0, -1]])
    assert np.all(np.abs(qd) <= vmax * (1 + 1e-6)) and np.all(np.abs(qdd) <= amax * (1 + 1e-6))
    assert np.allclose(qd[[0, -1]], 0.0)
    # between the samples too: finite differences of the velocities stay within the limits
    assert np.all(np.abs(np.diff(qd, axis=0) / np.diff(t)[:, None]) <= amax * 1.02)
    # on the path: every sample lies on the spline through the points
    cs = CubicSpline(spline_of(path), path, bc_type="clamped")
    s = np.linspace(0, 1, 4001)
    dense = cs(s)
    gaps = [np.linalg.norm(dense - x, axis=1).min() for x in q]
    assert max(gaps) < 2e-3


def test_no_acceleration_no_profile():
    """With no acceleration to spare the path cannot start: the planner says so."""
    path = random_path(3, 10)
    with pytest.raises(timing.TimingError, match="no feasible time profile"):
        timing._parameterize_smooth(path, np.full(6, 1.0), np.zeros(6), 0.01)
