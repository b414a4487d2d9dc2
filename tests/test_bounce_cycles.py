"""Bounced light (issue 26) against Cycles: the references themselves, and ours against them.

The references (blend_scenes/bounce_references.py) are Cycles' Diffuse bakes with Direct +
Indirect light (colour off) of the ``bounce_*`` scenes of blend_scenes/generate.py, 64 x 64 texels,
each the mean of two half-sample bakes whose difference measures its noise, and the same scenes'
direct-light bakes.

Two groups of tests:

- **The references** (run always): complete and baked from the scenes as they are generated
  now; bounced light adds to the direct light everywhere and is all there is where the direct
  light is 0; the room's floor comes near the figures issue 26 measured; one bounce lies between
  none and four; the colour room, mirror-symmetric in x with its red and green walls swapped,
  gives red on one side what it gives green on the other, within the references' noise.
- **Ours** (need the bounced-light engine: ``BakeSettings.bounces``; without it they skip with
  the reason "bounced light engine not merged"): each target baked through the add-on's engine
  with ``bounces=None`` (the scene's Cycles diffuse bounce limit) is within 3 % relative RMSE of
  the reference, beyond the reference's own noise (``sqrt(RMSE^2 - noise^2) / mean``, as
  tests/regression_support.py judges the direct references); the high-frequency part of the
  error (the error minus its 5 x 5 box blur, RMS over the covered texels) is at most 0.5 % of the
  reference's mean beyond the same part of the reference's noise; ``bounces=1`` matches Cycles
  with one diffuse bounce; ``bounces=0`` matches the direct references within 0.5 % (the direct
  regression targets reach at most 0.35 % on flat-shaded scenes: docs/regression_figures.json);
  and a bake is deterministic (the same bits twice, and on 1 and 2 threads: on the overhang's
  model, the smallest target).

Ours is baked as tests/test_regression_cycles.py bakes the lamp scenes: K = 128, Cycles' texel
footprint with 4 x 4 points per texel (as lamp_spot's hard edges; the room's 2-degree sun through
the window frame casts edges sharper than a texel: 2 x 2 points leave 0.53 % there, 4 x 4 0.29 %;
the overhang's flat-shaded model's direct light, 0.74 % of the bounced mean in the high-frequency
part at 2 x 2, 0.20 % at 4 x 4), margin 0.  The bounce gather's rays per texel are those of 2 x 2
points either way (``bounce_rays.rays_per_point``: 4 x 4 points of 128 rays each).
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
from blend_scenes import bounce_references as bounce  # noqa: E402
from blend_scenes import cycles_bake, generate, references  # noqa: E402
from tests import regression_support as judge  # noqa: E402
from tests.addon_support import image_pixels  # noqa: E402

RESOLUTION = 128
THREADS = 2
FOOTPRINT = 4               # points per texel along each axis, in Cycles' footprint: the room's sun
DIRECT_FOOTPRINT = 4        # edges are steps within a texel; the gather's rays are 2 x 2 points'
RELATIVE_RMSE = 0.03        # excess over the reference's noise, relative to its mean (issue 26)
HIGH_FREQUENCY = 0.005      # the error's high-frequency part beyond the reference's, relative to its mean
DIRECT_EXCESS = 0.005       # bounces=0 against the direct references

ENGINE = "bounces" in {field.name for field in dataclasses.fields(BakeSettings)}
needs_engine = pytest.mark.skipif(not ENGINE, reason="bounced light engine not merged: BakeSettings has no "
                                                     "'bounces' field (issue 26)")

TARGETS = [(scene, obj) for scene, objects in bounce.SPECS.items() for obj, _ in objects]
TARGET_IDS = [f"{scene}-{obj}" for scene, obj in TARGETS]
ONE_BOUNCE = [(scene, obj) for scene, objects in bounce.SPECS.items() for obj, kinds in objects
              if "one_bounce" in kinds]


def _record(scene: str) -> dict:
    return json.loads((references.REFERENCES / f"{scene}.json").read_text())


def _covered(pixels: np.ndarray) -> np.ndarray:
    return pixels[..., 3] > 0.5


# --------------------------------------------------------------------------- the references


def test_references_are_complete_and_baked_from_the_scenes_as_generated(tmp_path):
    total = 0
    paths = generate.generate(list(bounce.SPECS), tmp_path)
    for path in paths:
        record = _record(path.stem)
        cycles_bake.open_blend(path)
        assert record["geometry_checksums"] == generate.scene_checksums(), (
            f"{path.stem}: the scene generator changed since its references were baked; rebake with "
            f"python -m blend_scenes.bounce_references --only {path.stem}")
        assert record["cycles"]["diffuse_bounces"] == bpy.context.scene.cycles.diffuse_bounces == 4
        expected = {(obj, kind) for obj, kinds in bounce.SPECS[path.stem] for kind in kinds}
        assert {(b["object"], b["kind"]) for b in record["bakes"]} == expected
        for entry in record["bakes"]:
            file = references.REFERENCES / entry["file"]
            total += file.stat().st_size
            assert entry["samples"] >= (4096 if entry["kind"] == "bounced" else 1024)
            assert entry["size"] == [bounce.SIZE, bounce.SIZE] and entry["margin"] == 0
            # Each reference resolves a 3 % error: its own noise is well below that.
            assert entry["noise"]["rmse"] < 0.012 * entry["mean"], (path.stem, entry["object"], entry["kind"])
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    assert total < 2**20, f"bounce references take {total / 2**20:.2f} MB"


@pytest.mark.parametrize("scene, obj", TARGETS, ids=TARGET_IDS)
def test_bounced_light_adds_to_the_direct_light(report_figure, scene, obj):
    full, full_entry = bounce.load(scene, obj, "bounced")
    direct, direct_entry = bounce.load(scene, obj, "direct")
    covered = _covered(full)
    np.testing.assert_array_equal(covered, _covered(direct))
    f, d = full[covered][:, :3].astype(np.float64), direct[covered][:, :3].astype(np.float64)
    sigma = math.hypot(full_entry["noise"]["rmse"], direct_entry["noise"]["rmse"])
    indirect = f - d
    share = indirect.mean() / f.mean()
    dark = d.mean(axis=1) < 1e-3 * d.mean()
    report_figure(f"bounce reference {scene}/{obj}: direct mean {d.mean():.5f}, direct + indirect {f.mean():.5f} "
                  f"(noise {100 * full_entry['noise']['rmse'] / f.mean():.2f} %, high-frequency "
                  f"{100 * full_entry['noise_high_frequency'] / f.mean():.2f} %), indirect {100 * share:.1f} % of "
                  f"the light; {int(dark.sum())} texels without direct light")
    # The mean of the indirect light is positive by many standard errors of the two means.
    assert indirect.mean() > 10 * sigma / math.sqrt(indirect.size)
    # Texel by texel it is never negative beyond the noise (4 sigma of the per-texel difference).
    below = np.mean(indirect < -4 * sigma)
    assert below < 1e-3, f"{100 * below:.2f} % of the texels lose light with the bounces"
    # Where no direct light arrives in the room (the floor along the window's wall, which the window
    # does not see), bounced light is all there is. (Elsewhere such texels are the overhang's ground
    # inside the model, which blend_scenes/generate.py's _rest_on leaves sunk to its equator, not
    # 1 cm above the ground as its docstring says: shut in, and as dark with the bounces.)
    if scene == "bounce_room":
        assert dark.sum() > 50
        assert np.all(f[dark].mean(axis=1) > 0.0)
        assert f[dark].mean() > 0.05 * f.mean()


def _room_figures():
    full, _ = bounce.load("bounce_room", "Floor", "bounced")
    direct, _ = bounce.load("bounce_room", "Floor", "direct")
    covered = _covered(full)
    f, d = full[covered][:, :3].astype(np.float64), direct[covered][:, :3].astype(np.float64)
    shadowed = d.mean(axis=1) < d.mean()   # out of the sun's patch
    return {"direct": d.mean(), "bounced": f.mean(), "indirect_share": 1.0 - d.mean() / f.mean(),
            "shadowed_indirect_share": 1.0 - d[shadowed].mean() / f[shadowed].mean(),
            "relative_rmse_of_direct": float(np.sqrt(np.mean((f - d) ** 2)) / f.mean())}


def test_the_room_comes_near_the_issues_figures(report_figure):
    """bounce_room was built (its sun's height and strength) to reproduce issue 26's floor: direct
    0.0149, direct + indirect 0.0441, 66 % indirect, 87 % in the shadowed part."""
    ours = _room_figures()
    report_figure("bounce_room/Floor against issue 26: " + ", ".join(
        f"{key} {value:.4f} (issue {bounce.ISSUE_ROOM[key]:.4f})" if key in bounce.ISSUE_ROOM else f"{key} {value:.3f}"
        for key, value in ours.items()))
    assert ours["direct"] == pytest.approx(bounce.ISSUE_ROOM["direct"], rel=0.03)
    assert ours["bounced"] == pytest.approx(bounce.ISSUE_ROOM["bounced"], rel=0.03)
    assert ours["indirect_share"] == pytest.approx(bounce.ISSUE_ROOM["indirect_share"], abs=0.02)
    assert ours["shadowed_indirect_share"] == pytest.approx(bounce.ISSUE_ROOM["shadowed_indirect_share"], abs=0.03)


@pytest.mark.parametrize("scene, obj", ONE_BOUNCE)
def test_one_bounce_lies_between_none_and_the_scenes_limit(scene, obj):
    levels = {kind: bounce.load(scene, obj, kind) for kind in ("direct", "one_bounce", "bounced")}
    means = {kind: pixels[_covered(pixels)][:, :3].mean() for kind, (pixels, _) in levels.items()}
    # By 10 standard errors of the means (texel noise / sqrt(texels)).
    error = {kind: entry["noise"]["rmse"] / math.sqrt(entry["covered_texels"]) for kind, (_, entry) in levels.items()}
    assert means["direct"] + 10 * error["one_bounce"] < means["one_bounce"]
    assert means["one_bounce"] + 10 * error["bounced"] < means["bounced"]


def test_colour_room_bleeds_colour_mirror_symmetrically(report_figure):
    """bounce_colour is symmetric under x -> -x but for its red (-x) and green (+x) walls, which that
    mirror swaps; the Floor's UVs run along x (u = (x + 2) / 4), so the red channel mirrored
    (columns reversed) equals the green one within the two channels' noise, and the direct light
    (a white lamp, colour off) is grey and symmetric."""
    full, entry = bounce.load("bounce_colour", "Floor", "bounced")
    direct, direct_entry = bounce.load("bounce_colour", "Floor", "direct")
    assert _covered(full).all()
    red, green, blue = (full[..., c].astype(np.float64) for c in range(3))
    sigma_red, sigma_green, _ = entry["noise"]["rmse_rgb"]
    expected = math.hypot(sigma_red, sigma_green)
    mirrored = float(np.sqrt(np.mean((red[:, ::-1] - green) ** 2)))
    unmirrored = float(np.sqrt(np.mean((red - green) ** 2)))
    half = red.shape[1] // 2
    report_figure(f"bounce_colour/Floor: red mirrored vs green RMSE {mirrored:.5f} (noise {expected:.5f}), "
                  f"unmirrored {unmirrored:.5f}; means R G B {red.mean():.4f} {green.mean():.4f} {blue.mean():.4f}")
    assert mirrored < 1.25 * expected
    assert unmirrored > 5 * expected, "no colour bleeding to see"
    # Red near the red wall, green near the green one, both above the blue that only white walls give.
    assert red[:, :half].mean() > green[:, :half].mean() and green[:, half:].mean() > red[:, half:].mean()
    assert blue.mean() < min(red.mean(), green.mean())
    np.testing.assert_array_equal(direct[..., 0], direct[..., 1])
    np.testing.assert_array_equal(direct[..., 0], direct[..., 2])
    # The direct light is symmetric in x and y to 0.01 % (twice its 1024-spp noise, which the
    # mirror does not pair independently); a lamp or UV map off by 1 cm shows as ~1 %.
    d = direct[..., 0].astype(np.float64)
    for flipped in (d[:, ::-1], d[::-1, :]):
        assert np.sqrt(np.mean((flipped - d) ** 2)) < 1e-3 * d.mean()


def test_high_frequency_part_of_a_box_blurred_field_is_zero_and_of_noise_is_most_of_it():
    """The helper the tests judge noise with: an affine field has no high-frequency part away from
    the edges (the blur of an affine function is itself), white noise keeps sqrt(1 - 1/25) of its RMS."""
    y, x = np.mgrid[0:64, 0:64].astype(np.float64)
    mask = np.zeros((64, 64), bool)
    mask[2:-2, 2:-2] = True
    affine = (0.3 + 0.01 * x + 0.02 * y)[..., None]
    inner = np.zeros_like(mask)
    inner[4:-4, 4:-4] = True
    detail = affine - bounce.box_blur(affine, mask)
    assert np.abs(detail[inner]).max() < 1e-12
    noise = np.random.default_rng(5).normal(0.0, 1.0, (64, 64, 3))
    full = np.ones((64, 64), bool)
    assert bounce.high_frequency(noise, full) == pytest.approx(math.sqrt(1 - 1 / 25), rel=0.05)


# --------------------------------------------------------------------------- ours


def _open(scene: str) -> None:
    (path,) = generate.ensure_scenes([scene])
    cycles_bake.open_blend(path)
    drift = sorted(name for name, value in _record(scene)["geometry_checksums"].items()
                   if generate.scene_checksums().get(name) != value)
    assert not drift, f"{scene}: {drift} differ from the references' geometry; rebake or regenerate"


_BAKES: dict = {}


def ours(scene: str, obj: str, bounces, threads: int = THREADS, again: bool = False,
         footprint: int | None = None) -> tuple[np.ndarray, float]:
    """Our irradiance image of the target ((H, W, 4), row 0 at the bottom) with that bounce setting,
    and its seconds; cached per setting (``again``: a fresh bake, not cached). ``footprint``: points
    per texel along each axis (None: DIRECT_FOOTPRINT with bounces=0, else FOOTPRINT)."""
    footprint = footprint or (DIRECT_FOOTPRINT if bounces == 0 else FOOTPRINT)
    key = (scene, obj, bounces, threads, footprint)
    if key in _BAKES and not again:
        return _BAKES[key]
    _open(scene)
    settings = BakeSettings(outputs=("irradiance",), quality="CUSTOM", resolution=RESOLUTION, width=bounce.SIZE,
                            height=bounce.SIZE, uv_map="UVMap", margin=0, samples_per_axis=footprint,
                            texel_footprint="CYCLES", antialiasing="EVERY_TEXEL", threads=threads,
                            bounces=bounces)
    started = time.perf_counter()
    engine.bake(bpy.context.scene, settings, targets=[obj])
    seconds = time.perf_counter() - started
    pixels = image_pixels(f"{obj}_irradiance").copy()
    if not again:
        _BAKES[key] = (pixels, seconds)
    return pixels, seconds


def _judge(scene: str, obj: str, kind: str, bounces) -> tuple[judge.Comparison, float, float]:
    """Ours against the reference of ``kind``: the comparison, and the error's high-frequency part
    beyond the reference's, relative to its mean, and the raw one."""
    reference, entry = bounce.load(scene, obj, kind)
    pixels, seconds = ours(scene, obj, bounces)
    covered = _covered(reference)
    np.testing.assert_array_equal(pixels[..., 3] > 0, covered, err_msg=f"{scene}/{obj}: coverage differs from Cycles'")
    comparison = judge.compare(f"{scene}/{obj} {kind}", "irradiance", pixels[covered][:, :3],
                               reference[covered][:, :3], entry["noise"]["rmse"])
    comparison.seconds = seconds
    error = pixels[..., :3].astype(np.float64) - reference[..., :3]
    raw = bounce.high_frequency(error, covered)
    beyond = math.sqrt(max(raw ** 2 - entry["noise_high_frequency"] ** 2, 0.0))
    return comparison, beyond / comparison.mean, raw / comparison.mean


def _indirect_high_frequency(scene: str, obj: str) -> float:
    """Diagnostic: the high-frequency part of the error of the indirect light alone, (ours with
    bounces minus ours without, at the same footprint) minus (Cycles' Direct + Indirect minus its
    Direct), beyond both references' high-frequency noise, relative to the bounced reference's mean:
    what is left when the direct part's texel-footprint differences at shadow edges are taken out."""
    full, full_entry = bounce.load(scene, obj, "bounced")
    direct, direct_entry = bounce.load(scene, obj, "direct")
    covered = _covered(full)
    with_bounces, _ = ours(scene, obj, None)
    without, _ = ours(scene, obj, 0, footprint=FOOTPRINT)
    error = (with_bounces[..., :3].astype(np.float64) - without[..., :3]) - (full[..., :3].astype(np.float64)
                                                                              - direct[..., :3])
    raw = bounce.high_frequency(error, covered)
    noise = math.hypot(full_entry["noise_high_frequency"], direct_entry["noise_high_frequency"])
    return math.sqrt(max(raw ** 2 - noise ** 2, 0.0)) / full_entry["mean"]


@needs_engine
@pytest.mark.parametrize("scene, obj", TARGETS, ids=TARGET_IDS)
def test_bounced_light_matches_cycles(report_figure, scene, obj):
    comparison, high, raw = _judge(scene, obj, "bounced", None)
    report_figure(f"bounced light {scene}/{obj}: relative excess {100 * comparison.excess:.2f} % (<= "
                  f"{100 * RELATIVE_RMSE:g} %; RMSE {comparison.rmse:.5f}, reference noise {comparison.noise:.5f}, "
                  f"mean {comparison.mean:.5f}, bias {100 * comparison.relative_bias:+.2f} %); high-frequency part "
                  f"{100 * high:.3f} % beyond the reference's (<= {100 * HIGH_FREQUENCY:g} %; raw {100 * raw:.3f} %; "
                  f"of the indirect part alone {100 * _indirect_high_frequency(scene, obj):.3f} %); "
                  f"ours {comparison.seconds:.1f} s")
    assert comparison.excess <= RELATIVE_RMSE, judge.line(comparison)
    assert high <= HIGH_FREQUENCY


@needs_engine
@pytest.mark.parametrize("scene, obj", ONE_BOUNCE)
def test_one_bounce_matches_cycles_with_one_diffuse_bounce(report_figure, scene, obj):
    comparison, high, _ = _judge(scene, obj, "one_bounce", 1)
    report_figure(f"one bounce {scene}/{obj}: relative excess {100 * comparison.excess:.2f} %, bias "
                  f"{100 * comparison.relative_bias:+.2f} %, high-frequency {100 * high:.3f} %")
    assert comparison.excess <= RELATIVE_RMSE, judge.line(comparison)


@needs_engine
@pytest.mark.parametrize("scene, obj", TARGETS, ids=TARGET_IDS)
def test_without_bounces_the_direct_part_stays_exact(report_figure, scene, obj):
    comparison, _, _ = _judge(scene, obj, "direct", 0)
    report_figure(f"bounces=0 {scene}/{obj} against the direct reference: relative excess "
                  f"{100 * comparison.excess:.3f} % (<= {100 * DIRECT_EXCESS:g} % + 3 x resolution "
                  f"{100 * comparison.resolution:.3f} %), bias {100 * comparison.relative_bias:+.3f} %")
    assert comparison.excess <= DIRECT_EXCESS + judge.EXCESS_FLOOR * comparison.resolution, judge.line(comparison)


@needs_engine
def test_bounced_bake_is_deterministic_and_independent_of_threads():
    # The model under the overhang: the smallest target (its first bake is the accuracy test's).
    scene, obj = "bounce_overhang", "Model"
    first, _ = ours(scene, obj, None)
    again, _ = ours(scene, obj, None, again=True)
    one_thread, _ = ours(scene, obj, None, threads=1)
    assert np.array_equal(first, again), "two bakes of the same scene differ"
    assert np.array_equal(first, one_thread), "1 and 2 threads differ"
