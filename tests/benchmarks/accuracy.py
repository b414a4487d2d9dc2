"""Error against time: Silhouette Bake beside Cycles and an Embree Monte-Carlo baseline.

    python3 build.py bench accuracy [--write-presets] [--only SCENE ...] [--quick] [--out DIR]

(``--only bounce_room``: the bounced-light case alone, tests/benchmarks/bounce_accuracy.py.)

For each case (scene, target object, AO or irradiance E/pi) it bakes the target's texels at the
stored Cycles reference's size (blend_scenes/references/) with

- ours: the add-on engine (``prepare`` + ``compute``), K = 8 ... 512, and K = 1024 as our own
  converged answer; where a texel holds many small triangles (Suzanne) also with Cycles' texel
  footprint (``texel_footprint="CYCLES"``);
- Cycles: CPU, no adaptive sampling or denoising, 4 ... 4096 samples (powers of 4),
  seed 11 (the references used 1 and 2);
- Embree (``tests/benchmarks/embree_sampler.py``): cosine-weighted stratified rays from the same
  shade points as ours, as many per point as Cycles takes per texel (on a big image every n-th
  row and column, its time scaled to the whole image; ours always integrates every texel, as a
  bake does, because neighbouring texels share work in the core); in the lamp scenes as many
  shadow rays per lamp and point, sampling each lamp's area or cap (next-event estimation, as a
  path tracer lights a diffuse point),

all on the same machine in the same run with two threads (two worker processes for Embree, whose
Python binding holds the GIL), timing wall clock and CPU (best of up to ``--repeats`` runs when a
run takes under 3 s). Ours and Embree include the engine's ``prepare`` (occluder export, shade
points, world map); Cycles' time is its bake operator's (scene sync, BVH, render).

Errors are RMSE over the covered texels (irradiance: divided by the reference's mean):
- against the stored Cycles reference, noise-corrected: sqrt(RMSE^2 - noise^2), the reference's
  noise measured from its two half-sample bakes (the raw RMSE cannot fall below that noise);
- each method against its own converged answer: Cycles against the reference (the same figure),
  ours and Embree against ours at K = 1024 at the same shade points.
The times each method needs to reach 0.01 and 0.002 are interpolated on the log-log curves.

Also measured: the shadow-terminator model difference (Cycles rebaked with
``shadow_terminator_geometry_offset = 0`` on the smooth-shaded targets, the references' seeds, so
the difference is paired), and with ``--write-presets`` the quality presets
(addon/quality_presets.json) from the standard scene, suzanne_sunset/Suzanne.

Writes docs/accuracy.md, docs/accuracy.png and docs/accuracy.json (every measured figure). With
``--only``, the cases (and model differences) of the other scenes keep their figures from the
existing docs/accuracy.json, so one case can be added or re-measured without running them all;
the page says which were measured when.
"""
from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import platform
import sys
import time
import types
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

THREADS = 2
RESOLUTIONS = (8, 16, 32, 64, 128, 256, 512)
OWN_REFERENCE_K = 1024
CYCLES_SEED = 11
TARGETS = (0.01, 0.002)
CHEAP_SECONDS = 3.0   # runs shorter than this are repeated, the best kept


@dataclasses.dataclass(frozen=True)
class Case:
    scene: str
    target: str
    kind: str                                    # "ao" or "irradiance"
    samples: tuple = (4, 16, 64, 256, 1024, 4096)  # Cycles spp per texel; Embree rays per texel
    subset: int = 1                              # Embree: every subset-th column and row (ours: all texels)
    footprint: int = 0                           # > 1: ours also with the CYCLES footprint, n x n
    distance: float | None = None                # AO within this distance (a DISTANCE_SPECS reference)
    embree: bool = True                          # False: no Embree runs (it reads no materials)
    without: tuple = ()                          # (setting, value): ours also without a material's effect

    @property
    def label(self) -> str:
        within = f" within {self.distance:g} m" if self.distance is not None else ""
        return f"{self.scene}/{self.target} {'AO' if self.kind == 'ao' else 'irradiance'}{within}"


CASES = (
    Case("sphere_plane", "Ground", "ao"),
    Case("suzanne_sunset", "Suzanne", "ao", footprint=4),
    Case("suzanne_sunset", "Suzanne", "irradiance", footprint=4),
    Case("room_window", "Room", "ao"),
    Case("room_window", "Room", "irradiance"),
    Case("instanced_cluster", "Ground", "ao", subset=4),
    Case("cad_part", "Part", "ao"),
    Case("local_ao", "Suzanne", "ao", footprint=4, distance=1.0),
    # Lamps (black worlds): soft shadows of area lamps (with spreads, under a ceiling) and of point
    # lamps with a radius; Embree samples each lamp directly (next-event estimation).
    Case("lamp_area", "Ground", "irradiance", footprint=2),
    Case("lamp_point", "Ground", "irradiance", footprint=2),
    # Materials (issue 25): a bump-mapped model and alpha-cutout foliage; also ours with the mesh's
    # normals and with opaque cards, what the bake gave before. Embree reads no materials.
    Case("bump_suzanne", "Suzanne", "ao", footprint=4, embree=False, without=(("shading_normals", "MESH"),)),
    Case("bump_suzanne", "Suzanne", "irradiance", footprint=4, embree=False,
         without=(("shading_normals", "MESH"),)),
    Case("foliage", "Ground", "ao", embree=False, without=(("transparency", "OPAQUE"),)),
)
#: The K at which ours is also baked without the material's effect (Case.without).
WITHOUT_K = 128
QUICK = dict(resolutions=(16, 64), own_k=256, samples=(4, 16))
# Smooth-shaded targets whose AO Cycles' shadow-terminator offset changes (kind, attribute).
TERMINATOR_TARGETS = (
    ("sphere_plane", "Sphere", "ao", None),
    ("suzanne_sunset", "Suzanne", "ao", None),
    ("suzanne_sunset", "Suzanne", "irradiance", None),
    ("demo", "Suzanne", "ao", None),
    ("cad_part", "Part", "ao", None),
    ("vertex_scene", "Target", "ao", "AO"),
)
STANDARD = ("suzanne_sunset", "Suzanne")   # the presets' scene


# --------------------------------------------------------------------------- measuring

def timed(function, repeats: int):
    """(result, wall seconds, CPU seconds) of the fastest of up to ``repeats`` runs; one run only
    when it takes CHEAP_SECONDS or more."""
    best = None
    for _ in range(max(1, repeats)):
        cpu, wall = time.process_time(), time.perf_counter()
        result = function()
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        if best is None or wall < best[1]:
            best = (result, wall, cpu)
        if wall >= CHEAP_SECONDS:
            break
    return best


@dataclasses.dataclass
class Run:
    method: str          # cycles, embree, ours, ours_footprint
    setting: int         # spp / rays per texel, or K
    wall: float
    cpu: float
    rmse: float          # raw, against the Cycles reference (relative for irradiance)
    corrected: float     # sqrt(rmse^2 - noise^2)
    own: float | None    # against the method's own converged answer (ours/Embree: ours at K=1024)
    rays_per_texel: float | None = None


@dataclasses.dataclass
class CaseResult:
    case: Case
    size: tuple
    texels: int
    compared: int
    noise: float             # reference noise, relative for irradiance
    reference_samples: int
    mean: float
    prepare_seconds: float
    points: int
    extrapolation: float     # Embree's times are scaled by this (1 unless a subset is integrated)
    runs: list = dataclasses.field(default_factory=list)

    @property
    def resolution(self) -> float:
        """Smallest noise-corrected error this reference resolves: the standard deviation of
        RMSE^2 - noise^2 is about 2 noise^2 / sqrt(texels) (both estimated over the same texels)."""
        return self.noise * math.sqrt(2.0) / self.compared ** 0.25

    def curve(self, method: str, which: str):
        runs = [r for r in self.runs if r.method == method and (which != "own" or r.own is not None)]
        return [(r.wall, r.own if which == "own" else r.corrected) for r in sorted(runs, key=lambda r: r.setting)]


def rmse(a, b) -> float:
    return float(np.sqrt(np.mean((np.asarray(a, np.float64) - np.asarray(b, np.float64)) ** 2)))


def _values(array, kind):
    """(V,) for AO, (V, 3) for irradiance."""
    array = np.asarray(array, np.float64)
    if kind == "ao":
        return array[:, 0] if array.ndim == 2 else array
    return array[:, :3] if array.ndim == 2 and array.shape[1] >= 3 else np.repeat(array.reshape(-1, 1), 3, axis=1)


def _settings(case, entry, resolution, footprint=None, overrides=()):
    import math

    from addon.settings import BakeSettings

    width, height = entry["size"]
    # One point per texel, or Cycles' footprint in every texel.
    extra = dict(samples_per_axis=footprint or 1, texel_footprint="CYCLES", antialiasing="EVERY_TEXEL")
    extra.update(dict(overrides))
    # The distance the reference was baked with; unbounded for the others (baked far beyond the scene).
    distance = case.distance if case.distance is not None else math.inf
    return BakeSettings(outputs=(case.kind,), quality="CUSTOM", resolution=resolution, width=width, height=height,
                        uv_map=entry["uv_map"], margin=0, ao_distance=distance, threads=THREADS, bounces=0, **extra)


def measure_case(case: Case, args) -> CaseResult:
    import bpy

    from addon.blender import bake as engine
    from addon.texels import texel_image
    from blend_scenes import references

    resolutions = QUICK["resolutions"] if args.quick else RESOLUTIONS
    own_k = QUICK["own_k"] if args.quick else OWN_REFERENCE_K
    samples = QUICK["samples"] if args.quick else case.samples
    reference, entry = references.load_reference(case.scene, case.target, case.kind, distance=case.distance)
    width, height = entry["size"]
    flat = reference.reshape(-1, 4)
    covered = np.flatnonzero(flat[:, 3] > 0.5)

    prepared, prepare_seconds, _ = timed(
        lambda: engine.prepare(bpy.context.scene, _settings(case, entry, own_k), [case.target]), args.repeats)
    prepared.parts()  # every tile's points at once (the one-pass view): texture_set.samples
    (texture_set,) = prepared.works[0].texture_sets
    pixel = texture_set.samples.pixel
    keep = np.flatnonzero((pixel % width % case.subset == 0) & (pixel // width % case.subset == 0))
    compare = pixel[keep]
    if not np.array_equal(np.sort(pixel), covered):
        raise RuntimeError(f"{case.label}: the engine covers other texels than Cycles")
    points = types.SimpleNamespace(positions=prepared.positions[keep], normals=prepared.normals[keep])
    extrapolation = len(pixel) / len(keep)
    truth = _values(flat[compare], case.kind)
    scale = float(truth.mean()) if case.kind == "irradiance" else 1.0
    noise = entry["noise"]["rmse"] / scale
    result = CaseResult(case, (width, height), len(covered), len(compare), noise, entry["samples"], float(truth.mean()),
                        prepare_seconds, len(pixel), extrapolation)
    print(f"\n== {case.label}: {width}x{height}, {len(covered):,} texels ({len(compare):,} compared), reference "
          f"{entry['samples']} spp, noise {noise:.5f}{' (relative)' if case.kind == 'irradiance' else ''}; "
          f"prepare {prepare_seconds:.2f} s", flush=True)

    def add(method, setting, values, wall, cpu, own=None, rays=None):
        values = _values(values, case.kind)
        raw = rmse(values, truth) / scale
        run = Run(method, setting, wall, cpu, raw, math.sqrt(max(raw ** 2 - noise ** 2, 0.0)),
                  None if own is None else rmse(values, own) / scale, rays)
        result.runs.append(run)
        print(f"  {method:15s} {setting:5d}  wall {wall:8.3f} s  cpu {cpu:8.3f} s  RMSE vs Cycles {raw:.5f} "
              f"(corrected {run.corrected:.5f})" + ("" if own is None else f"  vs converged {run.own:.2e}"), flush=True)

    # Ours, one point per texel (where Cycles' box is centred), then our converged answer: every
    # texel, as a bake integrates them (neighbouring texels share work in the core, so a sparse
    # subset would cost more per texel than the bake does), compared on the subset.
    ours = {}
    for k in (*resolutions, own_k):
        part = dataclasses.replace(prepared, settings=prepared.settings.replace(resolution=k), seconds={})
        output, wall, cpu = timed(part.compute_points, args.repeats)
        values = np.asarray(output[case.kind]).reshape(len(pixel), -1)[keep]
        ours[k] = (_values(values, case.kind), prepare_seconds + wall, cpu)
    own = ours[own_k][0]
    for k in resolutions:
        add("ours", k, ours[k][0], ours[k][1], ours[k][2], own)
    add("ours", own_k, own, ours[own_k][1], ours[own_k][2])

    # Ours with Cycles' footprint (vs Cycles only: a different quantity from the point values).
    if case.footprint and case.subset == 1:
        fp_prepared, fp_prepare, _ = timed(
            lambda: engine.prepare(bpy.context.scene, _settings(case, entry, own_k, case.footprint), [case.target]),
            args.repeats)
        fp_prepared.parts()
        (fp_set,) = fp_prepared.works[0].texture_sets
        for k in resolutions:
            part = dataclasses.replace(fp_prepared, settings=fp_prepared.settings.replace(resolution=k), seconds={})
            output, wall, cpu = timed(part.compute_points, args.repeats)
            values = np.asarray(output[case.kind]).reshape(len(fp_prepared.positions), -1)
            image, _ = texel_image(values, fp_set.samples)
            add("ours_footprint", k, image.reshape(width * height, -1)[compare], fp_prepare + wall, cpu)

    # Ours without the material's effect (the mesh's normals, opaque occluders), as before issue 25.
    if case.without:
        footprint = case.footprint if case.subset == 1 else None
        plain, plain_prepare, _ = timed(
            lambda: engine.prepare(bpy.context.scene, _settings(case, entry, WITHOUT_K, footprint, case.without),
                                   [case.target]), args.repeats)
        plain.parts()  # every tile's points at once (the one-pass view): plain_set.samples
        (plain_set,) = plain.works[0].texture_sets
        output, wall, cpu = timed(plain.compute_points, args.repeats)
        values = np.asarray(output[case.kind]).reshape(len(plain.positions), -1)
        image, _ = texel_image(values, plain_set.samples)
        add("ours_without", WITHOUT_K, image.reshape(width * height, -1)[compare], plain_prepare + wall, cpu)

    # Embree from the same shade points.
    if case.embree:
        _embree_runs(case, args, prepared, points, samples, extrapolation, own, add)
    _cycles_runs(case, args, samples, width, height, entry, compare, add)
    return result


def _embree_runs(case, args, prepared, points, samples, extrapolation, own, add):
    from tests.benchmarks.embree_sampler import ParallelEmbree

    prepare_seconds = prepared.seconds.get("prepare", 0.0)
    with ParallelEmbree(prepared.vertices, prepared.triangles, processes=THREADS) as embree:
        embree.ao(points.positions[:8], points.normals[:8], 1)  # waits for the workers to start and build
        from addon.lights import native_lights

        lamps = native_lights(prepared.lights) if case.kind == "irradiance" else []
        world_is_black = prepared.environment is not None and np.ndim(prepared.environment) == 1 and \
            not np.any(np.asarray(prepared.environment) > 0)
        for spp in samples:
            lamp_cpu = {}  # the lamps' and the world's worker seconds together
            if case.kind == "ao":
                function = lambda s=spp: embree.ao(points.positions, points.normals, s, seed=CYCLES_SEED,  # noqa: E731
                                                   max_distance=case.distance)
            elif lamps:
                def function(s=spp, spent=lamp_cpu):
                    values = embree.lights(points.positions, points.normals, lamps, s, seed=CYCLES_SEED)
                    spent["seconds"] = embree.cpu_seconds
                    if not world_is_black:
                        values = values + embree.irradiance(points.positions, points.normals, s,
                                                            environment=prepared.environment, seed=CYCLES_SEED)
                        spent["seconds"] += embree.cpu_seconds
                    return values
            else:
                function = lambda s=spp: embree.irradiance(points.positions, points.normals, s,  # noqa: E731
                                                           environment=prepared.environment, seed=CYCLES_SEED)
            values, wall, cpu = timed(function, args.repeats)
            cpu = lamp_cpu.get("seconds", embree.cpu_seconds)  # the workers' (the parent only waits)
            rays = spp * (len(lamps) + (0 if lamps and world_is_black else 1)) if lamps else spp
            add("embree", spp, values, prepare_seconds + embree.build_seconds + wall * extrapolation,
                cpu * extrapolation, own, rays)


def _cycles_runs(case, args, samples, width, height, entry, compare, add):
    from blend_scenes import cycles_bake

    bake_type = "AO" if case.kind == "ao" else "DIFFUSE_DIRECT"
    for spp in samples:
        def bake(s=spp):
            pixels, seconds, _ = cycles_bake.bake_image(case.target, bake_type, size=(width, height), samples=s,
                                                        uv_map=entry["uv_map"], margin=0, seed=CYCLES_SEED,
                                                        ao_distance=case.distance)
            return pixels, seconds
        (pixels, seconds), _, cpu = timed(bake, args.repeats)
        add("cycles", spp, pixels.reshape(-1, 4)[compare], seconds, cpu)


# --------------------------------------------------------------------------- model differences

def terminator_differences(args) -> list[dict]:
    """Cycles with shadow_terminator_geometry_offset 0 against the stored references (offset 0.1),
    baked with the references' seeds and sample counts (paired), and ours against both."""
    import bpy

    from addon.blender import bake as engine
    from addon.settings import BakeSettings
    from addon.texels import texel_image
    from blend_scenes import cycles_bake, generate, references

    out = []
    for scene_name, obj, kind, attribute in TERMINATOR_TARGETS:
        if args.only and scene_name not in args.only:
            continue
        (path,) = generate.ensure_scenes([scene_name])
        cycles_bake.open_blend(path)
        reference, entry = references.load_reference(scene_name, obj, kind, attribute)
        bake_type = references.KINDS[kind]
        samples = entry["samples"]
        if attribute is None:
            width, height = entry["size"]
            footprint = 4 if obj == "Suzanne" else None
            # One point per texel, or Cycles' footprint in every texel.
            extra = dict(samples_per_axis=footprint or 1, texel_footprint="CYCLES", antialiasing="EVERY_TEXEL")
            settings = BakeSettings(outputs=(kind,), quality="CUSTOM", resolution=128, width=width, height=height,
                                    margin=0, threads=THREADS, bounces=0, **extra)
            prepared = engine.prepare(bpy.context.scene, settings, [obj])
            values = prepared.compute_points()[kind]  # (makes every tile's points: texture_set.samples)
            (texture_set,) = prepared.works[0].texture_sets
            image, _ = texel_image(np.asarray(values).reshape(len(prepared.positions), -1), texture_set.samples)
            mask = reference[..., 3].ravel() > 0.5
            ours = image.reshape(width * height, -1)[mask]
        else:
            settings = BakeSettings(outputs=(kind,), quality="CUSTOM", resolution=128, target="ATTRIBUTE",
                                    attribute_domain=entry["domain"], attribute_prefix="sbacc_", threads=THREADS,
                                    bounces=0)
            engine.bake(bpy.context.scene, settings, [obj])
            mesh = bpy.data.objects[obj].data
            data = np.empty(len(mesh.attributes[f"sbacc_{kind}"].data) * 4, np.float32)
            mesh.attributes[f"sbacc_{kind}"].data.foreach_get("color", data)
            ours = data.reshape(-1, 4)
            mask = np.ones(len(reference), bool)
        for o in bpy.data.objects:
            o.shadow_terminator_geometry_offset = 0.0
        halves = []
        for seed in references.SEEDS:
            if attribute is None:
                pixels, _, _ = cycles_bake.bake_image(obj, bake_type, size=entry["size"][0], samples=samples // 2,
                                                      seed=seed, margin=0)
                halves.append(pixels.reshape(-1, 4)[mask])
            else:
                values, _, _, _ = cycles_bake.bake_vertex_colors(obj, bake_type, attribute=attribute,
                                                                 samples=samples // 2, seed=seed)
                halves.append(values)
        offset0 = (halves[0] + halves[1]) / 2
        stored = reference.reshape(-1, 4)[mask]
        scale = float(stored[:, :3].mean()) if kind == "irradiance" else 1.0
        channels = slice(0, 3) if kind == "irradiance" else slice(0, 1)
        row = {"scene": scene_name, "object": obj + (f" '{attribute}'" if attribute else ""), "kind": kind,
               "samples": samples, "relative": kind == "irradiance",
               "offset_effect_rmse": rmse(stored[:, channels], offset0[:, channels]) / scale,
               "offset_effect_mean": float((stored[:, channels] - offset0[:, channels]).mean()) / scale,
               "ours_vs_stored": rmse(ours[:, channels], stored[:, channels]) / scale,
               "ours_vs_offset0": rmse(ours[:, channels], offset0[:, channels]) / scale,
               "noise": entry["noise"]["rmse"] / scale}
        out.append(row)
        print(f"terminator offset: {scene_name}/{row['object']} {kind}: Cycles 0.1 vs 0 RMSE "
              f"{row['offset_effect_rmse']:.5f} (mean {row['offset_effect_mean']:+.5f}); ours vs 0.1 "
              f"{row['ours_vs_stored']:.5f}, vs 0 {row['ours_vs_offset0']:.5f}; reference noise {row['noise']:.5f}",
              flush=True)
    return out


# --------------------------------------------------------------------------- presets

def standard_preparation():
    """The presets' standard scene (STANDARD) prepared as a bake of its reference's texels, one
    point each: (the AO bake's PreparedBake, the irradiance bake's, under the scene's HDRI)."""
    import bpy

    from addon.blender import bake as engine
    from addon.settings import BakeSettings
    from blend_scenes import cycles_bake, generate, references

    scene_name, obj = STANDARD
    (path,) = generate.ensure_scenes([scene_name])
    cycles_bake.open_blend(path)
    prepared = {}
    for kind in ("ao", "irradiance"):
        _, entry = references.load_reference(scene_name, obj, kind)
        settings = BakeSettings(outputs=(kind,), quality="CUSTOM", resolution=64, width=entry["size"][0],
                                height=entry["size"][1], margin=0, bounces=0)
        prepared[kind] = engine.prepare(bpy.context.scene, settings, [obj])
    return prepared["ao"], prepared["irradiance"]


def measure_presets(args, repeats: int) -> dict:
    """Per preset K on the standard scene: one-thread time per point (AO path and textured-world
    path) and the error against our K = 1024 (the error K controls; how far a bake is from Cycles'
    is in the accuracy tables, and hardly depends on K beyond 32)."""
    from addon import planning
    from addon.core import Scene

    reference_k = QUICK["own_k"] if args.quick else OWN_REFERENCE_K
    ao_points, env_points = standard_preparation()
    environment = env_points.environment
    points, normals = ao_points.positions, ao_points.normals
    with Scene(ao_points.vertices, ao_points.triangles) as scene:
        ref_ao = scene.integrate(points, normals, ("ao",), resolution=reference_k, threads=THREADS)["ao"]
        ref_irr = scene.integrate(points, normals, ("irradiance",), resolution=reference_k, environment=environment,
                                  threads=THREADS)["irradiance"]
        mean_irr = float(ref_irr.mean())
        presets = {}
        for name, old in planning.load_presets()["presets"].items():
            k = old["resolution"]
            ao, t_ao, _ = timed(lambda k=k: scene.integrate(points, normals, ("ao",), resolution=k, threads=1)["ao"],
                                repeats)
            irr, t_env, _ = timed(lambda k=k: scene.integrate(points, normals, ("irradiance",), resolution=k,
                                                              environment=environment, threads=1)["irradiance"],
                                  repeats)
            presets[name] = {
                "label": old["label"], "resolution": k,
                "seconds_per_point_thread": t_ao / len(points),
                "seconds_per_point_thread_environment": t_env / len(points),
                "ao_rmse": rmse(ao, ref_ao),
                "irradiance_relative_rmse": rmse(irr, ref_irr) / mean_irr,
            }
            p = presets[name]
            print(f"preset {name:10s} K={k:4d}  AO {p['seconds_per_point_thread'] * 1e6:7.1f} us/pt/thread, RMSE "
                  f"{p['ao_rmse']:.2e};  sky {p['seconds_per_point_thread_environment'] * 1e6:7.1f} us/pt/thread, "
                  f"rel. RMSE {p['irradiance_relative_rmse']:.2e}", flush=True)
    # The stated error at a preset is the largest measured at it or at any higher preset, so that a
    # higher preset never promises more error (under this scene's small sun the irradiance error
    # is not monotone in K at the lowest ones); the measured figures are kept beside them.
    names = list(presets)
    for key in ("ao_rmse", "irradiance_relative_rmse"):
        worst = 0.0
        for name in reversed(names):
            presets[name][f"{key}_measured"] = presets[name][key]
            worst = max(worst, presets[name][key])
            presets[name][key] = worst
    return {"points": len(points), "triangles": int(len(ao_points.triangles)), "reference_k": reference_k,
            "presets": presets, "environment": env_points.plan.world_description}


def write_presets(measured: dict, load_average) -> Path:
    """Rewrite addon/quality_presets.json: per-preset figures from ``measured``; the figures this
    benchmark does not measure (scene build, triangle scaling, panorama) stay as they were."""
    from addon import planning

    old = planning.load_presets()
    data = dict(old)
    data["measured"] = {
        "script": "tests/benchmarks/accuracy.py --write-presets",
        "scene": f"blend_scenes/{STANDARD[0]}.blend: {STANDARD[1]} (subdivided twice) over a plane, its "
                 f"128x128 texels (one point each), world {measured['environment']}",
        "triangles": measured["triangles"],
        "shade_points": measured["points"],
        "threads": 1,
        "reference_resolution": measured["reference_k"],
        "environment": measured["environment"],
        "machine": f"{platform.machine()} {platform.processor() or ''} {os.cpu_count()} CPUs".replace("  ", " "),
        "python": platform.python_version(),
        "load_average": load_average,
        "date": datetime.date.today().isoformat(),
        "inherited": {"keys": ["scene_build_seconds_per_triangle", "triangle_scaling", "panorama_render_seconds"],
                      "from": old.get("measured", {}).get("script", "tools/calibrate_presets.py"),
                      "date": old.get("measured", {}).get("date")},
    }
    data["presets"] = measured["presets"]
    planning.PRESETS_FILE.write_text(json.dumps(data, indent=2) + "\n")
    planning.load_presets.cache_clear()
    return planning.PRESETS_FILE


def check_presets_are_read() -> list[str]:
    """What the add-on now says for each preset (reads the file the way a bake's plan does)."""
    from addon import planning

    planning.load_presets.cache_clear()
    lines = []
    for name in planning.preset_names():
        k = planning.preset(name)["resolution"]
        lines.append(f"{name}: K = {k}; 10,000 points, 15,746 triangles, 2 threads: "
                     f"{planning.estimate_seconds(10_000, 15_746, k, False, 2):.2f} s AO, "
                     f"{planning.estimate_seconds(10_000, 15_746, k, True, 2):.2f} s sky; "
                     f"{planning.expected_error(('ao', 'irradiance'), k, True)}")
    return lines


# --------------------------------------------------------------------------- reporting

def time_to(curve, target):
    """(seconds, qualifier) at which a log-log curve first reaches ``target``: qualifier '' when
    interpolated, '<=' when the first point is already below, None when it is never reached.
    ``curve`` is in order of the setting (K or samples); its times are made non-decreasing first
    (a larger setting does not cost less: where it measured less, that was timing noise)."""
    points, longest = [], 0.0
    for t, e in curve:
        longest = max(longest, t)
        if longest > 0:
            points.append((longest, e))
    if not points:
        return None, None
    if points[0][1] <= target:
        return points[0][0], "<="
    for (t0, e0), (t1, e1) in zip(points, points[1:], strict=False):
        if e1 <= target < e0:
            if e1 <= 0:
                return t1, "<="
            f = (math.log(target) - math.log(e0)) / (math.log(e1) - math.log(e0))
            return math.exp(math.log(t0) + f * (math.log(t1) - math.log(t0))), ""
    return None, None


def _fmt_time(value):
    seconds, qualifier = value
    if seconds is None:
        return "not reached"
    return f"{qualifier}{seconds:.3g} s"


def _ratio(slow, fast, slow_longest=None):
    """slow / fast as text; ``slow_longest``: the slow method's longest run, for a lower bound
    when it never reached the target."""
    (ts, qs), (tf, qf) = slow, fast
    if tf is None:
        return "-"
    if ts is None:  # the slow method never got there: its longest run is a lower bound
        return "-" if slow_longest is None else f"> {slow_longest / tf:.3g}x"
    if qf == "<=" and qs != "<=":
        return f">= {ts / tf:.3g}x"
    if qs == "<=" and qf != "<=":
        return f"<= {ts / tf:.3g}x"
    if qs == "<=" and qf == "<=":
        return "-"
    return f"{ts / tf:.3g}x"


def time_tables(results) -> list[str]:
    lines = []
    for which, title, methods in (
            ("own", "Convergence: each method against its own converged answer (Cycles: the reference, "
                    "noise-corrected; Embree and ours: ours at K = 1024, same shade points)",
             ("cycles", "embree", "ours")),
            ("cycles", "Against the Cycles reference, noise-corrected (model differences included)",
             ("cycles", "embree", "ours", "ours_footprint"))):
        lines += [f"### {title}", ""]
        header = "| case | target | " + " | ".join(_METHOD_LABELS[m] for m in methods) + \
                 " | Cycles / ours | Embree / ours |"
        lines += [header, "|" + "---|" * (header.count("|") - 1)]
        for r in results:
            relative = r.case.kind == "irradiance"
            for target in TARGETS:
                times = {}
                for m in methods:
                    curve = r.curve(m, "own" if (which == "own" and m != "cycles") else "cycles")
                    times[m] = time_to(curve, target) if curve else (None, None)
                best_ours = times["ours"]
                if which == "cycles" and "ours_footprint" in times and times["ours_footprint"][0] is not None:
                    if best_ours[0] is None or times["ours_footprint"][0] < best_ours[0]:
                        best_ours = times["ours_footprint"]
                cells = [("—" if not r.curve(m, "cycles") else _fmt_time(times[m])) for m in methods]
                what = f"{100 * target:g} %" if relative else f"{target:g}"
                longest = {m: max((t for t, _ in r.curve(m, "cycles")), default=None) for m in ("cycles", "embree")}
                lines.append(f"| {r.case.label} | {what} | " + " | ".join(cells) +
                             f" | {_ratio(times['cycles'], best_ours, longest['cycles'])} | "
                             f"{_ratio(times['embree'], best_ours, longest['embree'])} |")
        lines.append("")
    return lines


_METHOD_LABELS = {"cycles": "Cycles", "embree": "Embree", "ours": "ours", "ours_footprint": "ours, Cycles footprint",
                  "ours_without": "ours, without the material (mesh normals or opaque occluders)"}


def runs_table(r: CaseResult) -> list[str]:
    unit = " (relative)" if r.case.kind == "irradiance" else ""
    lines = [f"#### {r.case.label}: {r.size[0]}x{r.size[1]}, {r.texels:,} texels"
             + (f", {r.compared:,} compared (ours integrates every texel, as a bake does; Embree integrates "
                f"the compared ones and its times are scaled by {r.extrapolation:.1f} to the whole image)"
                if r.extrapolation > 1 else "")
             + f"; reference {r.reference_samples} spp, noise {r.noise:.5f}{unit}", "",
             "| method | K or spp | wall s | CPU s | RMSE vs Cycles | noise-corrected | vs converged |",
             "|---|---|---|---|---|---|---|"]
    for run in r.runs:
        own = "-" if run.own is None else f"{run.own:.2e}"
        setting = f"K = {run.setting}" if run.method.startswith("ours") else f"{run.setting} spp"
        lines.append(f"| {_METHOD_LABELS[run.method]} | {setting} | {run.wall:.3f} | {run.cpu:.3f} | {run.rmse:.5f} | "
                     f"{run.corrected:.5f} | {own} |")
    return lines + [""]


def plot(results, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    columns = 4
    rows = math.ceil((len(results) + 1) / columns)
    fig, axes = plt.subplots(rows, columns, figsize=(4.6 * columns, 4.0 * rows), squeeze=False)
    styles = [("cycles", "cycles", "Cycles vs its reference", dict(color="tab:blue", marker="o", ls="-")),
              ("embree", "own", "Embree vs converged", dict(color="tab:orange", marker="s", ls="-")),
              ("embree", "cycles", "Embree vs Cycles", dict(color="tab:orange", marker="s", ls="--", mfc="none")),
              ("ours", "own", "ours vs converged (K=1024)", dict(color="tab:green", marker="^", ls="-")),
              ("ours", "cycles", "ours vs Cycles", dict(color="tab:green", marker="^", ls="--", mfc="none")),
              ("ours_footprint", "cycles", "ours, Cycles footprint, vs Cycles",
               dict(color="tab:purple", marker="v", ls="--", mfc="none"))]
    for ax, r in zip(axes.flat, results, strict=False):
        for method, which, label, style in styles:
            curve = [(t, e) for t, e in r.curve(method, which) if e > 0]  # log axes: a corrected 0 is left out
            if curve:
                t, e = zip(*curve, strict=True)
                ax.plot(t, e, label=label, ms=4, lw=1.3, **style)
                if which == "own" or method == "cycles":  # name the cheapest and the dearest setting
                    runs = sorted((run for run in r.runs if run.method == method
                                   and (run.own if which == "own" else run.corrected)), key=lambda run: run.setting)
                    for run in (runs[0], runs[-1]):
                        text = f"K={run.setting}" if method.startswith("ours") else f"{run.setting} spp"
                        ax.annotate(text, (run.wall, run.own if which == "own" else run.corrected), fontsize=6,
                                    xytext=(3, 3), textcoords="offset points", color=style["color"])
        for target in TARGETS:
            ax.axhline(target, color="0.6", lw=0.8)
        ax.axhline(r.noise, color="tab:blue", lw=0.8, ls=":")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
        errors = [e for run in r.runs for e in (run.corrected, run.own) if e]
        ax.set_ylim(max(1e-7, min(1e-5, 0.5 * min(errors, default=1e-5))), min(3.0, max(0.5, 1.5 * max(errors))))
        ax.set_title(r.case.label + (f" (1/{r.case.subset ** 2} of texels)" if r.case.subset > 1 else ""), fontsize=10)
        ax.set_xlabel("wall seconds (2 threads)")
        ax.set_ylabel("relative RMSE" if r.case.kind == "irradiance" else "RMSE")
        ax.grid(True, which="major", lw=0.3)
    legend_ax = axes.flat[len(results)]
    handles, labels = axes.flat[0].get_legend_handles_labels()
    for ax in axes.flat[1:len(results)]:
        for h, lab in zip(*ax.get_legend_handles_labels(), strict=True):
            if lab not in labels:
                handles.append(h)
                labels.append(lab)
    legend_ax.legend(handles, labels, loc="center", fontsize=9, frameon=False)
    legend_ax.text(0.5, 0.06, "grey: RMSE 0.01 and 0.002; blue dotted: the reference's noise\n"
                   "(errors against Cycles are noise-corrected)", ha="center", fontsize=8,
                   transform=legend_ax.transAxes)
    legend_ax.axis("off")
    for ax in axes.flat[len(results) + 1:]:
        ax.axis("off")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _measured_note(meta) -> list[str]:
    """A line saying which cases come from earlier runs, when some do."""
    earlier = sorted({d for d in meta.get("measured", {}).values() if d != meta["date"]})
    if not earlier:
        return []
    rows = ", ".join(f"{label} ({date})" for label, date in meta["measured"].items() if date != meta["date"])
    this_run = ", ".join(label for label, date in meta["measured"].items() if date == meta["date"])
    return ["", f"This run measured only {this_run}; "
            f"the other cases keep the figures of their own runs (--only merges into docs/accuracy.json): {rows}. "
            "Timings of different runs are comparable only as far as the machine's load allows."]


def markdown(results, differences, presets, preset_lines, meta) -> str:
    out = ["# Accuracy against time: ours, Cycles and Embree", "",
           f"Measured by `python3 build.py bench accuracy{meta['flags']}` ({meta['script']}) on {meta['machine']}, "
           f"{meta['date']}, in {meta['total_minutes']:.1f} min; load average {meta['load_before']} before and "
           f"{meta['load_after']} after (the machine is shared). Every method runs with {THREADS} threads (Embree: "
           f"{THREADS} worker processes), timed as wall clock, best of up to {meta['repeats']} runs where a run takes "
           f"under {CHEAP_SECONDS:g} s; CPU time is listed beside it. Ours and Embree include the engine's prepare "
           "(occluder export, shade points, world map); Cycles' time is its bake operator's. The raw figures are in "
           "docs/accuracy.json.", "",
           "Errors are RMSE over the target's covered texels (irradiance E/pi: divided by the reference's mean). "
           "Against the stored Cycles reference they are noise-corrected, sqrt(RMSE^2 - noise^2), with the "
           "reference's noise measured from its two half-sample bakes: the raw RMSE of anything against a "
           "reference cannot go below that noise. Ours and Embree are also compared with our own K = 1024 at "
           "the same shade points (their convergence without Cycles' noise or model differences). Ours uses one "
           "shade point per texel, at Cycles' sample point; \"ours, Cycles footprint\" averages 4 x 4 points "
           "over Cycles' +-1/4-texel jitter box on the owner triangle (`texel_footprint=\"CYCLES\"`), which is "
           "what a Cycles texel is, at about 11 times the points. Embree traces as many cosine-weighted, "
           "stratified rays per point as Cycles takes samples per texel; it looks the sky up in the same "
           "equirectangular map as ours, without importance sampling (Cycles samples the sky's importance map). "
           "A case \"within D m\" is AO with Cycles' world AO distance D: ours with max_distance D, Embree's rays "
           "of length D.",
           *_measured_note(meta), "", "![error against time](accuracy.png)", "",
           "## References", "",
           "Noise-corrected errors below the last column are not resolved by the reference (the spread of "
           "RMSE^2 - noise^2 over that many texels).", "",
           "| case | size | texels compared | spp | noise RMSE | resolved down to |", "|---|---|---|---|---|---|"]
    for r in results:
        f = (lambda v: f"{100 * v:.3f} %") if r.case.kind == "irradiance" else (lambda v: f"{v:.5f}")
        out.append(f"| {r.case.label} | {r.size[0]}x{r.size[1]} | {r.compared:,} | {r.reference_samples} | "
                   f"{f(r.noise)} | {f(r.resolution)} |")
    out += ["", "## Time to reach RMSE 0.01 and 0.002 (irradiance: 1 % and 0.2 %)", "",
            "Interpolated on the log-log curves; \"<=\" where the cheapest setting is already below; \"not "
            "reached\" where the sweep ends above. Ratios: the other method's time over ours (the faster of ours "
            "and ours with Cycles' footprint in the second table), so > 1 means ours is faster.", ""]
    out += time_tables(results)
    out += ["## Known model differences", "",
            "**Texel footprint.** A Cycles texel with more than one sample is the mean over a box of +-1/4 texel "
            "around its sample point, on the triangle that owns that point (tests/test_cycles_conventions.py). "
            "Ours with one point per texel differs from it where the signal bends within a texel: on "
            "suzanne_sunset/Suzanne (128^2 texels over 15.7k triangles, so a texel holds several small triangles) "
            "by the \"ours vs Cycles\" floors above; the Cycles footprint takes most of that away.", "",
            "**Shadow-terminator offset.** Cycles lifts the origins of AO and shadow rays on smooth-shaded "
            "triangles (`Object.shadow_terminator_geometry_offset`, default 0.1); the add-on lifts the shade "
            "points of those triangles the same way (`addon/shade_points.py`, `terminator_lift`), so \"ours\" "
            "follows the object's setting. Cycles rebaked here with the offset at 0 (the references' seeds and "
            "sample counts, so the two Cycles bakes share their random numbers and differ by the offset alone) "
            "shows how much the setting matters, and that ours now sits at the offset-0.1 side:", "",
            "| target | kind | spp | Cycles 0.1 vs 0: RMSE | mean (0.1 minus 0) | ours vs 0.1 | ours vs 0 | "
            "reference noise |", "|---|---|---|---|---|---|---|---|"]
    for d in differences:
        f = (lambda v: f"{100 * v:.3f} %") if d["relative"] else (lambda v: f"{v:.5f}")
        out.append(f"| {d['scene']}/{d['object']} | {d['kind']} | {d['samples']} | {f(d['offset_effect_rmse'])} | "
                   f"{'+' if d['offset_effect_mean'] >= 0 else ''}{f(d['offset_effect_mean'])} | "
                   f"{f(d['ours_vs_stored'])} | {f(d['ours_vs_offset0'])} | {f(d['noise'])} |")
    out += ["", "Ours there: K = 128, Suzanne with the Cycles footprint (4 x 4), the objects' own offset (0.1).", ""]
    if presets:
        from tools import calibrate_presets

        record = {"cases": [{"case": dataclasses.asdict(r.case), "runs": [dataclasses.asdict(x) for x in r.runs]}
                            for r in results]}
        out += ["## Quality presets (addon/quality_presets.json)", "",
                f"Written by {meta.get('presets_from', 'this run')} from {STANDARD[0]}/{STANDARD[1]} "
                f"({presets['points']:,} shade points, one per "
                f"texel, {presets['triangles']:,} triangles, world {presets['environment']}), one thread, best of "
                f"{meta['repeats']}. Two errors, labelled apart: the *discretisation* error against our K = "
                f"{presets['reference_k']} at the same shade points (what K controls), and the distance *from "
                "converged Cycles*: the noise-corrected RMSE of ours at that K (one point per texel) against the "
                "stored references of the cases above, their median and the worst.", "",
                "| preset | K | us/point/thread AO | us/point/thread sky | AO RMSE, discretisation: stated "
                "(measured) | AO RMSE from Cycles: median, worst | irradiance rel. RMSE, discretisation: stated "
                "(measured) | irradiance from Cycles: median, worst |", "|---|---|---|---|---|---|---|---|"]
        for p in presets["presets"].values():
            try:
                cycles = calibrate_presets.cycles_distances(record, p["resolution"])
            except ValueError:  # --quick: its ladders lack this K
                cycles = {}
            ao, irr = cycles.get("ao_rmse", {}).values(), cycles.get("irradiance_relative_rmse", {}).values()
            out.append(f"| {p['label']} | {p['resolution']} | {p['seconds_per_point_thread'] * 1e6:.1f} | "
                       f"{p['seconds_per_point_thread_environment'] * 1e6:.1f} | {p['ao_rmse']:.2e} "
                       f"({p['ao_rmse_measured']:.2e}) | "
                       + (f"{np.median(list(ao)):.2e}, {max(ao):.2e}" if ao else "-")
                       + f" | {100 * p['irradiance_relative_rmse']:.3f} % "
                       f"({100 * p['irradiance_relative_rmse_measured']:.3f} %) | "
                       + (f"{100 * np.median(list(irr)):.3f} %, {100 * max(irr):.3f} %" if irr else "-") + " |")
        out += ["", "A preset states the largest discretisation error measured at it or at a higher preset, so "
                "that a higher preset never promises more error; beyond K = 32 the distance from Cycles is model "
                "differences (the texel footprint on Suzanne's small triangles is the worst case; with Cycles' "
                "footprint it is the \"ours, Cycles footprint\" rows above), so it hardly falls with K."]
        out += ["", "What the add-on's plan now says (addon.planning read back from the file):", ""]
        out += [f"- {line}" for line in preset_lines]
        out.append("")
    out += ["## Every run", ""]
    for r in results:
        out += runs_table(r)
    return "\n".join(out) + "\n"


def _load():
    return round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None


def _stored_result(record: dict) -> CaseResult:
    """A CaseResult read back from docs/accuracy.json."""
    # JSON gives lists; a Case holds tuples (it is a dict key in _merge_stored).
    case = Case(**{**record["case"], "samples": tuple(record["case"]["samples"]),
                   "without": tuple(tuple(pair) for pair in record["case"].get("without", ()))})
    fields = {k: v for k, v in record.items() if k not in ("case", "runs", "measured")}
    result = CaseResult(case=case, **{**fields, "size": tuple(fields["size"])})
    result.runs = [Run(**r) for r in record["runs"]]
    return result


def _merge_stored(results, differences, presets, args, date):
    """With --only: the cases and model differences of the other scenes from docs/accuracy.json
    (in CASES order), and its presets unless this run rewrote them. Returns (results, differences,
    presets, {case label: date measured})."""
    dates = {r.case.label: date for r in results}
    stored_path = args.out / "accuracy.json"
    if not args.only or not stored_path.is_file():
        return results, differences, presets, dates
    stored = json.loads(stored_path.read_text())
    earlier = stored["meta"]
    measured = {r.case: r for r in results}
    kept = {}
    for record in stored["cases"]:
        if record["case"]["scene"] not in args.only:
            result = _stored_result(record)
            kept[result.case] = result
            dates[result.case.label] = record.get("measured", earlier["date"])
    merged = [measured.get(c) or kept[c] for c in CASES if c in measured or c in kept]
    differences = [d for d in stored.get("model_differences", []) if d["scene"] not in args.only] + differences
    return merged, differences, presets if presets is not None else stored.get("presets"), dates


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--only", nargs="+", metavar="SCENE", help="only these scenes")
    parser.add_argument("--quick", action="store_true", help="short ladders, for trying the script out")
    parser.add_argument("--repeats", type=int, default=3, help="runs per cheap measurement; the best is kept")
    parser.add_argument("--write-presets", action="store_true",
                        help="rewrite addon/quality_presets.json from this run (standard scene: suzanne_sunset; "
                             "with --quick the distances from Cycles are kept, its short ladders lack the presets' K)")
    parser.add_argument("--presets-file", type=Path, default=None,
                        help="where --write-presets writes (default: the add-on's addon/quality_presets.json)")
    parser.add_argument("--skip-model-differences", action="store_true")
    parser.add_argument("--out", type=Path, default=ROOT / "docs", help="folder for accuracy.md/.png/.json")
    args = parser.parse_args(argv)

    import bpy  # noqa: F401  (before blend_scenes, which needs it first)

    from blend_scenes import cycles_bake, generate
    from tests.benchmarks import bounce_accuracy

    started, load_before = time.perf_counter(), _load()
    cases = [c for c in CASES if not args.only or c.scene in args.only]
    results = []
    for scene_name in dict.fromkeys(c.scene for c in cases):
        (path,) = generate.ensure_scenes([scene_name])
        for case in (c for c in cases if c.scene == scene_name):
            cycles_bake.open_blend(path)  # afresh for each case: nothing one leaves behind affects the next
            results.append(measure_case(case, args))
    # Bounced light (issue 26): its own reference and ladders (tests/benchmarks/bounce_accuracy.py).
    bounced = bounce_accuracy.measure(args.quick) if not args.only or bounce_accuracy.SCENE in args.only else None
    # (Not in --quick runs: fewer samples than the references' would not pair the bakes.)
    differences = [] if args.skip_model_differences or args.quick else terminator_differences(args)
    presets, preset_lines = None, []
    if args.write_presets:
        if args.presets_file is not None:
            from addon import planning

            planning.PRESETS_FILE = args.presets_file.resolve()  # the add-on reads it from there too
            if not planning.PRESETS_FILE.exists():
                planning.PRESETS_FILE.write_text((ROOT / "addon" / "quality_presets.json").read_text())
        presets = measure_presets(args, args.repeats)
        written = write_presets(presets, _load())
        preset_lines = check_presets_are_read()
        print(f"wrote {written}")
        print("\n".join(preset_lines))
    today = datetime.date.today().isoformat()
    results, differences, presets, dates = _merge_stored(results, differences, presets, args, today)
    if presets is not None and not preset_lines:
        preset_lines = check_presets_are_read()
    meta = {"script": "tests/benchmarks/accuracy.py", "date": today,
            "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}, "
                       f"bpy {bpy.app.version_string}",
            "flags": "".join(f" {a}" for a in (argv if argv is not None else sys.argv[1:])),
            "total_minutes": (time.perf_counter() - started) / 60, "load_before": load_before, "load_after": _load(),
            "repeats": args.repeats, "measured": dates,
            "presets_from": "this run" if args.write_presets else
            f"the run of {json.loads((args.out / 'accuracy.json').read_text())['meta']['date']}"
            if presets is not None else None}
    record = {"meta": meta, "cases": [{**dataclasses.asdict(r), "case": dataclasses.asdict(r.case),
                                       "measured": dates[r.case.label]} for r in results],
              "model_differences": differences, "presets": presets}
    stored_path = args.out / "accuracy.json"
    if bounced is None and stored_path.is_file():  # not measured in this run: as last measured
        bounced = json.loads(stored_path.read_text()).get("bounced_light")
    record["bounced_light"] = bounced
    if args.write_presets and not args.quick:  # the distances from Cycles of the cases as they now stand
        from addon import planning
        from tools import calibrate_presets

        written = (args.out / "accuracy.json").resolve()
        source = written.relative_to(ROOT).as_posix() if written.is_relative_to(ROOT) else str(written)
        data = calibrate_presets.add_cycles_distances(json.loads(planning.PRESETS_FILE.read_text()), record, source)
        planning.PRESETS_FILE.write_text(json.dumps(data, indent=2) + "\n")
        preset_lines = check_presets_are_read()
    args.out.mkdir(parents=True, exist_ok=True)
    plot(results, args.out / "accuracy.png")
    (args.out / "accuracy.md").write_text(markdown(results, differences, presets, preset_lines, meta)
                                          + "\n".join(bounce_accuracy.markdown(bounced)) + ("\n" if bounced else ""))
    (args.out / "accuracy.json").write_text(json.dumps(record, indent=1) + "\n")
    print("\n".join(time_tables(results)))
    print(f"wrote {args.out / 'accuracy.md'}, accuracy.png, accuracy.json in {meta['total_minutes']:.1f} min")
    return 0


if __name__ == "__main__":
    sys.exit(main())
