#!/usr/bin/env python3
"""A padded convex hull of a collision mesh: the tight simplified link geometry for a cell
where one box per link is too coarse (it blocks motions the real meshes allow).

    python robots/common/scripts/padded_hull.py IN.stl OUT.stl [--pad 0.005] [--floor Z] [--x-max X]

Every vertex of the hull moves `pad` metres outward along its normal, so the result
encloses the mesh with at least about that margin; --floor keeps it above z = Z (a base
standing on its mounting plane must not reach into the table); --x-max takes only the part
of the mesh with x <= X (a forearm body without its wrist fork, which another primitive
holds)."""
import argparse

import numpy as np
import trimesh


def clipped_points(mesh, x_max):
    """The mesh's surface points with x <= x_max: its vertices there and where its edges
    cross the plane x = x_max (their convex hull holds that part of the mesh)."""
    v = mesh.vertices
    pts = [v[v[:, 0] <= x_max]]
    for i, j in ((0, 1), (1, 2), (2, 0)):
        a, b = mesh.vertices[mesh.faces[:, i]], mesh.vertices[mesh.faces[:, j]]
        d = b[:, 0] - a[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (x_max - a[:, 0]) / d
        ok = np.isfinite(t) & (t >= 0) & (t <= 1)
        pts.append(a[ok] + t[ok, None] * (b[ok] - a[ok]))
    return np.vstack(pts)


def padded_hull(mesh, pad, floor=None, x_max=None):
    if x_max is not None:
        mesh = trimesh.PointCloud(clipped_points(mesh, x_max))
    hull = mesh.convex_hull
    vertices = hull.vertices + pad * hull.vertex_normals
    if floor is not None:
        vertices[:, 2] = np.maximum(vertices[:, 2], floor)
    return trimesh.Trimesh(vertices, hull.faces).convex_hull


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("source")
    ap.add_argument("target")
    ap.add_argument("--pad", type=float, default=0.005, help="margin in metres (default 0.005)")
    ap.add_argument("--floor", type=float, default=None, help="no point below this z (m)")
    ap.add_argument("--x-max", type=float, default=None, help="only the part of the mesh with x <= this (m)")
    args = ap.parse_args(argv)
    hull = padded_hull(trimesh.load(args.source, force="mesh"), args.pad, args.floor, args.x_max)
    hull.export(args.target)
    print(f"{args.target}: {len(hull.vertices)} vertices, {len(hull.faces)} faces, volume {hull.volume:.4f} m^3")


if __name__ == "__main__":
    main()
