"""What each SH order costs against band 1 (figures, not a test; `python3 build.py bench sh`).

A real mesh (spot, from ../shared/models, or a generated UV sphere without them) on a ground plane;
shade points on the model and the ground laid out as a texture bake has them (runs of neighbouring
points). For each order N (bands 0 .. N-1) the ``sh`` output is integrated on one thread:

- under a uniform sky (tangent frame, closed form),
- under an HDR sky (the world frame's tables: their set-up is timed apart),
- lit by lamps alone (a sun of 5 degrees and a rectangle lamp, a black world),
- and the ``transfer`` output (PRT vectors) under the uniform sky,

the uniform-sky cases under both strip rules (``strip_rule``: "exact", the default, exact in u;
"centre", each strip's centre isoline, O(1/K^2) in u), and the time per point (the fastest of a
few rounds) is set against order 2 of its case (for ``sh``, order 2 is ``sh1``: the moments alone,
under either rule) and against AO alone under the uniform sky, timed in the same run. The paper's claim (AO, direct
light and PRT vectors cost about the same) is the ratio at order 3 or 4; the table shows where the
per-isoline work of many bands starts to show. Everything is measured in this run, interleaved order by order.
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from addon.core import Scene  # noqa: E402
from addon.lights import AreaLight, Sun  # noqa: E402
from tests.reference import disc_environment, load_obj, merge, quad, uv_sphere  # noqa: E402

MODELS = Path(os.environ.get("SILHOUETTE_BAKE_MODELS") or ROOT.parent / "shared" / "models")
ORDERS = (2, 3, 4, 5, 6, 8, 12, 16)


def scene_and_points(count: int):
    """The mesh on a ground plane, and `count` points (half on the mesh, half on the ground)."""
    path = MODELS / "spot.obj"
    if path.is_file():
        vertices, faces = load_obj(path)
        name = "spot"
    else:
        vertices, faces = uv_sphere(0.5, [0, 0, 0.5], 64, 32)
        name = "UV sphere (no ../shared/models)"
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    size = float((hi - lo).max())
    vertices = vertices - [0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), lo[2] - 0.01 * size]
    ground = quad([-2 * size, -2 * size, 0.0], [4 * size, 0, 0], [0, 4 * size, 0])
    all_vertices, all_faces = merge((vertices, faces), ground)
    rng = np.random.default_rng(29)
    # On the model: at triangle centres, in runs along the face order (a texture's neighbours).
    chosen = np.sort(rng.choice(len(faces), count // 2, replace=False))
    tri = vertices[faces[chosen]]
    normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    keep = np.linalg.norm(normal, axis=1) > 0
    on_model = tri.mean(axis=1)[keep]
    model_normals = normal[keep] / np.linalg.norm(normal[keep], axis=1, keepdims=True)
    side = int(math.sqrt(count // 2))
    g = (np.stack(np.meshgrid(np.linspace(-1, 1, side), np.linspace(-1, 1, side)), -1).reshape(-1, 2)) * size
    on_ground = np.column_stack([g, np.zeros(len(g))])
    points = np.vstack([on_model, on_ground])
    normals = np.vstack([model_normals, np.tile([0.0, 0.0, 1.0], (len(on_ground), 1))])
    return Scene(all_vertices, all_faces), points, normals, name, len(faces)


def _fastest(scene, points, normals, order, repeats, outputs=("sh",), **kwargs) -> float:
    """The least CPU time of ``repeats`` integrations of ``points`` (seconds)."""
    best = math.inf
    for _ in range(repeats):
        start = time.process_time()
        scene.integrate(points, normals, outputs=outputs, sh_bands=order, threads=1, **kwargs)
        best = min(best, time.process_time() - start)
    return best


def seconds_per_point(scene, points, normals, order, repeats, **kwargs):
    """CPU seconds per point and of the set-up, both on one clock: the set-up (the HDR tables) is
    what integrating one point costs, and the per-point cost what the other points add to it. (The
    core's own setup_seconds is wall time, which a loaded machine stretches past the CPU time.)"""
    one = _fastest(scene, points[:1], normals[:1], order, repeats, **kwargs)
    every = _fastest(scene, points, normals, order, repeats, **kwargs)
    return (every - one) / (len(points) - 1), one


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=2000)
    parser.add_argument("--resolution", type=int, default=64)
    parser.add_argument("--repeats", type=int, default=4)
    args = parser.parse_args(argv)
    scene, points, normals, name, triangles = scene_and_points(args.points)
    sky = disc_environment(256, 512, [0.3, 0.2, 0.9], math.radians(10), [30.0, 25.0, 20.0], [0.3, 0.4, 0.6])
    size = float(np.ptp(points, axis=0).max())
    lamps = [Sun(direction=(-0.3, -0.2, -1.0), strength=3.0, angle=math.radians(5)),
             AreaLight((0.3 * size, 0.2 * size, 1.5 * size), power=100.0, shape="RECTANGLE", size=0.4 * size,
                       size_y=0.2 * size)]
    uniform = (0.5, 0.6, 0.8)
    cases = {"uniform sky, exact": {"environment": uniform},
             "uniform sky, centre": {"environment": uniform, "strip_rule": "centre"},
             "HDR sky": {"environment": sky},
             "lamps only": {"environment": (0, 0, 0), "lights": lamps},
             "transfer, uniform sky, exact": {"environment": uniform, "outputs": ("transfer",)},
             "transfer, uniform sky, centre": {"environment": uniform, "outputs": ("transfer",),
                                               "strip_rule": "centre"}}
    print(f"# SH order against band 1: {name} ({triangles:,} triangles) on a ground plane, {len(points):,} points, "
          f"K = {args.resolution}, one thread, the fastest of {args.repeats} rounds")
    print(f"# {platform.machine()}, {os.cpu_count()} cores, {time.strftime('%Y-%m-%d')}, load {os.getloadavg()[0]:.1f}")
    table = {case: {} for case in cases}
    for order in ORDERS:  # interleaved: each order runs every case before the next order
        for case, kwargs in cases.items():
            table[case][order] = seconds_per_point(scene, points, normals, order, args.repeats,
                                                   resolution=args.resolution, **kwargs)
    ao, _ = seconds_per_point(scene, points, normals, 2, args.repeats, resolution=args.resolution,
                              outputs=("ao",), environment=uniform)
    print(f"# AO alone, uniform sky: {ao * 1e6:.1f} us / point")
    print("| order (bands) | " + " | ".join(f"{case}: us / point (x order 2, x AO)" for case in cases)
          + " | HDR sky's set-up (one point), s |")
    print("| --- | " + " | ".join("---" for _ in cases) + " | --- |")
    for order in ORDERS:
        cells = []
        for case in cases:
            seconds, _ = table[case][order]
            base, _ = table[case][2]
            cells.append(f"{seconds * 1e6:.1f} ({seconds / base:.2f}x, {seconds / ao:.2f}x)")
        print(f"| {order} (0-{order - 1}) | " + " | ".join(cells) + f" | {table['HDR sky'][order][1]:.2f} |")
    print("# exact against centre, same run (x):")
    for order in ORDERS:
        sh, transfer = ((table[f"{kind}, exact"][order][0] / table[f"{kind}, centre"][order][0])
                        for kind in ("uniform sky", "transfer, uniform sky"))
        print(f"#   order {order}: sh {sh:.2f}x, transfer {transfer:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
