"""The numba kernels of the collision checker (collision/checker.py) and of the joint-space
cover of the cell set-up (description/joint_space_cover.py), one copy of each:

- `joint_tables(model)`: a RobotModel's movable joints as the kernels' arrays;
- `moving_frames`: forward kinematics of the moving frames (the root, then the child of every
  movable joint; fixed joints folded into the next joint's origin), mimic joints included;
- `obb_overlap`: the separating-axis test of two oriented boxes, box a grown by a pad;
- `broad_phase`: the checker's broad phase of N configurations (element poses, bounding
  spheres, then `obb_overlap` or a box-against-half-space test per pair, and for a cylinder
  `cylinder_apart`);
- `cylinder_apart`: separating axes between a cylinder (its exact extent) and a box;
- `frames_batch`, `leaves_overlap`, `overlap_batch`: the cover's moving frames of N
  configurations and whether the leaf boxes of two links overlap.

Conventions: frames and element poses are 3x4 affine matrices (rotation | translation) in the
model's root frame; jpre[k] is the fixed transform from joint k's parent frame to its
origin, jaxis[k] its unit axis, jint[k] = (parent frame, 1 if prismatic else 0, column of
q or -1), jmo[k] = (multiplier, offset) of q[column] (1, 0 unless a mimic joint).

Every kernel lives in this one file on purpose: numba's on-disk cache (cache=True, in
__pycache__ next to this file) checks only the file of the function it loads, so a kernel
calling a kernel of another file could keep running the other file's old code after an
edit; here a change to any kernel recompiles all of them on first use."""
import math

import numpy as np
from numba import njit

EPS = 1e-9              # broad-phase slack: never let rounding drop a touching pair
CYLINDER_SLACK = 1e-5   # m: a cylinder is only called apart beyond FCL's own tolerances


def joint_tables(model):
    """(frame_of, jpre, jaxis, jint, jmo) of a RobotModel: frame_of maps the root and the child
    link of each movable joint to its moving frame (0 the root, k + 1 that of joint k); the
    arrays as in the module docstring, q's columns those of model.joint_names."""
    col = {n: i for i, n in enumerate(model.joint_names)}
    frame_of = {model.root: 0}
    pre, axis, ints, mo = [], [], [], []
    for link in model.link_order[1:]:
        j = model.parent_joint(link)
        if not j.movable:
            continue
        parent, offset = model.rigidly_attached(j.parent)
        pre.append((offset @ j.origin)[:3])
        axis.append(j.axis)
        if j.mimic is not None:
            src, mult, off = j.mimic
            column = col.get(src, -1)
        else:
            column, mult, off = col[j.name], 1.0, 0.0
        ints.append((frame_of[parent], 1 if j.type == "prismatic" else 0, column))
        mo.append((mult, off))
        frame_of[link] = len(pre)
    return (frame_of, np.array(pre, float).reshape(-1, 3, 4), np.array(axis, float).reshape(-1, 3),
            np.array(ints, np.int64).reshape(-1, 3), np.array(mo, float).reshape(-1, 2))


# ------------------------------------------------------------------ shared by both
@njit(cache=True)
def affine(a, b, out):
    """out = a @ b for 3x4 affine matrices (rotation | translation)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = a[i, 0] * b[0, j] + a[i, 1] * b[1, j] + a[i, 2] * b[2, j]
        out[i, 3] = a[i, 0] * b[0, 3] + a[i, 1] * b[1, 3] + a[i, 2] * b[2, 3] + a[i, 3]


@njit(cache=True)
def moving_frames(q, jpre, jaxis, jint, jmo, frames, tmp):
    """Forward kinematics of the moving frames: frame 0 is the root, frame k+1 the child
    of movable joint k; jint[k] = (parent frame, prismatic?, column of q or -1)."""
    for i in range(3):
        for j in range(4):
            frames[0, i, j] = 1.0 if i == j else 0.0
    for k in range(jpre.shape[0]):
        col = jint[k, 2]
        v = jmo[k, 1]
        if col >= 0:
            v += jmo[k, 0] * q[col]
        affine(frames[jint[k, 0]], jpre[k], tmp)
        x, y, z = jaxis[k, 0], jaxis[k, 1], jaxis[k, 2]
        out = frames[k + 1]
        if jint[k, 1] == 1:
            for i in range(3):
                for j in range(3):
                    out[i, j] = tmp[i, j]
                out[i, 3] = tmp[i, 3] + (tmp[i, 0] * x + tmp[i, 1] * y + tmp[i, 2] * z) * v
        else:
            c, s = math.cos(v), math.sin(v)
            w = 1.0 - c
            r00, r01, r02 = c + x * x * w, x * y * w - z * s, x * z * w + y * s
            r10, r11, r12 = y * x * w + z * s, c + y * y * w, y * z * w - x * s
            r20, r21, r22 = z * x * w - y * s, z * y * w + x * s, c + z * z * w
            for i in range(3):
                a0, a1, a2 = tmp[i, 0], tmp[i, 1], tmp[i, 2]
                out[i, 0] = a0 * r00 + a1 * r10 + a2 * r20
                out[i, 1] = a0 * r01 + a1 * r11 + a2 * r21
                out[i, 2] = a0 * r02 + a1 * r12 + a2 * r22
                out[i, 3] = tmp[i, 3]


@njit(cache=True)
def obb_overlap(ra, ca, ha, rb, cb, hb, pad, rot, arot):
    """Separating-axis test of two oriented boxes (rotation columns are the box axes);
    box a is grown by pad. rot and arot are 3x3 scratch arrays."""
    d0, d1, d2 = cb[0] - ca[0], cb[1] - ca[1], cb[2] - ca[2]
    ha0, ha1, ha2 = ha[0] + pad, ha[1] + pad, ha[2] + pad
    hb0, hb1, hb2 = hb[0], hb[1], hb[2]
    for i in range(3):
        for j in range(3):
            v = ra[0, i] * rb[0, j] + ra[1, i] * rb[1, j] + ra[2, i] * rb[2, j]
            rot[i, j] = v
            arot[i, j] = abs(v) + 1e-12
    t0 = ra[0, 0] * d0 + ra[1, 0] * d1 + ra[2, 0] * d2
    t1 = ra[0, 1] * d0 + ra[1, 1] * d1 + ra[2, 1] * d2
    t2 = ra[0, 2] * d0 + ra[1, 2] * d1 + ra[2, 2] * d2
    # axes of a
    if abs(t0) > ha0 + hb0 * arot[0, 0] + hb1 * arot[0, 1] + hb2 * arot[0, 2] + EPS:
        return False
    if abs(t1) > ha1 + hb0 * arot[1, 0] + hb1 * arot[1, 1] + hb2 * arot[1, 2] + EPS:
        return False
    if abs(t2) > ha2 + hb0 * arot[2, 0] + hb1 * arot[2, 1] + hb2 * arot[2, 2] + EPS:
        return False
    # axes of b
    if abs(t0 * rot[0, 0] + t1 * rot[1, 0] + t2 * rot[2, 0]) > \
            ha0 * arot[0, 0] + ha1 * arot[1, 0] + ha2 * arot[2, 0] + hb0 + EPS:
        return False
    if abs(t0 * rot[0, 1] + t1 * rot[1, 1] + t2 * rot[2, 1]) > \
            ha0 * arot[0, 1] + ha1 * arot[1, 1] + ha2 * arot[2, 1] + hb1 + EPS:
        return False
    if abs(t0 * rot[0, 2] + t1 * rot[1, 2] + t2 * rot[2, 2]) > \
            ha0 * arot[0, 2] + ha1 * arot[1, 2] + ha2 * arot[2, 2] + hb2 + EPS:
        return False
    # cross products a_i x b_j
    t = (t0, t1, t2)
    h_a = (ha0, ha1, ha2)
    h_b = (hb0, hb1, hb2)
    for i in range(3):
        i1, i2 = (i + 1) % 3, (i + 2) % 3
        for j in range(3):
            j1, j2 = (j + 1) % 3, (j + 2) % 3
            r_a = h_a[i1] * arot[i2, j] + h_a[i2] * arot[i1, j]
            r_b = h_b[j1] * arot[i, j2] + h_b[j2] * arot[i, j1]
            if abs(t[i2] * rot[i1, j] - t[i1] * rot[i2, j]) > r_a + r_b + EPS:
                return False
    return True


# ------------------------------------------------------- the checker's broad phase
@njit(cache=True)
def cylinder_apart(rc, cc, radius, half_len, rb, cb, hb, pad):
    """True when an axis separates a cylinder (rotation rc, its axis the third column, centre
    cc, radius, half length) from a box (rotation rb with the box axes as columns, centre cb,
    half sizes hb) by more than pad + CYLINDER_SLACK. The axes tried: the box's three, the
    cylinder's, their cross products and the line between the centres, with the cylinder's
    exact extent along each (radius * sin + half length * |cos|). A box that bounds a shape
    (its oriented bounding box) gives a test for that shape: apart here, apart there."""
    a0, a1, a2 = rc[0, 2], rc[1, 2], rc[2, 2]
    d0, d1, d2 = cb[0] - cc[0], cb[1] - cc[1], cb[2] - cc[2]
    gap = pad + CYLINDER_SLACK
    for k in range(8):
        if k < 3:
            u0, u1, u2 = rb[0, k], rb[1, k], rb[2, k]
        elif k == 3:
            u0, u1, u2 = a0, a1, a2
        elif k < 7:
            b0, b1, b2 = rb[0, k - 4], rb[1, k - 4], rb[2, k - 4]
            u0, u1, u2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
        else:
            u0, u1, u2 = d0, d1, d2
        norm = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
        if norm < 1e-6:
            continue
        u0, u1, u2 = u0 / norm, u1 / norm, u2 / norm
        c = u0 * a0 + u1 * a1 + u2 * a2
        extent = radius * math.sqrt(max(0.0, 1.0 - c * c)) + half_len * abs(c)
        for i in range(3):
            extent += hb[i] * abs(u0 * rb[0, i] + u1 * rb[1, i] + u2 * rb[2, i])
        if abs(u0 * d0 + u1 * d1 + u2 * d2) > extent + gap:
            return True
    return False


@njit(cache=True)
def broad_phase(qs, jpre, jaxis, jint, jmo, el_frame, el_local, el_center, el_half, el_radius,
                 el_plane, el_cylinder, world_box, pairs, pair_pad, poses, flags):
    """For every configuration: the pose of each robot element (into poses, N x R x 3 x 4)
    and which element pairs may touch (flags, N x P). Pair (a, b, kind): a is a robot
    element; kind 0: b is a robot element, 1: b is world element b - R, 2: b is a plane
    (world element b - R, el_plane = normal, -, offset). el_cylinder[e] is 1 for a cylinder
    (el_half = radius, radius, half length), whose pairs that overlap as boxes also get
    `cylinder_apart` (its bounding box is loose: a wrist next to a cylinder flange overlaps
    it as a box in most configurations)."""
    n_frames = jpre.shape[0] + 1
    n_robot = el_frame.shape[0]
    n_all = el_center.shape[0]
    frames = np.empty((n_frames, 3, 4))
    tmp = np.empty((3, 4))
    rot = np.empty((3, 3))
    arot = np.empty((3, 3))
    centers = np.empty((n_all, 3))
    for w in range(n_all - n_robot):
        for i in range(3):
            centers[n_robot + w, i] = world_box[w, i, 3]
    for n in range(qs.shape[0]):
        moving_frames(qs[n], jpre, jaxis, jint, jmo, frames, tmp)
        for e in range(n_robot):
            g = poses[n, e]
            affine(frames[el_frame[e]], el_local[e], g)
            for i in range(3):
                centers[e, i] = (g[i, 0] * el_center[e, 0] + g[i, 1] * el_center[e, 1]
                                 + g[i, 2] * el_center[e, 2] + g[i, 3])
        for p in range(pairs.shape[0]):
            a, b, kind = pairs[p, 0], pairs[p, 1], pairs[p, 2]
            pad = pair_pad[p]
            ok = False
            if kind == 2:
                w = b - n_robot
                nx, ny, nz = el_plane[w, 0], el_plane[w, 1], el_plane[w, 2]
                ga = poses[n, a]
                s = nx * centers[a, 0] + ny * centers[a, 1] + nz * centers[a, 2] - el_plane[w, 4]
                for i in range(3):
                    s -= abs(nx * ga[0, i] + ny * ga[1, i] + nz * ga[2, i]) * el_half[a, i]
                ok = s <= pad + EPS
            else:
                dx = centers[a, 0] - centers[b, 0]
                dy = centers[a, 1] - centers[b, 1]
                dz = centers[a, 2] - centers[b, 2]
                reach = el_radius[a] + el_radius[b] + pad + EPS
                if dx * dx + dy * dy + dz * dz <= reach * reach:
                    gb = poses[n, b] if kind == 0 else world_box[b - n_robot]
                    ok = obb_overlap(poses[n, a], centers[a], el_half[a], gb, centers[b], el_half[b], pad,
                                     rot, arot)
                    if ok and el_cylinder[a] == 1:
                        ok = not cylinder_apart(poses[n, a], centers[a], el_half[a, 0], el_half[a, 2], gb,
                                                centers[b], el_half[b], pad)
                    if ok and el_cylinder[b] == 1:
                        ok = not cylinder_apart(gb, centers[b], el_half[b, 0], el_half[b, 2], poses[n, a],
                                                centers[a], el_half[a], pad)
            flags[n, p] = ok


# ------------------------------------------------------------ the joint-space cover
@njit(cache=True)
def frames_batch(qs, jpre, jaxis, jint, jmo, out):
    """out[n] = the moving frames at configuration qs[n]."""
    tmp = np.empty((3, 4))
    for n in range(qs.shape[0]):
        moving_frames(qs[n], jpre, jaxis, jint, jmo, out[n], tmp)


@njit(cache=True)
def leaves_overlap(fa, fb, ra, ca, ha, rada, rb, cb, hb, radb, sphere_b, grow):
    """Whether a leaf box of link a (frame fa), grown by `grow`, overlaps one of link b
    (frame fb); sphere_b = (centre x, y, z, radius) of b's leaves in b's frame. The boxes
    are compared in a's frame."""
    rab = np.empty((3, 3))
    tab = np.empty(3)
    for i in range(3):
        for j in range(3):
            rab[i, j] = fa[0, i] * fb[0, j] + fa[1, i] * fb[1, j] + fa[2, i] * fb[2, j]
        tab[i] = fa[0, i] * (fb[0, 3] - fa[0, 3]) + fa[1, i] * (fb[1, 3] - fa[1, 3]) + fa[2, i] * (fb[2, 3] - fa[2, 3])
    nb = cb.shape[0]
    wr = np.empty((nb, 3, 3))
    wc = np.empty((nb, 3))
    for k in range(nb):
        for i in range(3):
            wc[k, i] = rab[i, 0] * cb[k, 0] + rab[i, 1] * cb[k, 1] + rab[i, 2] * cb[k, 2] + tab[i]
            for j in range(3):
                wr[k, i, j] = rab[i, 0] * rb[k, 0, j] + rab[i, 1] * rb[k, 1, j] + rab[i, 2] * rb[k, 2, j]
    sc = np.empty(3)
    for i in range(3):
        sc[i] = rab[i, 0] * sphere_b[0] + rab[i, 1] * sphere_b[1] + rab[i, 2] * sphere_b[2] + tab[i]
    rot, arot = np.empty((3, 3)), np.empty((3, 3))
    g = grow * 1.7320508075688772
    for i in range(ca.shape[0]):
        dx, dy, dz = ca[i, 0] - sc[0], ca[i, 1] - sc[1], ca[i, 2] - sc[2]
        reach = rada[i] + sphere_b[3] + g
        if dx * dx + dy * dy + dz * dz > reach * reach:
            continue
        for k in range(nb):
            dx, dy, dz = ca[i, 0] - wc[k, 0], ca[i, 1] - wc[k, 1], ca[i, 2] - wc[k, 2]
            reach = rada[i] + radb[k] + g
            if dx * dx + dy * dy + dz * dz > reach * reach:
                continue
            if obb_overlap(ra[i], ca[i], ha[i], wr[k], wc[k], hb[k], grow, rot, arot):
                return True
    return False


@njit(cache=True)
def overlap_batch(qs, grows, jpre, jaxis, jint, jmo, frame_a, frame_b, ra, ca, ha, rada,
                  rb, cb, hb, radb, sphere_b, out):
    """out[n]: the leaf boxes of link a (moving frame frame_a, grown by grows[n]) and b
    overlap at configuration qs[n]."""
    frames = np.empty((jpre.shape[0] + 1, 3, 4))
    tmp = np.empty((3, 4))
    for n in range(qs.shape[0]):
        moving_frames(qs[n], jpre, jaxis, jint, jmo, frames, tmp)
        out[n] = leaves_overlap(frames[frame_a], frames[frame_b], ra, ca, ha, rada, rb, cb, hb, radb, sphere_b,
                                grows[n])
