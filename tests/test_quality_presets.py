"""addon/quality_presets.json as the add-on reads it, and its figures against their sources.

A preset states two errors, labelled apart (tools/calibrate_presets.py says why): the
discretisation error against our own K = 1024, written by the accuracy benchmark
(``python3 build.py bench accuracy --write-presets``) from the standard scene, and the distance from
converged Cycles on the regression scenes, taken from the benchmark's cases (docs/accuracy.json).
Here each is related to its source: the discretisation error is measured again on the standard
scene, the distances from Cycles are recomputed from docs/accuracy.json, and those cases, at the
regression tests' K, agree with what the regression tests document (docs/regression_figures.json).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from addon import planning

ROOT = Path(__file__).resolve().parent.parent
ACCURACY = json.loads((ROOT / "docs" / "accuracy.json").read_text())
KEYS = ("label", "resolution", "seconds_per_point_thread", "seconds_per_point_thread_environment", "ao_rmse",
        "irradiance_relative_rmse", "cycles_ao_rmse_median", "cycles_ao_rmse_max",
        "cycles_irradiance_relative_rmse_median", "cycles_irradiance_relative_rmse_max", "cycles_cases")
ERRORS = ("ao_rmse", "irradiance_relative_rmse")


def presets() -> list[dict]:
    planning.load_presets.cache_clear()
    return sorted((planning.preset(n) for n in planning.preset_names()), key=lambda p: p["resolution"])


def test_presets_file_has_what_the_plan_reads():
    planning.load_presets.cache_clear()
    data = planning.load_presets()
    assert data["format"] == 1 and data["default"] in data["presets"]
    measured = data["measured"]
    assert (ROOT / measured["script"].split()[0]).is_file(), measured["script"]
    assert measured["triangles"] > 0 and measured["shade_points"] > 0 and measured["threads"] >= 1
    assert (ROOT / measured["cycles"]["source"]).is_file() and (ROOT / measured["cycles"]["script"]).is_file()
    for key in measured.get("inherited", {}).get("keys", []):
        assert key in data, f"{key} is said to be kept from an earlier run but is missing"
    for name in planning.preset_names():
        preset = planning.preset(name)
        assert all(key in preset for key in KEYS), name
        assert preset["seconds_per_point_thread"] > 0 and preset["seconds_per_point_thread_environment"] > 0


def test_a_preset_states_the_largest_discretisation_error_at_it_or_above():
    """The stated figure is the rule applied to the measured ones (the irradiance error under the
    standard scene's small sun is not monotone in K at the lowest presets)."""
    ordered = presets()
    for lower, higher in zip(ordered, ordered[1:], strict=False):
        assert higher["resolution"] > lower["resolution"]
    for i, p in enumerate(ordered):
        for key in ERRORS:
            assert p[key] == max(q[f"{key}_measured"] for q in ordered[i:]), (p["label"], key)


def test_the_discretisation_figures_are_the_benchmarks():
    """The measured figures are those of the benchmark run that docs/accuracy.json records."""
    source = ACCURACY["presets"]
    assert source["reference_k"] == planning.load_presets()["measured"]["reference_resolution"] == 1024
    for p in presets():
        name = next(n for n in planning.preset_names() if planning.preset(n) is p)
        for key in ERRORS:
            assert p[f"{key}_measured"] == source["presets"][name][f"{key}_measured"], (name, key)


@pytest.mark.slow
def test_the_discretisation_error_is_measured_again():
    """The standard scene's texels baked now at every preset's K and at K = 1024 (two threads:
    results do not depend on the count): the same errors as the preset states it measured."""
    pytest.importorskip("bpy")
    from addon.core import Scene
    from tests.benchmarks.accuracy import rmse, standard_preparation

    ao_points, env_points = standard_preparation()
    points, normals = ao_points.positions, ao_points.normals
    found = {}
    with Scene(ao_points.vertices, ao_points.triangles) as scene:
        def bake(k):
            return (scene.integrate(points, normals, ("ao",), resolution=k, threads=2)["ao"],
                    scene.integrate(points, normals, ("irradiance",), resolution=k, threads=2,
                                    environment=env_points.environment)["irradiance"])
        ao_ref, irradiance_ref = bake(1024)
        for p in presets():
            ao, irradiance = bake(p["resolution"])
            found[p["label"]] = (rmse(ao, ao_ref), rmse(irradiance, irradiance_ref) / float(irradiance_ref.mean()))
    for p in presets():
        # The core is deterministic; 2 % leaves room for a change of rounding, none for a change of method.
        assert found[p["label"]] == pytest.approx((p["ao_rmse_measured"], p["irradiance_relative_rmse_measured"]),
                                                  rel=0.02), p["label"]


def _case_label(case: dict) -> str:
    within = f" within {case['distance']:g} m" if case.get("distance") is not None else ""
    return f"{case['scene']}/{case['target']} {'AO' if case['kind'] == 'ao' else 'irradiance'}{within}"


def test_the_distances_from_cycles_are_the_accuracy_cases():
    """Recomputed from docs/accuracy.json: each case's noise-corrected RMSE of ours (one point per
    texel) at the preset's K, their median and largest, per kind."""
    for p in presets():
        for kind, key in (("ao", "ao_rmse"), ("irradiance", "irradiance_relative_rmse")):
            values = {_case_label(c["case"]): next(r["corrected"] for r in c["runs"]
                                                   if r["method"] == "ours" and r["setting"] == p["resolution"])
                      for c in ACCURACY["cases"] if c["case"]["kind"] == kind}
            assert values and p["cycles_cases"][key] == values, (p["label"], key)
            assert p[f"cycles_{key}_median"] == pytest.approx(float(np.median(list(values.values()))))
            assert p[f"cycles_{key}_max"] == max(values.values())


#: The accuracy cases that are regression targets baked the same way at K = 128: (the run of the
#: benchmark, the target in docs/regression_figures.json). Where the regression test uses Cycles'
#: texel footprint so does the benchmark's "ours_footprint" run.
SAME_BAKE = {
    "sphere_plane/Ground AO": ("ours", "sphere_plane/Ground ao"),
    "suzanne_sunset/Suzanne AO": ("ours_footprint", "suzanne_sunset/Suzanne ao"),
    "suzanne_sunset/Suzanne irradiance": ("ours_footprint", "suzanne_sunset/Suzanne irradiance"),
    "room_window/Room AO": ("ours", "room_window/Room ao"),
    "room_window/Room irradiance": ("ours", "room_window/Room irradiance"),
    "instanced_cluster/Ground AO": ("ours", "instanced_cluster/Ground ao"),
    "cad_part/Part AO": ("ours", "cad_part/Part ao"),
    "local_ao/Suzanne AO within 1 m": ("ours_footprint", "local_ao/Suzanne ao within 1 m"),
    "lamp_area/Ground irradiance": ("ours_footprint", "lamp_area/Ground irradiance"),
    "lamp_point/Ground irradiance": ("ours_footprint", "lamp_point/Ground irradiance"),
    "bump_suzanne/Suzanne AO": ("ours_footprint", "bump_suzanne/Suzanne ao"),
    "bump_suzanne/Suzanne irradiance": ("ours_footprint", "bump_suzanne/Suzanne irradiance"),
    "foliage/Ground AO": ("ours", "foliage/Ground ao"),
}


def test_the_accuracy_cases_agree_with_the_regression_tests_figures():
    """The benchmark's distance from Cycles at K = 128 (the Very High preset's source) and the
    regression tests' documented excess (their runs, tests/regression_support.py) are two
    measurements of one thing: they agree within the reference's resolution."""
    from tests import regression_support

    documented = regression_support.documented()
    assert {_case_label(c["case"]) for c in ACCURACY["cases"]} == set(SAME_BAKE)
    for case in ACCURACY["cases"]:
        method, key = SAME_BAKE[_case_label(case["case"])]
        benchmark = next(r["corrected"] for r in case["runs"] if r["method"] == method and r["setting"] == 128)
        figures = documented[key]
        assert abs(benchmark - figures["excess"]) <= max(0.05 * figures["excess"], figures["resolution"]), \
            (key, benchmark, figures["excess"], figures["resolution"])


def test_the_plan_states_both_errors_labelled():
    for p in presets():
        text = planning.expected_error(("ao", "irradiance"), p["resolution"], textured=True)
        assert f"discretisation (against K = 1024): AO RMSE ~{p['ao_rmse']:.1e}" in text
        assert f"irradiance ~{100 * p['irradiance_relative_rmse']:.2g} %" in text
        assert (f"against converged Cycles on the test scenes: AO RMSE {p['cycles_ao_rmse_median']:.1e} median, "
                f"{p['cycles_ao_rmse_max']:.1e} worst") in text
        assert (f"irradiance {100 * p['cycles_irradiance_relative_rmse_median']:.2g} % median, "
                f"{100 * p['cycles_irradiance_relative_rmse_max']:.2g} % worst") in text
