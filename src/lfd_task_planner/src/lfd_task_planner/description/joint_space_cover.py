"""Geometry of a robot's links for the cell generator's sampling: forward kinematics of
many configurations at once (the collision checker's numba kernels, collision/kernels.py),
the lowest point of every link above the mounting plane, leaf boxes that cover each link,
and certified collision-free regions of a link pair's joint space.

Why the certified regions (`PairMemo`): a pair of links that never collides but comes
close (a forearm and the flange in its wrist fork) passes the checker's broad phase in
most samples, and each pass is an FCL call from Python. KR 6 R900 with the gripper: the
forearm - flange pair alone took 185,000 of 206,000 such calls (6 of the 7 s of sorting its
pairs). The pose of one link relative to the other depends only on the joints between them
(here joints 5 and 6), so their joint space is cut into boxes; a box is free everywhere
inside when, at its centre, the links' leaf boxes do not overlap even grown by the most any
point can move within the box (`reach` per joint times the box's half-width, summed).
Samples falling into a free box need no test; the rest go to FCL as before, so every
answer is FCL's. The leaf boxes (a mesh's triangles cut small and grouped by grid cell,
each box holding its triangles' corners) hold the surface FCL's mesh test sees."""
import math

import numpy as np

from ..collision.kernels import frames_batch, joint_tables, leaves_overlap, overlap_batch

MAX_LEVEL = {1: 10, 2: 8, 3: 6}  # joint-space boxes down to 1/2^level of each joint's range
MAX_TESTS = 60000                # per pair
LEAF_SIZE = (0.012, 0.05)        # m: grid cell of a mesh's leaf boxes (extent / 12 within these)
BOX_PAD = 1e-4                   # m added to every leaf box: FCL counts touching as colliding


def subdivide(vertices, faces, max_edge):
    """The triangles (M, 3, 3) of the same surface, no edge longer than max_edge (longest
    edges halved)."""
    tri = np.asarray(vertices, float)[np.asarray(faces, np.int64).reshape(-1, 3)]
    for _ in range(40):
        edges = np.stack([np.linalg.norm(tri[:, (k + 1) % 3] - tri[:, k], axis=1) for k in range(3)], axis=1)
        longest = edges.argmax(axis=1)
        big = edges[np.arange(len(tri)), longest] > max_edge
        if not big.any():
            break
        t, k = tri[big], longest[big]
        idx = np.arange(len(t))
        a, b, c = t[idx, k], t[idx, (k + 1) % 3], t[idx, (k + 2) % 3]
        mid = (a + b) / 2.0
        tri = np.concatenate([tri[~big], np.stack([a, mid, c], axis=1), np.stack([mid, b, c], axis=1)])
    return tri


def mesh_leaves(vertices, faces, cell=None):
    """(rotations, centres, halves) of oriented boxes whose union holds every triangle:
    the triangles cut to edges of at most half a cell, grouped by the grid cell of their
    centroid, one box per group along its principal axes holding every corner."""
    v = np.asarray(vertices, float)
    extent = float(np.ptp(v, axis=0).max())
    cell = cell or min(max(extent / 12.0, LEAF_SIZE[0]), LEAF_SIZE[1])
    tri = subdivide(v, faces, cell / 2.0)
    keys = np.floor(tri.mean(axis=1) / cell).astype(np.int64)
    keys -= keys.min(axis=0)
    span = keys.max(axis=0) + 1
    _, group = np.unique((keys[:, 0] * span[1] + keys[:, 1]) * span[2] + keys[:, 2], return_inverse=True)
    group = np.asarray(group).reshape(-1)
    n = int(group.max()) + 1
    order = np.argsort(np.repeat(group, 3), kind="stable")
    pts = tri.reshape(-1, 3)[order]
    g3 = np.repeat(group, 3)[order]
    starts = np.r_[0, np.flatnonzero(np.diff(g3)) + 1]
    count = np.diff(np.r_[starts, len(g3)]).astype(float)
    mean = np.add.reduceat(pts, starts, axis=0) / count[:, None]
    d = pts - mean[g3]
    cov = np.add.reduceat(d[:, :, None] * d[:, None, :], starts, axis=0)
    _, vecs = np.linalg.eigh(cov)
    rot = vecs[:, :, ::-1].copy()
    flip = np.linalg.det(rot) < 0
    rot[flip, :, 2] *= -1.0
    local = np.einsum("nj,nji->ni", d, rot[g3])
    lo = np.minimum.reduceat(local, starts, axis=0)
    hi = np.maximum.reduceat(local, starts, axis=0)
    centre = mean + np.einsum("gij,gj->gi", rot, (lo + hi) / 2.0)
    return rot, centre, (hi - lo) / 2.0


def _shape_leaves(shape):
    """Leaf boxes of one URDF collision shape in its link frame."""
    t = np.asarray(shape.origin, float)
    r, p = t[:3, :3], t[:3, 3]
    if shape.kind == "mesh":
        mesh = shape.load_mesh()
        rot, centre, half = mesh_leaves(mesh.vertices, mesh.faces)
    elif shape.kind == "box":
        rot, centre, half = np.eye(3)[None], np.zeros((1, 3)), np.asarray(shape.dims, float)[None] / 2.0
    elif shape.kind == "cylinder":
        radius, length = shape.dims
        rot, centre, half = np.eye(3)[None], np.zeros((1, 3)), np.array([[radius, radius, length / 2.0]])
    elif shape.kind == "sphere":
        rot, centre, half = np.eye(3)[None], np.zeros((1, 3)), np.full((1, 3), shape.dims[0])
    else:
        raise ValueError(f"shape kind '{shape.kind}' has no leaf boxes")
    return np.einsum("ij,njk->nik", r, rot), centre @ r.T + p, half


# ------------------------------------------------------------------------- geometry
def _support_points(shape):
    """Points whose convex hull holds the shape (in its link frame): a mesh's hull
    vertices, a box's corners, a cylinder's rims (64-gons), a sphere's 26 directions."""
    t = np.asarray(shape.origin, float)
    if shape.kind == "mesh":
        mesh = shape.load_mesh()
        pts = np.asarray(mesh.convex_hull.vertices if len(mesh.vertices) > 3 else mesh.vertices, float)
    elif shape.kind == "box":
        pts = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float) * np.asarray(shape.dims) / 2.0
    elif shape.kind == "cylinder":
        radius, length = shape.dims
        a = np.linspace(0.0, 2.0 * math.pi, 65)[:-1]
        rim = np.c_[radius * np.cos(a), radius * np.sin(a)] / math.cos(math.pi / 64)
        pts = np.vstack([np.c_[rim, np.full(len(a), z)] for z in (-length / 2.0, length / 2.0)])
    elif shape.kind == "sphere":
        d = np.array([[x, y, z] for x in (-1, 0, 1) for y in (-1, 0, 1) for z in (-1, 0, 1) if (x, y, z) != (0, 0, 0)], float)
        pts = shape.dims[0] * d / np.linalg.norm(d, axis=1)[:, None] / math.cos(math.pi / 4)
    else:
        raise ValueError(f"shape kind '{shape.kind}' has no support points")
    return pts @ t[:3, :3].T + t[:3, 3]


class LinkGeometry:
    """Moving frames, and support points of the given links (joint columns:
    model.joint_names)."""

    def __init__(self, model, links):
        self.model, self.links = model, list(links)
        self.index = {name: i for i, name in enumerate(self.links)}
        self._kinematics()
        self.offset = {name: model.rigidly_attached(name)[1] for name in self.links}
        self._leaves = {}
        self._support = None

    def _kinematics(self):
        self.frame_of, *kin = joint_tables(self.model)
        self._kin = tuple(kin)      # (jpre, jaxis, jint, jmo), the collision checker's kinematics

    @property
    def support(self):
        """Per link: (moving frame index, support points in that frame)."""
        if self._support is None:
            self._support = []
            for name in self.links:
                pts = np.vstack([_support_points(s) for s in self.model.links[name].collisions])
                off = self.offset[name]
                self._support.append((self.frame_of[self.model.rigidly_attached(name)[0]],
                                      pts @ off[:3, :3].T + off[:3, 3]))
        return self._support

    def frames(self, qs):
        """(N, frames, 3, 4) moving frames at each configuration."""
        qs = np.ascontiguousarray(np.atleast_2d(qs), float)
        out = np.empty((len(qs), len(self._kin[0]) + 1, 3, 4))
        frames_batch(qs, *self._kin, out)
        return out

    def lowest_points(self, qs):
        """(N, links) height of each link's lowest point above z = 0 of the root frame."""
        frames = self.frames(qs)
        out = np.empty((len(frames), len(self.links)))
        for i, (frame, pts) in enumerate(self.support):
            f = frames[:, frame]
            out[:, i] = (pts @ f[:, 2, :3].T).min(axis=0) + f[:, 2, 3]
        return out

    def height_invariant(self, qs):
        """Per link: True when its height profile above the root's z = 0 plane is the same
        at every configuration (the base, and links turning only about a vertical axis)."""
        frames = self.frames(qs)
        return [bool(np.abs(frames[:, f, 2, :] - frames[0, f, 2, :]).max() < 1e-9) for f, _ in self.support]

    def leaves(self, link):
        """(rotations, centres, halves, radii, sphere) of the link's leaf boxes in its
        moving frame; sphere = (centre, radius) holding them all."""
        if link not in self._leaves:
            off = self.offset[link]
            parts = [_shape_leaves(s) for s in self.model.links[link].collisions]
            rot = np.einsum("ij,njk->nik", off[:3, :3], np.concatenate([p[0] for p in parts]))
            centre = np.concatenate([p[1] for p in parts]) @ off[:3, :3].T + off[:3, 3]
            half = np.concatenate([p[2] for p in parts]) + BOX_PAD
            radius = np.linalg.norm(half, axis=1)
            middle = (centre.min(axis=0) + centre.max(axis=0)) / 2.0
            sphere = np.r_[middle, (np.linalg.norm(centre - middle, axis=1) + radius).max()]
            self._leaves[link] = tuple(np.ascontiguousarray(x) for x in (rot, centre, half, radius, sphere))
        return self._leaves[link]

    def overlap_batch(self, a, b, qs, grows):
        """(N,) bool: the leaf boxes of a (grown by grows[n]) and b overlap at qs[n]."""
        qs = np.ascontiguousarray(np.atleast_2d(qs), float)
        ra, ca, ha, rada, _ = self.leaves(a)
        rb, cb, hb, radb, sphere_b = self.leaves(b)
        out = np.zeros(len(qs), np.bool_)
        overlap_batch(qs, np.ascontiguousarray(grows, float), *self._kin,
                      self.frame_of[self.model.rigidly_attached(a)[0]], self.frame_of[self.model.rigidly_attached(b)[0]],
                      ra, ca, ha, rada, rb, cb, hb, radb, sphere_b, out)
        return out

    def overlap(self, a, b, q, grow=0.0):
        """Whether the leaf boxes of links a (grown by `grow`) and b overlap at q."""
        frames = self.frames(q)[0]
        ra, ca, ha, rada, _ = self.leaves(a)
        rb, cb, hb, radb, sphere_b = self.leaves(b)
        fa = frames[self.frame_of[self.model.rigidly_attached(a)[0]]]
        fb = frames[self.frame_of[self.model.rigidly_attached(b)[0]]]
        return bool(leaves_overlap(fa, fb, ra, ca, ha, rada, rb, cb, hb, radb, sphere_b, float(grow)))

    def size(self, link):
        """Largest distance of the link's geometry (its leaf boxes) from its own frame origin."""
        _, centre, _, radius, _ = self.leaves(link)
        return float((np.linalg.norm(centre - self.offset[link][:3, 3], axis=1) + radius).max())


# ------------------------------------------------------------------- certified regions
def pair_joints(model, a, b):
    """(joints between links a and b, each with the link whose geometry it moves), or None
    when a mimic joint is among them. The relative pose of a and b depends on these only."""
    def up(link):
        out = []
        while True:
            j = model.parent_joint(link)
            if j is None:
                return out
            out.append(j)
            link = j.parent

    ua, ub = up(a), up(b)
    common = {j.name for j in ua} & {j.name for j in ub}
    side = [(j, a) for j in ua if j.name not in common] + [(j, b) for j in ub if j.name not in common]
    movable = [(j, link) for j, link in side if j.movable]
    if any(j.mimic is not None for j, _ in movable):
        return None
    return movable


def reach(model, joint, link, size):
    """Most that any point of `link` (geometry within `size` of its frame origin) moves per
    unit of `joint` (rad or m), whatever the other joints: the lengths of every fixed offset
    and prismatic travel from the joint to the link, plus the link's size."""
    if joint.type == "prismatic":
        return 1.0
    length, current = size, link
    while current != joint.child:
        j = model.parent_joint(current)
        length += float(np.linalg.norm(j.origin[:3, 3]))
        if j.type == "prismatic":
            length += max(abs(j.lower), abs(j.upper)) if np.isfinite(j.lower) and np.isfinite(j.upper) else 0.0
        current = j.parent
    return length


class PairMemo:
    """Boxes of the joint space of links (a, b) where they cannot collide, on a grid of
    2^level cells per joint; `free(qs)` says which configurations lie in one.
    `overlap(qs, grows)` says per configuration whether the links' covers, the one grown by
    grows[n], overlap (the pair's joints in `columns` of qs, the others 0). Cells are tested
    a level at a time; a cell whose covers meet at its centre is not cut further."""

    def __init__(self, columns, lo, hi, reaches, overlap, n_joints, budget=MAX_TESTS):
        self.columns = list(columns)
        self.lo, self.hi = np.asarray(lo, float), np.asarray(hi, float)
        self.reaches = np.asarray(reaches, float)
        dims = len(self.columns)
        self.level = MAX_LEVEL[dims]
        self.grid = np.zeros((1 << self.level,) * dims, bool)
        self.tests = 0
        levels = np.zeros((1, dims), np.int64)
        index = np.zeros((1, dims), np.int64)
        while len(levels) and self.tests < budget:
            width = (self.hi - self.lo) / (1 << levels)
            centre = self.lo + (index + 0.5) * width
            grow = (self.reaches * width / 2.0).sum(axis=1)
            qs = np.zeros((len(levels), n_joints))
            qs[:, self.columns] = centre
            hit = overlap(qs, grow)
            self.tests += len(levels)
            for lv, ix in zip(levels[~hit], index[~hit]):
                shift = self.level - lv
                self.grid[tuple(slice(int(i) << int(s), (int(i) + 1) << int(s)) for i, s in zip(ix, shift))] = True
            undecided = np.flatnonzero(hit)
            if not len(undecided):
                break
            touching = overlap(qs[undecided], np.zeros(len(undecided)))
            self.tests += len(undecided)
            keep = undecided[~touching]
            levels, index, width = levels[keep], index[keep], width[keep]
            spread = np.where(levels < self.level, self.reaches * width, -1.0)
            k = spread.argmax(axis=1)
            ok = spread[np.arange(len(k)), k] > 0
            levels, index, k = levels[ok], index[ok], k[ok]
            rows = np.arange(len(k))
            levels[rows, k] += 1
            index[rows, k] *= 2
            other = index.copy()
            other[rows, k] += 1
            levels, index = np.vstack([levels, levels]), np.vstack([index, other])
        self.fraction = float(self.grid.mean())

    def free(self, qs):
        q = np.asarray(qs, float)[:, self.columns]
        cells = np.floor((q - self.lo) / (self.hi - self.lo) * (1 << self.level)).astype(np.int64)
        cells = np.clip(cells, 0, (1 << self.level) - 1)
        return self.grid[tuple(cells.T)]
