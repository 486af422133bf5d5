"""Analytic IK for ortho-parallel arms with a spherical wrist (the OPW class of
Brandstötter et al. 2014), with the geometry derived from the URDF chain itself.

The chain is described at q = 0 by its joint screws (product of exponentials), so the
URDF's own zero pose, offsets and axis signs are used as they are: no per-robot table.
Position: joint 1 from the wrist centre's lateral offset, joints 2 and 3 from a planar
two-link problem; orientation: Paden-Kahan subproblems 2 and 1 on the wrist axes.
"""
import math
from dataclasses import dataclass

import numpy as np

TWO_PI = 2.0 * math.pi


class NotOpwError(ValueError):
    """The chain is not of the OPW class (the reason says which property fails)."""


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _rotate(w, angle, v):
    """Rotate vector v about unit axis w by angle (Rodrigues)."""
    c, s = math.cos(angle), math.sin(angle)
    k = _dot(w, v) * (1.0 - c)
    x = _cross(w, v)
    return (v[0] * c + x[0] * s + w[0] * k,
            v[1] * c + x[1] * s + w[1] * k,
            v[2] * c + x[2] * s + w[2] * k)


def _angle_about(w, p, q):
    """Subproblem 1: the angle about unit axis w that turns p onto q (their parts normal to w).
    Returns None when p has no part normal to w (the angle is then arbitrary)."""
    dp, dq = _dot(w, p), _dot(w, q)
    pp = (p[0] - w[0] * dp, p[1] - w[1] * dp, p[2] - w[2] * dp)
    qq = (q[0] - w[0] * dq, q[1] - w[1] * dq, q[2] - w[2] * dq)
    if _dot(pp, pp) < 1e-18:
        return None
    return math.atan2(_dot(w, _cross(pp, qq)), _dot(pp, qq))


def _wrap(a):
    """Angle into [-pi, pi)."""
    return (a + math.pi) % TWO_PI - math.pi


def _clamp1(x):
    return 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x)


@dataclass
class OpwGeometry:
    """What the solver needs, all taken from the chain at q = 0 (base frame)."""
    s1: float           # +1: joint 1 turns about +z, -1: about -z
    p1: tuple           # a point on axis 1 (x, y)
    beta: float         # heading of axis 2 in the xy plane at q = 0
    b: float            # lateral offset of the wrist centre along axis 2
    u: tuple            # in-plane horizontal unit vector (z x w2)
    p2: tuple           # joint 2 in the arm plane (u, z)
    v23: tuple          # joint 2 -> joint 3 in the plane
    v3w: tuple          # joint 3 -> wrist centre in the plane
    s3: float           # +1 when axis 3 is parallel to axis 2, -1 antiparallel
    w2: tuple
    w4: tuple
    w5: tuple
    w6: tuple
    x6: tuple           # a unit vector normal to w6
    d_w: tuple          # wrist centre in the tool frame
    g6: tuple           # R0^T w6
    h6: tuple           # R0^T x6
    tol_planar: float = 1e-9

    def parameters(self):
        """Classic OPW-style parameters (metres) for reports: a1, c1 (joint 2 position),
        c2 (upper arm), a2/c3 (forearm offset/length), b (lateral), c4 (wrist to tool)."""
        l1 = math.hypot(*self.v23)
        e = (self.v23[0] / l1, self.v23[1] / l1)
        c3 = self.v3w[0] * e[0] + self.v3w[1] * e[1]
        a2 = self.v3w[0] * e[1] - self.v3w[1] * e[0]
        return {"a1": self.p2[0], "c1": self.p2[1], "c2": l1, "a2": a2, "c3": c3,
                "b": self.b, "c4": math.sqrt(_dot(self.d_w, self.d_w)),
                "sign_corrections": [self.s1, 1.0, self.s3, 1.0, 1.0, 1.0]}


def derive(chain, tol=1e-7):
    """OpwGeometry of a 6-R chain, or NotOpwError naming the property that fails."""
    if chain.dof != 6 or any(t not in ("revolute", "continuous") for t in chain.types):
        raise NotOpwError(f"needs 6 revolute joints, chain {chain.base}->{chain.tip} has "
                          f"{chain.dof} ({', '.join(chain.types)})")
    w, p, t0 = chain.zero_screws()
    z = np.array([0.0, 0.0, 1.0])
    if np.linalg.norm(np.cross(w[0], z)) > tol:
        raise NotOpwError("axis 1 is not vertical in the base frame")
    s1 = float(np.sign(w[0] @ z))
    if abs(w[1] @ z) > tol:
        raise NotOpwError("axis 2 is not orthogonal to axis 1")
    if np.linalg.norm(np.cross(w[1], w[2])) > tol:
        raise NotOpwError("axes 2 and 3 are not parallel")
    # wrist centre: the point nearest to the lines of axes 4, 5 and 6
    a = np.zeros((3, 3))
    rhs = np.zeros(3)
    for i in (3, 4, 5):
        proj = np.eye(3) - np.outer(w[i], w[i])
        a += proj
        rhs += proj @ p[i]
    try:
        c0 = np.linalg.solve(a, rhs)
    except np.linalg.LinAlgError as exc:
        raise NotOpwError("wrist axes are parallel") from exc
    for i in (3, 4, 5):
        d = c0 - p[i]
        if np.linalg.norm(d - w[i] * (w[i] @ d)) > tol:
            raise NotOpwError("wrist axes 4, 5, 6 do not intersect in one point")
    if np.linalg.norm(np.cross(w[3], w[4])) < 1e-6 or np.linalg.norm(np.cross(w[4], w[5])) < 1e-6:
        raise NotOpwError("consecutive wrist axes are parallel")
    w2 = w[1]
    beta = math.atan2(w2[1], w2[0])
    u = np.cross(z, w2)
    u /= np.linalg.norm(u)
    origin = np.array([p[0][0], p[0][1], 0.0])

    def planar(x):
        d = x - origin
        return (float(d @ u), float(x[2]))

    p2, p3, pw = planar(p[1]), planar(p[2]), planar(c0)
    r0, pos0 = t0[:3, :3], t0[:3, 3]
    x6 = np.cross(w[5], [1.0, 0.0, 0.0])
    if np.linalg.norm(x6) < 0.5:
        x6 = np.cross(w[5], [0.0, 1.0, 0.0])
    x6 /= np.linalg.norm(x6)
    v23 = (p3[0] - p2[0], p3[1] - p2[1])
    v3w = (pw[0] - p3[0], pw[1] - p3[1])
    if math.hypot(*v23) < 1e-9 or math.hypot(*v3w) < 1e-9:
        raise NotOpwError("degenerate arm: zero link length")
    tup = lambda v: tuple(float(x) for x in v)  # noqa: E731
    return OpwGeometry(
        s1=s1, p1=(float(p[0][0]), float(p[0][1])), beta=beta,
        b=float((c0 - origin) @ w2), u=tup(u), p2=p2, v23=v23, v3w=v3w,
        s3=float(np.sign(w[2] @ w2)), w2=tup(w2), w4=tup(w[3]), w5=tup(w[4]), w6=tup(w[5]),
        x6=tup(x6), d_w=tup(r0.T @ (c0 - pos0)), g6=tup(r0.T @ w[5]), h6=tup(r0.T @ x6))


def solve(geo, position, rotation, seed=None):
    """Every IK solution (up to 8, angles in [-pi, pi)) for the tip pose; rotation is a
    3x3 nested sequence or array. A wrist or shoulder singularity takes the seed's value
    for the free joint (0 without a seed)."""
    r = [[float(rotation[i][j]) for j in range(3)] for i in range(3)]
    px, py, pz = float(position[0]), float(position[1]), float(position[2])

    def rmul(v):
        return (r[0][0] * v[0] + r[0][1] * v[1] + r[0][2] * v[2],
                r[1][0] * v[0] + r[1][1] * v[1] + r[1][2] * v[2],
                r[2][0] * v[0] + r[2][1] * v[1] + r[2][2] * v[2])

    dw = rmul(geo.d_w)
    cx, cy, cz = px + dw[0] - geo.p1[0], py + dw[1] - geo.p1[1], pz + dw[2]
    a6, b6 = rmul(geo.g6), rmul(geo.h6)
    rho = math.hypot(cx, cy)
    alpha = math.atan2(cy, cx)
    if rho < 1e-12:
        thetas = [geo.s1 * seed[0] if seed is not None else 0.0]
    elif abs(geo.b) > rho:
        return []
    else:
        k = math.acos(_clamp1(geo.b / rho))
        thetas = [alpha - geo.beta - k, alpha - geo.beta + k]
    l1sq = geo.v23[0] ** 2 + geo.v23[1] ** 2
    l2sq = geo.v3w[0] ** 2 + geo.v3w[1] ** 2
    l1l2 = 2.0 * math.sqrt(l1sq * l2sq)
    delta0 = math.atan2(geo.v3w[1], geo.v3w[0]) - math.atan2(geo.v23[1], geo.v23[0])
    w2, w4, w5, w6 = geo.w2, geo.w4, geo.w5, geo.w6
    c45 = _dot(w4, w5)
    n45 = _cross(w4, w5)
    n45sq = _dot(n45, n45)
    c56 = _dot(w5, w6)
    ux, uy, uz = geo.u
    out = []
    for theta in thetas:
        ct, st = math.cos(theta), math.sin(theta)
        # wrist centre with joint 1 undone, into the arm plane
        xr, yr = ct * cx + st * cy, -st * cx + ct * cy
        dx = xr * ux + yr * uy - geo.p2[0]
        dz = cz - geo.p2[1]
        cg = (dx * dx + dz * dz - l1sq - l2sq) / l1l2
        if abs(cg) > 1.0 + geo.tol_planar:
            continue
        g = math.acos(_clamp1(cg))
        q1 = geo.s1 * theta
        for gamma in ((g, -g) if g > 1e-12 else (g,)):
            psi3 = gamma - delta0                       # rotation angle of joint 3
            cp, sp = math.cos(psi3), math.sin(psi3)
            vx = geo.v23[0] + cp * geo.v3w[0] - sp * geo.v3w[1]
            vz = geo.v23[1] + sp * geo.v3w[0] + cp * geo.v3w[1]
            q2 = math.atan2(dz, dx) - math.atan2(vz, vx)
            q3 = geo.s3 * psi3
            # undo the arm's rotation: Rarm = Rz(theta) Rot(w2, q2 + psi3)
            arm = q2 + psi3
            v = _rotate(w2, -arm, _rotate((0.0, 0.0, 1.0), -theta, a6))
            mx = _rotate(w2, -arm, _rotate((0.0, 0.0, 1.0), -theta, b6))
            # subproblem 2: Rot(w4,q4) Rot(w5,q5) w6 = v
            c4v = _dot(w4, v)
            al = (c45 * c56 - c4v) / (c45 * c45 - 1.0)
            be = (c45 * c4v - c56) / (c45 * c45 - 1.0)
            gsq = (1.0 - al * al - be * be - 2.0 * al * be * c45) / n45sq
            gs = math.sqrt(gsq) if gsq > 0.0 else 0.0
            for gm in ((gs, -gs) if gs > 1e-12 else (gs,)):
                zv = (al * w4[0] + be * w5[0] + gm * n45[0],
                      al * w4[1] + be * w5[1] + gm * n45[1],
                      al * w4[2] + be * w5[2] + gm * n45[2])
                q5 = _angle_about(w5, w6, zv)
                q4 = _angle_about(w4, zv, v)
                if q4 is None:                          # wrist singular: q4 + q6 coupled
                    q4 = seed[3] if seed is not None else 0.0
                if q5 is None:
                    q5 = 0.0
                nx = _rotate(w5, -q5, _rotate(w4, -q4, mx))
                q6 = _angle_about(w6, geo.x6, nx)
                out.append((_wrap(q1), _wrap(q2), _wrap(q3), _wrap(q4), _wrap(q5), _wrap(q6 or 0.0)))
    return out


def expand_turns(solutions, lower, upper, tol=1e-9):
    """Each solution with every 2*pi turn of every joint that stays within the limits;
    solutions with a joint outside its limits in every turn are dropped."""
    out = []
    for sol in solutions:
        options = []
        for q, lo, hi in zip(sol, lower, upper):
            k_lo = math.ceil((lo - tol - q) / TWO_PI)
            k_hi = math.floor((hi + tol - q) / TWO_PI)
            vals = [q + k * TWO_PI for k in range(k_lo, k_hi + 1)]
            if not vals:
                break
            options.append(vals)
        else:
            combos = [()]
            for vals in options:
                combos = [c + (v,) for c in combos for v in vals]
            out.extend(combos)
    return out


def sort_by_distance(solutions, seed):
    """Nearest to the seed first (Euclidean in joint space)."""
    s = np.asarray(seed, dtype=float)
    return sorted(solutions, key=lambda q: float(np.sum((np.asarray(q) - s) ** 2)))
