"""Bakes streamed tile by tile (addon/tiles.py, addon/output_buffers.py, addon/streaming.py) write
what one pass over the whole image writes, bit for bit.

- Pure numpy and the core: a bumpy heightfield with UV islands, overlapping UVs and slivers, cut
  into windows of 16 x 16 texels (so tile edges cross islands everywhere), against the whole
  image rasterised at once, integrated in one core call and averaged and margined by
  ``texels.texel_image``, the independent one-pass reference (it reads a dense image).
- The engine through the pip ``bpy`` module (tests/test_streaming_engine.py): the same bake with
  tiles of a few texels and with one tile, images, UDIM, vertex targets and selected to active.
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from addon.core import Scene  # noqa: E402
from addon.output_buffers import TexelBuffers, group_channels, rgba  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from addon.shade_points import SurfaceMesh, build_shade_points  # noqa: E402
from addon.texels import rasterize_uv, texel_image  # noqa: E402
from addon.tiles import TargetPoints, expected_counts, texel_windows  # noqa: E402
from addon.results import TextureSet  # noqa: E402


def heightfield(cells: int = 12, seed: int = 3) -> SurfaceMesh:
    """A bumpy grid of cells x cells quads whose UVs are islands (every other row of quads moved
    and shrunk, some triangles overlapping others, a few slivers)."""
    rng = np.random.default_rng(seed)
    g = np.linspace(-1.0, 1.0, cells + 1)
    x, y = np.meshgrid(g, g)
    z = 0.25 * np.sin(3 * x) * np.cos(2 * y) + 0.05 * rng.standard_normal(x.shape)
    positions = np.stack([x, y, z], -1).reshape(-1, 3)
    quads = [(j * (cells + 1) + i, j * (cells + 1) + i + 1, (j + 1) * (cells + 1) + i + 1, (j + 1) * (cells + 1) + i)
             for j in range(cells) for i in range(cells)]
    triangles = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], np.int64)
    loops = np.arange(triangles.size).reshape(-1, 3)
    uv = (positions[:, :2] + 1.0) / 2.0
    loop_uvs = uv[triangles.ravel()].copy()
    per_triangle = loop_uvs.reshape(-1, 3, 2)
    rows = (np.arange(len(triangles)) // 2) // cells
    per_triangle[rows % 2 == 1] = 0.5 + 0.8 * (per_triangle[rows % 2 == 1] - 0.5) + [0.013, -0.021]
    per_triangle[::7] += 0.031                                     # overlaps with their neighbours
    per_triangle[5, 2] = per_triangle[5, 1] + [1e-4, 2e-4]         # a sliver
    normals = np.repeat(np.cross(positions[triangles[:, 1]] - positions[triangles[:, 0]],
                                 positions[triangles[:, 2]] - positions[triangles[:, 0]]), 3, axis=0)
    return SurfaceMesh(positions, triangles, loops, normals, per_triangle.reshape(-1, 2))


def one_pass(mesh, width, height, settings, scene, outputs):
    """The whole image at once: samples, one core call, texel_image with its margin."""
    samples = rasterize_uv(mesh.triangle_uvs(), width, height, samples_per_axis=settings.samples_per_axis,
                           footprint=settings.texel_footprint)
    points = build_shade_points(mesh, samples.triangle, samples.barycentric, samples.pixel)
    results = scene.integrate(points.position, points.normal, outputs=outputs, resolution=16, threads=2)
    return samples, results


@pytest.mark.parametrize("samples_per_axis, footprint", [(1, "TEXEL"), (2, "TEXEL"), (3, "CYCLES")])
def test_tiles_write_what_one_pass_writes(samples_per_axis, footprint):
    mesh = heightfield()
    width, height, margin = 61, 47, 3
    settings = BakeSettings(outputs=("ao", "bent_normal"), samples_per_axis=samples_per_axis,
                            texel_footprint=footprint, margin=margin, antialiasing="EVERY_TEXEL",
                            margin_type="EXTEND")
    outputs = ("ao", "bent_normal")
    with Scene(mesh.positions, mesh.triangle_vertices) as scene:
        samples, whole = one_pass(mesh, width, height, settings, scene, outputs)
        target = TargetPoints(mesh, settings, [TextureSet("Grid", None, width, height)], budget=256)
        tiles = target.tiles(0)
        assert len(tiles) == 12  # windows of 16 x 16 texels (or fewer, at the right and top)
        buffers = TexelBuffers(width, height, {"ao": 1, "bent_normal": 3}, margin)
        seen = 0
        for tile in tiles:
            part = target.make(tile)
            seen += len(part)
            results = scene.integrate(part.points.position, part.points.normal, outputs=outputs, resolution=16,
                                      threads=1)
            buffers.add(part.samples, {"ao": results["ao"][:, None], "bent_normal": results["bent_normal"]})
        buffers.finish()
    assert seen == len(samples)
    for key, values in (("ao", whole["ao"][:, None]), ("bent_normal", whole["bent_normal"])):
        image, _ = texel_image(values, samples, margin=margin)
        assert np.array_equal(buffers.pixels[key][..., :-1], image), key  # bit for bit
        _, filled = texel_image(np.ones((len(samples), 1)), samples, margin=margin, fill=-1.0)
    reference_mask = texel_image(np.ones((len(samples), 1)), samples, margin=margin, fill=0.0)[0][..., 0] > 0
    assert np.array_equal(buffers.filled, reference_mask)
    assert buffers.filled.sum() > buffers.covered.sum() > 0
    # An image of one channel of bent_normal, margin filled from that channel alone, as the
    # whole-image bake fills each image.
    image, _ = texel_image(whole["bent_normal"][:, :1], samples, margin=margin)
    assert np.array_equal(buffers.group_rgba("bent_normal", [0]), rgba(image, reference_mask))


def test_expected_counts_are_exact_without_a_coarse_pass_and_close_with_one():
    mesh = heightfield(cells=16)
    uvs = mesh.triangle_uvs()
    for size, tolerance in ((200, 0), (2500, 0.02)):
        windows = texel_windows(size, size, 1, budget=128 * 128)
        counts = expected_counts(uvs, size, size, windows)
        actual = [len(rasterize_uv(uvs, size, size, window=w)) for w in windows] if size <= 200 else None
        if actual is not None:
            assert counts.tolist() == actual
        total = len(rasterize_uv(uvs, size, size))
        assert abs(counts.sum() - total) <= tolerance * total + 1e-9


def test_group_channels_follow_the_registry_split():
    settings = BakeSettings(outputs=("sh1",))
    values = np.arange(2 * 12, dtype=np.float64).reshape(2, 3, 4)
    from addon.outputs import REGISTRY

    layout = REGISTRY["sh1"]
    flat = layout.exr_values(values, settings)
    for group, columns in group_channels("sh1", settings).items():
        assert np.array_equal(flat[:, columns], layout.split(values, settings)[group])


def test_a_session_integrates_points_as_one_call_does():
    """Scene.session sets the core up once (pool, an environment's tables, lamps) for the tiles of
    a bake: chunks of points through it give integrate()'s bits for all of them at once."""
    from addon.lights import Sun

    mesh = heightfield()
    samples = rasterize_uv(mesh.triangle_uvs(), 40, 40)
    points = build_shade_points(mesh, samples.triangle, samples.barycentric, samples.pixel)
    sky = np.ones((8, 16, 3), np.float32)
    sky[:3] = [3.0, 2.0, 1.0]
    arguments = dict(outputs=("ao", "irradiance", "sh1"), resolution=16, environment=sky, max_distance=0.5,
                     lights=[Sun(direction=(0.3, 0.2, -1.0), strength=2.0, angle=0.2)], threads=2)
    box = (points.position.min(axis=0), points.position.max(axis=0))
    with Scene(mesh.positions, mesh.triangle_vertices) as scene:
        whole = scene.integrate(points.position, points.normal, **arguments)
        assert scene.last_integration["passes"] == 2  # AO within 0.5, the rest unbounded with the sun
        with scene.session(**arguments, points_within=box) as session:
            cuts = [0, 7, 300, 301, 900, len(points)]
            parts = [session.integrate(points.position[a:b], points.normal[a:b]) for a, b in zip(cuts[:-1], cuts[1:])]
            assert session.last_integration["passes"] == 2
            with pytest.raises(ValueError, match="outside the session's points_within box"):
                session.integrate(points.position[:3] + 10.0, points.normal[:3])
        for name in arguments["outputs"]:
            assert np.array_equal(np.concatenate([p[name] for p in parts]), whole[name]), name
