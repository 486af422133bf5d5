"""Time-optimal path parameterisation under per-joint velocity and acceleration limits, from
rest to rest: TOPP-RA's two passes (Pham & Pham 2018: backward controllable sets, then the
greedy forward pass) with constant path acceleration between grid points.

The planner's only constraints are these box limits, where each stage is a 2-variable linear
program in (x = ds/dt^2, u = d2s/dt2) solved exactly in closed form here; toppra solves the
general case in a Python loop per grid point (2.4 ms a path, 16 paths a use-case plan), this
kernel takes a few microseconds. `profile(spline, grid, vmax, amax)` returns a `Profile` that
evaluates q, qd, qdd at times like toppra's trajectories; timing.py uses it.
"""
import numpy as np
from numba import njit

_EPS = 1e-12


@njit(cache=True)
def _rows(qs, qss, qs1, qss1, ds):
    """The stage's joint acceleration rows cu * u + cx * x in [-amax, amax]: at its grid
    point, and at the next one reached with the same u (TOPP-RA's interpolation scheme:
    without it a clamped spline's zero slope at the ends lets u grow without bound)."""
    n = qs.shape[0]
    cu = np.empty(2 * n)
    cx = np.empty(2 * n)
    for j in range(n):
        cu[j], cx[j] = qs[j], qss[j]
        cu[n + j], cx[n + j] = qs1[j] + 2.0 * ds * qss1[j], qss1[j]
    return cu, cx


@njit(cache=True)
def _u_bounds(cu, cx, amax2, x):
    """The path acceleration u the rows allow at state x: [lo, hi]."""
    lo, hi = -np.inf, np.inf
    for r in range(cu.shape[0]):
        if abs(cu[r]) < _EPS:
            continue
        a = (-amax2[r] - cx[r] * x) / cu[r]
        b = (amax2[r] - cx[r] * x) / cu[r]
        if a > b:
            a, b = b, a
        lo = max(lo, a)
        hi = min(hi, b)
    return lo, hi


@njit(cache=True)
def _max_x(cu, cx, amax2, xv, hi_next, ds):
    """The largest x <= xv at this grid point from which some allowed u reaches
    [0, hi_next] at the next one; -1 when none (the path cannot be followed)."""
    m_rows = cu.shape[0]
    xmax = xv
    L0 = np.empty(m_rows + 1)
    L1 = np.empty(m_rows + 1)
    U0 = np.empty(m_rows + 1)
    U1 = np.empty(m_rows + 1)
    m = 0
    for r in range(m_rows):       # u >= L0 + L1 x and u <= U0 + U1 x
        if abs(cu[r]) <= _EPS:
            if abs(cx[r]) > _EPS:     # cx x alone: |cx| x <= a
                xmax = min(xmax, amax2[r] / abs(cx[r]))
            continue
        if cu[r] > 0:
            L0[m], U0[m] = -amax2[r] / cu[r], amax2[r] / cu[r]
        else:
            L0[m], U0[m] = amax2[r] / cu[r], -amax2[r] / cu[r]
        L1[m] = U1[m] = -cx[r] / cu[r]
        m += 1
    L0[m], L1[m] = 0.0, -1.0 / (2.0 * ds)
    U0[m], U1[m] = hi_next / (2.0 * ds), -1.0 / (2.0 * ds)
    m += 1
    xmin = 0.0
    for a in range(m):
        for b in range(m):
            c = L1[a] - U1[b]                # (L1 - U1) x <= U0 - L0
            r = U0[b] - L0[a]
            if c > _EPS:
                xmax = min(xmax, r / c)
            elif c < -_EPS:
                xmin = max(xmin, r / c)
            elif r < -1e-9:
                return -1.0
    if xmax < xmin - 1e-9:
        return -1.0
    return max(xmax, 0.0)


@njit(cache=True)
def passes(qs, qss, vmax, amax, ds):
    """x = ds/dt^2 at each grid point (rest at both ends), or an empty array when the path
    cannot be followed. qs, qss: (N+1, dof) path derivatives at the grid; ds: grid step."""
    N = qs.shape[0] - 1
    n = qs.shape[1]
    amax2 = np.concatenate((amax, amax))
    xv = np.full(N + 1, np.inf)
    for i in range(N + 1):
        for j in range(n):
            if abs(qs[i, j]) > _EPS:
                xv[i] = min(xv[i], (vmax[j] / qs[i, j]) ** 2)
    hi = np.zeros(N + 1)
    for i in range(N - 1, -1, -1):
        cu, cx = _rows(qs[i], qss[i], qs[i + 1], qss[i + 1], ds)
        h = _max_x(cu, cx, amax2, xv[i], hi[i + 1], ds)
        if h < 0.0:
            return np.empty(0)
        hi[i] = h
    x = np.zeros(N + 1)
    for i in range(N):
        cu, cx = _rows(qs[i], qss[i], qs[i + 1], qss[i + 1], ds)
        lo, up = _u_bounds(cu, cx, amax2, x[i])
        u = min(up, (hi[i + 1] - x[i]) / (2.0 * ds))
        if u < lo:
            u = lo
        x[i + 1] = min(max(x[i] + 2.0 * ds * u, 0.0), hi[i + 1])
    x[N] = 0.0
    return x


class Profile:
    """s(t) with constant path acceleration between grid points, and q(t) through the path
    spline: `duration`, `__call__(t, order)` for order 0, 1, 2 (like toppra's trajectories)."""

    # an interior grid point where the passes leave no speed at all (a clamped spline's end
    # bending hard within one grid step: the arm must all but stop there) gets this much, so
    # the step still takes a finite time and s(t) reaches it (toppra leaves ~1e-7 there too)
    MIN_X = 1e-7

    def __init__(self, spline, grid, x):
        self.spline, self.s = spline, np.asarray(grid, float)
        x = np.array(x, float)
        x[1:-1] = np.maximum(x[1:-1], self.MIN_X)
        sd = np.sqrt(np.maximum(x, 0.0))
        ds = np.diff(self.s)
        dt = 2.0 * ds / np.maximum(sd[:-1] + sd[1:], 1e-300)
        self.t = np.concatenate([[0.0], np.cumsum(dt)])
        self.sd, self.u = sd, (x[1:] - x[:-1]) / (2.0 * ds)
        self.duration = float(self.t[-1])

    def path_state(self, t):
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        i = np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, len(self.u) - 1)
        tau = t - self.t[i]
        s = np.minimum(self.s[i] + self.sd[i] * tau + 0.5 * self.u[i] * tau ** 2, self.s[-1])
        return s, np.maximum(self.sd[i] + self.u[i] * tau, 0.0), self.u[i]

    def __call__(self, t, order=0):
        s, sd, sdd = self.path_state(t)
        if order == 0:
            return self.spline(s)
        if order == 1:
            return self.spline(s, 1) * sd[:, None]
        return self.spline(s, 1) * sdd[:, None] + self.spline(s, 2) * (sd ** 2)[:, None]


def profile(spline, grid, vmax, amax):
    """The time-optimal Profile of the spline path over `grid` (uniform, from 0), or None
    when no finite-time profile exists within the limits."""
    grid = np.asarray(grid, float)
    qs, qss = np.ascontiguousarray(spline(grid, 1)), np.ascontiguousarray(spline(grid, 2))
    x = passes(qs, qss, np.asarray(vmax, float), np.asarray(amax, float), float(grid[1] - grid[0]))
    if len(x) == 0 or not np.any(x[1:-1] > Profile.MIN_X):
        return None
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        out = Profile(spline, grid, x)
    return out if np.isfinite(out.duration) and out.duration > 0.0 else None
