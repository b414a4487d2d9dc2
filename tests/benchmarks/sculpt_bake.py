"""High to low from a dense sculpt, ours beside Cycles, both through their command lines
(figures, not a test; `python3 build.py bench sculpt`, writes a section of docs/core_speed.md).

The scene stands in for the production case of issue 22: a real model of ../shared/models
Loop-subdivided to a sculpt's density (teapot x4: 1.62M triangles), and its low poly made as an
artist makes it, a Decimate modifier (collapse, ratio 0.02) applied to a copy and unwrapped with
Smart UV Project. High is the source, Low the target (Cycles' Selected to Active, extrusion
--extrusion, no cage, no maximum ray distance), AO into a --size map, margin 0.

Each bake is its own process, as a user runs it, timed whole (load, preparation, bake, files) with
its peak resident memory (the child's rusage):

- ours: ``python -m addon.batch SCENE --objects Low --selected-to-active --source High --extrusion E
  --size N --outputs ao --resolution K --threads T --margin 0 --ao-distance inf`` at each --ours K;
- Cycles: the same file through ``blend_scenes/cycles_bake.py`` (this script's ``cycles`` command,
  with the pip bpy module: CPU, fixed seed, no adaptive sampling or denoising, T threads) at each
  --cycles spp, and at --reference spp for the reference.

Errors are AO RMSE against the reference over the texels the reference covers. The generated
.blend and the reference are cached under the user cache folder (``$XDG_CACHE_HOME`` or
~/.cache, then silhouette-bake-bench/sculpt/), keyed by the settings that make them, and made
again when missing; the reference's time is then that of the run that made it.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
MODELS = ROOT.parent / "shared" / "models"
HEADING = "## Sculpt high to low beside Cycles"
TARGET, SOURCE = "Low", "High"
SIZE_METRES = 2.0  # the model's largest dimension after scaling (Suzanne's size)


@dataclass
class Run:
    """One bake process: what ran and what it cost."""
    label: str
    wall_s: float
    cpu_s: float
    peak_bytes: int
    bake_s: float          # the bake alone: our core's time (report.json), Cycles' bake operator
    rmse: float = float("nan")
    detail: str = ""


def cache_folder() -> Path:
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "silhouette-bake-bench" / "sculpt"


#: Runs the command given as its arguments and writes its exit status and rusage (JSON) to the
#: file named first.  A child's ru_maxrss starts at its parent's resident size at the fork (Linux
#: keeps the copied address space's high-water mark through exec), so the command is started from
#: this small launcher rather than from the caller, which may be large (a test run).
_LAUNCHER = """import json, os, subprocess, sys
child = subprocess.Popen(sys.argv[2:])
_, status, usage = os.wait4(child.pid, 0)
with open(sys.argv[1], "w") as f:
    json.dump({"exit": os.waitstatus_to_exitcode(status), "cpu": usage.ru_utime + usage.ru_stime,
               "maxrss_kb": usage.ru_maxrss}, f)
"""


def measured(label: str, command: list[str], env=None) -> tuple[Run, str]:
    """Run `command` as a child process: its wall time, CPU time and peak resident memory."""
    with tempfile.TemporaryDirectory() as folder:
        usage_file = Path(folder) / "usage.json"
        started = time.perf_counter()
        child = subprocess.run([sys.executable, "-c", _LAUNCHER, str(usage_file), *command], cwd=ROOT, env=env,
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, check=False)
        wall = time.perf_counter() - started
        output = child.stdout
        usage = json.loads(usage_file.read_text()) if usage_file.is_file() else {"exit": child.returncode}
    if usage["exit"] != 0:
        raise SystemExit(f"sculpt_bake: {label} failed (exit {usage['exit']}):\n{output[-4000:]}")
    return Run(label, wall, usage["cpu"], usage["maxrss_kb"] * 1024, float("nan")), output


# --------------------------------------------------------------------------- in the child (bpy)

def generate(path: Path, model: str, levels: int, ratio: float) -> None:
    """Write the High/Low pair (see the module's docstring) to `path`."""
    import bpy

    sys.path.insert(0, str(ROOT))
    from tests.benchmarks.meshes import loop_subdivide
    from tests.reference import load_obj

    vertices, faces = loop_subdivide(*load_obj(MODELS / f"{model}.obj"), levels)
    vertices = vertices[:, [0, 2, 1]] * [1.0, -1.0, 1.0]  # OBJ's y up -> Blender's z up
    lo, hi = vertices.min(axis=0), vertices.max(axis=0)
    vertices = (vertices - 0.5 * (lo + hi)) * (SIZE_METRES / float((hi - lo).max()))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.world = bpy.data.worlds.new("World")
    mesh = bpy.data.meshes.new(SOURCE)
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", vertices.astype(np.float32).ravel())
    mesh.loops.add(3 * len(faces))
    mesh.loops.foreach_set("vertex_index", faces.astype(np.int32).ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(0, 3 * len(faces), 3, dtype=np.int32))
    mesh.update(calc_edges=True)
    mesh.shade_smooth()
    high = bpy.data.objects.new(SOURCE, mesh)
    scene.collection.objects.link(high)
    low = bpy.data.objects.new(TARGET, mesh.copy())
    low.data.name = TARGET
    scene.collection.objects.link(low)
    modifier = low.modifiers.new("Decimate", "DECIMATE")
    modifier.decimate_type, modifier.ratio = "COLLAPSE", ratio
    decimated = bpy.data.meshes.new_from_object(low.evaluated_get(bpy.context.evaluated_depsgraph_get()))
    previous = low.data
    low.modifiers.remove(modifier)
    low.data = decimated
    bpy.data.meshes.remove(previous)
    decimated.name = TARGET
    bpy.ops.object.select_all(action="DESELECT")
    bpy.context.view_layer.objects.active = low
    low.select_set(True)
    bpy.ops.object.mode_set(mode="EDIT")
    bpy.ops.mesh.select_all(action="SELECT")
    bpy.ops.uv.smart_project(island_margin=0.02)
    bpy.ops.object.mode_set(mode="OBJECT")
    high.select_set(True)
    bake = scene.render.bake
    bake.use_selected_to_active, bake.use_cage, bake.max_ray_distance = True, False, 0.0
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    low_triangles = sum(len(polygon.vertices) - 2 for polygon in decimated.polygons)
    print(json.dumps({"high_triangles": len(faces), "low_triangles": low_triangles,
                      "low_faces": len(decimated.polygons)}))


def cycles(blend: Path, samples: int, size: int, extrusion: float, threads: int, out: Path) -> None:
    """Cycles' AO bake of Low from High; the pixels to `out` (.npy), the operator's time to stdout."""
    sys.path.insert(0, str(ROOT))
    from blend_scenes import cycles_bake

    configure = cycles_bake.configure_cycles

    def with_threads(scene, *args, **kwargs):  # the reference settings, at a fixed thread count
        distance = configure(scene, *args, **kwargs)
        scene.render.threads_mode, scene.render.threads = "FIXED", threads
        return distance

    cycles_bake.configure_cycles = with_threads
    cycles_bake.open_blend(blend)
    pixels, seconds, _ = cycles_bake.bake_image(TARGET, "AO", size=size, samples=samples, selected_to_active={
        "sources": [SOURCE], "extrusion": extrusion, "max_ray_distance": 0.0})
    np.save(out, pixels)
    print(json.dumps({"seconds": seconds}))


# --------------------------------------------------------------------------- the parent

def last_json(output: str) -> dict:
    return json.loads([line for line in output.splitlines() if line.startswith("{")][-1])


def ensure_scene(args) -> tuple[Path, dict]:
    folder = cache_folder()
    folder.mkdir(parents=True, exist_ok=True)
    stem = f"{args.model}_loop{args.levels}_decimate{args.ratio:g}"
    blend, info_path = folder / f"{stem}.blend", folder / f"{stem}.json"
    if not (blend.is_file() and info_path.is_file()):
        print(f"generating {blend} ({args.model} Loop x{args.levels}, Decimate {args.ratio:g}, Smart UV Project)",
              flush=True)
        partial = blend.with_suffix(".partial.blend")
        run, output = measured("generate", [sys.executable, __file__, "generate", str(partial), args.model,
                                            str(args.levels), str(args.ratio)])
        info = {**last_json(output), "generate_s": run.wall_s, "made": time.strftime("%Y-%m-%d %H:%M")}
        partial.replace(blend)
        info_path.write_text(json.dumps(info))
    return blend, json.loads(info_path.read_text())


def cycles_run(args, blend: Path, samples: int, out: Path) -> Run:
    command = [sys.executable, __file__, "cycles", str(blend), str(samples), str(args.size), str(args.extrusion),
               str(args.threads), str(out)]
    run, output = measured(f"Cycles {samples} spp", command)
    run.bake_s = last_json(output)["seconds"]
    return run


def ensure_reference(args, blend: Path) -> tuple[np.ndarray, Run, str]:
    stem = blend.stem + f"_size{args.size}_extrusion{args.extrusion:g}_ao{args.reference}spp"
    pixels, record = blend.with_name(stem + ".npy"), blend.with_name(stem + ".json")
    if pixels.is_file() and record.is_file() and pixels.stat().st_mtime >= blend.stat().st_mtime:
        saved = json.loads(record.read_text())
        return np.load(pixels), Run(**saved["run"]), f"cached, made {saved['made']}"
    partial = pixels.with_name(stem + ".partial.npy")
    run = cycles_run(args, blend, args.reference, partial)
    partial.replace(pixels)
    record.write_text(json.dumps({"run": run.__dict__, "made": time.strftime("%Y-%m-%d %H:%M")}))
    return np.load(pixels), run, "made in this run"


def ours_run(args, blend: Path, resolution: int, out: Path) -> tuple[Run, np.ndarray]:
    import OpenImageIO as oiio

    command = [sys.executable, "-m", "addon.batch", str(blend), "--objects", TARGET, "--selected-to-active",
               "--source", SOURCE, "--no-use-cage", "--extrusion", str(args.extrusion), "--max-ray-distance", "0",
               "--size", str(args.size), "--outputs", "ao", "--resolution", str(resolution), "--threads",
               str(args.threads), "--margin", "0", "--ao-distance", "inf", "--out", str(out)]
    run, _ = measured(f"ours K = {resolution}", command, env={**os.environ, "PYTHONPATH": str(ROOT)})
    report = json.loads((out / "report.json").read_text())
    target = report["objects"][0]
    run.bake_s = target["core_seconds"]
    timings = ", ".join(f"{name} {seconds:.1f} s" for name, seconds in report["timings"].items()
                        if isinstance(seconds, (int, float)) and seconds >= 0.5)
    run.detail = f"{target['shade_points']:,} shade points; {timings}"
    image = oiio.ImageInput.open(str(out / target["outputs"][0]["file"]))
    pixels = np.ascontiguousarray(image.read_image("float")[::-1])  # files run top down, Blender bottom up
    image.close()
    return run, pixels[..., 0]


def rmse(values: np.ndarray, reference: np.ndarray, covered: np.ndarray) -> float:
    return float(np.sqrt(np.mean((values[covered] - reference[covered]) ** 2)))


def gib(n: float) -> str:
    return f"{n / 2**30:.2f} GB"


def table(runs: list[Run], versus: Run) -> list[str]:
    spp = versus.label.split()[1]
    out = [f"| bake | process time | of it the bake | process CPU time | peak memory | AO RMSE | time / Cycles {spp} "
           f"spp | CPU time / Cycles {spp} spp | RMSE / Cycles {spp} spp |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        out.append(f"| {r.label} | {r.wall_s:.1f} s | {r.bake_s:.1f} s | {r.cpu_s:.1f} s | {gib(r.peak_bytes)} "
                   f"| {r.rmse:.4f} | {r.wall_s / versus.wall_s:.2f}x | {r.cpu_s / versus.cpu_s:.2f}x "
                   f"| {r.rmse / versus.rmse:.2f}x |")
    return out


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["generate"]:
        generate(Path(argv[1]), argv[2], int(argv[3]), float(argv[4]))
        return 0
    if argv[:1] == ["cycles"]:
        cycles(Path(argv[1]), int(argv[2]), int(argv[3]), float(argv[4]), int(argv[5]), Path(argv[6]))
        return 0
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--model", default="teapot", choices=("teapot", "beast", "spot"))
    parser.add_argument("--levels", type=int, default=4, help="Loop subdivisions of the model (teapot x4: 1.62M)")
    parser.add_argument("--ratio", type=float, default=0.02, help="the Decimate (collapse) ratio of the low poly")
    parser.add_argument("--size", type=int, default=512, help="the map's size (N x N)")
    parser.add_argument("--extrusion", type=float, default=0.02, help="Selected to Active extrusion (the model is 2 m)")
    parser.add_argument("--threads", type=int, default=2, help="threads of every bake, ours and Cycles'")
    parser.add_argument("--ours", type=int, nargs="+", default=[16, 32], help="our resolutions K")
    parser.add_argument("--cycles", type=int, nargs="+", default=[64, 256], help="Cycles' samples per texel")
    parser.add_argument("--reference", type=int, default=1024, help="samples of Cycles' reference")
    parser.add_argument("--keep", type=Path, help="keep every bake's files in this folder (default: none kept)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "core_speed.md",
                        help="markdown file whose section this rewrites ('-': none)")
    args = parser.parse_args(argv)
    if not MODELS.is_dir():
        print(f"sculpt_bake: the real meshes are not available ({MODELS} does not exist)", file=sys.stderr)
        return 1
    load = os.getloadavg()[0]
    blend, info = ensure_scene(args)
    print(f"scene {blend}: High {info['high_triangles']:,} triangles ({args.model} Loop x{args.levels}), Low "
          f"{info['low_triangles']:,} triangles (Decimate {args.ratio:g}, Smart UV Project); {args.size}² AO, "
          f"extrusion {args.extrusion:g}, {args.threads} threads, load average {load:.1f}", flush=True)
    reference, reference_run, made = ensure_reference(args, blend)
    covered = reference[..., 3] > 0
    truth = reference[..., 0]
    print(f"reference: Cycles {args.reference} spp, {made}: {reference_run.wall_s:.1f} s, {covered.sum():,} texels "
          "covered", flush=True)
    runs = []
    with tempfile.TemporaryDirectory(prefix="sb-sculpt-") as scratch:
        if args.keep is not None:
            args.keep.mkdir(parents=True, exist_ok=True)
            scratch = args.keep
        # Ours and Cycles' alternate, so that a spell of load on this shared machine falls on both.
        for index in range(max(len(args.ours), len(args.cycles))):
            if index < len(args.ours):
                k = args.ours[index]
                run, ao = ours_run(args, blend, k, Path(scratch) / f"ours{k}")
                run.rmse = rmse(ao, truth, covered)
                runs.append(run)
                print(f"  {run.label}: {run.wall_s:.1f} s, core {run.bake_s:.1f} s, CPU {run.cpu_s:.1f} s, peak "
                      f"{gib(run.peak_bytes)}, RMSE {run.rmse:.4f} ({run.detail})", flush=True)
            if index < len(args.cycles):
                spp = args.cycles[index]
                out = Path(scratch) / f"cycles{spp}.npy"
                run = cycles_run(args, blend, spp, out)
                run.rmse = rmse(np.load(out)[..., 0], truth, covered)
                runs.append(run)
                print(f"  {run.label}: {run.wall_s:.1f} s, bake {run.bake_s:.1f} s, CPU {run.cpu_s:.1f} s, peak "
                      f"{gib(run.peak_bytes)}, RMSE {run.rmse:.4f}", flush=True)
    end_load = os.getloadavg()[0]
    ours = [r for r in runs if r.label.startswith("ours")]
    theirs = [r for r in runs if r.label.startswith("Cycles")]
    versus = max(theirs, key=lambda r: int(r.label.split()[1]))
    lines = [HEADING, "",
             f"`python3 build.py bench sculpt --size {args.size}` on {time.strftime('%Y-%m-%d')} (x86_64, "
             f"{os.cpu_count()} cores shared with other engineers, load average {load:.1f} before and "
             f"{end_load:.1f} after: compare within this table only). High: {args.model} Loop-subdivided "
             f"{args.levels} times, {info['high_triangles']:,} triangles, {SIZE_METRES:g} m across; Low: its Decimate "
             f"(collapse, ratio {args.ratio:g}), {info['low_triangles']:,} triangles, Smart UV Project. AO of High "
             f"onto Low, Selected to Active, extrusion {args.extrusion:g}, no cage, {args.size}², margin 0, "
             f"{args.threads} threads each, each bake its own process through its command line (ours: "
             "`python -m addon.batch ... --selected-to-active`, its default adaptive anti-aliasing; Cycles: the bpy "
             "module through blend_scenes/cycles_bake.py). Process time is the whole process (load, preparation, "
             "bake, files); 'of it the bake' is our core's time (report.json) or Cycles' bake operator; CPU time "
             "the process's user and system time (less moved by other users' load than the wall time); peak "
             f"memory the process's peak resident size. RMSE over the {covered.sum():,} texels that Cycles' "
             f"{args.reference}-spp reference covers (its bake: {reference_run.wall_s:.1f} s, "
             f"{gib(reference_run.peak_bytes)}, {made}).", ""]
    lines += table(ours + theirs, versus)
    lines += ["", *[f"- {r.label}: {r.detail}" for r in ours]]
    print("\n".join(lines[2:]))
    record = cache_folder() / f"{blend.stem}_size{args.size}_runs.json"
    record.write_text(json.dumps({"date": time.strftime("%Y-%m-%d %H:%M"), "load": [load, end_load],
                                  "reference": reference_run.__dict__, "runs": [r.__dict__ for r in runs]}, indent=1))
    print(f"runs recorded in {record}")
    if str(args.out) != "-":
        sys.path.insert(0, str(ROOT))
        from tests.benchmarks.core_speed import write_part

        write_part(args.out, HEADING, "\n".join(lines))
        print(f"written the '{HEADING[3:]}' section of {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
