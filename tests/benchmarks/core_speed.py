"""Speed of the visibility core on real meshes (figures, not a test; `python3 build.py bench`).

For each mesh in ../shared/models on a ground plane, and K = 64, 128, 256, 512, it prints:
microseconds per integral (wall time with every core, and CPU time of one core), contour edges per
point, BVH nodes visited per contour edge, and the same points with a brute-force contour scan
(every edge tested), with the ratio. Shade points are sampled on the model's faces and on the
ground around it, offset off their faces as the add-on does. Everything is measured in this run.
"""
from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from addon.core import Scene  # noqa: E402
from tests.reference import load_obj, merge, quad, uv_sphere  # noqa: E402

MODELS = ROOT.parent / "shared" / "models"
TARGET_US = 100.0  # issue: at K = 256 on beast.obj at most 100 us of one core per AO integral


def scene_with_ground(vertices):
    """A ground quad under the model (the OBJ files are y-up), three times its footprint."""
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    extent = float((hi - lo).max())
    ground = quad([lo[0] - extent, lo[1], lo[2] - extent], [0, 0, 3 * extent], [3 * extent, 0, 0])
    return ground, lo, hi, extent


def shade_points(vertices, faces, lo, hi, extent, count, seed=0):
    """Half on the model's faces (uniform by area), half on the ground within the model's shadow."""
    rng = np.random.default_rng(seed)
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    area = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    tri = rng.choice(len(faces), size=count // 2, p=area / area.sum())
    r1, r2 = np.sqrt(rng.random(len(tri))), rng.random(len(tri))
    points = (1 - r1)[:, None] * a[tri] + (r1 * (1 - r2))[:, None] * b[tri] + (r1 * r2)[:, None] * c[tri]
    normals = np.cross(b[tri] - a[tri], c[tri] - a[tri])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    points += normals * 1e-6 * extent
    ground_count = count - len(tri)
    centre = 0.5 * (lo + hi)
    ground = np.column_stack([centre[0] + rng.uniform(-0.75, 0.75, ground_count) * (hi[0] - lo[0]),
                              np.full(ground_count, lo[1] + 1e-6 * extent),
                              centre[2] + rng.uniform(-0.75, 0.75, ground_count) * (hi[2] - lo[2])])
    up = np.tile([0.0, 1.0, 0.0], (ground_count, 1))
    return np.vstack([points, ground]), np.vstack([normals, up])


def measure(scene, points, normals, resolution, threads, contour_search="bvh"):
    """(CPU or wall seconds per integral, stats): CPU time with one thread, wall time otherwise."""
    clock = time.process_time if threads == 1 else time.perf_counter
    start = clock()
    result = scene.integrate(points, normals, outputs=("ao",), resolution=resolution, threads=threads,
                             contour_search=contour_search, return_stats=True)
    return (clock() - start) / len(points), result["stats"]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--points", type=int, default=1500, help="shade points per mesh")
    parser.add_argument("--resolutions", type=int, nargs="+", default=[64, 128, 256, 512])
    parser.add_argument("--models", nargs="+", default=["teapot", "spot", "beast", "smooth_sphere"],
                        help="OBJ names in ../shared/models, or smooth_sphere (a generated 65k-triangle UV "
                             "sphere: few contours among many edges, where the BVH pays most)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "core_speed.md", help="markdown table to write")
    args = parser.parse_args(argv)
    if not MODELS.is_dir():
        print(f"core_speed: the real meshes are not available ({MODELS} does not exist)", file=sys.stderr)
        return 1
    cores = os.cpu_count() or 1
    rows = []
    print(f"core speed on {platform.processor() or platform.machine()}, {cores} cores; "
          f"{args.points} shade points per mesh (half on the model, half on the ground)")
    header = ("| mesh | triangles | K | us/integral, 1 core | us/integral, wall, all cores | contour edges/point "
              "| nodes/contour edge | brute-force scan, us (1 core) | BVH speed-up (same points) |")
    print(header)
    print("|" + "---|" * 9)
    for name in args.models:
        if name == "smooth_sphere":
            vertices, faces = uv_sphere(1.0, [0.0, 1.0, 0.0], segments=256, rings=128)
        else:
            vertices, faces = load_obj(MODELS / f"{name}.obj")
        ground, lo, hi, extent = scene_with_ground(vertices)
        scene = Scene(*merge((vertices, faces), ground))
        points, normals = shade_points(vertices, faces, lo, hi, extent, args.points)
        # The scan is slow: every 5th point (model and ground alike) gives its rate, and the BVH is
        # timed on the same subset for the ratio.
        subset = slice(None, None, 5)
        for resolution in args.resolutions:
            one_core, stats = measure(scene, points, normals, resolution, threads=1)
            wall, _ = measure(scene, points, normals, resolution, threads=None)
            brute, _ = measure(scene, points[subset], normals[subset], resolution, threads=1,
                               contour_search="brute_force")
            bvh_subset, _ = measure(scene, points[subset], normals[subset], resolution, threads=1)
            contours = stats["contour_edges"].mean()
            nodes_per_contour = stats["nodes_visited"].sum() / max(1, stats["contour_edges"].sum())
            row = (f"| {name} | {scene.info['faces']} | {resolution} | {one_core * 1e6:.1f} | {wall * 1e6:.1f} "
                   f"| {contours:.0f} | {nodes_per_contour:.1f} | {brute * 1e6:.1f} | {brute / bvh_subset:.2f}x |")
            print(row, flush=True)
            rows.append(row)
            if name == "beast" and resolution == 256:
                verdict = "meets" if one_core * 1e6 <= TARGET_US else "misses"
                print(f"  -> beast at K = 256: {one_core * 1e6:.0f} us of one core per AO integral; "
                      f"{verdict} the {TARGET_US:.0f} us target")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        "# Core speed\n\nMeasured by `python3 build.py bench` on "
        f"{platform.processor() or platform.machine()} ({cores} cores), {time.strftime('%Y-%m-%d')}; "
        f"{args.points} shade points per mesh, half on the model and half on the ground, AO only.\n"
        "'1 core' is CPU time with one thread; 'wall' uses every core. Nodes are child-box tests of the "
        "4-wide dual BVH.\n\n" + header + "\n|" + "---|" * 9 + "\n" + "\n".join(rows) + "\n")
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
