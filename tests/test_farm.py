"""Sharded bakes (addon/farm/): the partition, shards merged against the one-shot bake, refusals,
and the Open Job Description template run locally by openjd-cli.

- The partition (pure numpy): cuts against a closed form, runs of tiles of balanced cost.
- ``--shard I/N`` for I = 0..N-1, then ``merge DIR``, writes OpenEXR files whose pixels equal the
  one-shot bake's bit for bit (image target), and attributes equal bit for bit (vertex target,
  shards on different thread counts): the core's result for a point depends neither on the points
  integrated with it nor on the threads; under area lamps too.
- merge refuses missing, duplicate, foreign and mismatched shards, damaged data and a changed
  .blend, with exit 2 and one line naming them, and writes nothing; a shard killed before its
  commit leaves nothing and is rerun alone.
- ``--shards N --openjd JOB.yaml``: ``openjd check`` passes and ``openjd run JOB.yaml --step Merge
  --run-dependencies`` bakes the files of the one-shot bake.

Images are small and K is low (16); the bounced light that each shard computes over the whole scene
is kept where shards are merged against the one-shot bake (image, vertex), and left out (--bounces 0)
where the test is about which shards merge (refusals, a killed shard, OpenJD).
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon import staging  # noqa: E402
from addon.farm import manifest  # noqa: E402
from addon.farm.partition import ALIGN, balanced_bounds, tile_bounds, tile_shares  # noqa: E402
from blend_scenes import generate  # noqa: E402
from tests.test_batch import Running, cli, error_line, read_top_down, saved_attributes  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
IMAGE = ["--objects", "Suzanne,Cube", "--outputs", "ao,bent_normal,irradiance", "--size", "48", "--resolution", "16",
         "--margin", "2", "--bent-normal-space", "tangent"]
# The refusal and recovery tests check which shards merge, not the light they hold: direct light only
# there (each shard's bounce cache over the whole scene is most of a shard's time); the shard tests
# keep the bounced light.
DIRECT = [*IMAGE, "--bounces", "0"]
VERTEX = ["--objects", "Torus,Cube", "--target", "vertex", "--outputs", "ao,irradiance,sh1", "--resolution", "16"]
# openjd-cli beside this interpreter (requirements.txt pins it); $SILHOUETTE_BAKE_OPENJD points
# elsewhere (tests/test_ci_refusals.py points it at a file that does not exist).
OPENJD = Path(os.environ.get("SILHOUETTE_BAKE_OPENJD") or Path(sys.executable).parent / "openjd")


# --------------------------------------------------------------------------- the partition

def evenly_spread_runs(total: int, runs: int = 128, length: int = 32) -> np.ndarray:
    """(runs, length) curve positions: runs of consecutive points spread evenly over [0, total)."""
    starts = np.linspace(0, total - length, runs).round().astype(np.int64)
    return starts[:, None] + np.arange(length)[None, :]


def test_cuts_split_a_step_of_cost_where_the_closed_form_puts_them():
    """Cost 1 per point on the first half of the curve and 3 on the second: two shards meet where
    x = T/2 + T/6 (each holds T of the 2T); four meet at T/2, 2T/3 and 5T/6."""
    total = 1 << 20
    runs = evenly_spread_runs(total)
    costs = np.where(runs.ravel() < total // 2, 1.0, 3.0)
    two = balanced_bounds(total, runs, costs, 2)
    assert two[0] == 0 and two[-1] == total
    assert abs(two[1] - 2 * total / 3) < 0.01 * total and two[1] % ALIGN == 0
    four = balanced_bounds(total, runs, costs, 4)
    for cut, expected in zip(four[1:-1], (total / 2, 2 * total / 3, 5 * total / 6), strict=True):
        assert abs(cut - expected) < 0.01 * total


def test_shards_take_runs_of_tiles_of_balanced_cost():
    """Tiles of uneven sizes (a bake's windows: full ones, island edges, empty ones) under a cost
    that varies tenfold along the bake, known for every point: the shards' runs of tiles hold
    even shares, within what one tile can move."""
    rng = np.random.default_rng(7)
    expected = rng.integers(0, 4000, 400)
    expected[rng.random(400) < 0.2] = 0
    edges = np.concatenate([[0], np.cumsum(expected)])
    total = int(edges[-1])

    def density(x):
        return 1.0 + 9.0 * (0.5 + 0.5 * np.sin(x / total * 7.0)) ** 2

    runs = evenly_spread_runs(total)
    positions, costs = runs.mean(axis=1), density(runs).mean(axis=1)
    exact = np.array([density(np.arange(a, b) + 0.5).sum() for a, b in zip(edges[:-1], edges[1:])])
    for shards in (1, 2, 5, 8, 100):
        bounds = tile_bounds(expected, positions, costs, shards)
        assert bounds[0] == 0 and bounds[-1] == len(expected) and np.all(np.diff(bounds) > 0)
        work = np.array([exact[a:b].sum() for a, b in zip(bounds[:-1], bounds[1:])])
        largest_tile = exact.max()
        assert work.max() - work.mean() <= largest_tile + 0.02 * work.mean(), (shards, work)
        shares = tile_shares(expected, positions, costs, bounds)
        assert abs(shares.sum() - 1) < 1e-12
        np.testing.assert_allclose(shares, work / work.sum(), atol=0.01)
        assert np.array_equal(tile_bounds(expected, positions, costs, shards), bounds)  # deterministic


def test_fewer_tiles_than_shards_leave_some_empty_and_cover_every_tile():
    bounds = tile_bounds(np.array([10, 0, 5, 7, 1]), np.array([3.0, 15.0]), np.array([1.0, 2.0]), 8)
    assert bounds.tolist() == [0, 1, 2, 3, 4, 5, 5, 5, 5]


# --------------------------------------------------------------------------- helpers

@pytest.fixture(scope="module")
def demo(tmp_path_factory) -> Path:
    return generate.generate(["demo"], tmp_path_factory.mktemp("farm_scenes"))[0]


def bake_ok(*args, env=None):
    result = cli(*args, env=env)
    assert result.returncode == 0, result.stderr
    return result


def exr_files(folder: Path) -> dict:
    return {p.name: read_top_down(p) for p in sorted(folder.glob("*.exr"))}


def assert_same_files(found: dict, expected: dict) -> None:
    assert sorted(found) == sorted(expected) and expected
    for name, (pixels, channels) in expected.items():
        assert found[name][1] == channels, name
        assert found[name][0].shape == pixels.shape, name
        assert np.array_equal(found[name][0], pixels), name  # bit for bit


def shards_of(folder: Path) -> list[str]:
    return sorted(p.name for p in manifest.shard_folder(folder).glob("*"))


def nothing_written(folder: Path) -> None:
    assert not list(folder.glob("*.exr")) and not (folder / "report.json").exists()
    assert not [p for p in folder.rglob("*") if p.name.startswith(staging.PREFIX)]


@pytest.fixture(scope="module")
def one_shot(demo, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("one_shot")
    bake_ok(demo, *IMAGE, "--out", out)
    return out


@pytest.fixture(scope="module")
def one_shot_direct(demo, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("one_shot_direct")
    bake_ok(demo, *DIRECT, "--out", out)
    return out


# --------------------------------------------------------------------------- shards and merge

def test_image_shards_merged_equal_the_one_shot_bake(demo, one_shot, tmp_path):
    out = tmp_path / "sharded"
    for index in (2, 0, 1):  # any order, one process each
        result = bake_ok(demo, *IMAGE, "--out", out, "--shard", f"{index}/3")
        assert "merge them when all 3 are done" in result.stdout
        assert not list(out.glob("*.exr")) and not (out / "report.json").exists()  # no final file
    assert len(shards_of(out)) == 6
    merged = bake_ok("merge", out)
    assert str(out / "report.json") in merged.stdout
    assert_same_files(exr_files(out), exr_files(one_shot))
    assert not manifest.shard_folder(out).exists()  # consumed by the merge

    report = json.loads((out / "report.json").read_text())
    expected = json.loads((one_shot / "report.json").read_text())
    assert report["shade_points"] == expected["shade_points"]
    assert report["settings"]["properties"] == {**expected["settings"]["properties"], "exr_directory": str(out)}
    assert [(o["name"], o["shade_points"]) for o in report["objects"]] == \
        [(o["name"], o["shade_points"]) for o in expected["objects"]]
    assert report["core_path"] == expected["core_path"]
    farm = report["farm"]
    assert farm["count"] == 3 and [s["index"] for s in farm["shards"]] == [0, 1, 2]
    assert sum(s["points"] for s in farm["shards"]) == expected["shade_points"]
    assert abs(sum(s["expected_share"] for s in farm["shards"]) - 1) < 1e-9
    for shard in farm["shards"]:
        assert set(shard["timings"]) >= {"open", "prepare", "scene", "partition", "integrate", "write", "total"}
    assert report["timings"]["compute"] == pytest.approx(farm["integrate_seconds"]["sum"])


def test_shards_of_an_atlas_in_integer_formats_with_packing_merge_into_the_one_shot_files(demo, tmp_path):
    """The new formats through the farm: 16-bit PNG and TIFF files, a packed file and an atlas
    shared by two objects; merged, every file holds the one-shot bake's pixels bit for bit (a TIFF
    file also holds the time it was written)."""
    from addon import image_formats

    args = ["--objects", "Suzanne,Cube", "--outputs", "ao,bent_normal", "--size", "64", "--resolution", "16",
            "--layout", "atlas", "--pack", "R=ao,G=0.5"]
    for fmt in ("png16", "tiff16"):
        one, sharded = tmp_path / f"one_{fmt}", tmp_path / f"sharded_{fmt}"
        bake_ok(demo, *args, "--format", fmt, "--out", one)
        for index in (1, 0):
            bake_ok(demo, *args, "--format", fmt, "--out", sharded, "--shard", f"{index}/2")
        bake_ok("merge", sharded)
        files = sorted(p.name for p in one.iterdir() if p.name != "report.json")
        suffix = ".png" if fmt == "png16" else ".tif"
        assert files == sorted(f"Atlas.{k}{suffix}" for k in ("ao", "bent_normal", "packed"))
        assert files == sorted(p.name for p in sharded.iterdir() if p.name != "report.json")
        for name in files:
            a, a_channels, _ = image_formats.read(one / name)
            b, b_channels, _ = image_formats.read(sharded / name)
            assert a_channels == b_channels and np.array_equal(a, b), name


def test_vertex_shards_on_different_threads_merged_equal_the_one_shot_bake(demo, tmp_path):
    bake_ok(demo, *VERTEX, "--out", tmp_path / "one")
    for index, threads in ((0, 1), (1, 2)):
        bake_ok(demo, *VERTEX, "--out", tmp_path / "two", "--shard", f"{index}/2", "--threads", str(threads))
    bake_ok("merge", tmp_path / "two", "--keep-shards")
    assert len(shards_of(tmp_path / "two")) == 4  # kept
    found = saved_attributes(tmp_path / "two" / "demo.baked.blend", ["Torus", "Cube"])
    expected = saved_attributes(tmp_path / "one" / "demo.baked.blend", ["Torus", "Cube"])
    assert sorted(found) == sorted(expected) and expected
    for key, (domain, values) in expected.items():
        assert found[key][0] == domain and np.array_equal(found[key][1], values), key


def test_lamp_shards_merged_equal_the_one_shot_bake(tmp_path):
    """Area lamps with soft shadows (the core's lamp integrals) reach every shard as they reach
    the one-shot bake."""
    (blend,) = generate.generate(["lamp_area"], tmp_path)
    # direct light only: the result is checked against Cycles' direct-only reference below
    args = ["--objects", "Ground", "--outputs", "irradiance,sh1", "--size", "40", "--resolution", "16",
            "--bounces", "0"]
    bake_ok(blend, *args, "--out", tmp_path / "one")
    for index in range(3):
        bake_ok(blend, *args, "--out", tmp_path / "three", "--shard", f"{index}/3")
    bake_ok("merge", tmp_path / "three")
    one = exr_files(tmp_path / "one")
    assert_same_files(exr_files(tmp_path / "three"), one)
    report = json.loads((tmp_path / "three" / "report.json").read_text())
    assert report["settings"]["lights"] == "scene" and report["plan"]["light_lines"]
    # The lamp lit what the shards baked (the world is black): the mean E/pi that Cycles' stored
    # reference of this ground has (at 96 x 96 texels; here 40 x 40), and the occluder's soft shadow.
    from blend_scenes import references

    pixels, channels = one["Ground.irradiance.exr"]
    assert tuple(channels[:3]) == ("R", "G", "B")
    reference, _ = references.load_reference("lamp_area", "Ground", "irradiance")
    ours = pixels[..., :3][pixels[..., 3] > 0]
    theirs = reference[..., :3][reference[..., 3] > 0.5]
    assert len(ours) == 40 * 40 and ours.mean() == pytest.approx(theirs.mean(), rel=0.03)
    assert ours.min() < 0.5 * ours.max()  # the shadow


def test_merge_refuses_missing_duplicate_foreign_and_mismatched_shards(demo, one_shot_direct, tmp_path):
    out = tmp_path / "out"
    folder = manifest.shard_folder(out)
    for index in (0, 2):
        bake_ok(demo, *DIRECT, "--out", out, "--shard", f"{index}/3")

    def refused(*expected_parts):
        result = cli("merge", out)
        assert result.returncode == 2, result.stderr
        line = error_line(result)
        assert line.startswith(f"cannot merge {folder}: ") and line.endswith("nothing was written"), line
        for part in expected_parts:
            assert part in line, line
        nothing_written(out)
        return line

    refused("missing shard 1/3")
    [first] = list(folder.glob("*.0000-of-0003.json"))
    shutil.copy(first, folder / "copy of shard 0.json")
    refused("duplicate shard 0/3: ", first.name, "copy of shard 0.json", "missing shard 1/3")
    (folder / "copy of shard 0.json").unlink()

    bake_ok(demo, *DIRECT, "--resolution", "8", "--out", out, "--shard", "0/1")   # another request
    bake_ok(demo, *DIRECT, "--out", out, "--shard", "1/2")                         # another shard count
    foreign = [p.name for p in folder.glob("*.0000-of-0001.json")]
    odd = [p.name for p in folder.glob("*.0001-of-0002.json")]
    assert len(foreign) == 1 and len(odd) == 1 and foreign[0][:16] != first.name[:16]
    refused(f"foreign shards of another request: shard 0/1 ({foreign[0]})",
            f"mismatched shard count: shard 1/2 ({odd[0]})", "missing shard 1/3")
    for name in foreign + odd:
        (folder / name).unlink()
        (folder / name.replace(".json", ".npz")).unlink()

    # The missing shard, rerun alone; then a damaged data file, and a .blend edited since.
    bake_ok(demo, *DIRECT, "--out", out, "--shard", "1/3")
    data = folder / first.name.replace(".json", ".npz")
    saved = data.read_bytes()
    data.write_bytes(saved[:-7] + b"damaged")
    refused(f"shard 0/3 ({first.name}): its data file {data.name} is damaged")
    data.write_bytes(saved)
    changed = tmp_path / "changed.blend"
    shutil.copy(demo, changed)
    for index in range(2):
        bake_ok(changed, *DIRECT, "--out", tmp_path / "changed", "--shard", f"{index}/2")
    with open(changed, "ab") as handle:
        handle.write(b"\0")
    result = cli("merge", tmp_path / "changed")
    assert result.returncode == 2 and "changed since its shards were baked" in error_line(result)
    nothing_written(tmp_path / "changed")

    bake_ok("merge", out)
    assert_same_files(exr_files(out), exr_files(one_shot_direct))


def test_a_shard_killed_before_its_commit_leaves_nothing_and_is_rerun_alone(demo, one_shot_direct, tmp_path):
    out = tmp_path / "out"
    bake_ok(demo, *DIRECT, "--out", out, "--shard", "0/2")
    running = Running(demo, *DIRECT, "--out", out, "--shard", "1/2",
                      env={"SILHOUETTE_BAKE_PAUSE_BEFORE_COMMIT": "30"})
    running.wait_for("pausing")
    running.process.send_signal(signal.SIGTERM)
    assert running.finish() == 128 + signal.SIGTERM
    assert len(shards_of(out)) == 2  # shard 0's two files, nothing of shard 1
    nothing_written(out)
    result = cli("merge", out)
    assert result.returncode == 2 and "missing shard 1/2" in error_line(result)
    bake_ok(demo, *DIRECT, "--out", out, "--shard", "1/2")
    bake_ok("merge", out)
    assert_same_files(exr_files(out), exr_files(one_shot_direct))


@pytest.mark.parametrize("arguments, message", [
    (["--shard", "3/3"], "is not a shard: give I/N with 0 <= I < N"),
    (["--shard", "1"], "is not a shard"),
    (["--shards", "4"], "--shards N writes a job template: give --openjd JOB.yaml too"),
    (["--openjd", "JOB.yaml"], "--openjd needs --shards N"),
    (["--shard", "0/2", "--shards", "2", "--openjd", "JOB.yaml"], "give one of them"),
    (["--openj", "JOB.yaml", "--shards", "2"], "write --openjd in full"),
    (["--farm-worker", "blender"], "give it with --openjd JOB.yaml"),
    (["--farm-w", "blender", "--openjd", "JOB.yaml", "--shards", "2"], "write --farm-worker in full"),
])
def test_bad_farm_arguments_are_refused(demo, tmp_path, arguments, message):
    result = cli(demo, *IMAGE, "--out", tmp_path, *[str(tmp_path / a) if a == "JOB.yaml" else a for a in arguments])
    assert result.returncode == 2 and message in error_line(result)
    assert not list(tmp_path.iterdir())


def test_merge_of_a_folder_without_shards_says_so(tmp_path):
    result = cli("merge", tmp_path)
    assert result.returncode == 2
    assert error_line(result) == (f"no shards in {tmp_path / 'shards'}: bake them first with --shard I/N --out "
                                  f"{tmp_path}")


# --------------------------------------------------------------------------- Open Job Description

@pytest.mark.openjd
@pytest.mark.skipif(not OPENJD.exists(), reason="openjd-cli is not installed (requirements.txt pins it)")
def test_the_openjd_template_checks_and_runs_locally_as_the_one_shot_bake(demo, one_shot_direct, tmp_path):
    bundle = tmp_path / "bundle"   # a job bundle: the template beside the scene and its outputs
    bundle.mkdir()
    blend = bundle / "demo.blend"
    shutil.copy(demo, blend)
    job = bundle / "job.yaml"
    result = bake_ok(blend, *DIRECT, "--out", bundle / "out", "--shards", "3", "--openjd", job)
    assert f"Wrote {job}: 3 Bake tasks" in result.stdout
    assert not (bundle / "out").exists()  # it bakes nothing
    text = job.read_text()
    assert "specificationVersion: \"jobtemplate-2023-09\"" in text and "{{Task.Param.Shard}}/3" in text

    check = subprocess.run([str(OPENJD), "check", str(job)], capture_output=True, text=True, timeout=60)
    assert check.returncode == 0 and "passes validation checks" in check.stdout, check.stdout + check.stderr
    run = subprocess.run([str(OPENJD), "run", str(job), "--step", "Merge", "--run-dependencies"],
                         capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert run.returncode == 0, run.stdout[-4000:] + run.stderr[-2000:]
    assert "Chunks run: 4" in run.stdout  # three shards and the merge
    assert_same_files(exr_files(bundle / "out"), exr_files(one_shot_direct))
    report = json.loads((bundle / "out" / "report.json").read_text())
    assert report["farm"]["count"] == 3 and report["input"]["blend_file"] == str(blend)
