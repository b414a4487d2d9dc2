"""Adaptive anti-aliasing (addon/antialiasing.py), the default.

- Units, each against a computation of its own: the roughness of a straight gradient is 0, of a
  step the step's size on both texels beside it, of an island's border a share of the one-sided
  difference; the tolerances follow the preset; a texel that is refined holds exactly the
  weighted mean of Cycles' footprint (``addon.texels.cycles_footprint``), a probed one the mean of
  its one point and its probe, the others their one point; and a farm's shard, deciding only its
  own texels from their neighbourhood, decides as the whole bake does.
- The goal on the held-out scenes of ``tests/antialiasing_scenes.py`` (contact shadows, four
  lamps, thin geometry; made for this check), at 256 x 256 with the default quality: within
  0.003 AO RMSE and 0.5 % irradiance of the 4 x 4 *As Cycles* bake (compared on every second
  texel of every second row, a quarter of them, where that bake is made), with at most 1.5 times
  the one-point bake's shade points; and one point per texel alone misses the goal on each, so
  the check can fail.  (Times: tests/benchmarks/antialiasing.py, docs/antialiasing.md.)
"""
from __future__ import annotations

import numpy as np
import pytest

from addon import antialiasing, planning
from addon.shade_points import SurfaceMesh
from addon.texels import TexelSamples, cycles_footprint, rasterize_uv, texel_image

# A 1 x 1 plane in the z = 0 plane, UVs = its coordinates, two triangles.
PLANE = SurfaceMesh(positions=[[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], triangle_vertices=[[0, 1, 2], [0, 2, 3]],
                    triangle_loops=[[0, 1, 2], [0, 2, 3]], loop_normals=[[0, 0, 1]] * 4,
                    loop_uvs=[[0, 0], [1, 0], [1, 1], [0, 1]])


def _one_point(size=16):
    return rasterize_uv(PLANE.triangle_uvs(), size, size)


def _values_at(samples, function):
    x = (samples.pixel % samples.width + 0.501) / samples.width
    y = (samples.pixel // samples.width + 0.502) / samples.height
    return function(x, y)


def test_a_gradient_has_no_roughness_and_a_step_has_its_size_on_both_sides():
    samples = _one_point()
    gradient = {"ao": _values_at(samples, lambda x, y: 0.3 * x + 0.2 * y)}
    rough = antialiasing.roughness(gradient, samples)
    column = samples.pixel % 16
    row = samples.pixel // 16
    interior = (column > 0) & (column < 15) & (row > 0) & (row < 15)
    np.testing.assert_allclose(rough[interior], 0.0, atol=1e-12)
    # At the image's border only one neighbour holds a value: BORDER_SHARE of the one-sided difference.
    np.testing.assert_allclose(rough[~interior].max(), antialiasing.BORDER_SHARE * 0.3 / 16, rtol=1e-9)
    step = {"ao": _values_at(samples, lambda x, y: np.where(x < 0.5, 1.0, 0.4))}
    rough = antialiasing.roughness(step, samples)
    beside = ((column == 7) | (column == 8)) & interior
    np.testing.assert_allclose(rough[beside], 0.6, atol=1e-12)
    assert np.all(rough[interior & ~beside] < 1e-12)
    # Unbounded outputs count against their mean on the scale lattice: twice as bright, same roughness.
    light = {"irradiance": np.stack([2.0 * step["ao"]] * 3, axis=1)}
    np.testing.assert_allclose(antialiasing.roughness(light, samples)[beside], 1.2 / np.mean(
        2.0 * step["ao"][antialiasing.scale_lattice(samples)]), rtol=1e-9)


def test_the_tolerances_follow_the_quality_preset():
    values = [antialiasing.tolerances(planning.preset(name)["resolution"]) for name in planning.preset_names()]
    texel = [t.texel for t in values]
    assert texel == sorted(texel, reverse=True) and texel[0] > texel[-1]      # finer presets refine more
    low, high = antialiasing.TEXEL_TOLERANCE_RANGE
    assert all(low <= t <= high for t in texel)
    for t in values:
        assert t.candidate == pytest.approx(antialiasing.CANDIDATE_PER_TEXEL * t.texel)
    high_k = planning.preset("HIGH")["resolution"]
    assert antialiasing.tolerances(high_k).texel == pytest.approx(
        antialiasing.TOLERANCE_PER_ERROR * planning.figure(high_k, "ao_rmse"))


class _Work:
    """The parts of a TargetWork that adaptive anti-aliasing reads."""

    def __init__(self, samples):
        from addon.results import TargetWork, TextureSet

        texture_set = TextureSet("Plane", None, samples.width, samples.height, samples=samples, start=0,
                                 stop=len(samples))
        self.work = TargetWork("Plane", "IMAGE", np.eye(4), 0, len(samples), [texture_set])


def _bake(samples, function, points=None):
    """Adaptive anti-aliasing of ``function`` (x, y) -> value on the plane, decided for ``points``."""
    work = _Work(samples).work
    adaptive = antialiasing.AdaptiveBake([work], {(0, 0): antialiasing.TexelRefiner(PLANE)}, 4,
                                         antialiasing.Tolerances(0.05, 0.01))

    def integrate(points):
        return {"ao": function(points.position[:, 0], points.position[:, 1])}

    first = {"ao": _values_at(samples, function)}
    refinement = antialiasing.refine(adaptive, first, integrate, points)
    return adaptive, first, refinement, work


def test_refined_texels_hold_cycles_footprint_mean_and_probed_ones_their_probes_mean():
    samples = _one_point()

    def disc(x, y):  # a sharp-edged disc: texels along its edge bend
        return np.where((x - 0.47) ** 2 + (y - 0.53) ** 2 < 0.09, 0.2, 0.9)

    adaptive, first, refinement, work = _bake(samples, disc)
    summary = adaptive.summary(refinement)
    assert 0 < summary.refined < summary.candidates < len(samples) / 2
    works, merged = antialiasing.combine([work], first, refinement)
    image, _ = texel_image(merged["ao"], works[0].texture_sets[0].samples)
    image = image[..., 0].ravel()
    footprint = refinement.footprints.sets[0]
    candidates = footprint.texels
    refined = candidates[refinement.refined]
    # Independently: Cycles' footprint of every candidate, its weighted mean, and the probe's mean.
    full = cycles_footprint(TexelSamples(16, 16, 1, samples.pixel[candidates], samples.triangle[candidates],
                                         samples.barycentric[candidates], samples.coverage, 0), PLANE.triangle_uvs(), 4)
    corners = PLANE.triangle_uvs()[full.triangle]
    position = np.einsum("sk,skd->sd", full.barycentric, corners)
    value = disc(position[:, 0], position[:, 1])
    owner = np.searchsorted(np.sort(samples.pixel[candidates]), full.pixel)
    order = np.argsort(samples.pixel[candidates])
    mean = np.bincount(owner, full.weight * value, len(candidates)) / np.bincount(owner, full.weight, len(candidates))
    pixel_of = samples.pixel[candidates][order]
    refined_pixels = samples.pixel[refined]
    np.testing.assert_allclose(image[refined_pixels], mean[np.searchsorted(pixel_of, refined_pixels)], atol=1e-6)
    probe = np.isin(full.slot, [0, 3, 12, 15])
    probe_sum = np.bincount(owner[probe], value[probe], len(candidates))
    probe_count = np.bincount(owner[probe], minlength=len(candidates))
    probed = candidates[~refinement.refined]
    at = np.searchsorted(pixel_of, samples.pixel[probed])
    expected = (first["ao"][probed] + probe_sum[at]) / (1 + probe_count[at])
    np.testing.assert_allclose(image[samples.pixel[probed]], expected, atol=1e-6)
    others = np.setdiff1d(np.arange(len(samples)), candidates)
    np.testing.assert_allclose(image[samples.pixel[others]], first["ao"][others], atol=1e-6)


def test_a_shard_deciding_its_own_texels_from_their_neighbourhood_decides_as_the_whole_bake():
    samples = _one_point(24)

    def rings(x, y):
        return 0.5 + 0.5 * np.sign(np.sin(40.0 * np.hypot(x - 0.3, y - 0.6)))

    adaptive, first, whole, _ = _bake(samples, rings)
    chosen = np.random.default_rng(3).permutation(len(samples))[: len(samples) // 3]
    needed = adaptive.neighbourhood(chosen)
    assert len(needed) > len(chosen)
    partial = {"ao": np.zeros(len(samples))}
    partial["ao"][needed] = first["ao"][needed]       # what a shard integrates: its own and their neighbours
    _, _, shard, _ = _bake(samples, rings, points=np.sort(chosen))
    adaptive_partial = antialiasing.AdaptiveBake(adaptive.works, adaptive.refiners, 4, adaptive.tolerances)
    mine = adaptive_partial.candidates(partial, np.sort(chosen))[(0, 0)]
    all_candidates = whole.footprints.sets[0].texels
    np.testing.assert_array_equal(mine, np.intersect1d(all_candidates, chosen))
    np.testing.assert_array_equal(shard.footprints.sets[0].texels, mine)
    flags = dict(zip(all_candidates.tolist(), whole.refined.tolist(), strict=True))
    assert [flags[t] for t in mine.tolist()] == shard.refined.tolist()


@pytest.fixture(scope="module")
def held_out():
    pytest.importorskip("bpy")
    from tests.addon_support import ensure_registered
    from tests.antialiasing_scenes import SCENES, measure

    ensure_registered()
    return {name: measure(name, size=256, stride=2) for name in SCENES}


@pytest.mark.parametrize("name", ["contact", "lamps", "thin"])
def test_adaptive_meets_the_goal_on_the_held_out_scenes_and_one_point_does_not(held_out, name):
    from tests.antialiasing_scenes import GOALS

    found = held_out[name]
    print(f"{name}: {found['refined']:,} of {found['texels']:,} texels refined, {found['probed']:,} probed, "
          f"{found['points_ratio']:.3f}x the one-point shade points; "
          + ", ".join(f"{k} {v['adaptive']:.5f} (one point {v['one_point']:.5f})" for k, v in found["errors"].items()))
    assert found["points_ratio"] <= GOALS["points"]
    for key, error in found["errors"].items():
        assert error["adaptive"] <= GOALS[key], (key, error)
    assert any(error["one_point"] > GOALS[key] for key, error in found["errors"].items())
    assert 0 < found["refined"] < found["probed"]


def test_the_footprints_lifted_points_stay_above_the_ground_the_torus_lies_on():
    """A smooth torus lying on the ground (its lowest ring in the ground's plane, as in
    tests/defect_scenes.py): the shadow terminator offset lifts the footprint points near that
    ring onto the smooth surface, below the ground.  The engine's refinement keeps them where
    the one-point pass's are kept (``core.Scene.clear_lifts``): on or above the plane z = 0,
    which some of them cross without it."""
    bpy = pytest.importorskip("bpy")
    from addon import core
    from addon.blender import bake as engine
    from addon.settings import BakeSettings
    from tests import defect_scenes
    from tests.addon_support import ensure_registered

    ensure_registered()
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    defect_scenes.white_world(bpy)
    {c.name: c for c in defect_scenes.CASES}["vertices in the ground's plane, texel bake"].build(bpy)
    settings = BakeSettings(outputs=("ao",), width=64, height=64, margin=0, threads=2, write_exr=False)
    prepared = engine.prepare(bpy.context, settings, ["Ring"])
    assert prepared.adaptive is not None and prepared.positions[:, 2].min() >= 0.0  # the one-point pass
    integrated = []

    def integrate(points):
        integrated.append(np.array(points.position))
        return {"ao": np.zeros(len(points))}

    first = {"ao": np.zeros(prepared.shade_points)}
    first["ao"][::7] = 1.0  # rough everywhere: (nearly) every texel is probed
    lifted = prepared.adaptive.footprints(prepared.adaptive.candidates(first)).positions
    with core.Scene(prepared.vertices, prepared.triangles) as scene:
        antialiasing.refine(prepared.adaptive, first, integrate, clear_lifts=antialiasing.lift_clearer(scene, 2))
    found = np.concatenate(integrated)
    print(f"{len(found):,} footprint points, {int((lifted[:, 2] < 0).sum()):,} lifted below the ground; "
          f"after clearing the lowest z {found[:, 2].min():.3g}")
    assert (lifted[:, 2] < -1e-6).any()
    assert found[:, 2].min() >= 0.0


def test_surface_crossings_bounded_walk_is_the_unbounded_closest_hits_answer():
    """surface_crossings bounds its rays by the longest segment; its answer is the unbounded closest
    hit's (a face on a segment: its closest hit lies within the segment), on a soup of crossing
    faces with segments from 1e-4 to 3 units, ending short of, exactly at and past their hits."""
    from addon.core import Scene

    rng = np.random.default_rng(7)
    centres = rng.uniform(-1, 1, (3000, 1, 3))
    vertices = (centres + rng.normal(0, 0.08, (3000, 3, 3))).reshape(-1, 3)
    scene = Scene(vertices, np.arange(len(vertices)).reshape(-1, 3), threads=1)
    origins = rng.uniform(-1.2, 1.2, (4000, 3))
    directions = rng.normal(size=(4000, 3))
    directions /= np.linalg.norm(directions, axis=1)[:, None]
    unbounded = scene.closest_hits(origins, directions)
    length = 10.0 ** rng.uniform(-4, np.log10(3), 4000)
    hit = unbounded["triangle"] >= 0
    at = np.flatnonzero(hit)[:300]
    length[at] = unbounded["distance"][at]                     # ending at the hit (the face counts)
    length[at[:100]] = np.nextafter(length[at[:100]], 0.0)    # just short of it
    ends = origins + length[:, None] * directions
    got = antialiasing.surface_crossings(scene, threads=1)(origins, ends)
    span = np.linalg.norm(ends - origins, axis=1)
    again = scene.closest_hits(origins, (ends - origins) / span[:, None])
    expected = (again["triangle"] >= 0) & (again["distance"] <= span)
    assert np.array_equal(got, expected)
    assert 300 < expected.sum() < 3700
