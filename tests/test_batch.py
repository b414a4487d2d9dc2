"""The batch CLI (addon/batch.py), run as a user runs it: a subprocess on generated .blend files.

- Successful image and vertex bakes, whose files and attributes equal what the add-on's engine
  (addon.blender.bake.bake) computes in this process on the same file, oriented as Blender's
  Image.save_render stores a baked image.
- Every failure class: its exit status and its one line on stderr (real ENOSPC from a tiny tmpfs in
  a private mount namespace, and a monkeypatched write layer in-process).
- Interrupts: SIGINT/SIGTERM leave nothing; SIGKILL leaves only the staging folder, which the next
  run removes; a commit killed half-way is finished by the next run.
- report.json.
- The same under the real Blender 4.3 binary (marked real_blender), whose files and attributes
  equal those of the pip-module run of the same scene.

Images are small and K is low (16), so the whole file runs in well under a minute.
"""
from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import addon.core  # noqa: E402
from addon import batch, exr, planning, platforms, staging  # noqa: E402
from addon.blender import bake as engine  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from blend_scenes import generate  # noqa: E402
from tools import real_blender  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
ERROR = "silhouette-bake: error: "
# Small, quick bakes; direct light only (the bounce pass has tests of its own: tests/test_bounce_bake.py).
SMALL = ["--size", "48", "--resolution", "16", "--margin", "2", "--bounces", "0"]


# --------------------------------------------------------------------------- helpers

def cli(*args, env=None, timeout=120) -> subprocess.CompletedProcess:
    """``python -m addon.batch ARGS`` from the project root, as a user runs it."""
    return subprocess.run([sys.executable, "-m", "addon.batch", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, timeout=timeout, env={**os.environ, **(env or {})})


def error_line(result) -> str:
    """The one error line, which is stderr's last line."""
    lines = [line for line in result.stderr.splitlines() if line.strip()]
    errors = [line for line in lines if line.startswith(ERROR)]
    assert len(errors) == 1 and lines[-1] == errors[0], result.stderr
    return errors[0][len(ERROR):]


def leftovers(folder: Path) -> list[str]:
    """Temporary things a run may leave: staging folders and *.tmp* files, anywhere below."""
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*")
                  if p.name.startswith(staging.PREFIX) or ".tmp" in p.name)


def digest(folder: Path) -> dict[str, str]:
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir()) if p.is_file()}


def read_top_down(path) -> tuple[np.ndarray, list[str]]:
    """A file's pixels as stored (row 0 at the top) and its channel names, via OpenImageIO."""
    import OpenImageIO as oiio

    reader = oiio.ImageInput.open(str(path))
    assert reader is not None, oiio.geterror()
    try:
        names = list(reader.spec().channelnames)
        pixels = np.asarray(reader.read_image("float"))
    finally:
        reader.close()
    return pixels, names


def _can_mount() -> bool:
    if not sys.platform.startswith("linux") or os.geteuid() != 0 or shutil.which("unshare") is None:
        return False
    probe = subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c",
                            "mount -t tmpfs -o size=16k tmpfs /mnt"], capture_output=True)
    return probe.returncode == 0


CAN_MOUNT = _can_mount()
needs_mount = pytest.mark.skipif(not CAN_MOUNT, reason="needs root and unshare to mount a small tmpfs")


def cli_on_tmpfs(mount_point: Path, options: str, *args) -> subprocess.CompletedProcess:
    """The CLI with ``mount_point`` a fresh tmpfs (mount options ``options``) in a private mount
    namespace, which vanishes with the process; what is left on it is listed on stdout as
    ``LEFT <path>`` lines."""
    import shlex

    mount_point.mkdir(parents=True, exist_ok=True)
    command = shlex.join([sys.executable, "-m", "addon.batch", *map(str, args)])
    where = shlex.quote(str(mount_point))
    script = (f"mount -t tmpfs -o {options} tmpfs {where} || exit 99; {command}; status=$?; "
              f"find {where} -mindepth 1 | sed 's/^/LEFT /'; exit $status")
    return subprocess.run(["unshare", "--mount", "--propagation", "private", "sh", "-c", script], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


class Running:
    """The CLI as a background process whose stderr lines are collected as they come."""

    def __init__(self, *args, env=None):
        self.process = subprocess.Popen([sys.executable, "-m", "addon.batch", *map(str, args)], cwd=ROOT,
                                        stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                                        env={**os.environ, **(env or {})})
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self):
        for line in self.process.stderr:
            self.lines.append(line.rstrip("\n"))

    def wait_for(self, text: str, timeout: float = 60) -> None:
        deadline = time.monotonic() + timeout
        while not any(text in line for line in self.lines):
            assert self.process.poll() is None, "\n".join(self.lines)
            assert time.monotonic() < deadline, f"no {text!r} in:\n" + "\n".join(self.lines)
            time.sleep(0.02)

    def finish(self, timeout: float = 60) -> int:
        code = self.process.wait(timeout)
        self._reader.join(timeout)
        return code


# --------------------------------------------------------------------------- scenes

@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    """demo.blend (blend_scenes/generate.py), plain.blend (nothing selected: Ground and Box with
    UVs, NoUV without, an Empty, a Subdivided mesh whose modifier changes the topology) and
    bad.blend (not a .blend)."""
    folder = tmp_path_factory.mktemp("batch_scenes")
    demo = generate.generate(["demo"], folder)[0]
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    scene = bpy.context.scene
    world = bpy.data.worlds.new("World")
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    scene.world = world
    bpy.ops.mesh.primitive_plane_add(size=4.0)
    bpy.context.active_object.name = "Ground"
    bpy.ops.mesh.primitive_cube_add(size=0.6, location=(-0.8, 0.0, 0.3))
    bpy.context.active_object.name = "Box"
    bpy.ops.mesh.primitive_cube_add(size=0.5, location=(0.8, 0.4, 0.25))
    no_uv = bpy.context.active_object
    no_uv.name = "NoUV"
    while no_uv.data.uv_layers:
        no_uv.data.uv_layers.remove(no_uv.data.uv_layers[0])
    bpy.ops.mesh.primitive_cube_add(size=0.4, location=(0.5, -0.9, 0.2))
    subdivided = bpy.context.active_object
    subdivided.name = "Subdivided"
    subdivided.modifiers.new("Subdivision", "SUBSURF").render_levels = 1
    bpy.ops.object.empty_add(location=(0.0, 0.0, 2.0))
    bpy.context.active_object.name = "Marker"
    for ob in scene.objects:
        ob.select_set(False)
    plain = folder / "plain.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(plain), check_existing=False)
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    bad = folder / "bad.blend"
    bad.write_bytes(b"this is not a blend file\n" * 40)
    return {"demo": demo, "plain": plain, "bad": bad, "folder": folder}


@pytest.fixture(autouse=True)
def _empty_file_after():
    yield
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")


IMAGE_ARGS = ["--objects", "Suzanne,Cube", "--outputs", "ao,irradiance,bent_normal", *SMALL, "--previews"]


@pytest.fixture(scope="module")
def image_run(scenes, tmp_path_factory):
    out = tmp_path_factory.mktemp("batch_image")
    started = time.perf_counter()
    result = cli(scenes["demo"], *IMAGE_ARGS, "--out", out)
    result.wall_seconds = time.perf_counter() - started  # the whole process, as this test saw it
    return result, out


def engine_image_bake(blend, out: Path) -> dict:
    """What the add-on's engine writes for IMAGE_ARGS, in this process: its report and the
    images' bottom-up RGBA pixels."""
    bpy.ops.wm.open_mainfile(filepath=str(blend), load_ui=False, use_scripts=False)
    settings = BakeSettings(outputs=("ao", "irradiance", "bent_normal"), quality="DRAFT", width=48, height=48,
                            margin=2, write_exr=True, exr_directory=str(out), bounces=0)  # as SMALL's --bounces 0
    report = engine.bake(bpy.context.scene, settings, targets=["Suzanne", "Cube"])
    pixels = {}
    for name in report.images:
        image = bpy.data.images[name]
        values = np.empty(len(image.pixels), np.float32)
        image.pixels.foreach_get(values)
        pixels[name] = values.reshape(image.size[1], image.size[0], 4)
    return {"report": report, "pixels": pixels}


def read_attributes(objects) -> dict:
    """{(object, attribute): (domain, float32 values)} of the sb_ attributes of the open file."""
    found = {}
    for name in objects:
        mesh = bpy.data.objects[name].data
        for attribute in mesh.attributes:
            if attribute.name.startswith("sb_"):
                key, width = ("color", 4) if attribute.data_type == "FLOAT_COLOR" else ("vector", 3)
                values = np.empty(len(attribute.data) * width, np.float32)
                attribute.data.foreach_get(key, values)
                found[(name, attribute.name)] = (attribute.domain, values.reshape(-1, width))
    return found


def saved_attributes(blend_path, objects) -> dict:
    bpy.ops.wm.open_mainfile(filepath=str(blend_path), load_ui=False, use_scripts=False)
    return read_attributes(objects)


def assert_same_attributes(found: dict, expected: dict, tolerance: float = 0.0) -> None:
    assert sorted(found) == sorted(expected) and found
    for key, (domain, values) in expected.items():
        assert found[key][0] == domain, key
        assert found[key][1].shape == values.shape, key
        assert np.abs(found[key][1] - values).max() <= tolerance, key


def assert_same_images(folder_a: Path, folder_b: Path, tolerance: float = 0.0) -> int:
    """Every EXR of folder_a equals folder_b's (channel names and pixels); returns the count."""
    names = sorted(p.name for p in folder_a.glob("*.exr"))
    assert names == sorted(p.name for p in folder_b.glob("*.exr")) and names
    for name in names:
        a, channels_a = read_top_down(folder_a / name)
        b, channels_b = read_top_down(folder_b / name)
        assert channels_a == channels_b and a.shape == b.shape, name
        assert np.abs(a - b).max() <= tolerance, name
    return len(names)


# --------------------------------------------------------------------------- success

def test_image_bake_writes_readable_files_and_nothing_else(image_run):
    result, out = image_run
    assert result.returncode == 0, result.stderr
    expected = {f"{ob}.{o}.{ext}" for ob in ("Suzanne", "Cube") for o in ("ao", "irradiance", "bent_normal")
                for ext in ("exr", "png", "render.png")} | {"report.json"}
    assert {p.name for p in out.iterdir()} == expected
    assert leftovers(out) == []
    channels = {"ao": ["Y", "A"], "irradiance": ["R", "G", "B", "A"], "bent_normal": ["X", "Y", "Z", "A"]}
    for output, names in channels.items():
        pixels, found = read_top_down(out / f"Suzanne.{output}.exr")
        assert found == names and pixels.shape == (48, 48, len(names))
        assert np.isfinite(pixels).all() and 0.2 < pixels[..., -1].mean() < 1.0  # islands + margin
    import OpenImageIO as oiio

    preview = oiio.ImageInput.open(str(out / "Suzanne.ao.png"))
    spec = preview.spec()
    png = np.asarray(preview.read_image())
    preview.close()
    assert (spec.width, spec.height, spec.nchannels, str(spec.format)) == (48, 48, 3, "uint8")
    assert spec.getattribute("oiio:ColorSpace") == "sRGB"
    # The preview is the EXR, sRGB-encoded, in the same (top-down) order.
    ao, _ = read_top_down(out / "Suzanne.ao.exr")
    from addon.previews import srgb_encode

    expected_png = np.where(ao[..., 1] > 0, srgb_encode(ao[..., 0]), 0.0)
    assert np.abs(png[..., 0].astype(float) - expected_png).max() <= 0.5 / 255 + 1e-6
    assert "Baked" in result.stdout and str(out / "report.json") in result.stdout


@pytest.fixture(scope="module")
def engine_run(scenes, tmp_path_factory):
    out = tmp_path_factory.mktemp("batch_engine")
    run = engine_image_bake(scenes["demo"], out)
    saved = {}
    scene = bpy.context.scene
    scene.render.image_settings.file_format = "OPEN_EXR"
    scene.render.image_settings.color_depth = "32"
    for name in ("Suzanne_ao", "Suzanne_irradiance"):
        path = out / f"saved_{name}.exr"
        bpy.data.images[name].save_render(str(path), scene=scene)
        saved[name] = read_top_down(path)[0]
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    return {**run, "out": out, "saved": saved}


def test_image_files_equal_the_engines(image_run, engine_run):
    _, out = image_run
    report = engine_run["report"]
    assert len(report.files) == 6
    for path in report.files:  # the same names: <object>.<output>.exr
        ours, names = exr.read_exr(out / Path(path).name)
        theirs, their_names = exr.read_exr(path)
        assert names == their_names and np.array_equal(ours, theirs), path
    # ... and the engine's Blender images (bottom-up RGBA, as Image.pixels).
    for name, rgba in engine_run["pixels"].items():
        object_name, output = name.split("_", 1)
        ours, names = exr.read_exr(out / f"{object_name}.{output}.exr")
        colour = ours[..., :1] if output == "ao" else ours[..., :3]
        part = rgba[..., :colour.shape[2]]
        assert np.array_equal(part, np.broadcast_to(colour, part.shape))
        assert np.array_equal(rgba[..., 3], ours[..., -1])


def test_image_files_are_oriented_as_blender_saves_a_baked_image(image_run, engine_run):
    _, out = image_run
    ao, names = read_top_down(out / "Suzanne.ao.exr")
    saved = engine_run["saved"]["Suzanne_ao"]
    assert names == ["Y", "A"] and saved.shape == (48, 48, 4)
    assert np.abs(saved[..., 0] - ao[..., 0]).max() <= 1e-6
    assert np.abs(saved[..., 3] - ao[..., 1]).max() <= 1e-6
    assert np.abs(saved[::-1, :, 0] - ao[..., 0]).max() > 0.1  # the test can tell up from down
    irradiance, _ = read_top_down(out / "Suzanne.irradiance.exr")
    assert np.abs(engine_run["saved"]["Suzanne_irradiance"][..., :3] - irradiance[..., :3]).max() <= 1e-6


def test_report_json(image_run, scenes):
    result, out = image_run
    report = json.loads((out / "report.json").read_text())
    assert report["format"] == 1 and report["status"] == "complete"
    assert report["versions"]["core"] == addon.core.library_version()
    assert report["versions"]["blender"] == bpy.app.version_string
    assert report["versions"]["blender_binary"] == "bpy module"
    assert report["versions"]["python"] == sys.version.split()[0]
    # What a user on another platform reports with it: the platform and the library that loaded.
    assert report["versions"]["platform"] == platforms.current() and report["versions"]["system"]
    assert Path(report["versions"]["core_library"]).name == platforms.library_file(platforms.current())
    assert report["input"] == {"blend_file": str(scenes["demo"]), "scene": "demo"}
    assert report["output_folder"] == str(out) and report["saved_blend"] is None
    settings = report["settings"]
    assert settings["outputs"] == ["ao", "bent_normal", "irradiance"]
    assert (settings["target"], settings["width"], settings["height"], settings["margin"]) == ("image", 48, 48, 2)
    assert (settings["quality"], settings["resolution"], settings["quality_source"]) == ("DRAFT", 16, "--resolution")
    assert settings["previews"] is True and settings["threads"] is None
    assert report["objects_source"] == "--objects"
    assert report["plan"]["resolution"] == 16 and report["plan"]["world_kind"] == "UNIFORM"
    assert "Quality: Draft (K = 16)" in report["plan"]["lines"]
    # A bake this small is not timed beforehand: its expected time comes from the triangle count.
    assert report["shade_points"] <= engine.ESTIMATE_MIN_POINTS
    assert report["plan"]["estimate_basis"] == "triangle count"
    assert report["plan"]["estimated_seconds"] == report["plan"]["estimated_seconds_from_triangles"] > 0
    ao_rmse = planning.figure(16, "ao_rmse")
    assert report["expected_error"]["ao_rmse"] == ao_rmse
    assert report["expected_error"]["irradiance_relative_rmse"] is None
    assert [o["name"] for o in report["objects"]] == ["Suzanne", "Cube"]
    assert sum(o["shade_points"] for o in report["objects"]) == report["shade_points"] > 0
    timings = report["timings"]
    assert set(timings) == {"open", "prepare", "world", "compute", "write", "outputs", "total"}
    # The stages are disjoint parts of the run (the world's map is part of prepare), which is part
    # of the process this test timed: relations within one run, not durations.
    stages = sum(timings[k] for k in ("open", "prepare", "compute", "write", "outputs"))
    assert timings["world"] <= timings["prepare"] and stages <= timings["total"] <= result.wall_seconds
    assert sum(o["core_seconds"] for o in report["objects"]) <= timings["compute"] + 1e-6
    for target in report["objects"]:
        assert target["shade_points"] > 0
        assert [o["output"] for o in target["outputs"]] == ["ao", "bent_normal", "irradiance"]
        for item in target["outputs"]:
            assert item["file"] == f"{target['name']}.{item['output']}.exr" and (out / item["file"]).is_file()
            assert item["path"] == str(out / item["file"]) and (out / item["preview"]).is_file()
            assert item["expected_error"]["metric"] == "ao_rmse" and item["expected_error"]["value"] == ao_rmse
    channels = {o["output"]: o["channels"] for o in report["objects"][0]["outputs"]}
    assert channels == {"ao": ["Y", "A"], "bent_normal": ["X", "Y", "Z", "A"], "irradiance": ["R", "G", "B", "A"]}
    assert report["run"]["arguments"][0] == str(scenes["demo"]) and report["recovered"] == []


def test_vertex_bake_saves_a_copy_with_the_engines_attributes(scenes, tmp_path):
    """Direct light only (``--bounces 0``, and bounces=0 in the engine's bake): what this checks is the
    saved copy and its attributes. Bounced light in vertex bakes, on different thread counts, is
    tests/test_farm.py's test_vertex_shards_on_different_threads_merged_equal_the_one_shot_bake; the
    two bounce caches were most of this test's time."""
    out = tmp_path / "out"
    before = hashlib.sha256(scenes["demo"].read_bytes()).hexdigest()
    args = ["--target", "vertex", "--objects", "Torus,Cube", "--outputs", "ao,vector_irradiance", "--resolution", "16",
            "--threads", "1", "--bounces", "0"]
    result = cli(scenes["demo"], *args, "--out", out)
    assert result.returncode == 0, result.stderr
    assert sorted(p.name for p in out.iterdir()) == ["demo.baked.blend", "report.json"]
    assert hashlib.sha256(scenes["demo"].read_bytes()).hexdigest() == before  # the input is untouched
    assert leftovers(out) == []
    report = json.loads((out / "report.json").read_text())
    assert report["saved_blend"] == str(out / "demo.baked.blend")
    assert report["settings"]["threads"] == 1 and report["plan"]["threads"] == 1  # engine below: all cores
    assert report["objects"][0]["outputs"][1]["attributes"] == ["sb_vector_irradiance_r", "sb_vector_irradiance_g",
                                                                "sb_vector_irradiance_b"]
    found = saved_attributes(out / "demo.baked.blend", ["Torus", "Cube"])
    bpy.ops.wm.open_mainfile(filepath=str(scenes["demo"]), load_ui=False, use_scripts=False)
    engine.bake(bpy.context.scene, BakeSettings(outputs=("ao", "vector_irradiance"), quality="DRAFT",
                                                target="ATTRIBUTE", bounces=0), targets=["Torus", "Cube"])
    expected = read_attributes(["Torus", "Cube"])
    assert len(expected) == 2 * 4
    assert_same_attributes(found, expected)


def test_image_bake_with_save_blend_packs_the_images(scenes, tmp_path):
    saved = tmp_path / "elsewhere" / "with_images.blend"
    result = cli(scenes["demo"], "--objects", "Cube", *SMALL, "--out", tmp_path / "out", "--save-blend", saved)
    assert result.returncode == 0, result.stderr
    assert saved.is_file() and leftovers(tmp_path) == []
    ours, _ = exr.read_exr(tmp_path / "out" / "Cube.ao.exr")
    bpy.ops.wm.open_mainfile(filepath=str(saved), load_ui=False, use_scripts=False)
    image = bpy.data.images["Cube_ao"]
    assert image.packed_file is not None and image.is_float
    pixels = np.empty(len(image.pixels), np.float32)
    image.pixels.foreach_get(pixels)
    assert np.array_equal(pixels.reshape(48, 48, 4)[..., 0], ours[..., 0])


def test_default_objects_and_folder(scenes, tmp_path):
    """Nothing selected: every mesh with a UV map; files go to bake_output/ next to the .blend."""
    blend = tmp_path / "plain.blend"
    shutil.copy(scenes["plain"], blend)
    result = cli(blend, "--size", "24", "--resolution", "16")
    assert result.returncode == 0, result.stderr
    out = tmp_path / "bake_output"
    assert sorted(p.name for p in out.iterdir()) == ["Box.ao.exr", "Ground.ao.exr", "Subdivided.ao.exr",
                                                     "report.json"]
    report = json.loads((out / "report.json").read_text())
    assert report["objects_source"] == "all meshes with a UV map"
    assert report["settings"]["quality_source"] == "--resolution" and report["settings"]["resolution"] == 16


def _save_with_scene_settings(source, target, **values):
    """A copy of the .blend `source` at `target` whose scene's Silhouette Bake settings have these
    values (the add-on's properties registered for it where they are not)."""
    from addon.blender import props

    bpy.ops.wm.open_mainfile(filepath=str(source), load_ui=False, use_scripts=False)
    registered = hasattr(bpy.types.Scene, "silhouette_bake")
    if not registered:
        for cls in props.classes:
            bpy.utils.register_class(cls)
        props.register_properties()
    try:
        for name, value in values.items():
            setattr(bpy.context.scene.silhouette_bake, name, value)
        bpy.ops.wm.save_as_mainfile(filepath=str(target), copy=True)
    finally:
        if not registered:
            props.unregister_properties()
            for cls in reversed(props.classes):
                bpy.utils.unregister_class(cls)
    return target


def test_quality_comes_from_the_scene_when_set(scenes, tmp_path):
    blend = _save_with_scene_settings(scenes["demo"], tmp_path / "custom_quality.blend", quality="CUSTOM",
                                      resolution=12)
    result = cli(blend, "--objects", "Cube", "--size", "16", "--out", tmp_path / "out")
    assert result.returncode == 0, result.stderr
    settings = json.loads((tmp_path / "out" / "report.json").read_text())["settings"]
    assert (settings["quality"], settings["resolution"], settings["quality_source"]) == ("CUSTOM", 12, "scene")
    result = cli(scenes["demo"], "--objects", "Cube", "--size", "16", "--out", tmp_path / "default")
    settings = json.loads((tmp_path / "default" / "report.json").read_text())["settings"]
    # The panel's default (the presets file's): one .blend bakes alike in the panel and here.
    assert (settings["quality"], settings["resolution"], settings["quality_source"]) == ("HIGH", 64, "default (High)")
    assert planning.default_preset() == "HIGH" and BakeSettings().quality == "HIGH"


def test_ao_distance_comes_from_the_option_the_scene_or_the_world(scenes, tmp_path):
    """--ao-distance D (inf: unbounded) over the scene's Silhouette Bake AO Distance (if the file
    sets it) over the world's AO distance, as Cycles' AO bake uses it; report.json states it."""

    def bake(blend, name, *extra):
        out = tmp_path / name
        result = cli(blend, "--objects", "Ground", "--size", "24", "--resolution", "16", "--out", out, *extra)
        assert result.returncode == 0, result.stderr
        report = json.loads((out / "report.json").read_text())
        pixels, _ = read_top_down(out / "Ground.ao.exr")
        return report, float(pixels[..., 0].mean())

    report, world_mean = bake(scenes["plain"], "world")
    assert report["settings"]["ao_distance_source"] == "default (the world's AO distance)"
    assert report["plan"]["ao_distance"] == {"value": 10.0, "unbounded": False,
                                             "source": "World > Ambient Occlusion > Distance, which Cycles' AO "
                                                       "bake uses"}
    assert "AO distance: 10 m (World > Ambient Occlusion > Distance, which Cycles' AO bake uses)" in \
        report["plan"]["lines"]
    report, near_mean = bake(scenes["plain"], "near", "--ao-distance", "0.05")
    assert report["settings"]["ao_distance_source"] == "--ao-distance"
    assert report["plan"]["ao_distance"]["value"] == 0.05 and near_mean > world_mean + 0.01
    report, unbounded_mean = bake(scenes["plain"], "unbounded", "--ao-distance", "inf")
    assert report["plan"]["ao_distance"]["unbounded"] is True and report["plan"]["ao_distance"]["value"] is None
    assert unbounded_mean == pytest.approx(world_mean, abs=1e-6)  # the 4 m scene is within 10 m anyway

    blend = _save_with_scene_settings(scenes["plain"], tmp_path / "custom_distance.blend", ao_distance_mode="CUSTOM",
                                      ao_distance=0.05)
    report, scene_mean = bake(blend, "scene")
    assert report["settings"]["ao_distance_source"] == "scene"
    assert report["plan"]["ao_distance"]["value"] == pytest.approx(0.05)  # a single-precision property
    assert scene_mean == pytest.approx(near_mean, abs=1e-6)
    report, _ = bake(blend, "option", "--ao-distance", "unbounded")
    assert report["settings"]["ao_distance_source"] == "--ao-distance" and report["plan"]["ao_distance"]["unbounded"]


# --------------------------------------------------------------------------- failures

FAILURES = {
    "missing .blend": (lambda s, out: [s["folder"] / "missing.blend"], 2, "missing.blend: no such file"),
    "unreadable .blend": (lambda s, out: [s["bad"]], 2, "cannot read"),
    "a folder as .blend": (lambda s, out: [s["folder"]], 2, "is a folder, not a .blend file"),
    "unknown object": (lambda s, out: [s["demo"], "--objects", "Suzanne,Nope"], 2, "unknown object 'Nope'"),
    "not a mesh": (lambda s, out: [s["demo"], "--objects", "Camera"], 2, "'Camera' is a camera object, not a mesh"),
    "no UV map": (lambda s, out: [s["plain"], "--objects", "NoUV"], 2, "'NoUV' has no UV map"),
    "no such UV map": (lambda s, out: [s["demo"], "--uv-map", "Lightmap"], 2, "has no UV map 'Lightmap'"),
    "output folder below a file": (lambda s, out: [s["demo"], "--out", s["bad"] / "out"], 2,
                                   "is not writable: Not a directory"),
    "output folder is a file": (lambda s, out: [s["demo"], "--out", s["bad"]], 2, "is a file, not a folder"),
    "unknown output": (lambda s, out: [s["demo"], "--outputs", "ao,glow"], 2, "unknown output(s) glow"),
    "unknown option": (lambda s, out: [s["demo"], "--colour", "red"], 2, "unrecognized arguments: --colour"),
    "bad size": (lambda s, out: [s["demo"], "--size", "0x5"], 2, "is not a size"),
    "bad AO distance": (lambda s, out: [s["demo"], "--ao-distance", "-1"], 2, "is not a distance"),
    "no .blend argument": (lambda s, out: ["--size", "16"], 2, "SCENE.blend argument is missing"),
    "save-blend not a .blend": (lambda s, out: [s["demo"], "--target", "vertex", "--save-blend", out / "x.txt"], 2,
                                "must end in .blend"),
    "engine refuses (modifiers change the topology)": (
        lambda s, out: [s["plain"], "--target", "vertex", "--objects", "Subdivided"], 1,
        "modifiers change the topology"),
}


@pytest.mark.parametrize("case", list(FAILURES))
def test_failure_exit_status_and_one_line(scenes, tmp_path, case):
    build, status, message = FAILURES[case]
    out = tmp_path / "out"
    args = build(scenes, out)
    if "--out" not in args and args and str(args[0]).endswith(".blend"):
        args = [*args, "--out", out]
    result = cli(*args, "--resolution", "16")
    assert result.returncode == status, result.stderr
    assert message in error_line(result)
    assert not out.exists() or list(out.iterdir()) == []


def test_output_folder_not_writable_for_its_owner(scenes, tmp_path):
    if os.geteuid() == 0:
        pytest.skip("root writes into read-only folders; the read-only mount test covers this")
    out = tmp_path / "locked"
    out.mkdir(mode=0o500)
    result = cli(scenes["demo"], *SMALL, "--out", out)
    assert result.returncode == 2 and "is not writable: Permission denied" in error_line(result)


@needs_mount
def test_output_folder_on_a_read_only_file_system(scenes, tmp_path):
    result = cli_on_tmpfs(tmp_path / "ro", "ro,size=64k", scenes["demo"], *SMALL, "--out", tmp_path / "ro" / "out")
    assert result.returncode == 2, result.stderr
    assert "is not writable: Read-only file system" in error_line(result)


@needs_mount
@pytest.mark.parametrize("target", ["image", "vertex"])
def test_disk_full_on_a_small_file_system(scenes, tmp_path, target):
    """Real ENOSPC: a 64 KiB tmpfs.  (Blender's own compressed save reports success on a full
    disk and truncates the file; the CLI reads the copy back and says so.)"""
    mount = tmp_path / "small"
    args = ["--objects", "Cube", "--size", "256", "--resolution", "16", "--previews"] if target == "image" else \
        ["--objects", "Cube", "--target", "vertex", "--resolution", "16"]
    result = cli_on_tmpfs(mount, "size=64k", scenes["demo"], *args, "--out", mount / "out")
    assert result.returncode == 1, result.stderr
    message = error_line(result)
    assert message.startswith("disk full: no space left in") and "nothing was written" in message
    assert [line for line in result.stdout.splitlines() if line.startswith("LEFT ")] == [f"LEFT {mount / 'out'}"]


@pytest.mark.parametrize("layer", ["exr", "png", "report"])
def test_disk_full_in_the_write_layer_keeps_the_previous_outputs(scenes, tmp_path, monkeypatch, layer):
    """In-process: each write layer fails with ENOSPC; the previous run's files stay as they were."""
    import io

    from addon import previews

    out = tmp_path / "out"
    args = [str(scenes["demo"]), "--objects", "Cube", *SMALL, "--previews", "--out", str(out)]
    assert batch.main(args, stdout=io.StringIO(), stderr=io.StringIO()) == 0
    before = digest(out)

    def full(*_args, **_kwargs):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    target = {"exr": (exr, "write_exr"), "png": (previews, "write_png"), "report": (staging, "write_json_atomic")}
    monkeypatch.setattr(*target[layer], full)
    handler_before = signal.getsignal(signal.SIGINT)  # SIG_IGN where pytest runs in a background job
    stderr = io.StringIO()
    status = batch.main(args, stdout=io.StringIO(), stderr=stderr)
    assert status == 1
    lines = [line for line in stderr.getvalue().splitlines() if line.startswith(ERROR)]
    assert len(lines) == 1 and lines[0].startswith(ERROR + "disk full: no space left in " + str(out)), lines
    assert digest(out) == before and leftovers(out) == []
    assert signal.getsignal(signal.SIGINT) is handler_before  # main() put it back


# --------------------------------------------------------------------------- interrupts

BIG = ["--size", "512", "--resolution", "256"]  # a few seconds of core time: long enough to interrupt


def _stderr_of(running: Running):
    return type("Result", (), {"stderr": "\n".join(running.lines)})()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_signal_during_the_bake_leaves_nothing(scenes, tmp_path, signum):
    out = tmp_path / "out"
    running = Running(scenes["demo"], *BIG, "--out", out)
    running.wait_for("integrating")
    running.process.send_signal(signum)
    assert running.finish() == 128 + signum
    assert error_line(_stderr_of(running)) == f"interrupted by {signal.Signals(signum).name}; nothing was written"
    assert list(out.iterdir()) == []


def test_sigkill_leaves_only_a_staging_folder_that_the_next_run_removes(scenes, tmp_path):
    out = tmp_path / "out"
    running = Running(scenes["demo"], *BIG, "--out", out)
    running.wait_for("integrating")
    running.process.kill()
    assert running.finish() == -signal.SIGKILL
    left = list(out.iterdir())
    assert len(left) == 1 and left[0].name.startswith(staging.PREFIX) and left[0].name.endswith(staging.SUFFIX)
    assert [p.name for p in left[0].iterdir()] == ["lock"]
    result = cli(scenes["demo"], "--objects", "Cube", *SMALL, "--out", out)
    assert result.returncode == 0, result.stderr
    assert f"removed {left[0].name}, left by a run that was killed" in result.stderr
    assert sorted(p.name for p in out.iterdir()) == ["Cube.ao.exr", "report.json"] and leftovers(out) == []


def test_sigkill_before_the_commit_keeps_the_previous_outputs(scenes, tmp_path):
    out, elsewhere = tmp_path / "out", tmp_path / "elsewhere"
    first = cli(scenes["demo"], "--objects", "Cube", *SMALL, "--previews", "--out", out)
    assert first.returncode == 0, first.stderr
    before = digest(out)
    # Image files staged, and a .blend beside its final path: both must go.
    args = ["--objects", "Cube", *SMALL, "--outputs", "ao,irradiance", "--out", out,
            "--save-blend", elsewhere / "copy.blend"]
    running = Running(scenes["demo"], *args, env={batch.PAUSE_ENV: "60"})
    running.wait_for("pausing")
    running.process.kill()
    running.finish()
    assert digest(out) == before
    (folder,) = [p for p in out.iterdir() if p.name.startswith(staging.PREFIX)]
    assert sorted(p.name for p in folder.iterdir()) == ["Cube.ao.exr", "Cube.irradiance.exr", "external.json",
                                                        "lock", "report.json"]
    assert [p.name for p in elsewhere.iterdir()][0].startswith(".copy.silhouette-bake-")
    again = cli(scenes["demo"], *args)
    assert again.returncode == 0, again.stderr
    # The stale preview of Cube's AO went with the new AO; nothing temporary is left anywhere.
    assert sorted(p.name for p in out.iterdir()) == ["Cube.ao.exr", "Cube.irradiance.exr", "report.json"]
    assert [p.name for p in elsewhere.iterdir()] == ["copy.blend"] and leftovers(tmp_path) == []


def test_sigint_before_the_commit_keeps_the_previous_outputs(scenes, tmp_path):
    out = tmp_path / "out"
    assert cli(scenes["demo"], "--objects", "Cube", *SMALL, "--out", out).returncode == 0
    before = digest(out)
    running = Running(scenes["demo"], "--objects", "Cube", *SMALL, "--outputs", "ao,sh1", "--out", out,
                      env={batch.PAUSE_ENV: "60"})
    running.wait_for("pausing")
    running.process.send_signal(signal.SIGINT)
    assert running.finish() == 130
    assert digest(out) == before and leftovers(out) == []


class _Killed(BaseException):
    pass


def test_a_commit_killed_half_way_is_finished_by_the_next_run(tmp_path, monkeypatch):
    area = staging.Staging(tmp_path)
    names = ["a.exr", "b.exr", "report.json"]
    for name in names:
        area.path(name).write_text(f"new {name}")
        (tmp_path / name).write_text(f"old {name}")
    (tmp_path / "a.png").write_text("stale preview")
    real_replace, renamed = os.replace, []

    def dies_after_one(source, destination):  # the journal is written, then one output renamed
        if Path(destination).name != staging.JOURNAL:
            if renamed:
                raise _Killed()
            renamed.append(source)
        real_replace(source, destination)

    monkeypatch.setattr(os, "replace", dies_after_one)
    with pytest.raises(_Killed):
        area.commit([(area.path(n), tmp_path / n) for n in names], [tmp_path / "a.png"])
    monkeypatch.undo()
    assert [(tmp_path / n).read_text() for n in names] == ["new a.exr", "old b.exr", "old report.json"]
    area._close_lock()  # the process is gone, and its lock with it
    notes = staging.recover(tmp_path)
    assert len(notes) == 1 and notes[0].startswith("finished the interrupted commit")
    assert sorted(p.name for p in tmp_path.iterdir()) == names
    assert [(tmp_path / n).read_text() for n in names] == [f"new {n}" for n in names]


def test_recover_leaves_a_live_runs_staging_folder_alone(tmp_path):
    area = staging.Staging(tmp_path)
    assert staging.recover(tmp_path) == [] and area.folder.is_dir()
    area.discard()
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------- progress

class _Clock:
    def __init__(self, step: float):
        self.now, self.step = 0.0, step

    def __call__(self) -> float:
        self.now += self.step
        return self.now


def test_progress_lines_every_tenth_or_every_two_seconds():
    import io

    stream = io.StringIO()
    progress = batch.Progress(stream, interactive=False, clock=_Clock(0.001))
    for done in range(0, 1001, 5):
        assert progress(done, 1000) is True
    lines = stream.getvalue().splitlines()
    assert lines[0] == "silhouette-bake: integrating 1,000 shade points" and len(lines) == 11
    assert lines[-1].startswith("silhouette-bake: 100 % (1,000/1,000")
    slow = io.StringIO()
    progress = batch.Progress(slow, interactive=False, clock=_Clock(0.5))
    for done in range(0, 21):
        progress(done, 1000)  # 2 % in 10 s: a line every 2 s
    assert len(slow.getvalue().splitlines()) == 1 + 5


def test_progress_bar_on_a_terminal():
    import io

    stream = io.StringIO()
    progress = batch.Progress(stream, interactive=True, clock=_Clock(0.2))
    for done in (0, 500, 1000):
        progress(done, 1000)
    progress.finish()
    text = stream.getvalue()
    assert text.count("\r") == 3 and "[" + "#" * 30 + "] 100 %" in text and text.endswith("\n")


def test_core_seconds_per_object_are_interpolated_within_reports():
    progress = batch.Progress(open(os.devnull, "w"), interactive=False)
    progress.samples = [(10.0, 0), (11.0, 100), (13.0, 300)]
    assert progress.seconds_between(0, 50) == pytest.approx(0.5)
    assert progress.seconds_between(50, 200) == pytest.approx(1.5)
    assert progress.seconds_between(200, 300) == pytest.approx(1.0)


def test_blender_arguments_before_the_separator_are_not_ours():
    assert batch.script_arguments(["blender", "-b", "x.blend", "--python", "b.py", "--", "--size", "8"], True) == \
        ["--size", "8"]
    assert batch.script_arguments(["blender", "-b", "x.blend", "--python", "b.py"], True) == []
    assert batch.blend_arguments(["blender", "-b", "x.blend", "--python", "y.blend", "--", "z.blend"]) == ["x.blend"]
    assert batch.file_stem("Suzanne.001") == "Suzanne.001" and batch.file_stem("a/b c") == "a_b_c"


# --------------------------------------------------------------------------- the real Blender

REAL_BLENDER = (
    pytest.mark.real_blender,
    pytest.mark.skipif(not real_blender.is_provisioned(),
                       reason=f"no real Blender at {real_blender.chroot_dir()}: run 'python3 build.py blender'"),
    pytest.mark.skipif(not sys.platform.startswith("linux") or os.geteuid() != 0,
                       reason="the real-Blender chroot needs root on Linux"),
)


def real(function):
    """Marks a test real_blender, skipped where the chroot is not provisioned."""
    for mark in REAL_BLENDER:
        function = mark(function)
    return function


BATCH = ROOT / "addon" / "batch.py"


def blender(blend, *args, binds=(), script=BATCH, python_expr=None, env=None, timeout=300):
    return real_blender.run_blender_background(blend, script, [str(a) for a in args], python_expr=python_expr,
                                               binds=[ROOT, *binds], env=env, timeout=timeout)


@pytest.fixture(scope="module")
def scenes43(tmp_path_factory):
    """demo.blend written by Blender 4.3 (which cannot read bpy 5.0's files), for both runs."""
    folder = tmp_path_factory.mktemp("batch_blender43")
    result = real_blender.run_blender_background(None, ROOT / "blend_scenes" / "generate.py",
                                                 ["--only", "demo", "--out", str(folder)], binds=[ROOT, folder],
                                                 timeout=300)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    return folder


_SAVE_RENDER = """
import bpy, os, sys
ours = sys.argv[sys.argv.index("--") + 1:]
out = ours[ours.index("--out") + 1]
scene = bpy.context.scene
scene.render.image_settings.file_format = "OPEN_EXR"
scene.render.image_settings.color_depth = "32"
bpy.data.images["Suzanne_ao"].save_render(os.path.join(os.path.dirname(out), "saved_Suzanne_ao.exr"), scene=scene)
"""


@real
def test_real_blender_image_bake_equals_the_pip_module_run(scenes43, tmp_path):
    demo = scenes43 / "demo.blend"
    ours, theirs = tmp_path / "blender", tmp_path / "pip"
    result = blender(demo, *IMAGE_ARGS, "--out", ours, binds=[scenes43, tmp_path], python_expr=_SAVE_RENDER)
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-3000:]
    assert not [line for line in result.stderr.splitlines() if line.startswith(ERROR)]
    pip = cli(demo, *IMAGE_ARGS, "--out", theirs)
    assert pip.returncode == 0, pip.stderr
    assert assert_same_images(ours, theirs, tolerance=1e-5) == 6 and leftovers(ours) == []
    report = json.loads((ours / "report.json").read_text())
    assert report["versions"]["blender"].startswith("4.") and report["versions"]["python"].startswith("3.13")
    assert report["versions"]["numpy"].startswith("2.") and report["versions"]["blender_binary"] != "bpy module"
    assert report["versions"]["core"] == addon.core.library_version()
    for name in ("Suzanne.ao.png", "Cube.irradiance.png"):
        a, _ = read_top_down(ours / name)
        b, _ = read_top_down(theirs / name)
        assert np.abs(a - b).max() <= 1 / 255 + 1e-6
    # Oriented as the real Blender saves the baked image.
    saved, _ = read_top_down(tmp_path / "saved_Suzanne_ao.exr")
    ao, _ = read_top_down(ours / "Suzanne.ao.exr")
    assert np.abs(saved[..., 0] - ao[..., 0]).max() <= 1e-6 and np.abs(saved[..., 3] - ao[..., 1]).max() <= 1e-6



@real
def test_real_blender_vertex_bake_equals_the_pip_module_run(scenes43, tmp_path):
    demo = scenes43 / "demo.blend"
    # Direct light: with the demo's 4 bounces the two differed by 2.5e-5 in sh1 (the bounce pass's
    # albedo is each Blender's own Cycles bake).
    args = ["--target", "vertex", "--objects", "Torus,Cube", "--outputs", "ao,sh1", "--resolution", "16",
            "--bounces", "0"]
    result = blender(demo, *args, "--out", tmp_path / "blender", binds=[scenes43, tmp_path])
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-3000:]
    pip = cli(demo, *args, "--out", tmp_path / "pip")
    assert pip.returncode == 0, pip.stderr
    found = saved_attributes(tmp_path / "blender" / "demo.baked.blend", ["Torus", "Cube"])
    expected = saved_attributes(tmp_path / "pip" / "demo.baked.blend", ["Torus", "Cube"])
    assert len(found) == 2 * 5
    assert_same_attributes(found, expected, tolerance=1e-5)


REAL_FAILURES = {
    "unknown object": (["--objects", "Nope"], 2, "unknown object 'Nope'"),
    "not a mesh": (["--objects", "Camera"], 2, "'Camera' is a camera object, not a mesh"),
    "no such UV map": (["--uv-map", "Lightmap"], 2, "has no UV map 'Lightmap'"),
    "unknown option": (["--colour", "red"], 2, "unrecognized arguments: --colour"),
}


@real
@pytest.mark.parametrize("case", list(REAL_FAILURES))
def test_real_blender_failures(scenes43, tmp_path, case):
    args, status, message = REAL_FAILURES[case]
    result = blender(scenes43 / "demo.blend", *args, "--out", tmp_path / "out", binds=[scenes43, tmp_path])
    assert result.returncode == status, result.stdout[-2000:] + result.stderr[-2000:]
    assert message in error_line(result)
    assert not (tmp_path / "out").exists() or list((tmp_path / "out").iterdir()) == []


@real
def test_real_blender_files_given_after_the_separator(scenes43, tmp_path, scenes):
    """``blender -b --python addon/batch.py -- SCENE.blend ...``: the script opens the file, so
    a missing or unreadable one gets our exit status and message."""
    out = tmp_path / "out"
    result = blender(None, tmp_path / "missing.blend", "--out", out, binds=[tmp_path])
    assert result.returncode == 2 and "missing.blend: no such file" in error_line(result)
    bad = tmp_path / "bad.blend"
    shutil.copy(scenes["bad"], bad)
    result = blender(None, bad, "--out", out, binds=[tmp_path])
    assert result.returncode == 2 and "cannot read" in error_line(result)
    result = blender(None, scenes43 / "demo.blend", "--objects", "Cube", *SMALL, "--out", out,
                     binds=[scenes43, tmp_path])
    assert result.returncode == 0, result.stderr[-2000:]
    assert sorted(p.name for p in out.iterdir()) == ["Cube.ao.exr", "report.json"]
    # Given to Blender itself, a missing file stops Blender before the script runs (its own
    # message, exit status 1).
    result = blender(tmp_path / "missing.blend", "--out", out, binds=[tmp_path])
    assert result.returncode == 1 and "Cannot read file" in result.stdout


_DISK_FULL = """
import errno, os, runpy, sys
sys.path.insert(0, os.environ["SB_ROOT"])
import addon.exr
def full(*args, **kwargs):
    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
addon.exr.write_exr = full
runpy.run_path(os.path.join(os.environ["SB_ROOT"], "addon", "batch.py"), run_name="__main__")
"""


@real
def test_real_blender_disk_full_in_the_write_layer(scenes43, tmp_path):
    script = tmp_path / "disk_full.py"
    script.write_text(_DISK_FULL)
    out = tmp_path / "out"
    result = blender(scenes43 / "demo.blend", "--objects", "Cube", *SMALL, "--out", out, script=script,
                     binds=[scenes43, tmp_path], env={"SB_ROOT": str(ROOT)})
    assert result.returncode == 1, result.stdout[-2000:] + result.stderr[-2000:]
    assert error_line(result).startswith("disk full: no space left in")
    assert list(out.iterdir()) == []


def _host_pid_of(marker: str) -> int | None:
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                argv = (entry / "cmdline").read_bytes().split(b"\0")
            except OSError:
                continue
            if argv and argv[0].endswith(b"blender") and marker.encode() in argv:
                return int(entry.name)
    return None


@real
def test_real_blender_sigint_leaves_nothing(scenes43, tmp_path):
    out = tmp_path / "out"
    finished = {}

    def bake():
        finished["result"] = blender(scenes43 / "demo.blend", *BIG, "--out", out, binds=[scenes43, tmp_path])

    worker = threading.Thread(target=bake)
    worker.start()
    deadline = time.monotonic() + 120
    pid = None
    while time.monotonic() < deadline and worker.is_alive():
        pid = pid or _host_pid_of(str(out))
        if pid and out.is_dir() and any(out.iterdir()):
            break
        time.sleep(0.05)
    time.sleep(1.0)  # into the core's loop
    assert pid is not None and worker.is_alive()
    os.kill(pid, signal.SIGINT)
    worker.join(120)
    result = finished["result"]
    assert result.returncode == 130, result.stderr[-2000:]
    assert error_line(result) == "interrupted by SIGINT; nothing was written"
    assert list(out.iterdir()) == []


_INSTALLED = """
import bpy, os, runpy
assert bpy.ops.extensions.package_install_files(
    filepath=os.environ["SB_ZIP"], repo="user_default", enable_on_install=True) == {"FINISHED"}
folder = os.path.join(bpy.utils.user_resource("EXTENSIONS", path="user_default"), "silhouette_bake")
runpy.run_path(os.path.join(folder, "batch.py"), run_name="__main__")
import sys
print("BATCH_MODULES", sorted(name for name in sys.modules if name.endswith(".batch")))
"""


@real
def test_real_blender_runs_the_installed_extensions_batch_script(scenes43, tmp_path):
    sys.path.insert(0, str(ROOT))
    try:
        import build
    finally:
        sys.path.remove(str(ROOT))
    package = build.build_package()
    script = tmp_path / "installed.py"
    script.write_text(_INSTALLED)
    out = tmp_path / "out"
    result = blender(scenes43 / "demo.blend", "--objects", "Cube", *SMALL, "--out", out, script=script,
                     binds=[scenes43, tmp_path], env={"SB_ZIP": str(package)})
    assert result.returncode == 0, result.stdout[-2000:] + result.stderr[-2000:]
    assert "BATCH_MODULES ['bl_ext.user_default.silhouette_bake.batch']" in result.stdout
    pip = cli(scenes43 / "demo.blend", "--objects", "Cube", *SMALL, "--out", tmp_path / "pip")
    assert pip.returncode == 0 and assert_same_images(out, tmp_path / "pip", tolerance=1e-5) == 1


def test_a_bake_process_runs_openblas_on_one_thread_unless_told_otherwise(monkeypatch):
    """``python3 -m addon.batch`` sets OPENBLAS_NUM_THREADS=1 before numpy loads (its imports are
    the standard library's: numpy reads the variable once, at its own import), and keeps a value
    the user set."""
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    batch._one_blas_thread()
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1"
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "3")
    batch._one_blas_thread()
    assert os.environ["OPENBLAS_NUM_THREADS"] == "3"
    loaded = subprocess.run([sys.executable, "-c", "import sys, addon.batch; print('numpy' in sys.modules)"],
                            cwd=ROOT, capture_output=True, text=True, check=True)
    assert loaded.stdout.strip() == "False"
