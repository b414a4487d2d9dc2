"""Bounced light through the bake engine (``bounces``): 0 is today's direct-only bake bit for bit,
the default follows Cycles' diffuse bounce limit, the plan says what is computed and why, and a
bounced bake is deterministic on any thread count and adds the light a closed form gives."""
from __future__ import annotations

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon import bounce, sh_layouts  # noqa: E402
from addon import surface_integration as surfaces  # noqa: E402
from addon.blender import bake as engine  # noqa: E402
from addon.cli.arguments import parser as build_parser  # noqa: E402
from addon.cli.errors import UsageError  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from tests.addon_support import blank, box_on_ground, image_pixels, select_only, uniform_world  # noqa: E402

__all__ = ["blank"]


def _settings(**kwargs):
    base = dict(outputs=("irradiance",), quality="CUSTOM", resolution=32, width=16, height=16, margin=0,
                samples_per_axis=1, target="IMAGE")
    base.update(kwargs)
    return BakeSettings(**base)


def test_zero_bounces_is_the_direct_bake_bit_for_bit(blank):
    ground, _cube = box_on_ground()
    uniform_world((0.9, 0.8, 0.7))
    select_only(ground)
    prepared = engine.prepare(bpy.context, _settings(bounces=0, outputs=("irradiance", "sh1", "ao")))
    assert prepared.bounce is None
    results = prepared.compute_points()
    # Today's computation, called directly: the surface integration alone.
    direct = surfaces.integrate(prepared.occluders(), prepared.surface_points(), prepared.integrate_arguments(),
                                together=prepared.calls_together())
    for name in ("irradiance", "sh1", "ao"):
        np.testing.assert_array_equal(results[name], direct[name])
    assert any("direct light only" in line for line in prepared.plan.lines())


def test_the_default_is_cycles_diffuse_bounce_limit(blank):
    ground, _cube = box_on_ground()
    uniform_world()
    select_only(ground)
    bpy.context.scene.cycles.diffuse_bounces = 0
    assert engine.prepare(bpy.context, _settings()).bounce is None
    bpy.context.scene.cycles.diffuse_bounces = 3
    prepared = engine.prepare(bpy.context, _settings())
    assert prepared.bounce is not None and prepared.bounce.bounces == 3
    assert any("3 diffuse bounces (Cycles' diffuse bounce limit)" in line for line in prepared.plan.lines())
    # Nothing takes bounced light: no bounce pass.
    assert engine.prepare(bpy.context, _settings(outputs=("ao",))).bounce is None


def test_bounced_light_on_the_ground_beside_a_box(blank):
    """Next to a white box under a white sky the ground gets the light the box's side reflects:
    at least albedo x (the box side's view factor) x (the side's own light), and the same bits on
    one thread or two."""
    ground, _cube = box_on_ground()
    uniform_world()
    select_only(ground)
    runs = []
    for threads in (1, 2):
        prepared = engine.prepare(bpy.context, _settings(bounces=2, threads=threads))
        runs.append(prepared.compute_points()["irradiance"])
        direct = surfaces.integrate(prepared.occluders(), prepared.surface_points(), prepared.integrate_arguments(),
                                    together=prepared.calls_together())["irradiance"]
    np.testing.assert_array_equal(runs[0], runs[1])
    indirect = runs[0] - direct
    assert np.all(np.isfinite(indirect)) and np.all(indirect >= 0)
    points = prepared.surface_points().surface_position
    near = np.linalg.norm(points[:, :2] - [0.3, -0.2], axis=1) < 0.9
    far = np.linalg.norm(points[:, :2] - [0.3, -0.2], axis=1) > 1.6
    assert indirect[near].mean() > 3 * indirect[far].mean() > 0
    # The box's unlit-by-ground sides see at most half the sky: their radiosity <= albedo.  The
    # ground beside a face (its view factor there <= 1/2) gets at most albedo / 2.
    assert indirect.max() < 0.5 * 0.8 + 1e-9
    assert any(line.startswith("Bounced light: computed 2 bounces") for line in prepared.plan.lines())


def test_sh_of_higher_order_and_its_engine_layouts_take_the_bounced_light(blank):
    """sh of order 3 gets the bounced light as sh1 does (their shared bands agree), and an engine's
    layout is made from the sum of direct and bounced light: Unity's L2 of the bounced bake is
    sh_layouts.convert of its Sloan SH (the layouts are not linear in the SH: Godot's clips)."""
    ground, _cube = box_on_ground()
    uniform_world()
    select_only(ground)
    outputs = ("irradiance", "sh1", "sh")
    sloan = engine.prepare(bpy.context, _settings(bounces=1, outputs=outputs, sh_bands=3))
    assert sloan.bounce is not None
    baked = sloan.compute_points()
    direct = surfaces.integrate(sloan.occluders(), sloan.surface_points(), sloan.integrate_arguments(),
                                together=sloan.calls_together())
    bounced = baked["sh"] - direct["sh"]
    assert np.all(bounced[..., 0] >= 0) and bounced[..., 0].max() > 1e-3  # the box's light reached sh
    np.testing.assert_allclose(baked["sh"][..., :4] - direct["sh"][..., :4], baked["sh1"] - direct["sh1"],
                               rtol=1e-9, atol=1e-12)
    unity = engine.prepare(bpy.context, _settings(bounces=1, outputs=outputs, sh_bands=3, sh_layout="UNITY"))
    normals = surfaces.unit(unity.surface_points().normal)
    np.testing.assert_allclose(unity.compute_points()["sh"], sh_layouts.convert(baked["sh"], "UNITY", normals),
                               rtol=1e-12, atol=1e-15)


def test_cancel_during_the_bounce_pass(blank):
    ground, _cube = box_on_ground()
    uniform_world()
    select_only(ground)
    prepared = engine.prepare(bpy.context, _settings(bounces=1))
    calls = []

    def progress(done, total):
        calls.append((done, total))
        return done * 3 < total * 2  # stop inside the bounce pass (the last two thirds)
    with pytest.raises(engine.Cancelled):
        prepared.compute(progress)
    assert calls and all(d <= t for d, t in calls)


def test_the_command_line_flag():
    options = build_parser().parse_args(["--bounces", "3"])
    assert options.bounces_option == 3
    assert build_parser().parse_args(["--bounces", "cycles"]).bounces_option == "cycles"
    with pytest.raises(UsageError, match="bounces"):
        build_parser().parse_args(["--bounces", "-1"])
    with pytest.raises(ValueError, match="bounces"):
        BakeSettings(bounces=-2)
    assert bounce.bounced(("ao", "irradiance", "sh1")) == ("irradiance", "sh1")


def test_vertex_bakes_get_bounced_light_too(blank):
    """A vertex bake of the ground beside the box: the corners take the same gather as texels."""
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=9, y_subdivisions=9, size=4.0)
    ground = bpy.context.active_object
    bpy.ops.mesh.primitive_cube_add(size=1.0, location=(0.3, -0.2, 0.5))
    uniform_world()
    select_only(ground)
    settings = _settings(target="ATTRIBUTE", attribute_domain="CORNER", outputs=("irradiance", "vector_irradiance"))
    bounced = engine.prepare(bpy.context, settings.replace(bounces=1))
    results = bounced.compute_points()
    direct = engine.prepare(bpy.context, settings.replace(bounces=0)).compute_points()
    indirect = results["irradiance"] - direct["irradiance"]
    assert np.all(indirect >= 0) and indirect.max() > 0.02
    # E(n) = n . v for the bounced part as for the direct one
    n = bounced.surface_points().normal
    from_vector = np.einsum("qcj,qj->qc", results["vector_irradiance"] - direct["vector_irradiance"], n) / np.pi
    np.testing.assert_allclose(from_vector, indirect, atol=3e-3)


def test_selected_to_active_bakes_bounced_light_from_the_sources(blank):
    """The shade points lie on the source (a ground plane beside a box); the target a plane just
    below it takes their bounced light."""
    bpy.ops.mesh.primitive_plane_add(size=4.0, location=(0.0, 0.0, -0.02))
    low = bpy.context.active_object
    low.name = "Low"
    ground, _cube = box_on_ground()
    ground.name = "High"
    uniform_world()
    select_only(low, ground)
    settings = _settings(use_selected_to_active=True, cage_extrusion=0.1)
    bounced = engine.prepare(bpy.context, settings.replace(bounces=1), targets=["Low"], sources=["High"])
    assert bounced.bounce is not None
    direct = engine.prepare(bpy.context, settings.replace(bounces=0), targets=["Low"], sources=["High"])
    indirect = bounced.compute_points()["irradiance"] - direct.compute_points()["irradiance"]
    assert np.all(np.isfinite(indirect)) and np.all(indirect >= 0) and indirect.max() > 0.02


def test_report_states_the_bounce_pass_error_for_the_outputs_it_changes():
    """report.json's expected error for an output with bounced light in it is the bounce pass's
    (measured against Cycles' Direct + Indirect bakes, tests/test_bounce_cycles.py), not the direct
    light's closed form; AO, which takes no bounced light, keeps its own."""
    from addon import bounce
    from addon.cli import report

    bounced = report._expected_error("irradiance", 64, False, bounces=4)
    direct = report._expected_error("irradiance", 64, False, bounces=0)
    assert bounced["metric"] == "irradiance_relative_rmse" and bounced["value"] == bounce.EXPECTED_RELATIVE_RMSE
    assert "4 bounces" in bounced["measured_for"]
    assert direct["metric"] == "ao_rmse"
    assert report._expected_error("ao", 64, False, bounces=4) == report._expected_error("ao", 64, False)


def _baked_image(settings, tiles=None):
    """(RGBA pixels of the bake's one image, its PreparedBake): in tiles of ``tiles`` points, or one pass."""
    prepared = engine.prepare(bpy.context, settings)
    if tiles is None:
        report = prepared.write(prepared.compute_points())
    else:
        prepared.stream.retile(tiles)
        report = prepared.write(prepared.compute())
    (name,) = report.images
    return image_pixels(name).copy(), prepared


def test_a_bake_gathers_sparsely_in_tiles_as_in_one_pass_and_near_the_gather_at_every_point(blank, monkeypatch):
    """Where the texels are finer than the cache's cubes the last bounce is gathered at about one
    point per cube (``bounce_interpolation.Representatives``, chosen from every tile) and spread to
    the others: the same bits in tiles of 256 points as in one pass and on one thread or two, and
    within 0.5 % of the mean (RMSE) of the gather at every point, with no step (the difference's
    high-frequency part, against a 5 x 5 box blur, under 0.3 % of the mean), the box's footprint
    on the ground included (no light leaks under it)."""
    monkeypatch.setattr(bounce, "CACHE_NODES", 600)     # cubes of about 2 texels at 96^2
    monkeypatch.setattr(bounce, "SPARSE_MIN_POINTS", 0)  # a small bake gathers sparsely too
    ground, _cube = box_on_ground()
    uniform_world()
    select_only(ground)
    runs = {}
    for name, threads, tiles in (("one pass", 2, None), ("tiles", 2, 256), ("one thread", 1, 256)):
        runs[name], prepared = _baked_image(_settings(bounces=2, threads=threads, width=96, height=96), tiles)
        stats = prepared.bounce.stats
        assert prepared.bounce.spread is not None and 0 < stats.gather_points < 0.3 * stats.shade_points, name
        prepared.close()
    np.testing.assert_array_equal(runs["tiles"], runs["one pass"])
    np.testing.assert_array_equal(runs["tiles"], runs["one thread"])
    monkeypatch.setattr(bounce, "SPARSE_SHARE", 0.0)        # every point gathers itself
    every, dense = _baked_image(_settings(bounces=2, width=96, height=96))
    assert dense.bounce.spread is None
    dense.close()
    covered = every[..., 3] > 0
    assert covered.sum() > 0.9 * 96 * 96
    mean = every[..., 0][covered].mean()
    difference = np.where(covered, runs["one pass"][..., 0] - every[..., 0], 0.0)
    assert np.sqrt(np.mean(difference[covered] ** 2)) < 0.005 * mean     # measured 0.20 %
    blurred = np.zeros_like(difference)
    inner = covered.copy()
    for dy in range(-2, 3):
        for dx in range(-2, 3):
            blurred += np.roll(np.roll(difference, dy, 0), dx, 1) / 25.0
            inner &= np.roll(np.roll(covered, dy, 0), dx, 1)
    inner[:2], inner[-2:], inner[:, :2], inner[:, -2:] = False, False, False, False
    high = np.sqrt(np.mean((difference - blurred)[inner] ** 2))
    assert high < 0.003 * mean                                            # measured 0.16 %
