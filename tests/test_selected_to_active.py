"""Selected to active: rays from the target to the sources, what occludes, misses, and Cycles.

- The rays (addon/selected_to_active.py) against their definition in Blender's bake.cc, on
  hand-made meshes with a non-uniform object scale, flat and smooth faces, and a cage.
- What Cycles does, measured live on tiny scenes and compared with ours in the same run (each
  case names the rule it checks): the target and the cage do not occlude, other objects do, the
  sources do even when hidden from render; a ray does not look behind its start; Max Ray
  Distance is measured from the start; a miss is not baked and the margin fills it.
- The stored Cycles references of blend_scenes/selected_to_active.blend (a Suzanne pair, the
  high poly's ears cut off so that some texels miss): AO and irradiance with an extrusion, AO with
  a cage object, texel by texel (each held to its documented excess and bias, as in
  tests/test_regression_cycles.py; deliberate errors in the core's output must fail them) and the
  same texels missed.
- The engine's errors, and the command line (flags, and Cycles' own settings in the file).
"""
from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from addon import selected_to_active as s2a
from addon.core import Scene
from addon.shade_points import SurfaceMesh

ROOT = Path(__file__).resolve().parent.parent


# --------------------------------------------------------------------------- the rays (pure)

def _square(z=0.0, smooth=True, scale=(1.0, 1.0, 1.0), offset=(0.0, 0.0, 0.0)):
    """A unit square in z (two triangles) whose vertex normals lean outward, as a CageMesh."""
    positions = np.array([[0, 0, z], [1, 0, z], [1, 1, z], [0, 1, z]], float)
    lean = np.array([[-1, -1, 2], [1, -1, 2], [1, 1, 2], [-1, 1, 2]], float)
    matrix = np.diag([*scale, 1.0])
    matrix[:3, 3] = offset
    return s2a.CageMesh(positions=positions, vertex_normals=lean / np.linalg.norm(lean, axis=1, keepdims=True),
                        triangle_vertices=[[0, 1, 2], [0, 2, 3]], triangle_polygons=[0, 0],
                        polygon_normals=[[0, 0, 1]], polygon_smooth=[smooth], matrix_world=matrix)


def test_the_footprints_2x2_inverse_is_numpys_to_the_bit():
    """The texel footprint's UV inverse (a whole-array LU) gives np.linalg.inv's bits, so the
    footprints, and the bake, are what they were; on ties of the pivot, zeros, integer matrices,
    magnitudes over 1e+-50, and matrices numpy itself refuses or cannot invert in normal floats."""
    rng = np.random.default_rng(22)
    m = rng.standard_normal((60_000, 2, 2)) * np.exp(rng.uniform(-120, 120, (60_000, 1, 1)))
    m[:500, 1, 0] = m[:500, 0, 0]
    m[500:1000, 1, 0] = -m[500:1000, 0, 0]
    m[1000:3000] = rng.integers(-3, 4, (2000, 2, 2))
    m[3000:3100] *= 1e-300
    m = m[np.linalg.det(m) != 0]
    ours, numpys = s2a.inverse_2x2(m), np.linalg.inv(m)
    assert np.array_equal(ours.view(np.int64), numpys.view(np.int64))
    # The exact inverse (checks both against arithmetic of their own): within a few ulp of it.
    a, b, c, d = m[:, 0, 0], m[:, 0, 1], m[:, 1, 0], m[:, 1, 1]
    normal = (np.abs(m).max(axis=(1, 2)) < 1e100) & (np.abs(m).min(axis=(1, 2)) > 1e-100)
    det = (a * d - b * c)[normal]
    exact = np.stack([np.stack([d, -b], 1), np.stack([-c, a], 1)], 1)[normal] / det[:, None, None]
    well = np.abs(det) > 1e-6 * np.abs(m[normal]).max(axis=(1, 2)) ** 2
    assert np.allclose(ours[normal][well], exact[well], rtol=1e-9, atol=0)
    with pytest.raises(np.linalg.LinAlgError):
        s2a.inverse_2x2(np.array([[[1.0, 2.0], [2.0, 4.0]], [[1.0, 0.0], [0.0, 1.0]]]))


def test_extrusion_is_in_object_space_along_vertex_normals_on_smooth_faces():
    mesh = _square(scale=(2.0, 1.0, 3.0), offset=(5.0, 0.0, 0.0))
    bary = np.array([[0.2, 0.5, 0.3]])
    origins, directions = s2a.extrusion_rays(mesh, [0], bary, 0.1)
    point = bary[0] @ mesh.positions[[0, 1, 2]]
    normal = bary[0] @ mesh.vertex_normals[[0, 1, 2]]
    normal /= np.linalg.norm(normal)
    expected_origin = (point + 0.1 * normal) * [2.0, 1.0, 3.0] + [5.0, 0.0, 0.0]
    np.testing.assert_allclose(origins[0], expected_origin, atol=1e-12)
    inverse_transpose = -normal / np.array([2.0, 1.0, 3.0])  # M^-T n for a diagonal M
    np.testing.assert_allclose(directions[0], inverse_transpose / np.linalg.norm(inverse_transpose), atol=1e-12)


def test_flat_faces_extrude_along_the_polygon_normal_unless_the_cage_is_on():
    mesh = _square(smooth=False)
    bary = np.array([[0.2, 0.5, 0.3], [1 / 3, 1 / 3, 1 / 3]])
    origins, directions = s2a.extrusion_rays(mesh, [0, 1], bary, 0.25)
    np.testing.assert_allclose(directions, [[0, 0, -1], [0, 0, -1]], atol=1e-15)
    np.testing.assert_allclose(origins[:, 2], 0.25)
    _, smooth = s2a.extrusion_rays(mesh, [0, 1], bary, 0.25, smooth_everywhere=True)
    assert np.all(np.abs(smooth[:, :2]) > 1e-3)  # the leaning vertex normals


def test_cage_rays_start_on_the_cage_and_aim_at_the_target():
    target = _square()
    cage = _square(z=0.5, scale=(1.2, 1.2, 1.0), offset=(-0.1, -0.1, 0.0))
    bary = np.array([[0.2, 0.5, 0.3]])
    origins, directions = s2a.cage_rays(target, cage, [1], bary)
    on_target = bary[0] @ target.positions[[0, 2, 3]]
    on_cage = (bary[0] @ cage.positions[[0, 2, 3]]) * [1.2, 1.2, 1.0] + [-0.1, -0.1, 0.0]
    np.testing.assert_allclose(origins[0], on_cage, atol=1e-12)
    np.testing.assert_allclose(directions[0], (on_target - on_cage) / np.linalg.norm(on_target - on_cage))
    with pytest.raises(ValueError, match="the cage has 1 triangles and the target 2"):
        s2a.cage_rays(target, s2a.CageMesh(cage.positions, cage.vertex_normals, [[0, 1, 2]], [0],
                                           cage.polygon_normals, [True], cage.matrix_world), [0], bary)


def _surface(positions, triangles):
    positions = np.asarray(positions, float)
    normals = np.tile([0.0, 0.0, 1.0], (3 * len(triangles), 1))
    return SurfaceMesh(positions, np.asarray(triangles), np.arange(3 * len(triangles)).reshape(-1, 3), normals)


def test_the_closest_source_wins_and_misses_are_left_out():
    lower = _surface([[0, 0, -0.3], [1, 0, -0.3], [0, 1, -0.3]], [[0, 1, 2]])
    upper = _surface([[0, 0, -0.1], [1, 0, -0.1], [0, 1, -0.1], [5, 5, -0.1]], [[3, 3, 3], [0, 1, 2]])
    vertices, triangles, first = s2a.source_soup([lower, upper])
    origins = np.array([[0.2, 0.2, 0.0], [0.9, 0.9, 0.0], [0.3, 0.1, 0.0]])
    directions = np.tile([0.0, 0.0, -1.0], (3, 1))
    with Scene(vertices, triangles) as scene:
        hits = s2a.cast(scene, first, origins, directions)
        limited = s2a.cast(scene, first, origins, directions, max_ray_distance=0.05)
    assert hits.source.tolist() == [1, -1, 1] and hits.triangle.tolist() == [1, -1, 1]  # triangle 0 is degenerate
    np.testing.assert_allclose(hits.distance[[0, 2]], 0.1)
    assert limited.misses == 3
    points = s2a.source_shade_points([lower, upper], hits, np.array([7, 8, 9]))
    assert points.target.tolist() == [7, 9]
    np.testing.assert_allclose(points.surface_position[:, 2], -0.1, atol=1e-6)
    with pytest.raises(ValueError, match="max_ray_distance must be finite"):
        s2a.cast(Scene(vertices, triangles), first, origins, directions, max_ray_distance=-1.0)


def test_shade_points_on_one_source_are_the_rows_of_those_on_several():
    """Hits all on one source (taken straight from its builder) give the same bits, dtypes and
    order as the same hits among others' (placed row by row), misses left out."""
    rng = np.random.default_rng(3)
    first = _surface(rng.normal(size=(30, 3)), rng.integers(0, 30, size=(40, 3)))
    second = _surface(rng.normal(size=(30, 3)), rng.integers(0, 30, size=(40, 3)))
    count = 200
    source = rng.integers(0, 2, size=count)
    source[::13] = -1
    barycentric = rng.dirichlet([1.0, 1.0, 1.0], size=count)
    triangle = np.where(source >= 0, rng.integers(0, 40, size=count), -1)
    targets = rng.permutation(count) + 1000
    mixed = s2a.source_shade_points([first, second], s2a.SourceHits(source, triangle, barycentric, np.ones(count)),
                                    targets)
    alone = np.where(source == 1, 1, -1)
    single = s2a.source_shade_points([first, second], s2a.SourceHits(alone, triangle, barycentric, np.ones(count)),
                                     targets)
    rows = np.flatnonzero(source[source >= 0] == 1)
    assert len(single) == len(rows) == np.count_nonzero(source == 1) > 50
    for name in ("position", "normal", "surface_position", "geometric_normal", "triangle", "barycentric", "target"):
        expected, got = getattr(mixed, name)[rows], getattr(single, name)
        assert got.dtype == expected.dtype and got.shape == expected.shape
        assert np.array_equal(got.view(np.uint8), expected.view(np.uint8)), name


# --------------------------------------------------------------------------- Blender and Cycles

bpy = pytest.importorskip("bpy")

from addon.blender import bake as engine  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from blend_scenes import cycles_bake, generate, references  # noqa: E402
from tests import regression_support as judge  # noqa: E402
from tests.addon_support import attribute_values, blank, image_pixels  # noqa: E402

__all__ = ["blank"]

SIZE = 16
SPP = 128


def _plane(name, size, z):
    bpy.ops.mesh.primitive_plane_add(size=size, location=(0.0, 0.0, z))
    bpy.context.active_object.name = name
    return bpy.context.active_object


def _white_world():
    world = bpy.data.worlds.new("World")
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    bpy.context.scene.world = world


def _both(low, sources, **options):
    """(Cycles' AO, ours) for the tiny scene: (SIZE, SIZE, 4) each."""
    cycles_options = {"sources": [s.name for s in sources], "extrusion": options.get("cage_extrusion", 0.0),
                      "max_ray_distance": options.get("max_ray_distance", 0.0), "cage": options.get("cage_object", "")}
    theirs, _, _ = cycles_bake.bake_image(low.name, "AO", size=SIZE, samples=SPP, margin=options.get("margin", 0),
                                          ao_distance=1000.0, selected_to_active=cycles_options)
    settings = BakeSettings(outputs=("ao",), quality="CUSTOM", resolution=64, width=SIZE, height=SIZE,
                            margin=options.get("margin", 0), margin_type="EXTEND", use_selected_to_active=True,
                            use_cage=bool(options.get("cage_object")), cage_object=options.get("cage_object", ""),
                            cage_extrusion=options.get("cage_extrusion", 0.0),
                            max_ray_distance=options.get("max_ray_distance", 0.0))
    report = engine.bake(bpy.context.scene, settings, targets=[low.name], sources=[s.name for s in sources])
    return theirs, image_pixels(f"{low.name}_ao"), report


def _centre(pixels):
    c = SIZE // 2
    return float(pixels[c - 3:c + 3, c - 3:c + 3, 0].mean())


# Each case: a scene builder returning (target, sources, options), and what Cycles gives at the
# centre texels (measured with bpy 5.0.1, 64-128 spp, and checked again live below).
def _target_above_the_source():
    return _plane("Low", 1, 0.0), [_plane("High", 1, -0.05)], {"cage_extrusion": 0.1}


def _cage_above_the_source():
    low, high, cage = _plane("Low", 1, -0.2), _plane("High", 1, -0.05), _plane("Cage", 1, 0.0)
    return low, [high], {"cage_object": cage.name}


def _other_object_above_the_source():
    low, high = _plane("Low", 1, 0.0), _plane("High", 1, 0.05)
    _plane("Roof", 1, 0.1)
    return low, [high], {"cage_extrusion": 0.1}


def _source_hidden_from_render_above_the_other():
    low, high, high2 = _plane("Low", 1, 0.0), _plane("High", 1, -0.05), _plane("High2", 0.5, 0.3)
    high2.hide_render = True
    return low, [high, high2], {"cage_extrusion": 0.1}


def _other_object_hidden_from_render():
    low, high, other = _plane("Low", 1, 0.0), _plane("High", 1, -0.05), _plane("Hidden", 0.5, 0.3)
    other.hide_render = True
    return low, [high], {"cage_extrusion": 0.1}


CASES = {
    # rule: (builder, expected centre AO or None, expected baked texels)
    "the target does not occlude (AO 1 under it, not 0.007)": (_target_above_the_source, 1.0, SIZE * SIZE),
    "the cage object does not occlude": (_cage_above_the_source, 1.0, SIZE * SIZE),
    "other objects occlude": (_other_object_above_the_source, 0.007, SIZE * SIZE),
    "sources occlude even when hidden from render": (_source_hidden_from_render_above_the_other, 0.633, SIZE * SIZE),
    "other objects hidden from render do not": (_other_object_hidden_from_render, 1.0, SIZE * SIZE),
}


@pytest.mark.parametrize("rule", list(CASES))
def test_what_occludes_as_cycles_measured(blank, rule, report_figure):
    build, expected, baked = CASES[rule]
    _white_world()
    low, sources, options = build()
    theirs, ours, _ = _both(low, sources, **options)
    np.testing.assert_array_equal(ours[..., 3] > 0, theirs[..., 3] > 0)
    assert int((theirs[..., 3] > 0).sum()) == baked
    report_figure(f"selected to active, {rule}: centre AO Cycles {_centre(theirs):.4f} ({SPP} spp), "
                  f"ours {_centre(ours):.4f}")
    assert abs(_centre(theirs) - expected) < 0.03  # the rule holds in Cycles (as measured before)
    assert abs(_centre(ours) - _centre(theirs)) < 0.03
    rmse = float(np.sqrt(np.mean((ours[..., 0] - theirs[..., 0]) ** 2)))
    assert rmse < 0.05


@pytest.mark.parametrize("max_ray_distance, baked", [(0.14, 0), (0.16, SIZE * SIZE), (0.0, SIZE * SIZE)])
def test_max_ray_distance_is_measured_from_the_start_of_the_ray(blank, max_ray_distance, baked):
    _white_world()
    low, high = _plane("Low", 1, 0.0), _plane("High", 1, -0.05)   # the rays start at 0.1: 0.15 to go
    theirs, ours, report = _both(low, [high], cage_extrusion=0.1, max_ray_distance=max_ray_distance)
    assert int((theirs[..., 3] > 0).sum()) == baked == int((ours[..., 3] > 0).sum())
    assert report.misses["Low"] == (SIZE * SIZE - baked, SIZE * SIZE)
    assert any("found no source" in w for w in report.warnings) == (baked == 0)


def test_a_source_outside_the_start_of_the_ray_is_not_found(blank):
    _white_world()
    low, high = _plane("Low", 1, 0.0), _plane("High", 1, 0.2)
    theirs, ours, report = _both(low, [high], cage_extrusion=0.1)
    assert not np.any(theirs[..., 3] > 0) and not np.any(ours[..., 3] > 0)
    assert report.misses["Low"] == (SIZE * SIZE, SIZE * SIZE)


def test_misses_are_filled_by_the_margin_like_uncovered_texels(blank):
    _white_world()
    low, high = _plane("Low", 1, 0.0), _plane("High", 0.5, -0.05)
    theirs, ours, report = _both(low, [high], cage_extrusion=0.1, margin=2)
    assert report.misses["Low"] == (SIZE * SIZE - 64, SIZE * SIZE)
    np.testing.assert_array_equal(ours[..., 3] > 0, theirs[..., 3] > 0)
    assert int((ours[..., 3] > 0).sum()) == 64 + 4 * 8 * 2 + 4  # 8 x 8 hits, two rings of margin
    assert float(np.abs(ours[..., 0] - theirs[..., 0]).max()) < 0.05


def test_a_footprint_that_a_crossing_surface_hides_from_its_ray_is_refined_as_cycles_bakes_it(blank):
    """A wall crosses the floor at 45 degrees just beside texel column 8's centres: their rays hit
    the floor left of the wall, and the neighbours' hit the wall, all about as bright, yet each of
    those texels' footprints (on the floor, where Cycles carries the jitter box) reaches under the
    wall, where no ray lands and the wedge is dark.  Adaptive anti-aliasing must find them from the
    footprint itself (``antialiasing.cut_footprints``): it holds what the 4 x 4 bake and Cycles give."""
    _white_world()
    low, floor = _plane("Low", 2, 0.01), _plane("High", 2, 0.0)
    bpy.ops.mesh.primitive_plane_add(size=2, location=(0.08, 0.0, 0.0), rotation=(0.0, -math.pi / 4, 0.0))
    wall = bpy.context.active_object
    wall.name = "Wall"
    sources = [floor.name, wall.name]
    common = dict(outputs=("ao",), quality="CUSTOM", resolution=64, width=SIZE, height=SIZE, margin=0,
                  use_selected_to_active=True, cage_extrusion=0.3, write_exr=False)
    engine.bake(bpy.context.scene, BakeSettings(**common), targets=[low.name], sources=sources)
    adaptive = image_pixels(f"{low.name}_ao")[..., 0].copy()
    every_texel = BakeSettings(antialiasing="EVERY_TEXEL", samples_per_axis=4, texel_footprint="CYCLES", **common)
    engine.bake(bpy.context.scene, every_texel, targets=[low.name], sources=sources)
    every = image_pixels(f"{low.name}_ao")[..., 0].copy()
    theirs, _, _ = cycles_bake.bake_image(low.name, "AO", size=SIZE, samples=SPP, margin=0, ao_distance=1000.0,
                                          selected_to_active={"sources": sources, "extrusion": 0.3})
    rows = slice(4, SIZE - 4)  # away from the planes' ends
    column = 8                 # x in [0, 0.125]: centres at 0.0625, the wall meets the floor at 0.08
    hidden = float(every[rows, column].mean())
    assert hidden < float(every[rows, column - 2].mean()) - 0.1   # the footprint's part under the wall shows
    assert abs(hidden - float(theirs[rows, column, 0].mean())) < 0.03  # as Cycles bakes it
    np.testing.assert_allclose(adaptive[rows, column], every[rows, column], atol=0.02)


def test_colour_attributes_as_cycles_bakes_them(blank):
    """Into a face-corner colour attribute: each corner's ray, the same corners missed as Cycles."""
    _white_world()
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=6, y_subdivisions=6, size=1.0)
    low = bpy.context.active_object
    low.name = "Low"
    bpy.ops.mesh.primitive_uv_sphere_add(radius=0.3, location=(0.0, 0.0, -0.35))
    high = bpy.context.active_object
    high.name = "High"
    high.data.shade_smooth()
    _plane("Roof", 0.4, 0.4)
    attribute = low.data.color_attributes.new("AO", "FLOAT_COLOR", "CORNER")
    low.data.color_attributes.active_color = attribute
    cycles_bake.configure_cycles(bpy.context.scene, 256, 0, 1000.0)
    bpy.ops.object.select_all(action="DESELECT")
    high.select_set(True)
    low.select_set(True)
    bpy.context.view_layer.objects.active = low
    assert bpy.ops.object.bake(type="AO", target="VERTEX_COLORS", use_selected_to_active=True,
                               cage_extrusion=0.1) == {"FINISHED"}
    theirs = attribute_values(low, "AO")[:, 0]
    settings = BakeSettings(outputs=("ao",), quality="CUSTOM", resolution=64, target="ATTRIBUTE",
                            attribute_domain="CORNER", use_selected_to_active=True, cage_extrusion=0.1)
    report = engine.bake(bpy.context.scene, settings, targets=["Low"], sources=["High"])
    ours = attribute_values(low, "sb_ao")[:, 0]
    missed = theirs == 0
    assert report.misses["Low"] == (int(missed.sum()), len(theirs)) and 0 < missed.sum() < len(theirs)
    np.testing.assert_array_equal(ours == 0, missed)
    assert float(np.sqrt(np.mean((ours[~missed] - theirs[~missed]) ** 2))) < 0.02


# --------------------------------------------------------------------------- the stored references

RESOLUTION = 128
VARIANTS = [(variant, kind) for _, _, variant, _, kinds in references.VARIANT_SPECS["selected_to_active"]
            for kind in kinds]


def key_of(variant, kind):
    """The target's name in docs/regression_figures.json."""
    return f"selected_to_active/Low {kind} ({variant})"


@pytest.fixture(scope="module")
def pair_bakes():
    """Ours for every stored reference of the pair: {(variant, kind): ({perturbation name or None:
    ours}, reference, entry, report)}, each bake's write step also run with the deliberate errors
    (tests/regression_support.py)."""
    from tests.addon_support import ensure_registered

    ensure_registered()
    (path,) = generate.ensure_scenes(["selected_to_active"])
    cycles_bake.open_blend(path)
    record = json.loads((references.REFERENCES / "selected_to_active.json").read_text())
    drift = [n for n, c in record["geometry_checksums"].items() if generate.scene_checksums().get(n) != c]
    assert not drift, f"the scene changed since its references were baked: {drift}"
    found = {}
    scene = bpy.context.scene
    for obj, size, variant, options, kinds in references.VARIANT_SPECS["selected_to_active"]:
        settings = BakeSettings(outputs=tuple(kinds), quality="CUSTOM", resolution=RESOLUTION, width=size, height=size,
                                margin=0, samples_per_axis=4, texel_footprint="CYCLES", antialiasing="EVERY_TEXEL",
                                threads=2, bounces=0,  # the references are Cycles' direct-only bakes
                                use_selected_to_active=True, use_cage="cage" in options,
                                cage_object=options.get("cage", ""), cage_extrusion=options.get("extrusion", 0.0),
                                max_ray_distance=options.get("max_ray_distance", 0.0))
        prepared = engine.prepare(scene, settings, targets=[obj], sources=list(scene["sb_sources"]))
        def read(obj=obj, kinds=kinds):
            return {k: image_pixels(f"{obj}_{k}") for k in kinds}
        ours, report = judge.write_perturbed(prepared, prepared.compute_points(), read)
        for kind in kinds:
            reference, entry = references.load_reference("selected_to_active", obj, kind, variant=variant)
            found[(variant, kind)] = ({name: images[kind] for name, images in ours.items()}, reference, entry, report)
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    return found


def _comparison(pair_bakes, variant, kind, perturbation=None):
    ours, reference, entry, _ = pair_bakes[(variant, kind)]
    covered = reference[..., 3] > 0.5
    return judge.compare(key_of(variant, kind), kind, ours[perturbation][covered], reference[covered],
                         entry["noise"]["rmse"])


@pytest.mark.parametrize("variant, kind", VARIANTS)
def test_ours_matches_cycles_selected_to_active_reference(pair_bakes, report_figure, variant, kind):
    ours, reference, entry, report = pair_bakes[(variant, kind)]
    covered = reference[..., 3] > 0.5
    np.testing.assert_array_equal(ours[None][..., 3] > 0, covered, err_msg="ours baked other texels than Cycles")
    comparison = _comparison(pair_bakes, variant, kind)
    judge.record(comparison)
    missed, sampled = report.misses["Low"]
    report_figure(f"{judge.line(comparison)}; {missed} of {sampled} texels missed, as Cycles "
                  f"({sampled - entry['covered_texels']})")
    assert missed == sampled - entry["covered_texels"] > 0
    assert not judge.excess_failure(comparison), judge.excess_failure(comparison)
    assert not judge.bias_failure(comparison), judge.bias_failure(comparison)


@pytest.mark.parametrize("variant, kind", VARIANTS)
def test_deliberate_errors_fail_the_selected_to_active_checks(pair_bakes, variant, kind):
    for perturbation in judge.PERTURBATIONS:
        if kind in perturbation.kinds:
            comparison = _comparison(pair_bakes, variant, kind, perturbation.name)
            judge.record_rejections(perturbation, [comparison])
            assert judge.rejections(comparison), f"'{perturbation.name}' passes {judge.line(comparison)}"


def test_the_references_are_converged():
    record = json.loads((references.REFERENCES / "selected_to_active.json").read_text())
    assert {(b["variant"], b["kind"]) for b in record["bakes"]} == set(VARIANTS)
    for entry in record["bakes"]:
        assert entry["samples"] >= 1024 and entry["noise"]["rmse"] < 0.005
        assert (references.REFERENCES / entry["file"]).stat().st_size < 1 << 20


# --------------------------------------------------------------------------- errors and the CLI

@pytest.fixture
def pair_scene(blank):
    (path,) = generate.ensure_scenes(["selected_to_active"])
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    return bpy.context.scene


def _s2a(**kwargs):
    base = dict(outputs=("ao",), quality="CUSTOM", resolution=8, width=16, height=16, use_selected_to_active=True,
                cage_extrusion=0.08)
    base.update(kwargs)
    return BakeSettings(**base)


@pytest.mark.parametrize("change, kwargs, message", [
    (lambda: bpy.data.objects["High"].select_set(False), {}, "needs source objects"),
    (lambda: None, {"targets": ["Low", "Ground"]}, "bakes into one target"),
    (lambda: None, {"sources": ["Low"]}, "cannot also be one of its sources"),
    (lambda: None, {"sources": ["Nope"]}, "no object named 'Nope'"),
    (lambda: None, {"settings": _s2a(use_cage=True, cage_object="Ground")}, "invalid cage object 'Ground'"),
    (lambda: None, {"settings": _s2a(use_cage=True, cage_object="Lamp")}, "no valid cage object"),
    (lambda: None, {"settings": _s2a(use_selected_to_active=False), "sources": ["High"]}, "Selected to Active is off"),
])
def test_engine_errors_say_what_to_do(pair_scene, change, kwargs, message):
    change()
    settings = kwargs.pop("settings", _s2a())
    with pytest.raises(engine.BakeError, match=message):
        engine.prepare(bpy.context, settings, **kwargs)
    plan = engine.plan(bpy.context, settings, **kwargs)
    assert any(message in p for p in plan.problems)
    assert not [im for im in bpy.data.images if im.name.startswith("Low_")]


def test_the_plan_names_the_sources_and_the_occluders_without_target_and_cage(pair_scene):
    plan = engine.plan(bpy.context, _s2a(use_cage=True, cage_object="Cage"))
    assert not plan.problems
    line = next(line for line in plan.lines() if line.startswith("Target Low"))
    assert "from High (selected to active: rays from the cage 'Cage'" in line
    assert plan.occluder_objects == 2  # Ground and High: the target and the (hidden) cage do not occlude


def cli(*args):
    return subprocess.run([sys.executable, "-m", "addon.batch", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=180)


def test_cli_flags_and_the_files_cycles_settings(tmp_path):
    (path,) = generate.ensure_scenes(["selected_to_active"])
    flagged = cli(path, "--selected-to-active", "--objects", "Low", "--source", "High", "--extrusion", "0.08",
                  "--max-ray-distance", "0.3", "--size", "32", "--resolution", "8", "--out", tmp_path / "flags")
    assert flagged.returncode == 0, flagged.stderr
    # The file stores Cycles' Selected to Active with the same extrusion and distance, High selected
    # and Low active: no flag is needed.
    implied = cli(path, "--size", "32", "--resolution", "8", "--out", tmp_path / "file")
    assert implied.returncode == 0, implied.stderr
    reports = [json.loads((tmp_path / d / "report.json").read_text()) for d in ("flags", "file")]
    for report in reports:
        (target,) = report["objects"]
        assert target["name"] == "Low" and target["sources"] == ["High"]
        assert 0 < target["missed_texels"] < target["sampled_texels"]
        assert any("found no source" in w for w in report["warnings"])
    assert reports[0]["objects"][0]["missed_texels"] == reports[1]["objects"][0]["missed_texels"]
    assert reports[1]["settings"]["sources"]["use_selected_to_active"] == "Blender (render.bake.use_selected_to_active)"
    assert reports[0]["settings"]["sources"]["cage_extrusion"] == "--extrusion"
    from addon import exr

    a, _ = exr.read_exr(tmp_path / "flags" / "Low.ao.exr")
    b, _ = exr.read_exr(tmp_path / "file" / "Low.ao.exr")
    np.testing.assert_array_equal(a, b)


def test_cli_cage_and_errors(tmp_path):
    (path,) = generate.ensure_scenes(["selected_to_active"])
    caged = cli(path, "--selected-to-active", "--cage", "Cage", "--size", "32", "--resolution", "8",
                "--out", tmp_path / "cage")
    assert caged.returncode == 0, caged.stderr
    report = json.loads((tmp_path / "cage" / "report.json").read_text())
    assert report["settings"]["properties"]["cage_object"] == "Cage" and report["settings"]["properties"]["use_cage"]
    bad = cli(path, "--selected-to-active", "--source", "Nope", "--out", tmp_path / "bad")
    assert bad.returncode == 2 and "Nope" in bad.stderr.splitlines()[-1]
    bad = cli(path, "--selected-to-active", "--cage", "Ground", "--size", "8", "--out", tmp_path / "bad")
    assert bad.returncode == 1 and "invalid cage object 'Ground'" in bad.stderr.splitlines()[-1]
