"""Sharded bakes of the demo: each shard's fixed part against its integration, for 1, 2, 4 and 8
shards, and what that predicts for 100 machines (docs/farm.md).

    python3 build.py bench farm [--size 2048] [--shards 1,2,4,8] [--out DIR]

Runs the demo's bake (build.py's DEMO_BAKE without previews: Suzanne, AO and irradiance, K = 64)
once in one piece and then as N shards one after another on this machine (as N farm machines
would run them side by side), each shard a separate ``python -m addon.batch ... --shard I/N``
process, then ``merge``.  It prints, per N, the mean and largest fixed part of a shard (open the
.blend, export the occluders and cut the bake into tiles, build the core's BVH, the partition's
cost sample, write the shard) and its integration (the core on the shard's points), the merge,
and checks that the merged files equal the one-shot bake's pixels bit for bit.

The prediction for M machines: every machine pays the fixed part (it does not shrink with M);
the integration of one shard holding every point is divided by M and scaled by the imbalance of
the largest N (largest over mean of the shards' integration CPU time, which other work on a
shared machine disturbs less than wall time); the merge runs once after.
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
DEMO = ROOT / "blend_scenes" / "demo.blend"
BAKE = ["--outputs", "ao,irradiance", "--resolution", "high", "--threads", "2"]
FIXED = ("open", "prepare", "world", "scene", "partition", "write")


def run(*args) -> float:
    started = time.perf_counter()
    result = subprocess.run([sys.executable, "-m", "addon.batch", *map(str, args)], cwd=ROOT, capture_output=True,
                            text=True)
    if result.returncode != 0:
        sys.exit(f"failed: {' '.join(map(str, args))}\n{result.stderr[-3000:]}")
    return time.perf_counter() - started


def pixels(folder: Path) -> dict:
    import OpenImageIO as oiio

    found = {}
    for path in sorted(folder.glob("*.exr")):
        image = oiio.ImageBuf(str(path))
        found[path.name] = image.get_pixels(oiio.FLOAT)
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--size", type=int, default=2048)
    parser.add_argument("--shards", default="1,2,4,8")
    parser.add_argument("--machines", type=int, default=100)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    counts = [int(n) for n in args.shards.split(",")]
    out = args.out or Path(tempfile.mkdtemp(prefix="silhouette-farm-bench-"))
    size = ["--size", str(args.size)]

    one_wall = run(DEMO, *BAKE, *size, "--out", out / "one")
    one = json.loads((out / "one" / "report.json").read_text())
    reference = pixels(out / "one")
    print(f"demo {args.size}x{args.size}, {one['shade_points']:,} shade points, K = {one['settings']['resolution']}, "
          f"{one['plan']['threads']} threads: one run {one_wall:.1f} s (process), "
          f"core {one['timings']['compute']:.1f} s")
    print()
    print("| shards | fixed part per shard, mean (max) | of which BVH build | process start and exit | "
          "integration per shard, mean (max) | its CPU time, mean (max) | all shards' integration CPU | "
          "imbalance of CPU (max / mean) | merge | load average |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    rows = []
    for count in counts:
        folder = out / f"shards{count}"
        walls = [run(DEMO, *BAKE, *size, "--out", folder, "--shard", f"{i}/{count}") for i in range(count)]
        manifests = [json.loads(p.read_text()) for p in sorted((folder / "shards").glob("*.json"))]
        fixed = np.array([sum(m["timings"].get(k, 0.0) for k in FIXED) for m in manifests])
        # What the process spends outside its own timings (Python, bpy's import, exit): each task pays it too.
        start = np.array(walls) - np.array([m["timings"]["total"] for m in manifests])
        bvh = np.array([m["timings"]["scene"] for m in manifests])
        integrate = np.array([m["timings"]["integrate"] for m in manifests])
        cpu = np.array([m["timings"]["integrate_cpu"] for m in manifests])
        merge_wall = run("merge", folder)
        merged = pixels(folder)
        same = sorted(merged) == sorted(reference) and all(np.array_equal(merged[k], reference[k]) for k in reference)
        if not same:
            sys.exit(f"{count} shards merged differ from the one-shot bake")
        rows.append((count, fixed + start, integrate, cpu, merge_wall))
        print(f"| {count} | {fixed.mean():.1f} s ({fixed.max():.1f} s) | {bvh.mean():.2f} s | {start.mean():.1f} s | "
              f"{integrate.mean():.1f} s ({integrate.max():.1f} s) | {cpu.mean():.1f} s ({cpu.max():.1f} s) | "
              f"{cpu.sum():.1f} s | {cpu.max() / cpu.mean():.2f} | {merge_wall:.1f} s | {os.getloadavg()[0]:.1f} |")
    # The prediction: the fixed part and the merge of the largest N; the integration of one shard
    # holding every point (N = 1), divided among the machines and scaled by the largest N's
    # imbalance (of CPU time, which other work on a shared machine disturbs less than wall time).
    count, fixed, integrate, cpu, merge_wall = rows[-1]
    whole = rows[0][2].sum() if rows[0][0] == 1 else integrate.sum()
    machines = args.machines
    imbalance = cpu.max() / cpu.mean()
    share = whole / machines * imbalance
    predicted = fixed.mean() + share + merge_wall
    print()
    print(f"merged files equal the one-shot bake's pixels bit for bit for {', '.join(map(str, counts))} shards")
    print(f"{machines} machines: fixed part with process start {fixed.mean():.1f} s ({count} shards) + integration "
          f"{whole:.1f} s (1 shard) / {machines} x {imbalance:.2f} ({count} shards) = {share:.2f} s + merge "
          f"{merge_wall:.1f} s = {predicted:.1f} s wall, against {one_wall:.1f} s in one run "
          f"({one_wall / predicted:.1f}x); the fixed part is {100 * fixed.mean() / predicted:.0f} % of it")
    print(f"files in {out}")


if __name__ == "__main__":
    main()
