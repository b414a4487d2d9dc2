"""What a lamp costs per shade point (figures, not a test; `python3 build.py bench lamps`).

A real mesh (teapot, from ../shared/models, or a generated UV sphere without them) on a ground
plane; 2,000 shade points on the ground around it, half of them in its shadows. Each lamp kind
lights them alone (a black world, so the core integrates only the lamps): one thread, CPU time per
point, for K = 32 ... 512 (the lamp's lines, K / 2 in [16, 256], follow K), and a lamp with no
extent. The fit of the region lamps' time to a + b x lines is what addon/planning.py's
LAMP_SECONDS states. Everything is measured in this run.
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

from addon import planning  # noqa: E402
from addon.core import Scene  # noqa: E402
from addon.lights import AreaLight, EmissivePolygon, PointLight, SpotLight, Sun  # noqa: E402
from tests.reference import load_obj, merge, quad, uv_sphere  # noqa: E402

MODELS = ROOT.parent / "shared" / "models"


def lamp_cases(lo, hi):
    """Lamps above the model, scaled to its size."""
    centre, extent = 0.5 * (lo + hi), float((hi - lo).max())
    above = centre + np.array([0.3, 0.2, 1.5]) * extent
    return {
        "sun, 5 deg": Sun(direction=(-0.3, -0.2, -1.0), strength=3.0, angle=math.radians(5)),
        "point, radius (disk)": PointLight(tuple(above), 100.0, radius=0.1 * extent),
        "point, radius, no soft falloff (sphere)": PointLight(tuple(above), 100.0, radius=0.1 * extent,
                                                               soft_falloff=False),
        "spot, radius and blend": SpotLight(tuple(above), 100.0, radius=0.1 * extent, spot_size=math.radians(80),
                                            spot_blend=0.3),
        "area rectangle": AreaLight(tuple(above), power=100.0, shape="RECTANGLE", size=0.4 * extent,
                                    size_y=0.2 * extent),
        "area disk, spread 90 deg": AreaLight(tuple(above), power=100.0, shape="DISK", size=0.4 * extent,
                                              spread=math.radians(90)),
        "emissive quad": EmissivePolygon(vertices=above + 0.2 * extent * np.array(
            [[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]), radiance=(5, 5, 5)),
    }


def per_point(scene, points, normals, lights, resolution, repeats=3):
    best = math.inf
    for _ in range(repeats):
        start = time.process_time()
        scene.integrate(points, normals, outputs=("irradiance",), resolution=resolution, environment=(0, 0, 0),
                        lights=lights, threads=1)
        best = min(best, time.process_time() - start)
    return best / len(points)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--points", type=int, default=2000)
    parser.add_argument("--resolutions", type=int, nargs="+", default=[32, 64, 128, 256, 512])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "lamp_speed.md")
    args = parser.parse_args(argv)
    if (MODELS / "teapot.obj").is_file():
        vertices, faces = load_obj(MODELS / "teapot.obj")
        vertices = vertices[:, [0, 2, 1]] * [1, -1, 1]  # y-up to z-up, keeping the winding
        faces = faces[:, ::-1]
        model = "teapot"
    else:
        vertices, faces = uv_sphere(1.0, [0.0, 0.0, 1.2], 64, 32)
        model = "UV sphere 64 x 32"
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    extent = float((hi - lo).max())
    ground = quad([lo[0] - extent, lo[1] - extent, lo[2]], [3 * extent, 0, 0], [0, 3 * extent, 0])
    scene = Scene(*merge((vertices, faces), ground))
    rng = np.random.default_rng(0)
    points = np.column_stack([rng.uniform(lo[0] - 0.5 * extent, hi[0] + 0.5 * extent, args.points),
                              rng.uniform(lo[1] - 0.5 * extent, hi[1] + 0.5 * extent, args.points),
                              np.full(args.points, lo[2] + 1e-6 * extent)])
    normals = np.tile([0.0, 0.0, 1.0], (args.points, 1))
    cases = lamp_cases(lo, hi)
    header = "| lamp | " + " | ".join(f"K = {k} ({planning.light_lines(k)} lines)" for k in args.resolutions) + " |"
    rows = [header, "|" + "---|" * (len(args.resolutions) + 1)]
    print(f"lamp cost on {platform.processor() or platform.machine()}, {os.cpu_count()} cores, {model} "
          f"({scene.info['faces']} triangles), {args.points} points, one thread, us per point")
    print(header)
    fits = {}
    for name, lamp in cases.items():
        times = [per_point(scene, points, normals, [lamp], k) for k in args.resolutions]
        fits[name] = times
        rows.append(f"| {name} | " + " | ".join(f"{t * 1e6:.1f}" for t in times) + " |")
        print(rows[-1], flush=True)
    delta = [per_point(scene, points, normals, [PointLight(tuple(0.5 * (lo + hi) + [0, 0, 2 * extent]), 100.0)], k)
             for k in args.resolutions]
    rows.append("| point, no radius (one shadow ray) | " + " | ".join(f"{t * 1e6:.1f}" for t in delta) + " |")
    print(rows[-1])
    # Least squares of every region lamp's time on a + b lines.
    lines = np.array([planning.light_lines(k) for k in args.resolutions], float)
    x = np.tile(lines, len(fits))
    y = np.concatenate([np.array(t) for t in fits.values()])
    b, a = np.polyfit(x, y, 1)
    summary = (f"Fit over the region lamps: {a * 1e6:.1f} us + {b * 1e6:.3f} us per line; a lamp with no extent "
               f"{np.mean(delta) * 1e6:.1f} us (addon/planning.py LAMP_SECONDS states "
               f"{planning.LAMP_SECONDS['fixed'] * 1e6:.1f} + {planning.LAMP_SECONDS['per_line'] * 1e6:.3f} x lines "
               f"and {planning.LAMP_SECONDS['delta'] * 1e6:.1f}).")
    print(summary)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        "# Lamp cost\n\nMeasured by `python3 build.py bench lamps` (tests/benchmarks/lamp_speed.py) on "
        f"{platform.processor() or platform.machine()} ({os.cpu_count()} cores), {time.strftime('%Y-%m-%d')}, load "
        f"average {os.getloadavg()[0]:.2f}: {model} ({scene.info['faces']} triangles) on a ground plane, "
        f"{args.points} shade points on the ground around it, each lamp alone in a black world (so only the lamp "
        "is integrated: its contour search and its lines), microseconds of one core per point.\n\n"
        + "\n".join(rows) + "\n\n" + summary + "\n")
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
