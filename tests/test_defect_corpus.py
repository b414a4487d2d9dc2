"""The defect corpus (issue 23): each scene of tests/defect_scenes.py baked through the command line
(``addon.batch.main``, the CLI's code path in this process) and through the Python API
(``addon.blender.bake.bake``), and checked against a live Cycles bake of the same file (two
independent halves, so that its noise is measured) or against a closed form, never against our own
earlier output.

For each case: the CLI and the API write the same values; where Cycles bakes, ours is finite and
within AO RMSE ``EXCESS_BOUND`` of Cycles over Cycles' own noise, on every texel or corner both
bake, and bakes every texel Cycles bakes except those the case allows (triangles the bake leaves out
and reports, or texels whose rays miss in Cycles); the plan holds the lines the case names; a case
that cannot be baked fails with one line naming the object and the defect, never "unexpected".
"""
from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon import batch, exr  # noqa: E402
from addon.blender import bake as engine  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from tests import defect_fuzz, defect_scenes  # noqa: E402
from tests.addon_support import attribute_values, ensure_registered  # noqa: E402

SIZE = 32
RESOLUTION = 64
CYCLES_SAMPLES = 256          # in two halves of different seeds
VERTEX_SAMPLES = 1024
EXCESS_BOUND = 0.01
CASES = {case.name: case for case in defect_scenes.CASES}


def _cli_arguments(case, blend: Path, out: Path) -> list[str]:
    args = [str(blend), "--objects", case.target, "--outputs", "ao", "--resolution", str(RESOLUTION),
            "--ao-distance", "inf", "--threads", "2", "--out", str(out)]
    if case.kind == "IMAGE":
        args += ["--size", str(SIZE), "--margin", "0", "--texel-samples", "2", "--texel-footprint", "cycles"]
    else:
        args += ["--target", "vertex"]
    if case.selected_to_active:
        args += ["--selected-to-active", "--source", ",".join(case.selected_to_active["sources"]),
                 "--extrusion", str(case.selected_to_active["extrusion"])]
    return args


def _settings(case) -> BakeSettings:
    common = dict(outputs=("ao",), quality="CUSTOM", resolution=RESOLUTION, ao_distance=math.inf, threads=2)
    if case.selected_to_active:
        common.update(use_selected_to_active=True, cage_extrusion=case.selected_to_active["extrusion"])
    if case.kind == "IMAGE":
        return BakeSettings(width=SIZE, height=SIZE, margin=0, samples_per_axis=2, texel_footprint="CYCLES",
                            write_exr=False, **common)
    return BakeSettings(target="ATTRIBUTE", **common)


def _open(blend: Path) -> None:
    bpy.ops.wm.open_mainfile(filepath=str(blend), load_ui=False)


def _cli(case, blend: Path, out: Path):
    """(exit status, stderr, report.json or None, the values written: (H, W, 4) or (V,))."""
    stderr = io.StringIO()
    status = batch.main(_cli_arguments(case, blend, out), stdout=io.StringIO(), stderr=stderr)
    if status != 0:
        return status, stderr.getvalue(), None, None
    report = json.loads((out / "report.json").read_text())
    if case.kind == "IMAGE":
        pixels, _ = exr.read_exr(out / f"{case.target}.ao.exr")   # bottom-up, channels (AO, A)
        pixels = np.asarray(pixels, np.float32)
        return status, stderr.getvalue(), report, np.stack([pixels[..., 0], pixels[..., -1]], axis=-1)
    _open(out / f"{blend.stem}.baked.blend")
    return status, stderr.getvalue(), report, attribute_values(bpy.data.objects[case.target], "sb_ao")[:, 0]


def _api(case, blend: Path):
    """(the bake's report, the values written) through the Python API."""
    _open(blend)
    sources = case.selected_to_active["sources"] if case.selected_to_active else None
    report = engine.bake(bpy.context.scene, _settings(case), targets=[case.target], sources=sources)
    if case.kind == "IMAGE":
        image = bpy.data.images[f"{case.target}_ao"]
        pixels = np.empty(SIZE * SIZE * 4, np.float32)
        image.pixels.foreach_get(pixels)
        return report, pixels.reshape(SIZE, SIZE, 4)
    return report, attribute_values(bpy.data.objects[case.target], "sb_ao")[:, 0]


def _cycles(case, blend: Path):
    """(two halves of Cycles' AO bake, its POSITION bake or None)."""
    from blend_scenes import cycles_bake

    _open(blend)
    if case.kind == "VERTEX":
        halves = [cycles_bake.bake_vertex_colors(case.target, "AO", samples=VERTEX_SAMPLES // 2, seed=seed)[0][:, 0]
                  for seed in (1, 2)]
        return halves, None
    halves = [cycles_bake.bake_image(case.target, "AO", size=SIZE, samples=CYCLES_SAMPLES // 2, seed=seed,
                                     selected_to_active=case.selected_to_active)[0] for seed in (1, 2)]
    position = cycles_bake.bake_image(case.target, "POSITION", size=SIZE, samples=1,
                                      selected_to_active=case.selected_to_active)[0]
    return halves, position


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    """Each case's scene saved as a .blend (built once)."""
    ensure_registered()
    folder = tmp_path_factory.mktemp("defects")
    blends = {}
    for name, case in CASES.items():
        bpy.ops.wm.read_homefile(use_empty=True, app_template="")
        defect_scenes.white_world(bpy)
        case.build(bpy)
        blends[name] = folder / f"{len(blends):02d}.blend"
        bpy.ops.wm.save_as_mainfile(filepath=str(blends[name]))
    yield folder, blends
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")


def _plan_text(report: dict) -> str:
    return "\n".join(report["plan"]["lines"] + report["warnings"])


@pytest.mark.parametrize("name", list(CASES))
def test_defect(corpus, report_figure, name):
    case = CASES[name]
    folder, blends = corpus
    blend = blends[name]
    status, stderr, report, cli_values = _cli(case, blend, folder / f"out{blend.stem}")
    assert "unexpected" not in stderr, stderr
    if case.reference == "error":
        lines = [line for line in stderr.splitlines() if line.startswith("silhouette-bake: error: ")]
        assert status in (1, 2) and len(lines) == 1, stderr
        for text in case.lines:
            assert text in lines[0], lines[0]
        _open(blend)
        with pytest.raises(engine.BakeError) as raised:
            engine.bake(bpy.context.scene, _settings(case), targets=[case.target])
        assert "\n" not in str(raised.value)
        for text in case.lines:
            assert text in str(raised.value), str(raised.value)
        report_figure(f"defects/{name}: {lines[0][len('silhouette-bake: error: '):]}")
        return
    assert status == 0, stderr
    text = _plan_text(report)
    for wanted in case.lines:
        assert wanted in text, text
    api_report, api_values = _api(case, blend)
    assert "\n".join(api_report.lines()).count("Left out:") == text.count("Left out:")
    if case.kind == "IMAGE":
        np.testing.assert_array_equal(api_values[..., 3] > 0, cli_values[..., 1] > 0)
        covered = api_values[..., 3] > 0
        np.testing.assert_allclose(api_values[..., 0][covered], cli_values[..., 0][covered], rtol=0, atol=1e-6)
        ours, baked = api_values[..., 0], covered
    else:
        np.testing.assert_allclose(api_values, cli_values, rtol=0, atol=1e-6)
        ours, baked = api_values, np.ones(len(api_values), bool)
    assert np.all(np.isfinite(ours[baked])) and np.all((ours[baked] >= 0) & (ours[baked] <= 1 + 1e-6))
    if case.reference == "enclosed":
        assert np.abs(ours[baked]).max() <= 1e-9
        halves, _ = _cycles(case, blend)
        cycles = halves[0] if case.kind == "VERTEX" else halves[0][..., 0][halves[0][..., 3] > 0]
        assert cycles.max() == 0.0, "Cycles no longer sees nothing from inside a closed box"
        report_figure(f"defects/{name}: ours max {np.abs(ours[baked]).max():.1e}, Cycles max {cycles.max():.1e}")
        return
    halves, position = _cycles(case, blend)
    if case.kind == "IMAGE":
        cycles_covered = halves[0][..., 3] > 0.5
        missing = cycles_covered & ~baked
        allowed = case.left_out(position) if case.left_out else np.zeros_like(missing)
        assert not np.any(missing & ~allowed), f"{int((missing & ~allowed).sum())} texels Cycles bakes are missing"
        if case.left_out:
            assert missing.any(), "the defect left no texel out: the case does not test what it says"
        extra = baked & ~cycles_covered
        allowed_extra = defect_scenes.flap_texels(bpy, SIZE) if case.extra == "flap" else np.zeros_like(extra)
        assert not np.any(extra & ~allowed_extra), f"{int((extra & ~allowed_extra).sum())} texels only ours bakes"
        both = baked & cycles_covered
        a, b, mine = halves[0][..., 0][both], halves[1][..., 0][both], ours[both]
        detail = f"{int(both.sum())} texels, {int(missing.sum())} left out, {int(extra.sum())} only ours"
    else:
        keep = np.ones(len(ours), bool)
        if case.skip == "wound":  # the plan notes those faces; Cycles bakes them otherwise
            _open(blend)
            keep = ~defect_fuzz.noted_parts(bpy.data.objects[case.target], "VERTEX", text.splitlines())
            assert 0 < np.count_nonzero(~keep) < len(keep)
        a, b, mine = halves[0][keep], halves[1][keep], ours[keep]
        detail = f"{len(mine)} vertices" + (f" ({np.count_nonzero(~keep)} on flipped faces left aside)"
                                           if case.skip else "")
    if len(mine) == 0:  # nothing to bake into, in both
        report_figure(f"defects/{name}: {detail}, as Cycles; " + "; ".join(
            line.split("Note: ")[1] for line in text.splitlines() if "Note: " in line))
        return
    cycles = (a + b) / 2
    noise = float(np.sqrt(np.mean(((a - b) / 2) ** 2)))
    rmse = float(np.sqrt(np.mean((mine - cycles) ** 2)))
    excess = math.sqrt(max(rmse ** 2 - noise ** 2, 0.0))
    worst = int(np.argmax(np.abs(mine - cycles)))
    left_out = [line for line in text.splitlines() if "Left out:" in line]
    report_figure(f"defects/{name}: {detail}; AO RMSE {rmse:.4f}, Cycles noise {noise:.4f}, excess {excess:.4f}; "
                  f"largest difference {abs(mine[worst] - cycles[worst]):.3f} (ours {mine[worst]:.3f}, Cycles "
                  f"{cycles[worst]:.3f})" + (f"; {left_out[0].split('Left out: ')[1]}" if left_out else ""))
    assert excess <= EXCESS_BOUND
    if case.worst is not None:
        assert abs(mine[worst] - cycles[worst]) <= case.worst


@pytest.mark.parametrize("name", ["an occluder corner at NaN", "an occluder corner at 1e30"])
def test_left_out_geometry_is_reported_by_the_command_line(corpus, name):
    """As a user runs it (``python -m addon.batch`` in a process of its own): exit 0, the plan on
    stderr names the object, how many triangles and why, and report.json has the same as a record."""
    import subprocess
    import sys

    folder, blends = corpus
    out = folder / f"process{blends[name].stem}"
    result = subprocess.run([sys.executable, "-m", "addon.batch", *_cli_arguments(CASES[name], blends[name], out)],
                            cwd=Path(__file__).resolve().parent.parent, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    _open(blends[name])
    mesh = bpy.data.objects["Cube"].data
    mesh.calc_loop_triangles()
    touching = sum(4 in t.vertices[:] for t in mesh.loop_triangles)  # the defect is at vertex 4
    lines = [line for line in result.stderr.splitlines() if "Left out:" in line]
    assert len(lines) == 1 and f"'Cube': {touching} of 12 triangles left out of the occluders" in lines[0]
    (record,) = json.loads((out / "report.json").read_text())["plan"]["left_out"]
    assert (record["object"], record["role"], record["left_out"], record["triangles"]) == ("Cube", "occluder",
                                                                                          touching, 12)
    assert record["line"] in lines[0]
