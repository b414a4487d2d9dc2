"""Production-scale bakes, ours beside Cycles, each through its own command line (figures, not a
test; ``python3 build.py bench production``, writes docs/production.md).

- **High to low**: beast.obj (../shared/models) Loop-subdivided three times (4.13M triangles) and
  decimated to half by Blender's Decimate modifier (collapse): the high poly, a dense sculpt of
  about 2M triangles.  The low poly: beast.obj itself decimated to 2 % (Decimate, collapse),
  Smart UV Project, shaded smooth.  AO of the high poly baked into the low poly's UVs, selected to
  active with an extrusion of 2 % of the model's size, unbounded AO, margin 0, at 512^2 and
  2048^2: ours (``python -m addon.batch ... --selected-to-active --source High --extrusion E``)
  at K = 16 and 32, Cycles at 256 spp (``bpy.ops.object.bake`` with use_selected_to_active, in a
  process of its own: ``production.py cycles ...``), and the error of each against Cycles at
  1024 spp (RMSE over the texels both baked; Cycles' own 256-spp noise is in it too).  Each
  process is timed whole (wall clock, opening the file included) and its peak resident memory
  read by /usr/bin/time; our report.json gives the stages (prepare: export, the sources' scene;
  compute: the core's scene, the rays, the integration).
- **Memory that follows the outputs**: the demo scene (python3 build.py demo's) at 1024^2 to
  8192^2 with ao and irradiance: peak memory and time of each bake, and the slope of peak memory
  against the texels (bytes per texel).
- ``--large``: beast Loop x2 (1.03M triangles) on a ground quad, the ground's AO at 8192^2 (one
  shade point per texel under the model and around it).

The scenes are built once into out/bench/production/ (Blender's Decimate and Smart UV Project
through the pip bpy module).
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from tests.benchmarks.meshes import loop_subdivide, weld  # noqa: E402
from tests.reference import load_obj  # noqa: E402

MODELS = ROOT.parent / "shared" / "models" if (ROOT.parent / "shared" / "models").is_dir() else \
    ROOT.parents[1] / "shared" / "models"
WORK = ROOT / "out" / "bench" / "production"
DOC = ROOT / "docs" / "production.md"
PYTHON = sys.executable
HIGH_TO_LOW = WORK / "beast_high_to_low.blend"
LARGE = WORK / "beast_1m_ground.blend"
DEMO = ROOT / "blend_scenes" / "demo.blend"


# --------------------------------------------------------------------------- scenes (bpy)

def _mesh_object(bpy, name: str, vertices: np.ndarray, faces: np.ndarray):
    """A mesh object from numpy arrays through foreach_set (no Python lists per element)."""
    mesh = bpy.data.meshes.new(name)
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", np.asarray(vertices, np.float32).ravel())
    mesh.loops.add(faces.size)
    mesh.loops.foreach_set("vertex_index", np.asarray(faces, np.int32).ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    mesh.polygons.foreach_set("loop_total", np.full(len(faces), 3, np.int32))
    mesh.update()
    mesh.validate()
    obj = bpy.data.objects.new(name, mesh)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def _decimate(bpy, obj, ratio: float) -> None:
    modifier = obj.modifiers.new("Decimate", "DECIMATE")
    modifier.decimate_type = "COLLAPSE"
    modifier.ratio = ratio
    with bpy.context.temp_override(object=obj, active_object=obj, selected_objects=[obj]):
        bpy.ops.object.modifier_apply(modifier=modifier.name)


def _fresh_scene(bpy) -> None:
    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    world = bpy.data.worlds.new("World")
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    background = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    background.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    bpy.context.scene.world = world


def build_high_to_low(path: Path = HIGH_TO_LOW) -> dict:
    import bpy

    started = time.perf_counter()
    vertices, faces = load_obj(MODELS / "beast.obj")
    vertices, faces = weld(vertices, faces)
    _fresh_scene(bpy)
    dense, dense_faces = loop_subdivide(vertices, faces, 3)
    high = _mesh_object(bpy, "High", dense, dense_faces)
    del dense, dense_faces
    _decimate(bpy, high, 0.5)
    low = _mesh_object(bpy, "Low", vertices, faces)
    _decimate(bpy, low, 0.02)
    with bpy.context.temp_override(object=low, active_object=low, selected_objects=[low],
                                   selected_editable_objects=[low]):
        bpy.context.view_layer.objects.active = low
        bpy.ops.object.mode_set(mode="EDIT")
        bpy.ops.mesh.select_all(action="SELECT")
        bpy.ops.uv.smart_project(island_margin=0.01)
        bpy.ops.object.mode_set(mode="OBJECT")
    low.data.polygons.foreach_set("use_smooth", np.ones(len(low.data.polygons), bool))
    low.data.update()
    size = float(np.ptp(np.asarray(vertices), axis=0).max())
    bpy.context.scene["sb_extrusion"] = 0.02 * size
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    info = {"high": _triangles(high), "low": _triangles(low), "size": size, "extrusion": 0.02 * size,
            "seconds": time.perf_counter() - started}
    path.with_suffix(".json").write_text(json.dumps(info))
    return info


def build_large(path: Path = LARGE) -> dict:
    import bpy

    from tests.benchmarks.meshes import with_ground

    vertices, faces = load_obj(MODELS / "beast.obj")
    dense, dense_faces = loop_subdivide(vertices, faces, 2)
    _, (ground, ground_faces), (_, _, extent) = with_ground(dense, dense_faces)
    _fresh_scene(bpy)
    _mesh_object(bpy, "Beast", dense, dense_faces)
    plane = _mesh_object(bpy, "Ground", ground, ground_faces)
    # The ground faces +y (OBJ files are y-up): its UVs are x and z over its square.
    uv = (ground[ground_faces.ravel()][:, [0, 2]] - ground[0, [0, 2]]) / (3.0 * extent)
    plane.data.uv_layers.new(name="UVMap").data.foreach_set("uv", uv.astype(np.float32).ravel())
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    info = {"triangles": len(dense_faces) + len(ground_faces)}
    path.with_suffix(".json").write_text(json.dumps(info))
    return info


def _triangles(obj) -> int:
    obj.data.calc_loop_triangles()
    return len(obj.data.loop_triangles)


# --------------------------------------------------------------------------- one measured process

def measured(command: list[str], log: Path) -> dict:
    """Run ``command`` under /usr/bin/time -v: {"seconds" (wall), "peak_bytes", "returncode"}."""
    started = time.perf_counter()
    with open(log, "w") as handle:
        result = subprocess.run(["/usr/bin/time", "-v", *command], stdout=handle, stderr=subprocess.STDOUT,
                                cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)})
    seconds = time.perf_counter() - started
    text = log.read_text()
    peak = re.search(r"Maximum resident set size \(kbytes\): (\d+)", text)
    if result.returncode != 0:
        raise RuntimeError(f"{' '.join(command)} failed ({result.returncode}); see {log}")
    return {"seconds": seconds, "peak_bytes": int(peak.group(1)) * 1024 if peak else None}


def ours(blend: Path, out: Path, arguments: list[str], log: Path) -> dict:
    run = measured([PYTHON, "-m", "addon.batch", str(blend), *arguments, "--out", str(out)], log)
    report = json.loads((out / "report.json").read_text())
    run["timings"] = report["timings"]
    run["shade_points"] = report["shade_points"]
    return run


def cycles(blend: Path, size: int, samples: int, out: Path, log: Path) -> dict:
    run = measured([PYTHON, str(Path(__file__)), "cycles", str(blend), str(size), str(samples), str(out)], log)
    run.update(json.loads(out.with_suffix(".json").read_text()))
    return run


def cycles_process(blend: str, size: int, samples: int, out: str) -> None:
    """``production.py cycles BLEND SIZE SAMPLES OUT.npy``: Cycles' selected-to-active AO bake."""
    from blend_scenes import cycles_bake

    cycles_bake.open_blend(blend)
    import bpy

    extrusion = float(bpy.context.scene["sb_extrusion"])
    pixels, seconds, _ = cycles_bake.bake_image("Low", "AO", size=size, samples=samples, margin=0,
                                                selected_to_active={"sources": ["High"], "extrusion": extrusion})
    np.save(out, pixels)
    Path(out).with_suffix(".json").write_text(json.dumps({"bake_seconds": seconds}))


def rmse_against(ours_path: Path, reference: np.ndarray) -> tuple[float, int]:
    from addon import exr

    pixels, _ = exr.read_exr(ours_path)
    both = (pixels[..., -1] > 0) & (reference[..., 3] > 0.5)
    difference = pixels[..., 0][both] - reference[..., 0][both]
    return float(np.sqrt(np.mean(difference ** 2))), int(both.sum())


# --------------------------------------------------------------------------- the benchmarks

def high_to_low(sizes, resolutions, results: dict) -> None:
    info = json.loads(HIGH_TO_LOW.with_suffix(".json").read_text()) if HIGH_TO_LOW.exists() else build_in_process(
        "high_to_low")
    results["high_to_low_scene"] = info
    for size in sizes:
        folder = WORK / f"h2l_{size}"
        folder.mkdir(parents=True, exist_ok=True)
        reference_file = folder / "cycles_1024.npy"
        if not reference_file.exists():
            cycles(HIGH_TO_LOW, size, 1024, reference_file, folder / "cycles_1024.log")
        reference = np.load(reference_file)
        row = {"size": size, "cycles": {}, "ours": {}}
        run = cycles(HIGH_TO_LOW, size, 256, folder / "cycles_256.npy", folder / "cycles_256.log")
        pixels = np.load(folder / "cycles_256.npy")
        both = (pixels[..., 3] > 0.5) & (reference[..., 3] > 0.5)
        run["rmse"] = float(np.sqrt(np.mean((pixels[..., 0][both] - reference[..., 0][both]) ** 2)))
        row["cycles"]["256"] = run
        print(f"{size}^2 Cycles 256 spp: {run['seconds']:.1f} s (bake {run['bake_seconds']:.1f} s), peak "
              f"{run['peak_bytes'] / 2**30:.2f} GiB, RMSE {run['rmse']:.4f}", flush=True)
        for k in resolutions:
            out = folder / f"ours_{k}"
            arguments = ["--objects", "Low", "--selected-to-active", "--source", "High", "--extrusion",
                         f"{info['extrusion']:.6g}", "--size", str(size), "--resolution", str(k), "--outputs", "ao",
                         "--ao-distance", "inf", "--margin", "0", "--threads", "2"]
            run = ours(HIGH_TO_LOW, out, arguments, folder / f"ours_{k}.log")
            run["rmse"], run["texels"] = rmse_against(out / "Low.ao.exr", reference)
            row["ours"][str(k)] = run
            t = run["timings"]
            print(f"{size}^2 ours K = {k}: {run['seconds']:.1f} s (prepare {t['prepare']:.1f} s, compute "
                  f"{t['compute']:.1f} s, write {t['write']:.1f} s), peak {run['peak_bytes'] / 2**30:.2f} GiB, "
                  f"RMSE {run['rmse']:.4f} on {run['texels']:,} texels", flush=True)
        results.setdefault("high_to_low", []).append(row)


def demo_sizes(sizes, results: dict) -> None:
    rows = []
    for size in sizes:
        out = WORK / f"demo_{size}"
        run = ours(DEMO, out, ["--outputs", "ao,irradiance", "--size", str(size), "--resolution", "16"],
                   WORK / f"demo_{size}.log")
        run["size"] = size
        rows.append(run)
        print(f"demo {size}^2 ao,irradiance K = 16: {run['seconds']:.1f} s, peak {run['peak_bytes'] / 2**30:.2f} GiB, "
              f"{run['shade_points']:,} shade points", flush=True)
    texels = np.array([r["size"] ** 2 for r in rows], np.float64)
    peaks = np.array([r["peak_bytes"] for r in rows], np.float64)
    slope = float(np.polyfit(texels, peaks, 1)[0]) if len(rows) > 1 else None
    results["demo"] = {"rows": rows, "bytes_per_texel": slope}
    if slope is not None:
        print(f"peak memory grows by {slope:.1f} bytes per texel (ao + irradiance: 4 + 2 x 4 x 2 + 3 of buffers)")


def large(results: dict) -> None:
    if not LARGE.exists():
        build_in_process("large")
    out = WORK / "large_8192"
    run = ours(LARGE, out, ["--objects", "Ground", "--outputs", "ao", "--size", "8192", "--resolution", "16",
                            "--margin", "0"], WORK / "large_8192.log")
    results["large"] = run
    print(f"1M triangles, 8192^2: {run['seconds']:.1f} s, peak {run['peak_bytes'] / 2**30:.2f} GiB, "
          f"{run['shade_points']:,} shade points", flush=True)


def build_in_process(which: str) -> dict:
    WORK.mkdir(parents=True, exist_ok=True)
    subprocess.run([PYTHON, str(Path(__file__)), "build", which], check=True, cwd=ROOT,
                   env={**os.environ, "PYTHONPATH": str(ROOT)})
    path = HIGH_TO_LOW if which == "high_to_low" else LARGE
    return json.loads(path.with_suffix(".json").read_text())


def main(argv=None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] == ["cycles"]:
        cycles_process(argv[1], int(argv[2]), int(argv[3]), argv[4])
        return 0
    if argv[:1] == ["build"]:
        print(json.dumps(build_high_to_low() if argv[1] == "high_to_low" else build_large()))
        return 0
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[512, 2048], help="high-to-low image sizes")
    parser.add_argument("--resolutions", type=int, nargs="+", default=[16, 32], help="our K for high to low")
    parser.add_argument("--demo-sizes", type=int, nargs="*", default=[1024, 2048, 4096, 8192])
    parser.add_argument("--large", action="store_true", help="also the 1M-triangle scene at 8192^2")
    parser.add_argument("--skip-high-to-low", action="store_true")
    parser.add_argument("--json", type=Path, default=WORK / "figures.json")
    args = parser.parse_args(argv)
    WORK.mkdir(parents=True, exist_ok=True)
    results = {"machine": f"{platform.machine()}, {os.cpu_count()} cores", "date": datetime.date.today().isoformat()}
    if not args.skip_high_to_low:
        high_to_low(args.sizes, args.resolutions, results)
    if args.demo_sizes:
        demo_sizes(args.demo_sizes, results)
    if args.large:
        large(results)
    args.json.write_text(json.dumps(results, indent=1))
    print(f"figures: {args.json}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
