#!/usr/bin/env python3
"""Measure the quality presets and write addon/quality_presets.json.

    .venv/bin/python tools/calibrate_presets.py [--texels 128] [--reference 1024] [--dry-run]
    .venv/bin/python tools/calibrate_presets.py --cycles-only     # only the distances from Cycles

A preset states two errors, labelled apart, because they answer different questions:

- **discretisation** (``ao_rmse``, ``irradiance_relative_rmse``): how far the bake is from our own
  converged answer (K = ``--reference``, 1024) at the same shade points -- the error that K
  controls and that shrinks as K grows;
- **from converged Cycles** (``cycles_ao_rmse_median`` / ``_max``, ``cycles_irradiance_relative_rmse_median`` /
  ``_max``, and each case in ``cycles_cases``): how far the same K is from the stored Cycles
  references of the regression scenes (blend_scenes/references/), noise-corrected, with one shade
  point per texel (the add-on's default), as docs/accuracy.json records them
  (tests/benchmarks/accuracy.py). Model differences (a texel's footprint, Cycles' terminator
  offset) dominate it beyond K = 32, so it hardly falls with K; its median is the typical scene and
  its largest the worst measured (Suzanne's small triangles, whose texels Cycles averages).

The standard scene (DESIGN.md's benchmark): Suzanne subdivided twice (15.7k triangles) over a
ground plane; the shade points are the texels of Suzanne's own UV map at 128 x 128, built by the
add-on's shade-point layer exactly as a bake builds them.  For each preset's K it measures

- the core's wall time per shade point on one thread, for AO (tangent-frame closed form; also
  the path of irradiance under a uniform world) and for irradiance under an HDR sky (world-frame
  tables): "seconds per point per thread", the best of ``--repeats`` runs (single-threaded, so
  that other work on a shared machine disturbs it least; the plan divides by the thread count);
- AO RMSE against a run at the reference K, and the irradiance RMSE divided by the mean
  irradiance, against the same reference;
- once, the cost of building the core's scene per triangle;
- how the time per point grows with the scene: Suzanne subdivided 0 to 3 times at the default
  preset's K, fitted as (triangles / standard triangles) ^ exponent ("triangle_scaling");
- the wall time of rendering a procedural world (a Sky Texture) as the add-on's panorama;

and it takes the distances from Cycles from docs/accuracy.json. It needs the pip ``bpy`` module
(for Suzanne) and the built core library.  The accuracy benchmark (``python3 build.py bench
accuracy --write-presets``) rewrites the per-preset figures from its own standard scene
(blend_scenes/suzanne_sunset.blend under its HDRI), and the distances from Cycles from the cases it
has just measured, and keeps the scene-wide ones this script measures (scene build, triangle
scaling, panorama); running this script afterwards replaces the per-preset figures with its own.
The format is documented in addon/planning.py.
"""
from __future__ import annotations

import argparse
import datetime
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
ACCURACY_RECORD = ROOT / "docs" / "accuracy.json"
#: The figures of a preset that come from Cycles, per error: (key in docs/accuracy.json's kinds, preset keys).
CYCLES_KINDS = {"ao": "ao_rmse", "irradiance": "irradiance_relative_rmse"}

PRESETS = (  # name, label, K
    ("DRAFT", "Draft", 16),
    ("MEDIUM", "Medium", 32),
    ("HIGH", "High", 64),
    ("VERY_HIGH", "Very High", 128),
    ("ULTRA", "Ultra", 256),
)
DEFAULT = "HIGH"


def sky_map(height=256, width=512) -> np.ndarray:
    """An HDR sky: a blue gradient and a 3-degree sun 30 degrees up, 1000x brighter than the sky."""
    from addon.environment_maps import pixel_directions

    d = pixel_directions(height, width)
    sun = np.array([math.cos(math.radians(30)) * math.cos(math.radians(40)),
                    math.cos(math.radians(30)) * math.sin(math.radians(40)), math.sin(math.radians(30))])
    inside = d @ sun > math.cos(math.radians(3))
    up = np.clip(d[..., 2], 0, 1)[..., None]
    sky = (1 - up) * np.array([0.9, 0.9, 1.0]) + up * np.array([0.2, 0.35, 0.8])
    sky = np.where(d[..., 2:3] < 0, np.array([0.15, 0.12, 0.1]), sky)
    return np.where(inside[..., None], np.array([1000.0, 900.0, 800.0]), sky).astype(np.float32)


def standard_scene(texels: int, levels: int = 2):
    """(vertices, triangles, points, normals, description) of the standard scene (Suzanne
    subdivided ``levels`` times)."""
    import bpy

    from addon.blender import export
    from addon.texels import texel_shade_points

    bpy.ops.wm.read_homefile(use_empty=True, app_template="")
    bpy.ops.mesh.primitive_monkey_add(size=2.0, location=(0.0, 0.0, 1.0))
    monkey = bpy.context.active_object
    modifier = monkey.modifiers.new("Subdivision", "SUBSURF")
    modifier.levels = levels
    bpy.ops.mesh.primitive_plane_add(size=10.0, location=(0.0, 0.0, 0.0))
    depsgraph = bpy.context.evaluated_depsgraph_get()
    occluders = export.collect_occluders(depsgraph)
    with export.evaluated_mesh(monkey, depsgraph) as mesh:
        surface = export.surface_mesh(mesh, monkey.matrix_world, export.uv_layer_name(mesh))
    points, _ = texel_shade_points(surface, texels, texels)
    description = f"Suzanne (subdivided twice) over a plane, {texels}x{texels} texels of Suzanne"
    return occluders.vertices, occluders.triangles, points.position, points.normal, description


def panorama_seconds(repeats: int) -> float:
    """Wall time of the add-on's world panorama render of a Sky Texture world (best of runs)."""
    import bpy

    from addon.blender.world import render_panorama

    world = bpy.data.worlds.new("CalibrationSky")
    if bpy.app.version < (5, 0, 0):
        world.use_nodes = True
    sky = world.node_tree.nodes.new("ShaderNodeTexSky")
    background = next(n for n in world.node_tree.nodes if n.type == "BACKGROUND")
    world.node_tree.links.new(sky.outputs["Color"], background.inputs["Color"])
    seconds, _ = best_time(lambda: render_panorama(world), repeats)
    bpy.data.worlds.remove(world)
    return seconds


def best_time(function, repeats=3):
    best, result = math.inf, None
    for _ in range(repeats):
        started = time.perf_counter()
        result = function()
        best = min(best, time.perf_counter() - started)
    return best, result


def case_label(case: dict) -> str:
    """A case of docs/accuracy.json as tests/benchmarks/accuracy.py names it."""
    within = f" within {case['distance']:g} m" if case.get("distance") is not None else ""
    return f"{case['scene']}/{case['target']} {'AO' if case['kind'] == 'ao' else 'irradiance'}{within}"


def cycles_distances(record: dict, resolution: int) -> dict:
    """{preset key: {case label: error}}: the noise-corrected RMSE against the stored Cycles
    reference of each case of ``record`` (docs/accuracy.json) for ours at K = ``resolution`` with
    one shade point per texel (irradiance: relative to the reference's mean)."""
    out = {}
    for case in record["cases"]:
        run = next((r for r in case["runs"] if r["method"] == "ours" and r["setting"] == resolution), None)
        if run is None:
            raise ValueError(f"{case_label(case['case'])}: no run of ours at K = {resolution} in the accuracy record")
        out.setdefault(CYCLES_KINDS[case["case"]["kind"]], {})[case_label(case["case"])] = run["corrected"]
    return out


def add_cycles_distances(data: dict, record: dict, source: str = "docs/accuracy.json") -> dict:
    """Set every preset's distances from converged Cycles (see the module's docstring) in the
    presets ``data`` from the accuracy ``record``; returns ``data``."""
    for preset in data["presets"].values():
        cases = cycles_distances(record, preset["resolution"])
        preset["cycles_cases"] = cases
        for key, values in cases.items():
            preset[f"cycles_{key}_median"] = float(np.median(list(values.values())))
            preset[f"cycles_{key}_max"] = max(values.values())
    meta = record.get("meta", {})
    data["measured"]["cycles"] = {
        "source": source, "script": meta.get("script", "tests/benchmarks/accuracy.py"), "date": meta.get("date"),
        "about": "noise-corrected RMSE (irradiance: / the reference's mean) of ours at the preset's K, one shade point "
                 "per texel, against the stored Cycles reference of each regression scene in cycles_cases "
                 "(blend_scenes/references/); the median and the largest over them"}
    return data


def write_cycles_distances(presets_file: Path, record_file: Path = ACCURACY_RECORD) -> Path:
    """Rewrite only the distances from Cycles in ``presets_file`` from ``record_file``."""
    data = json.loads(presets_file.read_text())
    source = record_file.relative_to(ROOT).as_posix() if record_file.is_relative_to(ROOT) else str(record_file)
    add_cycles_distances(data, json.loads(record_file.read_text()), source)
    presets_file.write_text(json.dumps(data, indent=2) + "\n")
    return presets_file


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--texels", type=int, default=128)
    parser.add_argument("--reference", type=int, default=1024, help="K of the reference run")
    parser.add_argument("--repeats", type=int, default=2, help="runs per figure; the best is kept")
    parser.add_argument("--dry-run", action="store_true", help="print the table, do not write the file")
    parser.add_argument("--cycles-only", action="store_true",
                        help="only rewrite the distances from Cycles, from docs/accuracy.json")
    args = parser.parse_args(argv)
    if args.cycles_only:
        from addon.planning import PRESETS_FILE

        print(f"wrote {write_cycles_distances(PRESETS_FILE)}")
        return 0

    from addon.core import Scene
    from addon.planning import PRESETS_FILE

    vertices, triangles, points, normals, description = standard_scene(args.texels)
    threads = 1
    build, scene = best_time(lambda: Scene(vertices, triangles), args.repeats)
    environment = sky_map()
    print(f"{description}: {len(triangles)} triangles, {len(points)} shade points, {threads} threads; "
          f"scene build {build * 1e3:.1f} ms", flush=True)

    reference_ao = scene.integrate(points, normals, ("ao",), resolution=args.reference)["ao"]
    reference_irradiance = scene.integrate(points, normals, ("irradiance",), resolution=args.reference,
                                           environment=environment)["irradiance"]
    mean_irradiance = float(reference_irradiance.mean())
    presets = {}
    for name, label, K in PRESETS:
        t_ao, ao = best_time(lambda k=K: scene.integrate(points, normals, ("ao",), resolution=k,
                                                         threads=threads)["ao"], args.repeats)
        t_env, irradiance = best_time(lambda k=K: scene.integrate(points, normals, ("irradiance",), resolution=k,
                                                                  environment=environment,
                                                                  threads=threads)["irradiance"], args.repeats)
        presets[name] = {
            "label": label,
            "resolution": K,
            "seconds_per_point_thread": t_ao * threads / len(points),
            "seconds_per_point_thread_environment": t_env * threads / len(points),
            "ao_rmse": float(np.sqrt(np.mean((ao - reference_ao) ** 2))),
            "irradiance_relative_rmse": float(np.sqrt(np.mean((irradiance - reference_irradiance) ** 2))
                                              / mean_irradiance),
        }
        p = presets[name]
        print(f"{name:10s} K={K:4d}  AO {p['seconds_per_point_thread'] * 1e6:7.1f} us/pt/thread  "
              f"RMSE {p['ao_rmse']:.2e}   sky {p['seconds_per_point_thread_environment'] * 1e6:7.1f} us/pt/thread  "
              f"rel. RMSE {p['irradiance_relative_rmse']:.2e}", flush=True)

    scaling_k = {n: k for n, _, k in PRESETS}[DEFAULT]
    counts, per_point = [], []
    for levels in (0, 1, 2, 3):
        v, t, p, n, _ = standard_scene(64, levels)
        with Scene(v, t) as s:
            seconds, _ = best_time(lambda s=s, p=p, n=n: s.integrate(p, n, ("ao",), resolution=scaling_k,
                                                                     threads=threads), args.repeats)
        counts.append(int(len(t)))
        per_point.append(seconds * threads / len(p))
        print(f"scaling: {len(t):6d} triangles  {per_point[-1] * 1e6:7.1f} us/pt/thread", flush=True)
    exponent = float(np.polyfit(np.log(counts), np.log(per_point), 1)[0])
    print(f"scaling exponent {exponent:.3f}")

    panorama = panorama_seconds(args.repeats)
    print(f"panorama render {panorama:.2f} s")

    data = {
        "format": 1,
        "default": DEFAULT,
        "measured": {
            "script": "tools/calibrate_presets.py",
            "scene": description,
            "triangles": int(len(triangles)),
            "shade_points": int(len(points)),
            "threads": threads,
            "reference_resolution": args.reference,
            "environment": "HDR sky 512x256 with a 3-degree sun (1000x the sky)",
            "machine": f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} CPUs".strip(),
            "python": platform.python_version(),
            "load_average": round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
            "date": datetime.date.today().isoformat(),
        },
        "scene_build_seconds_per_triangle": build / len(triangles),
        "panorama_render_seconds": panorama,
        "triangle_scaling": {
            "about": "time per point ~ (occluder triangles / measured.triangles) ^ exponent, fitted at "
                     f"K = {scaling_k} on Suzanne subdivided 0..3 times ({64}x{64} texels)",
            "resolution": scaling_k,
            "triangles": counts,
            "seconds_per_point_thread": per_point,
            "exponent": exponent,
        },
        "presets": presets,
    }
    add_cycles_distances(data, json.loads(ACCURACY_RECORD.read_text()))
    text = json.dumps(data, indent=2) + "\n"
    if args.dry_run:
        print(text)
    else:
        PRESETS_FILE.write_text(text)
        print(f"wrote {PRESETS_FILE}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
