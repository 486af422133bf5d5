#!/usr/bin/env python3
"""A padded convex hull of a collision mesh: the tight simplified link geometry for a cell
where one box per link is too coarse (it blocks motions the real meshes allow).

    python robots/common/scripts/padded_hull.py IN.stl OUT.stl [--pad 0.005] [--floor Z]

Every vertex of the hull moves `pad` metres outward along its normal, so the result
encloses the mesh with at least about that margin; --floor keeps it above z = Z (a base
standing on its mounting plane must not reach into the table)."""
import argparse

import numpy as np
import trimesh


def padded_hull(mesh, pad, floor=None):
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
    args = ap.parse_args(argv)
    hull = padded_hull(trimesh.load(args.source, force="mesh"), args.pad, args.floor)
    hull.export(args.target)
    print(f"{args.target}: {len(hull.vertices)} vertices, {len(hull.faces)} faces, volume {hull.volume:.4f} m^3")


if __name__ == "__main__":
    main()
