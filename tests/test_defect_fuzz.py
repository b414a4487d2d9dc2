"""Seeded fuzzing at the add-on boundary on every test run (issue 23): ``CI_SEEDS`` seeds of
tests/defect_fuzz.py, each a real mesh (``../shared/models``) or the demo scene with one to three
random defects, baked by the add-on (the API, and the CLI's code path every fourth seed) and by
Cycles, and held to the invariants listed there.  ``python3 build.py fuzz`` runs many more."""
from __future__ import annotations

import pytest

pytest.importorskip("bpy")

from tests import defect_fuzz  # noqa: E402

CI_SEEDS = 24


@pytest.fixture(scope="module")
def bases(tmp_path_factory):
    if not defect_fuzz.available_scenes():
        pytest.skip(f"no fuzz scene: {defect_fuzz.MODELS} and {defect_fuzz.DEMO} are both missing")
    folder = tmp_path_factory.mktemp("fuzz")
    return folder, defect_fuzz.prepare_bases(folder)


@pytest.mark.parametrize("seed", range(CI_SEEDS))
def test_fuzzed_scene_keeps_the_invariants(bases, report_figure, seed):
    folder, scenes = bases
    outcome = defect_fuzz.run_seed(seed, scenes, folder)
    report_figure(f"fuzz/{outcome.line()}")
    assert not outcome.problems, outcome.line()
