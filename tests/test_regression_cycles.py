"""Regressions against Cycles: every stored reference (blend_scenes/references/) baked again by
the add-on's engine, compared texel by texel (or vertex by vertex), and one small live Cycles bake
per run so that the whole path from the .blend through both bakers is exercised each time.

Bounds (issue 5): AO RMSE <= 0.01; irradiance (E/pi) RMSE <= 2 % of the reference's mean. Each
comparison prints its figures into the summary ("figures" section): RMSE, the reference's own
noise (from its two half-sample bakes), the excess sqrt(RMSE^2 - noise^2) that is ours or a model
difference, and the time of our bake.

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

Known model differences that these bounds absorb (not loosened for them): Cycles' shadow-terminator
geometry offset (``Object.shadow_terminator_geometry_offset``, 0.1) lifts AO rays' origins on
smooth-shaded meshes; the core does not model it yet. Measured by rebaking with the offset at 0
(docs/accuracy.md), it accounts for AO RMSE 0.0025 on vertex_scene, 0.0021 on cad_part, 0.0012 on
the Suzannes, 0.0002 on the sphere, and 0.22 % of suzanne_sunset's irradiance under its HDRI;
Diffuse-direct under a uniform world does not change at all.

Lamps (issue 13): lamp_sun, lamp_point, lamp_spot, lamp_area and lamp_emission each bake a Ground
under a floating occluder (soft shadows) and a Card that nothing shadows, irradiance only (AO ignores
lamps), against the same 2 % bound; ours with Cycles' texel footprint (2 x 2 points, 4 x 4 for
lamp_spot), since penumbrae bend within a texel and a hard spot's edge is a step inside one.

room_window/Table is lit only through the window (mean E/pi 0.009), so its reference's own noise
is 11 % of its mean: a 2 % relative bound cannot be decided by RMSE against it. There the bound
applies to the excess over the reference's noise, and the summary says "noise-limited".
"""
from __future__ import annotations

import dataclasses
import json
import math
import time

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon.blender import bake as engine  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from blend_scenes import cycles_bake, generate, references  # noqa: E402
from tests.addon_support import attribute_values, image_pixels  # noqa: E402

AO_BOUND = 0.01            # AO RMSE
IRRADIANCE_BOUND = 0.02    # irradiance RMSE / reference mean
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


@dataclasses.dataclass
class Comparison:
    """Ours against one stored reference."""

    label: str
    kind: str
    rmse: float
    noise: float
    mean: float
    count: int
    seconds: float

    @property
    def excess(self) -> float:
        """The part of the RMSE that the reference's noise does not explain."""
        return math.sqrt(max(self.rmse ** 2 - self.noise ** 2, 0.0))

    @property
    def noise_limited(self) -> bool:
        """Whether the reference's own noise is too large to decide the bound by RMSE alone."""
        return self.kind == "irradiance" and self.noise / self.mean >= IRRADIANCE_BOUND / 2

    @property
    def figure(self) -> float:
        """What the bound applies to: AO RMSE, or irradiance RMSE (its excess where the reference
        is noise-limited) over the reference's mean."""
        if self.kind == "ao":
            return self.rmse
        return (self.excess if self.noise_limited else self.rmse) / self.mean

    @property
    def bound(self) -> float:
        return AO_BOUND if self.kind == "ao" else IRRADIANCE_BOUND

    def line(self) -> str:
        what = "AO RMSE" if self.kind == "ao" else "irradiance rel. RMSE"
        value = f"{self.figure:.4f}" if self.kind == "ao" else f"{100 * self.figure:.2f} %"
        bound = f"{self.bound:.3f}" if self.kind == "ao" else f"{100 * self.bound:.0f} %"
        note = " (noise-limited: excess over the reference's noise)" if self.noise_limited else ""
        return (f"{self.label:34s} {what:21s} {value:>8s} <= {bound:>5s}{note}; RMSE {self.rmse:.5f}, "
                f"reference noise {self.noise:.5f}, excess {self.excess:.5f}, mean {self.mean:.4f}, "
                f"{self.count:,} values, ours {self.seconds:.1f} s")


def _compare(label, kind, ours, reference, noise) -> Comparison:
    # Cycles can write NaN into a texel (see blend_scenes/references.py: a spot with blend 0):
    # those texels are left out, and the summary line counts them.
    finite = np.all(np.isfinite(reference[:, :3]), axis=1)
    if not finite.all():
        label = f"{label} ({int((~finite).sum())} NaN texel of Cycles left out)"
        ours, reference = ours[finite], reference[finite]
    d = ours[:, :3].astype(np.float64) - reference[:, :3]
    return Comparison(label, kind, float(np.sqrt(np.mean(d ** 2))), noise, float(reference[:, :3].mean()),
                      len(reference), 0.0)


def _settings(entry, footprint, n, attribute, kinds=KINDS):
    if attribute is not None:
        domain = "POINT" if entry["domain"] == "POINT" else "CORNER"
        return BakeSettings(outputs=kinds, quality="CUSTOM", resolution=RESOLUTION, target="ATTRIBUTE",
                            attribute_domain=domain, attribute_prefix="sbregr_", threads=THREADS)
    width, height = entry["size"]
    return BakeSettings(outputs=kinds, quality="CUSTOM", resolution=RESOLUTION, width=width, height=height,
                        uv_map=entry["uv_map"], margin=entry["margin"], samples_per_axis=n,
                        texel_footprint=footprint, threads=THREADS)


def _bake_ours(scene_name, obj, attribute, footprint, n, subset):
    """{kind: (ours (V, 3+), reference (V, 4), noise)} over the compared values, and the seconds."""
    kinds = kinds_of(scene_name)
    _, entry = references.load_reference(scene_name, obj, kinds[0], attribute)
    settings = _settings(entry, footprint, n, attribute, kinds)
    started = time.perf_counter()
    if subset is None:
        engine.bake(bpy.context.scene, settings, targets=[obj])
        results, pixels = None, None
    else:
        prepared = engine.prepare(bpy.context.scene, settings, targets=[obj])
        (texture_set,) = prepared.works[0].texture_sets
        pixel = texture_set.samples.pixel
        width = texture_set.width
        keep = np.flatnonzero((pixel % width % subset == 0) & (pixel // width % subset == 0))
        part = dataclasses.replace(prepared, positions=prepared.positions[keep], normals=prepared.normals[keep],
                                   seconds={})
        results, pixels = part.compute(), pixel[keep]
    seconds = time.perf_counter() - started
    out = {}
    for kind in kinds:
        reference, entry = references.load_reference(scene_name, obj, kind, attribute)
        noise = entry["noise"]["rmse"]
        if attribute is not None:
            ours = attribute_values(bpy.data.objects[obj], f"sbregr_{kind}")
            out[kind] = (ours, reference, noise)
            continue
        flat = reference.reshape(-1, 4)
        if results is not None:
            values = np.asarray(results[kind], np.float64).reshape(len(pixels), -1)
            values = np.repeat(values, 3, axis=1) if values.shape[1] == 1 else values
            assert np.all(flat[pixels, 3] > 0.5), "ours baked texels that Cycles did not"
            out[kind] = (values, flat[pixels], noise)
            continue
        image = image_pixels(f"{obj}_{kind}").reshape(-1, 4)
        covered = flat[:, 3] > 0.5
        np.testing.assert_array_equal(image[:, 3] > 0, covered, err_msg=f"{obj}: coverage differs from Cycles'")
        out[kind] = (image[covered], flat[covered], noise)
    return out, seconds


@pytest.fixture(scope="module")
def comparisons():
    """Every target baked once: {(scene, object, attribute, kind): Comparison}."""
    found = {}
    by_scene = {}
    for key, how in TARGETS.items():
        by_scene.setdefault(key[0], []).append((key, how))
    for scene_name, targets in by_scene.items():
        _open(scene_name)
        for (_, obj, attribute), (footprint, n, subset) in targets:
            values, seconds = _bake_ours(scene_name, obj, attribute, footprint, n, subset)
            label = f"{scene_name}/{obj}" + (f" '{attribute}'" if attribute else "")
            if subset:
                label += f" (1/{subset * subset})"
            for kind, (ours, reference, noise) in values.items():
                comparison = _compare(label, kind, ours, reference, noise)
                comparison.seconds = seconds
                found[(scene_name, obj, attribute, kind)] = comparison
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    return found


CASES = [(*key, kind) for key in TARGETS for kind in kinds_of(key[0])]


def test_every_stored_reference_is_compared():
    stored = {(name, b["object"], b.get("attribute")) for name in references.SPECS
              for b in _record(name)["bakes"]}
    assert stored == set(TARGETS), "a stored reference has no regression test, or a test no reference"


@pytest.mark.parametrize("scene_name, obj, attribute, kind", CASES,
                         ids=[f"{s}-{o}{'-' + a if a else ''}-{k}" for s, o, a, k in CASES])
def test_ours_matches_the_cycles_reference(comparisons, report_figure, scene_name, obj, attribute, kind):
    comparison = comparisons[(scene_name, obj, attribute, kind)]
    report_figure(comparison.line())
    assert comparison.figure <= comparison.bound, comparison.line()


def test_live_cycles_bake_agrees_with_ours_and_the_stored_reference(comparisons, report_figure):
    """A fresh Cycles bake (two halves, so its noise is measured), our bake, the stored reference."""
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
    values, _ = _bake_ours(scene_name, obj, None, footprint, n, None)
    ours = values["ao"][0][:, 0]
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    rmse_live = float(np.sqrt(np.mean((ours - live[covered][:, 0]) ** 2)))
    live_vs_stored = float(np.sqrt(np.mean((live[covered][:, 0] - reference[covered][:, 0]) ** 2)))
    stored = comparisons[(scene_name, obj, None, "ao")]
    expected_live = math.hypot(live_noise, stored.excess)      # ours has no noise, only its excess
    expected_stored = math.hypot(live_noise, stored.noise)     # two independent Cycles bakes
    report_figure(f"live Cycles {scene_name}/{obj} AO {LIVE_SAMPLES} spp ({seconds:.1f} s): noise {live_noise:.5f}; "
                  f"ours vs live RMSE {rmse_live:.5f} (expected {expected_live:.5f}); live vs stored "
                  f"{live_vs_stored:.5f} (expected {expected_stored:.5f})")
    assert 0.0 < live_noise < AO_BOUND
    # Over 16k texels the RMSE of a noise field is known to about 1 %; 15 % leaves room for the
    # noise estimate's own spread and Sobol's correlations, and none for a real regression.
    assert rmse_live <= 1.15 * expected_live
    assert 0.85 * expected_stored <= live_vs_stored <= 1.15 * expected_stored
