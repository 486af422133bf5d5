#!/usr/bin/env python3
"""A padded convex hull of a collision mesh: the tight simplified link geometry for a cell
where one box per link is too coarse (it blocks motions the real meshes allow).

    python robots/common/scripts/padded_hull.py IN.stl OUT.stl [--pad 0.005]

Every vertex of the hull moves `pad` metres outward along its normal, so the result
encloses the mesh with at least about that margin."""
import argparse

import trimesh


def padded_hull(mesh, pad):
    hull = mesh.convex_hull
    hull.vertices = hull.vertices + pad * hull.vertex_normals
    return hull.convex_hull


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("source")
    ap.add_argument("target")
    ap.add_argument("--pad", type=float, default=0.005, help="margin in metres (default 0.005)")
    args = ap.parse_args(argv)
    hull = padded_hull(trimesh.load(args.source, force="mesh"), args.pad)
    hull.export(args.target)
    print(f"{args.target}: {len(hull.vertices)} vertices, {len(hull.faces)} faces, volume {hull.volume:.4f} m^3")


if __name__ == "__main__":
    main()
