"""The batch CLI (addon/batch.py) at both ends of the supported range, on the same .blend files:

- ``blender --background SCENE.blend --python addon/batch.py -- ARGS`` in the real Blender 4.3.2
  (Python 3.13, numpy 2.2), and
- ``python -m addon.batch SCENE.blend ARGS`` with the pip bpy module 5.0.1 (Python 3.11, numpy 1.26).

The scenes are blend_scenes/ as Blender 4.3 writes them (fixture ``rb_scenes``; 4.3 cannot read
5.0's files).  Both ends must write the same files: OpenEXR pixels and channel names within 1e-5,
the vertex attributes of the saved .blend within 1e-5 (both files read back by the pip module),
report.json equal but for what depends on the run (times, paths, versions, the command line), and
the same exit status and error line for a bad argument.

Skipped unless 'python3 build.py blender' has provisioned the chroot (tools/real_blender.py).
"""
from __future__ import annotations

import copy
import json
import subprocess

import numpy as np
import pytest

from addon import exr
from tests.real_blender_support import MARKS, PIP_END, REAL_END, ROOT, pip_python, run_pip
from tools import real_blender

BATCH = ROOT / "addon" / "batch.py"
pytestmark = [*MARKS, pytest.mark.skipif(not BATCH.exists(), reason=(
    "addon/batch.py is not in this checkout (the batch CLI is written on branch 'batch'); "
    "these tests run once it is merged"))]
TOLERANCE = 1e-5

#: What depends on the run and not on the bake: left out of the comparison of the two reports.
RUN_KEYS = ("run", "versions", "timings", "output_folder", "saved_blend")


def _real(scene, args, out) -> subprocess.CompletedProcess:
    return real_blender.run_blender_background(scene, BATCH, [*args, "--out", str(out)],
                                               binds=[str(ROOT), str(scene.parent), str(out.parent)], timeout=300)


def _pip(scene, args, out) -> subprocess.CompletedProcess:
    return subprocess.run([pip_python(), "-m", "addon.batch", str(scene), *args, "--out", str(out)], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, check=False)


def _both(rb_scenes, tmp_path, scene_name, args):
    scene = rb_scenes / f"{scene_name}.blend"
    # Direct light at both ends: the bounce pass takes its albedo from each Blender's own Diffuse
    # Color bake, which Blender 4.3 and bpy 5.0 round differently (2.5e-5 in sh1, over TOLERANCE);
    # bounced light within one Blender is tests/test_farm.py's (shards) and the panel test's (4.3).
    args = [*args, "--bounces", "0"]
    runs = {}
    for end, run in (("real", _real), ("pip", _pip)):
        out = tmp_path / end
        runs[end] = (run(scene, args, out), out)
    return runs


def _assert_succeeded(runs) -> None:
    for end, (result, _) in runs.items():
        assert result.returncode == 0, f"{end} end: exit code {result.returncode}\n{result.stderr[-4000:]}"


def _version_tuple(text: str) -> tuple[int, ...]:
    return tuple(int(part) for part in text.split(".")[:2])


def _comparable(report: dict, out) -> dict:
    """The report without what depends on the run; the paths checked to lie in `out`."""
    report = copy.deepcopy(report)
    assert report["output_folder"] == str(out)
    for key in RUN_KEYS:
        report.pop(key)
    # Measured: the expected time of a bake timed on a sample of its points, and its plan line.
    report["plan"].pop("estimated_seconds")
    report["plan"]["lines"] = [line for line in report["plan"]["lines"] if not line.startswith("Expected:")]
    assert report["settings"]["properties"].pop("exr_directory") == str(out)
    for item in report["objects"]:
        item.pop("core_seconds")  # measured
        for output in item["outputs"]:
            for file in output.get("files", []):
                assert file.pop("path") == str(out / file["file"])
            if "path" in output:
                assert output.pop("path") == str(out / output["file"])
            if "blend_file" in output:
                assert output.pop("blend_file").startswith(str(out) + "/")
    return report


def _assert_reports_consistent(runs) -> dict:
    reports = {end: json.loads((out / "report.json").read_text()) for end, (_, out) in runs.items()}
    for end, want in (("real", REAL_END), ("pip", PIP_END)):
        versions = reports[end]["versions"]
        assert _version_tuple(versions["blender"]) == want["blender"], versions
        assert _version_tuple(versions["python"]) == want["python"], versions
        assert int(versions["numpy"].split(".")[0]) == want["numpy_major"], versions
        assert reports[end]["format"] == 1 and reports[end]["status"] == "complete"
    assert reports["real"]["versions"]["blender_binary"] == "/usr/bin/blender"
    assert reports["pip"]["versions"]["blender_binary"] == "bpy module"
    for key in ("core", "addon"):  # the same add-on and native library at both ends
        assert reports["real"]["versions"][key] == reports["pip"]["versions"][key]
    real, pip = (_comparable(reports[end], runs[end][1]) for end in ("real", "pip"))
    assert real == pip
    return reports["real"]


def _assert_exrs_equal(runs, report) -> None:
    (_, real_out), (_, pip_out) = runs["real"], runs["pip"]
    names = sorted(p.name for p in real_out.iterdir())
    assert names == sorted(p.name for p in pip_out.iterdir())
    files = {o["file"] for item in report["objects"] for o in item["outputs"]}      # an atlas: one for all
    assert sorted(files | {"report.json"}) == names
    for item in report["objects"]:
        for output in item["outputs"]:
            a, a_channels = exr.read_exr(real_out / output["file"])
            b, b_channels = exr.read_exr(pip_out / output["file"])
            assert a_channels == b_channels  # (OpenEXR keeps channels sorted by name)
            assert sorted(a_channels) == sorted(output["channels"])
            assert a.shape == b.shape == (output["height"], output["width"], len(output["channels"]))
            assert np.isfinite(a).all()
            difference = float(np.abs(a.astype(np.float64) - b).max())
            assert difference <= TOLERANCE, f"{output['file']}: {difference}"


IMAGE_CASES = {
    # Every output of two chosen objects, a uniform world (closed form), two threads.
    "demo_all_outputs": ("demo", ["--objects", "Suzanne,Cube", "--outputs", "all", "--size", "96",
                                  "--resolution", "16", "--threads", "2"]),
    # The selected mesh by default, a UV map and margin given, sharp edges and holes.
    "cad_part_margin": ("cad_part", ["--outputs", "ao,bent_normal", "--size", "128x64", "--uv-map", "UVMap",
                                     "--margin", "4", "--resolution", "draft"]),
    # An Environment Texture world: its pixels as each Blender reads them, into the core.
    "sunset_environment": ("suzanne_sunset", ["--outputs", "irradiance,sh1", "--size", "64", "--resolution", "16"]),
    # The files engines take, written by each Blender's OpenImageIO: 16-bit PNG (AO grey, a normal map,
    # irradiance linear) with AO packed into an ORM-like file; 16-bit TIFF and half-float OpenEXR in an atlas.
    "png16_packed": ("demo", ["--objects", "Suzanne,Cube", "--outputs", "ao,bent_normal,irradiance", "--size", "64",
                              "--resolution", "16", "--format", "png16", "--pack", "R=ao,G=keep,B=0.5"]),
    "tiff16_atlas": ("demo", ["--objects", "Suzanne,Cube,Ground", "--outputs", "ao,irradiance", "--size", "96",
                              "--resolution", "16", "--format", "tiff16", "--layout", "atlas"]),
    "exr16_directx": ("cad_part", ["--outputs", "ao,bent_normal", "--size", "64", "--resolution", "16", "--format",
                                "exr16", "--bent-normal-encoding", "directx"]),
    # Materials through each Blender's own baker: an image normal map, alpha-textured cards cut out.
    "normal_map_material": ("normal_map", ["--outputs", "ao,irradiance", "--size", "48", "--resolution", "16"]),
    "foliage_cutout": ("foliage", ["--outputs", "ao", "--size", "48", "--resolution", "16"]),
}


@pytest.mark.parametrize(("scene_name", "args"), list(IMAGE_CASES.values()), ids=list(IMAGE_CASES))
def test_image_outputs_equal_at_both_ends(rb_scenes, tmp_path, scene_name, args):
    runs = _both(rb_scenes, tmp_path, scene_name, args)
    _assert_succeeded(runs)
    report = _assert_reports_consistent(runs)
    assert report["objects"] and report["shade_points"] > 0
    _assert_exrs_equal(runs, report)


READ_ATTRIBUTES = r"""
import json, sys
import bpy
import numpy as np

arrays = {}
for end, blend in (("real", sys.argv[1]), ("pip", sys.argv[2])):
    bpy.ops.wm.open_mainfile(filepath=blend)
    for ob in bpy.data.objects:
        if ob.type != "MESH":
            continue
        for attribute in ob.data.attributes:
            if attribute.name.startswith("sb_"):
                width = 4 if attribute.data_type == "FLOAT_COLOR" else 3
                values = np.empty(len(attribute.data) * width, np.float32)
                attribute.data.foreach_get("color" if width == 4 else "vector", values)
                arrays[f"{end}/{ob.name}/{attribute.name}/{attribute.domain}"] = values
np.savez(sys.argv[3], **arrays)
print("RESULT " + json.dumps(sorted(arrays)))
"""


def test_vertex_attributes_equal_at_both_ends(rb_scenes, tmp_path):
    args = ["--target", "vertex", "--outputs", "ao,bent_normal,irradiance", "--resolution", "16"]
    runs = _both(rb_scenes, tmp_path, "vertex_scene", args)
    _assert_succeeded(runs)
    report = _assert_reports_consistent(runs)
    saved = {end: out / "vertex_scene.baked.blend" for end, (_, out) in runs.items()}
    for end, (_, out) in runs.items():
        assert sorted(p.name for p in out.iterdir()) == ["report.json", "vertex_scene.baked.blend"], end
    script = tmp_path / "read_attributes.py"
    script.write_text(READ_ATTRIBUTES)
    keys = run_pip(script, [saved["real"], saved["pip"], tmp_path / "attributes.npz"])
    arrays = np.load(tmp_path / "attributes.npz")
    expected = sorted(f"{end}/Target/sb_{name}/POINT" for end in ("real", "pip")
                      for name in ("ao", "bent_normal", "irradiance"))
    assert keys == expected
    assert [o["attributes"] for o in report["objects"][0]["outputs"]] == [["sb_ao"], ["sb_bent_normal"],
                                                                         ["sb_irradiance"]]
    for name in ("ao", "bent_normal", "irradiance"):
        real, pip = arrays[f"real/Target/sb_{name}/POINT"], arrays[f"pip/Target/sb_{name}/POINT"]
        assert real.shape == pip.shape and np.isfinite(real).all()
        assert float(np.abs(real - pip).max()) <= TOLERANCE, name
    ao = arrays["real/Target/sb_ao/POINT"].reshape(-1, 4)[:, 0]
    assert ao.size == 7958 and 0.0 <= ao.min() and ao.max() <= 1.0 and ao.min() < 0.9  # Suzanne: occluded


def test_bad_argument_fails_alike_at_both_ends(rb_scenes, tmp_path):
    runs = _both(rb_scenes, tmp_path, "demo", ["--objects", "Nope"])
    errors = {}
    for end, (result, out) in runs.items():
        assert result.returncode == 2, f"{end} end: exit code {result.returncode}\n{result.stderr[-3000:]}"
        lines = [line for line in result.stderr.splitlines() if line.startswith("silhouette-bake: error: ")]
        assert len(lines) == 1, result.stderr
        errors[end] = lines[0]
        assert not out.exists() or not any(out.iterdir())  # nothing written
    assert errors["real"] == errors["pip"]
    assert "unknown object 'Nope'" in errors["real"]


def test_shards_merged_in_the_real_blender_equal_its_one_shot_bake(rb_scenes, tmp_path):
    """--shard I/N and merge DIR through ``blender --background ... --python addon/batch.py --``
    (Python 3.13, numpy 2.2): the merged files equal that Blender's one-shot bake bit for bit;
    an Environment Texture world, so the world-frame path is sharded too.

    Direct light only (``--bounces 0``): what this test adds is the real Blender's shards and merge.
    That bounced light survives sharding bit for bit is tests/test_farm.py's
    test_image_shards_merged_equal_the_one_shot_bake (and its vertex test, on 1 and 2 threads), and
    this Blender runs the bounce pass in tests/test_real_blender_panel.py (the cancelled bake starts
    after its bounce cache). Each of the five processes here would otherwise build the whole scene's
    bounce cache, most of the test's two minutes."""
    scene = rb_scenes / "suzanne_sunset.blend"
    args = ["--outputs", "ao,irradiance,sh1", "--size", "64", "--resolution", "16", "--bounces", "0"]
    one = _real(scene, args, tmp_path / "one")
    assert one.returncode == 0, one.stderr[-4000:]
    for index in range(3):
        shard = _real(scene, [*args, "--shard", f"{index}/3"], tmp_path / "sharded")
        assert shard.returncode == 0, shard.stderr[-4000:]
    merged = real_blender.run_blender_background(scene, BATCH, ["merge", str(tmp_path / "sharded")],
                                                 binds=[str(ROOT), str(scene.parent), str(tmp_path)], timeout=300)
    assert merged.returncode == 0, merged.stderr[-4000:]
    files = sorted(p.name for p in (tmp_path / "one").glob("*.exr"))
    assert files and files == sorted(p.name for p in (tmp_path / "sharded").glob("*.exr"))
    for name in files:
        a, a_channels = exr.read_exr(tmp_path / "one" / name)
        b, b_channels = exr.read_exr(tmp_path / "sharded" / name)
        assert a_channels == b_channels and np.array_equal(a, b), name
    report = json.loads((tmp_path / "sharded" / "report.json").read_text())
    assert report["farm"]["count"] == 3 and report["versions"]["blender_binary"] != "bpy module"
