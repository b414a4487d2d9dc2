"""addon/quality_presets.json as the add-on reads it: written by the accuracy benchmark
(``python3 build.py bench accuracy --write-presets``), in the format addon/planning.py documents."""
from __future__ import annotations

from pathlib import Path

from addon import planning

ROOT = Path(__file__).resolve().parent.parent
KEYS = ("label", "resolution", "seconds_per_point_thread", "seconds_per_point_thread_environment", "ao_rmse",
        "irradiance_relative_rmse")


def test_presets_file_has_what_the_plan_reads():
    planning.load_presets.cache_clear()
    data = planning.load_presets()
    assert data["format"] == 1 and data["default"] in data["presets"]
    measured = data["measured"]
    assert (ROOT / measured["script"].split()[0]).is_file(), measured["script"]
    assert measured["triangles"] > 0 and measured["shade_points"] > 0 and measured["threads"] >= 1
    for key in measured.get("inherited", {}).get("keys", []):
        assert key in data, f"{key} is said to be kept from an earlier run but is missing"
    for name in planning.preset_names():
        preset = planning.preset(name)
        assert all(key in preset for key in KEYS), name
        assert preset["seconds_per_point_thread"] > 0 and preset["seconds_per_point_thread_environment"] > 0


def test_higher_presets_cost_more_and_promise_no_more_error():
    presets = sorted((planning.preset(n) for n in planning.preset_names()), key=lambda p: p["resolution"])
    for lower, higher in zip(presets, presets[1:], strict=False):
        assert higher["resolution"] > lower["resolution"]
        for key in ("ao_rmse", "irradiance_relative_rmse"):
            assert higher[key] <= lower[key], (key, lower["label"], higher["label"])
            assert higher.get(f"{key}_measured", higher[key]) <= higher[key]  # stated >= measured
    # What the panel shows for each preset comes from these figures.
    for p in presets:
        text = planning.expected_error(("ao", "irradiance"), p["resolution"], textured=True)
        assert f"{p['ao_rmse']:.1e}" in text
