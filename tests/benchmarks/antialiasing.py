"""Adaptive anti-aliasing against one point per texel and the 4 x 4 *As Cycles* bake.

    python3 build.py bench antialiasing [--sizes 256 512] [--repeats 3] [--out docs]

On the held-out scenes of ``tests/antialiasing_scenes.py`` (contact shadows, four lamps, thin
geometry) and on Suzanne of ``blend_scenes/suzanne_sunset`` (more triangles than texels: a
known hard case), at the default quality (High, K = 64), two threads:

- errors of one point per texel and of the adaptive bake against the 4 x 4 *As Cycles* bake of
  every texel, made from the same shade points in the same core scene (AO RMSE; irradiance RMSE
  over the reference's mean), the texels refined and probed, the shade points against the
  one-point bake's;
- times, one-point and adaptive bakes interleaved ``--repeats`` times (the fastest of each):
  the core (``PreparedBake.compute``) and the whole bake (prepare, compute, write) through the
  engine.

Prints a table and writes ``OUT/antialiasing.md`` and ``OUT/antialiasing.json``.
"""
from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))


def _timed_bakes(name: str, size: int, repeats: int) -> dict:
    """Fastest core and whole-bake seconds of the one-point and the adaptive bake, interleaved."""
    import bpy

    from addon.blender import bake as engine
    from addon.settings import BakeSettings

    outputs, target = _what(name)
    best = {}
    _open(name)
    for _ in range(repeats):
        for label, extra in (("one_point", {"samples_per_axis": 1}), ("adaptive", {})):
            settings = BakeSettings(outputs=outputs, width=size, height=size, margin=0, threads=2, bounces=0,
                                    **extra)
            started, cpu = time.perf_counter(), time.process_time()
            prepared = engine.prepare(bpy.context, settings, [target])
            cpu_prepare = time.process_time()
            results = prepared.compute()
            cpu_core = time.process_time() - cpu_prepare
            prepared.write(results)
            whole, cpu_whole = time.perf_counter() - started, time.process_time() - cpu
            core = prepared.seconds["compute"]
            old = best.get(label, (float("inf"),) * 4)
            best[label] = (min(old[0], core), min(old[1], whole), min(old[2], cpu_core), min(old[3], cpu_whole))
    keys = ("core_seconds", "bake_seconds", "core_cpu_seconds", "bake_cpu_seconds")
    return {key: {label: v[i] for label, v in best.items()} for i, key in enumerate(keys)}


def _what(name: str):
    from tests import antialiasing_scenes as scenes

    if name == "suzanne":
        return ("ao", "irradiance"), "Suzanne"
    return scenes.OUTPUTS[name], "Floor"


def _open(name: str) -> None:
    import bpy

    from blend_scenes import generate
    from tests import antialiasing_scenes as scenes

    if name == "suzanne":
        (path,) = generate.ensure_scenes(["suzanne_sunset"])
        bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    else:
        scenes.build(name)


def measure_all(sizes, repeats: int) -> list[dict]:
    from tests import antialiasing_scenes as scenes
    from tests.addon_support import ensure_registered

    ensure_registered()
    rows = []
    for size in sizes:
        for name in (*scenes.SCENES, "suzanne"):
            _open(name)
            if name == "suzanne":
                found = _measure_suzanne(size)
            else:
                found = scenes.measure(name, size=size, stride=1)
            found.update(_timed_bakes(name, size, repeats))
            found["tolerances"] = {"texel": found["tolerances"].texel, "candidate": found["tolerances"].candidate}
            rows.append(found)
            print(_line(found), flush=True)
    return rows


def _measure_suzanne(size: int) -> dict:
    """tests.antialiasing_scenes.measure on the open suzanne_sunset file's Suzanne."""
    from tests import antialiasing_scenes as scenes

    found = scenes.measure("suzanne_sunset", size=size, stride=1, target="Suzanne", outputs=("ao", "irradiance"))
    found["scene"] = "suzanne_sunset/Suzanne"
    return found


def _line(row: dict) -> str:
    errors = ", ".join(f"{k} {v['adaptive']:.5f} (one point {v['one_point']:.5f})" for k, v in row["errors"].items())
    core, bake = row["core_cpu_seconds"], row["bake_seconds"]
    return (f"{row['scene']} {row['size']}^2: refined {row['refined']:,} / probed {row['probed']:,} of "
            f"{row['texels']:,} texels; points {row['points_ratio']:.3f}x; core CPU {core['adaptive']:.2f} s / "
            f"{core['one_point']:.2f} s = {core['adaptive'] / core['one_point']:.2f}x, bake (wall) "
            f"{bake['adaptive']:.2f} s / {bake['one_point']:.2f} s = {bake['adaptive'] / bake['one_point']:.2f}x; "
            f"{errors}")


def _shown(errors: dict, key: str) -> str:
    """'adaptive (one point)' of an output's errors; irradiance in %."""
    if key not in errors:
        return "-"
    if key == "ao":
        return f"{errors[key]['adaptive']:.4f} ({errors[key]['one_point']:.4f})"
    return f"{100 * errors[key]['adaptive']:.3f} % ({100 * errors[key]['one_point']:.3f} %)"


def write_page(rows, out: Path, seconds: float, command: str = "python3 build.py bench antialiasing") -> None:
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    lines = ["# Adaptive anti-aliasing: error against the 4 x 4 *As Cycles* bake, and cost", "",
             f"Measured {datetime.date.today().isoformat()} on {platform.machine()}, {os.cpu_count()} CPUs, by "
             f"`{command}` ({seconds / 60:.1f} min, load average {load:.1f} at the end): "
             "High quality (K = 64), two threads, margin 0.  Errors over every texel, against the 4 x 4 "
             "*As Cycles* bake made from the same shade points in the same core scene (AO RMSE; irradiance "
             "RMSE / the reference's mean).  Times: the fastest of interleaved runs of the one-point and the "
             "adaptive bake through the engine: the core's CPU seconds (all its threads; the measure least "
             "disturbed by other work on this shared machine) and wall seconds (`PreparedBake.compute`), and the "
             "whole bake's wall seconds (prepare, compute, write).", "",
             "| scene | size | texels refined / probed | shade points vs one point | core CPU time vs one point | "
             "core wall time | bake wall time vs one point | AO RMSE adaptive (one point) | "
             "irradiance adaptive (one point) |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for row in rows:
        core, bake, wall = row["core_cpu_seconds"], row["bake_seconds"], row["core_seconds"]
        share = f"{100 * row['refined'] / row['texels']:.2f} % / {100 * row['probed'] / row['texels']:.2f} %"
        lines.append(f"| {row['scene']} | {row['size']}^2 | {row['refined']:,} / {row['probed']:,} of "
                     f"{row['texels']:,} ({share}) | {row['points_ratio']:.3f}x | "
                     f"{core['adaptive'] / core['one_point']:.2f}x ({core['adaptive']:.2f} s) | "
                     f"{wall['adaptive'] / wall['one_point']:.2f}x ({wall['adaptive']:.2f} s) | "
                     f"{bake['adaptive'] / bake['one_point']:.2f}x ({bake['adaptive']:.2f} s) | "
                     f"{_shown(row['errors'], 'ao')} | {_shown(row['errors'], 'irradiance')} |")
    lines += ["", "Goal (issue 27): within 0.003 AO RMSE and 0.5 % irradiance of the 4 x 4 *As Cycles* bake at no "
              "more than 1.5x the one-point cost.  The tolerances at High: a texel is probed where its outputs bend "
              f"by more than {rows[0]['tolerances']['candidate']:.3g} across it (a second difference), refined where "
              f"its probe differs from its one point by more than {rows[0]['tolerances']['texel']:.3g} "
              "(`addon/antialiasing.py`)."]
    out.mkdir(parents=True, exist_ok=True)
    (out / "antialiasing.md").write_text("\n".join(lines) + "\n")
    (out / "antialiasing.json").write_text(json.dumps(rows, indent=1, default=str) + "\n")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--sizes", type=int, nargs="+", default=[256, 512])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", type=Path, default=ROOT / "docs")
    args = parser.parse_args(argv)
    started = time.perf_counter()
    rows = measure_all(args.sizes, args.repeats)
    command = " ".join(["python3 build.py bench antialiasing", *(sys.argv[1:] if argv is None else argv)])
    write_page(rows, args.out, time.perf_counter() - started, command)
    print(f"wrote {args.out / 'antialiasing.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
