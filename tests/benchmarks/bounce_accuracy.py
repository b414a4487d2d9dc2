"""Bounced light's error against time (issue 26): the room lit through a window, ours beside Cycles.

Part of ``python3 build.py bench accuracy`` (tests/benchmarks/accuracy.py calls :func:`measure`
unless ``--only`` leaves out ``bounce_room``; ``--only bounce_room`` measures this case alone).

The case: bounce_room / Floor, 64 x 64 texels, Diffuse with Direct + Indirect (colour off), its
converged reference blend_scenes/references/bounce_room.Floor.irradiance.bounced.exr (32768 spp,
noise 0.8 % of its mean: blend_scenes/bounce_references.py). Measured in one run on this machine:

- Cycles at 16 ... 4096 spp (seed 11; the reference used 1 and 2), each bake timed (its bake
  operator: scene sync, BVH, render), its error the relative RMSE against the reference with the
  reference's noise taken out (sqrt(RMSE^2 - noise^2) / mean);
- ours (the add-on's engine, ``bounces=None``: the scene's diffuse bounce limit) at K = 16 ... 256
  with Cycles' texel footprint (2 x 2 points per texel), each bake timed whole (prepare, compute,
  write), its error the same figure. Without the bounced-light engine (BakeSettings has no
  ``bounces``) ours is reported missing and only Cycles is measured.

From each curve, the time to reach 3 % and 1 % (log-log interpolation, accuracy.time_to).
"""
from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

SCENE, TARGET = "bounce_room", "Floor"
CYCLES_SAMPLES = (16, 64, 256, 1024, 4096)
OUR_RESOLUTIONS = (16, 32, 64, 128, 256)
FOOTPRINT = 2
CYCLES_SEED = 11
THREADS = 2
GOALS = (0.03, 0.01)


def engine_available() -> bool:
    from addon.settings import BakeSettings

    return "bounces" in {field.name for field in dataclasses.fields(BakeSettings)}


def _error(values: np.ndarray, reference: np.ndarray, noise: float) -> tuple[float, float]:
    """(relative RMSE, the same with the reference's noise taken out)."""
    mean = float(reference.mean())
    rmse = float(np.sqrt(np.mean((np.asarray(values, np.float64) - reference) ** 2)))
    return rmse / mean, math.sqrt(max(rmse ** 2 - noise ** 2, 0.0)) / mean


def _cycles(reference_entry, covered, reference, samples) -> list[dict]:
    from blend_scenes import cycles_bake

    runs = []
    for spp in samples:
        pixels, seconds, _ = cycles_bake.bake_image(TARGET, "DIFFUSE_DIRECT_INDIRECT", size=reference_entry["size"][0],
                                                    samples=spp, margin=0, seed=CYCLES_SEED)
        raw, corrected = _error(pixels[covered][:, :3], reference, reference_entry["noise"]["rmse"])
        runs.append({"method": "cycles", "setting": spp, "seconds": seconds, "relative_rmse": raw,
                     "corrected": corrected})
        print(f"  cycles {spp:5d} spp  {seconds:8.2f} s  relative RMSE {100 * raw:6.2f} %  "
              f"(noise taken out {100 * corrected:6.2f} %)", flush=True)
    return runs


def _ours(reference_entry, covered, reference, resolutions) -> list[dict]:
    import bpy

    from addon.blender import bake as engine
    from addon.settings import BakeSettings
    from tests.addon_support import image_pixels

    runs = []
    size = reference_entry["size"][0]
    for k in resolutions:
        settings = BakeSettings(outputs=("irradiance",), quality="CUSTOM", resolution=k, width=size, height=size,
                                uv_map="UVMap", margin=0, samples_per_axis=FOOTPRINT, texel_footprint="CYCLES",
                                antialiasing="EVERY_TEXEL", threads=THREADS, bounces=None)
        started = time.perf_counter()
        engine.bake(bpy.context.scene, settings, targets=[TARGET])
        seconds = time.perf_counter() - started
        pixels = image_pixels(f"{TARGET}_irradiance")
        raw, corrected = _error(pixels[covered][:, :3], reference, reference_entry["noise"]["rmse"])
        runs.append({"method": "ours", "setting": k, "seconds": seconds, "relative_rmse": raw, "corrected": corrected})
        print(f"  ours   K = {k:4d}  {seconds:8.2f} s  relative RMSE {100 * raw:6.2f} %  "
              f"(noise taken out {100 * corrected:6.2f} %)", flush=True)
    return runs


def measure(quick: bool = False) -> dict:
    """Both curves and the times to each goal, printed and returned (for docs/accuracy.json);
    ``quick``: the first two rungs of each ladder only."""
    from blend_scenes import bounce_references, cycles_bake, generate
    from tests.benchmarks.accuracy import time_to

    reference, entry = bounce_references.load(SCENE, TARGET, "bounced")
    covered = reference[..., 3] > 0.5
    values = reference[covered][:, :3].astype(np.float64)
    (path,) = generate.ensure_scenes([SCENE])
    cycles_bake.open_blend(path)
    noise = entry["noise"]["rmse"] / float(values.mean())
    print(f"\n== bounced light {SCENE}/{TARGET}: {covered.sum():,} texels, reference {entry['samples']} spp, "
          f"noise {100 * noise:.2f} % of its mean {values.mean():.5f}", flush=True)
    runs = _cycles(entry, covered, values, CYCLES_SAMPLES[:2] if quick else CYCLES_SAMPLES)
    available = engine_available()
    if available:
        cycles_bake.open_blend(path)
        runs += _ours(entry, covered, values, OUR_RESOLUTIONS[:2] if quick else OUR_RESOLUTIONS)
    else:
        print("  ours: missing (the bounced-light engine is not merged: BakeSettings has no 'bounces')", flush=True)
    times = {}
    for method in ("cycles", "ours"):
        curve = [(r["seconds"], r["corrected"]) for r in runs if r["method"] == method]
        times[method] = {f"{goal:g}": time_to(curve, goal) if curve else (None, None) for goal in GOALS}
    for goal in GOALS:
        cells = []
        for method in ("cycles", "ours"):
            seconds, qualifier = times[method][f"{goal:g}"]
            cells.append(f"{method} {'missing' if method == 'ours' and not available else _fmt(seconds, qualifier)}")
        print(f"  time to {100 * goal:g} %: " + ", ".join(cells), flush=True)
    return {"scene": SCENE, "target": TARGET, "reference_samples": entry["samples"], "reference_noise": noise,
            "reference_mean": float(values.mean()), "texels": int(covered.sum()), "ours_available": available,
            "runs": runs, "time_to": times}


def _fmt(seconds, qualifier) -> str:
    return "not reached" if seconds is None else f"{qualifier}{seconds:.3g} s"


def markdown(result: dict | None) -> list[str]:
    """docs/accuracy.md's section of this case (empty when it was never measured)."""
    if not result:
        return []
    out = ["", "## Bounced light: the room lit through a window", "",
           f"{result['scene']}/{result['target']}, {result['texels']:,} texels, Diffuse Direct + Indirect against "
           f"Cycles at {result['reference_samples']} spp (its noise {100 * result['reference_noise']:.2f} % of its "
           "mean, taken out of each error). Ours: `bounces=None` (the scene's diffuse bounce limit), Cycles' "
           f"texel footprint ({FOOTPRINT} x {FOOTPRINT} points)." if result["ours_available"] else
           f"{result['scene']}/{result['target']}, {result['texels']:,} texels, Diffuse Direct + Indirect against "
           f"Cycles at {result['reference_samples']} spp (its noise {100 * result['reference_noise']:.2f} % of its "
           "mean, taken out of each error). **Ours is missing: the bounced-light engine was not merged when this "
           "was measured.**", "",
           "| goal | Cycles | ours |", "|---|---|---|"]
    for goal in GOALS:
        cycles = _fmt(*result["time_to"]["cycles"][f"{goal:g}"])
        ours = _fmt(*result["time_to"]["ours"][f"{goal:g}"]) if result["ours_available"] else "missing"
        out.append(f"| {100 * goal:g} % | {cycles} | {ours} |")
    out += ["", "| method | setting | seconds | relative RMSE | noise taken out |", "|---|---|---|---|---|"]
    for r in result["runs"]:
        setting = f"{r['setting']} spp" if r["method"] == "cycles" else f"K = {r['setting']}"
        out.append(f"| {r['method']} | {setting} | {r['seconds']:.2f} | {100 * r['relative_rmse']:.2f} % | "
                   f"{100 * r['corrected']:.2f} % |")
    return out
