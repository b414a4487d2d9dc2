"""Speed of the shade-point layer (not collected by pytest; prints figures).

    .venv/bin/python tests/benchmarks/shade_points.py

Meshes: a jittered grid of triangles whose UVs fill the image (many small triangles, no texel
alignment), and the same with few large triangles; figures are covered texels per second.
"""
from __future__ import annotations

import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from addon.shade_points import SurfaceMesh  # noqa: E402
from addon.texels import rasterize_uv, texel_image, texel_shade_points  # noqa: E402
from addon.vertex_samples import (  # noqa: E402
    corner_shade_points, corners_to_vertices, loop_vertices, samples_to_corners)


def jittered_grid(cells: int, seed: int = 0) -> SurfaceMesh:
    """A cells x cells grid of quads (two triangles each) on a wavy surface, UVs = jittered
    positions in [0, 1]^2, shared vertices (a watertight UV layout)."""
    rng = np.random.default_rng(seed)
    g = np.linspace(0.0, 1.0, cells + 1)
    u, v = np.meshgrid(g, g)
    jitter = rng.uniform(-0.3, 0.3, (2,) + u.shape) / cells
    jitter[:, [0, -1], :] = 0
    jitter[:, :, [0, -1]] = 0
    u, v = (u + jitter[0]).ravel(), (v + jitter[1]).ravel()
    positions = np.stack([u, v, 0.1 * np.sin(6 * u) * np.cos(4 * v)], axis=1)
    idx = np.arange((cells + 1) ** 2).reshape(cells + 1, cells + 1)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, 1:].ravel(), idx[1:, :-1].ravel()
    triangles = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    loops = np.arange(triangles.size).reshape(-1, 3)  # one loop per triangle corner
    normals = np.tile([0.0, 0.0, 1.0], (loops.size, 1))
    uvs = np.stack([u, v], 1)[triangles.ravel()]
    return SurfaceMesh(positions, triangles, loops, normals, uvs)


def timed(label: str, work, count_of):
    """Run once; print wall and CPU seconds (CPU time is the steadier figure on a shared box; the
    code is single-threaded numpy) and the rate in millions of items per CPU second."""
    wall, cpu = time.perf_counter(), time.process_time()
    result = work()
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    count = count_of(result)
    print(f"  {label:<40s} wall {wall:6.3f} s  cpu {cpu:6.3f} s  {count / cpu / 1e6:6.2f} M/s  ({count} items)")
    return result


def main() -> None:
    for cells, size, n in ((8, 1024, 1), (256, 1024, 1), (512, 2048, 1), (64, 1024, 2)):
        mesh = jittered_grid(cells)
        print(f"{mesh.triangle_count} triangles, {size}^2 texels, {n}x{n} samples per texel:")
        uvs = mesh.triangle_uvs()
        timed("rasterize_uv", partial(rasterize_uv, uvs, size, size, samples_per_axis=n), len)
        points, samples = timed("texel_shade_points (raster + points)",
                                partial(texel_shade_points, mesh, size, size, samples_per_axis=n),
                                lambda result: len(result[0]))
        count = len(samples)
        timed("texel_image, 3 channels, no margin", partial(texel_image, points.normal, samples),
              lambda _, count=count: count)
        timed("texel_image, 1 channel, margin 16", partial(texel_image, points.normal[:, :1], samples, margin=16),
              lambda _, count=count: count)
    mesh = jittered_grid(600)
    print(f"{mesh.loop_count} corners:")
    corners = timed("corner_shade_points", partial(corner_shade_points, mesh), len)
    values, _ = samples_to_corners(corners.normal, corners, mesh.loop_count)
    timed("corners_to_vertices", partial(corners_to_vertices, values, loop_vertices(mesh), len(mesh.positions)),
          lambda _: mesh.loop_count)


if __name__ == "__main__":
    main()
