"""Regressions against Cycles: every stored reference (blend_scenes/references/) baked again by
the add-on's engine, compared texel by texel (or vertex by vertex), and one small live Cycles bake
per run so that the whole path from the .blend through both bakers is exercised each time.

Bounds (issue 30; tests/regression_support.py states them): each target is held to what it
measurably reaches against its reference, as documented in docs/regression_figures.json (tables in
docs/testing.md): its excess over the reference's noise, sqrt(RMSE^2 - noise^2), may not grow by
more than a stated margin, and the mean of ours minus the reference (its bias) may not move by more
than a few standard errors of the reference's mean. Irradiance (E/pi) is judged relative to the
reference's mean. Each comparison prints its figures into the summary ("figures" section).

The tests' power is tested too: the bake's write step is run again with deliberate errors in the
core's output (AO + 0.005, irradiance x 1.01, AO with 10 % less occlusion), and every target must
reject each error that changes it.

How ours is baked to compare like with like (see docs/accuracy.md, "Known model differences"):
- the reference's size, UV map and margin 0, K = 128 (its discretisation error, measured in
  docs/accuracy.md against K = 1024: at most 2e-4 AO RMSE and 0.14 % irradiance under the HDRI, is
  small against the bounds);
- Cycles averages a texel over a +-1/4-texel box on the triangle that owns the texel's sample
  point; where that matters (Suzanne: 128^2 texels over 15.7k triangles, so a texel holds many
  small triangles; the demo's and the contact scene's contact shadows), ours uses the same footprint
  (``texel_footprint="CYCLES"``), elsewhere one point per texel, where Cycles' box is centred;
- instanced_cluster: its ground sees 13.7k contour edges per point against 100k triangles
  (0.8 ms per point on two threads), so the engine prepares every texel and a fixed 1/16 of them
  (every fourth column of every fourth row) is integrated and compared.

Known model differences, held in the documented figures rather than hidden by a loose bound: Cycles'
shadow-terminator geometry offset (``Object.shadow_terminator_geometry_offset``, 0.1) lifts AO
rays' origins on smooth-shaded meshes, and the add-on lifts those shade points the same way; what
is left (docs/accuracy.md, "Known model differences") shows as the documented bias of the
smooth-shaded targets (the Suzannes, cad_part, vertex_scene): up to 0.0006 in AO and 0.27 % in
irradiance, tens of standard errors of their references' means, where the others are within a few.

Lamps (issue 13): lamp_sun, lamp_point, lamp_spot, lamp_area and lamp_emission each bake a Ground
under a floating occluder (soft shadows) and a Card that nothing shadows, irradiance only (AO ignores
lamps); ours with Cycles' texel footprint (2 x 2 points, 4 x 4 for lamp_spot), since penumbrae bend
within a texel and a hard spot's edge is a step inside one.

room_window/Table is lit only through the window (mean E/pi 0.009), so its reference's own noise
is 11 % of its mean; its excess is 0 within a resolution of 3 %, and its bias check (0.1 % of the
mean per standard error) is what catches an irradiance scale there.
"""
from __future__ import annotations

import json
import math
import time

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon.blender import bake as engine  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from blend_scenes import cycles_bake, generate, references  # noqa: E402
from tests import regression_support as judge  # noqa: E402
from tests.addon_support import attribute_values, image_pixels  # noqa: E402

RESOLUTION = 128           # our K
THREADS = 2

# (scene, object, attribute or None) -> how ours is baked: texel footprint, n (samples per axis),
# subset (None: every texel; k: every k-th column of every k-th row, integrated from prepare()).
TARGETS = {
    ("sphere_plane", "Ground", None): ("TEXEL", 1, None),
    ("sphere_plane", "Sphere", None): ("TEXEL", 1, None),
    ("suzanne_sunset", "Suzanne", None): ("CYCLES", 4, None),
    ("suzanne_sunset", "Ground", None): ("TEXEL", 1, None),
    ("room_window", "Room", None): ("TEXEL", 1, None),
    ("room_window", "Table", None): ("TEXEL", 1, None),
    ("instanced_cluster", "Ground", None): ("TEXEL", 1, 4),
    ("cad_part", "Part", None): ("TEXEL", 1, None),
    ("vertex_scene", "Target", "AO"): (None, None, None),
    ("vertex_scene", "Target", "AO_corner"): (None, None, None),
    ("demo", "Suzanne", None): ("CYCLES", 2, None),
    ("demo", "Ground", None): ("CYCLES", 2, None),
    ("contact", "Floor", None): ("CYCLES", 4, None),
    ("contact", "Wall", None): ("CYCLES", 4, None),
    ("contact", "Crate", None): ("CYCLES", 4, None),
    ("contact", "Top", None): ("CYCLES", 4, None),
    ("contact", "Block", None): ("CYCLES", 4, None),
    ("contact", "Ball", None): ("CYCLES", 4, None),
    ("contact", "Post", None): ("CYCLES", 4, None),
    ("lamp_sun", "Ground", None): ("CYCLES", 2, None),
    ("lamp_sun", "Card", None): ("CYCLES", 2, None),
    ("lamp_point", "Ground", None): ("CYCLES", 2, None),
    ("lamp_point", "Card", None): ("CYCLES", 2, None),
    ("lamp_spot", "Ground", None): ("CYCLES", 4, None),   # the hard spot's edge: a step within texels
    ("lamp_spot", "Card", None): ("CYCLES", 4, None),
    ("lamp_area", "Ground", None): ("CYCLES", 2, None),
    ("lamp_area", "Card", None): ("CYCLES", 2, None),
    ("lamp_emission", "Ground", None): ("CYCLES", 2, None),
    ("lamp_emission", "Card", None): ("CYCLES", 2, None),
    # Materials: bump and normal maps vary within a texel, which Cycles' footprint averages.
    ("bump_suzanne", "Suzanne", None): ("CYCLES", 4, None),
    ("normal_map", "Sphere", None): ("CYCLES", 4, None),
    ("foliage", "Ground", None): ("TEXEL", 1, None),
}
KINDS = ("ao", "irradiance")
LAMP_SCENES = ("lamp_sun", "lamp_point", "lamp_spot", "lamp_area", "lamp_emission")


def kinds_of(scene_name: str) -> tuple[str, ...]:
    """The kinds of reference a scene stores (lamp scenes: irradiance only)."""
    return ("irradiance",) if scene_name in LAMP_SCENES else KINDS


# The live bake: demo / Ground at its reference size, two halves of LIVE_SAMPLES / 2. Not the
# reference's seeds (1, 2): a Sobol sequence with the same seed starts with the same samples, so
# the live halves would repeat the first quarter of the stored ones.
LIVE = ("demo", "Ground")
LIVE_SAMPLES = 256
LIVE_SEEDS = (3, 4)

pytestmark = pytest.mark.skipif(not list(references.REFERENCES.glob("*.json")), reason="no stored references")


def _open(scene_name: str) -> None:
    (path,) = generate.ensure_scenes([scene_name])
    cycles_bake.open_blend(path)
    stored = _record(scene_name)["geometry_checksums"]
    now = generate.scene_checksums()
    drift = sorted(name for name in stored if now.get(name) != stored[name])
    assert not drift, (f"{scene_name}: {drift} differ from the geometry the references were baked from; "
                       f"regenerate with 'python -m blend_scenes.generate --only {scene_name}' or rebake with "
                       f"'python -m blend_scenes.references --only {scene_name}'")


def _record(scene_name: str) -> dict:
    return json.loads((references.REFERENCES / f"{scene_name}.json").read_text())


def _settings(entry, footprint, n, attribute, kinds=KINDS):
    if attribute is not None:
        domain = "POINT" if entry["domain"] == "POINT" else "CORNER"
        return BakeSettings(outputs=kinds, quality="CUSTOM", resolution=RESOLUTION, target="ATTRIBUTE",
                            attribute_domain=domain, attribute_prefix="sbregr_", threads=THREADS, bounces=0)
    width, height = entry["size"]
    return BakeSettings(outputs=kinds, quality="CUSTOM", resolution=RESOLUTION, width=width, height=height,
                        uv_map=entry["uv_map"], margin=entry["margin"], samples_per_axis=n,
                        texel_footprint=footprint, antialiasing="EVERY_TEXEL", threads=THREADS,
                        bounces=0)  # the references are Cycles' direct-only bakes


def key_of(scene_name: str, obj: str, attribute: str | None, kind: str) -> str:
    """The target's name in docs/regression_figures.json."""
    return f"{scene_name}/{obj}" + (f" '{attribute}'" if attribute else "") + f" {kind}"


def _read_back(obj, attribute, kinds, covered):
    """Reads what the bake wrote for ``obj``: {kind: (V, C) values over the compared texels or
    vertices}."""
    if attribute is not None:
        return lambda: {kind: attribute_values(bpy.data.objects[obj], f"sbregr_{kind}").copy() for kind in kinds}
    return lambda: {kind: image_pixels(f"{obj}_{kind}").reshape(-1, 4)[covered] for kind in kinds}


def _bake_ours(scene_name, obj, attribute, footprint, n, subset):
    """{perturbation name or None: {kind: ours (V, C)}}, {kind: (reference (V, 4), noise)} over
    the compared values, and the seconds of our bake (prepare and compute)."""
    kinds = kinds_of(scene_name)
    _, entry = references.load_reference(scene_name, obj, kinds[0], attribute)
    settings = _settings(entry, footprint, n, attribute, kinds)
    refs = {}
    for kind in kinds:
        reference, kind_entry = references.load_reference(scene_name, obj, kind, attribute)
        refs[kind] = (reference.reshape(-1, 4), kind_entry["noise"]["rmse"])
    started = time.perf_counter()
    prepared = engine.prepare(bpy.context.scene, settings, targets=[obj])
    prepared.parts()  # every tile's points at once (the one-pass view): texture_set.samples
    if subset is not None:
        (texture_set,) = prepared.works[0].texture_sets
        pixel = texture_set.samples.pixel
        width = texture_set.width
        keep = np.flatnonzero((pixel % width % subset == 0) & (pixel // width % subset == 0))
        results = prepared.compute_points(points=keep)
        seconds = time.perf_counter() - started
        pixels = pixel[keep]
        for kind, (flat, _) in refs.items():
            assert np.all(flat[pixels, 3] > 0.5), "ours baked texels that Cycles did not"
            refs[kind] = (flat[pixels], refs[kind][1])

        def values(res):
            out = {}
            for kind in kinds:
                v = np.asarray(res[kind], np.float64).reshape(len(pixels), -1)
                out[kind] = np.repeat(v, 3, axis=1) if v.shape[1] == 1 else v
            return out
        ours = {p.name: values(p(results)) for p in judge.PERTURBATIONS}
        ours[None] = values(results)
        return ours, refs, seconds
    results = prepared.compute_points()
    seconds = time.perf_counter() - started
    covered = None
    if attribute is None:
        covered = refs[kinds[0]][0][:, 3] > 0.5
        for kind, (flat, noise) in refs.items():
            refs[kind] = (flat[covered], noise)
    ours, _ = judge.write_perturbed(prepared, results, _read_back(obj, attribute, kinds, covered))
    if attribute is None:
        alpha = image_pixels(f"{obj}_{kinds[0]}").reshape(-1, 4)[:, 3]
        np.testing.assert_array_equal(alpha > 0, covered, err_msg=f"{obj}: coverage differs from Cycles'")
    return ours, refs, seconds


@pytest.fixture(scope="module")
def comparisons():
    """Every target baked once: {(perturbation name or None, key): Comparison}."""
    found = {}
    by_scene = {}
    for key, how in TARGETS.items():
        by_scene.setdefault(key[0], []).append((key, how))
    for scene_name, targets in by_scene.items():
        _open(scene_name)
        for (_, obj, attribute), (footprint, n, subset) in targets:
            ours, refs, seconds = _bake_ours(scene_name, obj, attribute, footprint, n, subset)
            for perturbation, values in ours.items():
                for kind, (reference, noise) in refs.items():
                    comparison = judge.compare(key_of(scene_name, obj, attribute, kind), kind, values[kind],
                                               reference, noise)
                    comparison.seconds = seconds
                    if subset:
                        comparison.note = f"1/{subset * subset} of the texels"
                    found[(perturbation, comparison.key)] = comparison
                    if perturbation is None:
                        judge.record(comparison)
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    return found


CASES = [(*key, kind) for key in TARGETS for kind in kinds_of(key[0])]
CASE_IDS = [f"{s}-{o}{'-' + a if a else ''}-{k}" for s, o, a, k in CASES]


def test_every_stored_reference_is_compared():
    stored = {(name, b["object"], b.get("attribute")) for name in references.SPECS
              for b in _record(name)["bakes"]}
    assert stored == set(TARGETS), "a stored reference has no regression test, or a test no reference"
    assert {key_of(*case) for case in CASES} <= set(judge.documented()), "a target has no documented figures"


@pytest.mark.parametrize("scene_name, obj, attribute, kind", CASES, ids=CASE_IDS)
def test_ours_matches_the_cycles_reference(comparisons, report_figure, scene_name, obj, attribute, kind):
    """Ours is no farther from the reference than documented (its excess over the reference's
    noise, with the stated margin)."""
    comparison = comparisons[(None, key_of(scene_name, obj, attribute, kind))]
    report_figure(judge.line(comparison))
    assert not judge.excess_failure(comparison), judge.excess_failure(comparison)


@pytest.mark.parametrize("scene_name, obj, attribute, kind", CASES, ids=CASE_IDS)
def test_mean_of_ours_matches_the_cycles_reference(comparisons, scene_name, obj, attribute, kind):
    """The mean of ours minus the reference stays within a few standard errors of the reference's
    mean of its documented value."""
    comparison = comparisons[(None, key_of(scene_name, obj, attribute, kind))]
    assert not judge.bias_failure(comparison), judge.bias_failure(comparison)


@pytest.mark.parametrize("perturbation", judge.PERTURBATIONS, ids=judge.PERTURBATION_IDS)
def test_deliberate_errors_in_the_core_are_rejected(comparisons, report_figure, perturbation):
    """The core's output with a deliberate error, written by the bake's own write step: every target
    it changes fails its excess bound or its bias check."""
    changed = [c for (name, _), c in comparisons.items() if name == perturbation.name and c.kind in perturbation.kinds]
    assert changed
    rejected = judge.record_rejections(perturbation, changed)
    by = {check: sum(check in checks for checks in rejected.values()) for check in ("excess", "bias")}
    report_figure(f"deliberate error '{perturbation.name}': {len(changed)} targets changed, rejected by the excess "
                  f"bound on {by['excess']}, by the bias check on {by['bias']}")
    missed = sorted(key for key, checks in rejected.items() if not checks)
    assert not missed, f"'{perturbation.name}' passes every check of {missed}"


def test_live_cycles_bake_agrees_with_ours_and_the_stored_reference(comparisons, report_figure):
    """A fresh Cycles bake (two halves, so its noise is measured), our bake, the stored reference:
    ours is as far from the live bake as the live noise and our documented excess explain."""
    scene_name, obj = LIVE
    reference, entry = references.load_reference(scene_name, obj, "ao")
    _open(scene_name)
    halves, seconds = [], 0.0
    for seed in LIVE_SEEDS:
        pixels, sec, _ = cycles_bake.bake_image(obj, "AO", size=entry["size"][0], samples=LIVE_SAMPLES // 2,
                                                seed=seed, margin=0)
        halves.append(pixels)
        seconds += sec
    live = (halves[0] + halves[1]) / 2
    covered = reference[..., 3] > 0.5
    np.testing.assert_array_equal(live[..., 3] > 0.5, covered)
    live_noise = float(np.sqrt(np.mean(((halves[0] - halves[1])[covered][:, 0] / 2) ** 2)))
    footprint, n, _ = TARGETS[(scene_name, obj, None)]
    ours, _, _ = _bake_ours(scene_name, obj, None, footprint, n, None)
    ours = ours[None]["ao"][:, 0]
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    rmse_live = float(np.sqrt(np.mean((ours - live[covered][:, 0]) ** 2)))
    live_vs_stored = float(np.sqrt(np.mean((live[covered][:, 0] - reference[covered][:, 0]) ** 2)))
    documented = judge.limits(key_of(scene_name, obj, None, "ao"))
    stored = comparisons[(None, key_of(scene_name, obj, None, "ao"))]
    # Ours has no noise, only its excess: the documented one, not this run's (which a regression
    # would raise along with the live RMSE).
    expected_live = math.hypot(live_noise, documented.excess)
    expected_stored = math.hypot(live_noise, stored.noise)     # two independent Cycles bakes
    report_figure(f"live Cycles {scene_name}/{obj} AO {LIVE_SAMPLES} spp ({seconds:.1f} s): noise {live_noise:.5f}; "
                  f"ours vs live RMSE {rmse_live:.5f} (expected {expected_live:.5f} from the documented excess "
                  f"{documented.excess:.5f}); live vs stored {live_vs_stored:.5f} (expected {expected_stored:.5f})")
    assert 0.0 < live_noise < 0.01
    # Over 16k texels the RMSE of a noise field is known to about 1 %; 15 % leaves room for the
    # noise estimate's own spread and Sobol's correlations, and none for a real regression.
    assert rmse_live <= 1.15 * expected_live
    assert 0.85 * expected_stored <= live_vs_stored <= 1.15 * expected_stored
