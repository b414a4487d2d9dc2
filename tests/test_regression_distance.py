"""Regression against Cycles bakes of AO within a distance (blend_scenes/references/local_ao.*):
Suzanne on a ground plane with a pillar beside her and a backdrop 11.5 m away, Cycles' world AO
distance set to 0.25, 1 and 10 m.

Ours is baked the way a user would get it: the world's AO distance set to the reference's, and
the add-on's default "from the world" (so the plan must say it uses that distance), K = 128, the
reference's size, UV map and margin 0. Bounds as for the other references (tests/regression_support.py,
issue 30): the excess over the reference's noise and the bias, each against its documented figure
(docs/regression_figures.json); deliberate errors in the core's output (AO + 0.005, 10 % less
occlusion) must fail them, and so must an unbounded bake (what ignoring the distance would give).
Each comparison prints its figures into the summary.

Suzanne's 128^2 texels hold several of her 15.7k triangles each, so Cycles' footprint average
matters there (see test_regression_cycles.py): ours uses the same footprint (+-1/4 texel, 4 x 4
points) on Suzanne and one point per texel on the ground.
"""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon.blender import bake as engine  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from blend_scenes import cycles_bake, generate, references  # noqa: E402
from tests import regression_support as judge  # noqa: E402
from tests.addon_support import image_pixels  # noqa: E402

SCENE = "local_ao"
RESOLUTION = 128
THREADS = 2
HOW = {"Suzanne": ("CYCLES", 4), "Ground": ("TEXEL", 1)}  # texel footprint, samples per axis
CASES = [(obj, d) for obj in HOW for d in references.DISTANCES]

pytestmark = pytest.mark.skipif(not (references.REFERENCES / f"{SCENE}.json").is_file(),
                                reason="no stored references")


def _open():
    (path,) = generate.ensure_scenes([SCENE])
    cycles_bake.open_blend(path)
    import json

    stored = json.loads((references.REFERENCES / f"{SCENE}.json").read_text())["geometry_checksums"]
    now = generate.scene_checksums()
    assert stored == {name: now.get(name) for name in stored}, (
        f"{SCENE} differs from the geometry its references were baked from; rebake with "
        f"'python -m blend_scenes.references --only {SCENE}'")


def _settings(obj, entry, ao_distance=None):
    footprint, n = HOW[obj]
    width, height = entry["size"]
    return BakeSettings(outputs=("ao",), quality="CUSTOM", resolution=RESOLUTION, width=width, height=height,
                        uv_map=entry["uv_map"], margin=entry["margin"], samples_per_axis=n,
                        texel_footprint=footprint, antialiasing="EVERY_TEXEL", ao_distance=ao_distance,
                        threads=THREADS)


def key_of(obj, distance):
    """The target's name in docs/regression_figures.json (an unbounded bake is judged as the target)."""
    return f"{SCENE}/{obj} ao within {distance:g} m"


@pytest.fixture(scope="module")
def comparisons():
    """{(object, distance): {perturbation name or None: Comparison, "unbounded": Comparison}, "plan": the plan,
    "seconds": our bake's}, every case baked once (with its deliberate errors) and unbounded."""
    _open()
    found = {}
    for obj, distance in CASES:
        reference, entry = references.load_reference(SCENE, obj, "ao", distance=distance)
        flat = reference.reshape(-1, 4)
        covered = flat[:, 3] > 0.5
        bpy.context.scene.world.light_settings.distance = distance
        started = time.perf_counter()
        prepared = engine.prepare(bpy.context.scene, _settings(obj, entry), targets=[obj])
        results = prepared.compute_points()
        seconds = time.perf_counter() - started
        ours, _ = judge.write_perturbed(prepared, results, lambda obj=obj: image_pixels(f"{obj}_ao").reshape(-1, 4))
        np.testing.assert_array_equal(ours[None][:, 3] > 0, covered, err_msg=f"{obj}: coverage differs from Cycles'")
        engine.bake(bpy.context.scene, _settings(obj, entry, ao_distance=math.inf), targets=[obj])
        ours["unbounded"] = image_pixels(f"{obj}_ao").reshape(-1, 4)
        case = {name: judge.compare(key_of(obj, distance), "ao", values[covered], flat[covered], entry["noise"]["rmse"])
                for name, values in ours.items()}
        case[None].seconds = seconds
        judge.record(case[None])
        found[(obj, distance)] = {**case, "plan": prepared.plan}
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    return found


def test_every_distance_reference_is_compared():
    import json

    record = json.loads((references.REFERENCES / f"{SCENE}.json").read_text())
    assert {(b["object"], b["distance_case"]) for b in record["bakes"]} == set(CASES)


IDS = [f"{o}-{d:g}m" for o, d in CASES]


@pytest.mark.parametrize("obj, distance", CASES, ids=IDS)
def test_ao_within_the_worlds_distance_matches_cycles(comparisons, report_figure, obj, distance):
    case = comparisons[(obj, distance)]
    c, plan = case[None], case["plan"]
    report_figure(f"{judge.line(c)} (the world's distance); an unbounded bake would have RMSE "
                  f"{case['unbounded'].rmse:.4f}")
    assert plan.ao_distance == distance and "World > Ambient Occlusion" in plan.ao_distance_source
    assert any(line.startswith(f"AO distance: {distance:g} m") for line in plan.lines())
    assert not any("AO distance" in w for w in plan.warnings)  # it matches Cycles: nothing to warn of
    assert not judge.excess_failure(c), judge.excess_failure(c)


@pytest.mark.parametrize("obj, distance", CASES, ids=IDS)
def test_mean_of_ao_within_the_distance_matches_cycles(comparisons, obj, distance):
    c = comparisons[(obj, distance)][None]
    assert not judge.bias_failure(c), judge.bias_failure(c)


@pytest.mark.parametrize("obj, distance", CASES, ids=IDS)
def test_deliberate_errors_and_an_unbounded_bake_are_rejected(comparisons, obj, distance):
    """Each deliberate error in the core's output, and the bake that ignores the distance, fail a check."""
    case = comparisons[(obj, distance)]
    for perturbation in judge.PERTURBATIONS:
        if perturbation.name in case:
            judge.record_rejections(perturbation, [case[perturbation.name]])
            assert judge.rejections(case[perturbation.name]), f"'{perturbation.name}' passes {case[None].key}"
    unbounded = case["unbounded"]
    assert "excess" in judge.rejections(unbounded) and "bias" in judge.rejections(unbounded), judge.line(unbounded)
