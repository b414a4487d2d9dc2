"""Cycles references of bounced light (issue 26): Diffuse bakes with Direct + Indirect light.

    python -m blend_scenes.bounce_references [--only NAME ...] [--samples N] [--out DIR]

The scenes are generate.py's ``bounce_*`` (a room lit through a window, a courtyard, a model
under an overhang, a room with a red and a green wall). Each target is baked at 64 x 64 texels,
margin 0, as blend_scenes/references.py bakes the direct-light references (two independent bakes
of half the samples, seeds 1 and 2; the stored image is their mean; the noise is measured from
their difference), in three kinds:

- ``bounced``: type DIFFUSE, pass filter {'DIRECT', 'INDIRECT'}, no COLOR: E/pi per colour
  channel with the light that bounced off other surfaces, up to the scene's own
  ``cycles.diffuse_bounces`` (4, Cycles' default): what a bake with ``bounces=None`` must give;
- ``one_bounce`` (the room only): the same with ``diffuse_bounces`` set to 1, to pin down what
  a bounce count means (``bounces=1``);
- ``direct``: pass filter {'DIRECT'}: today's output, which ``bounces=0`` must still give.

Files ``<scene>.<object>.irradiance.<kind>.exr`` (float32 RGBA, alpha = coverage) and
``<scene>.json`` as the other references have, each entry with its ``noise``
(references.noise_estimate: RMSE(a - b)/2 over the covered texels, per channel too) and
``noise_high_frequency``: the RMS of (a - b)/2 minus its 5 x 5 box blur (``high_frequency``),
the part of the reference's noise that the regression test's high-frequency figure also sees.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import bpy  # isort: skip  (bmesh/mathutils, used by generate, exist only after bpy)
import numpy as np

from . import cycles_bake, generate, references

SIZE = 64
BLUR = 5      # texels: the box blur that separates the high-frequency part of an error
# kind -> (Cycles bake type, diffuse bounce limit or None for the scene's own)
KINDS = {
    "bounced": ("DIFFUSE_DIRECT_INDIRECT", None),
    "one_bounce": ("DIFFUSE_DIRECT_INDIRECT", 1),
    "direct": ("DIFFUSE_DIRECT", None),
}
# scene -> list of (object, {kind: samples, both halves together}). At least the issue's 4096 spp;
# the room, lit through its window alone, takes 8 x that (and 16 x for its direct and one-bounce
# parts) to bring its noise near 1 % of its level (it is 2.4 % at 4096 spp: too coarse to judge
# an error of 3 %, or a high-frequency part of 0.5 %).
SPECS = {
    "bounce_room": [("Floor", {"bounced": 32768, "one_bounce": 16384, "direct": 16384})],
    "bounce_courtyard": [("Ground", {"bounced": 4096, "direct": 1024})],
    "bounce_overhang": [("Ground", {"bounced": 4096, "direct": 1024}), ("Model", {"bounced": 4096, "direct": 1024})],
    "bounce_colour": [("Floor", {"bounced": 4096, "direct": 1024})],
}
# The figures issue 26 measured on its room's floor (64^2, colour off): what bounce_room was built
# to come near.
ISSUE_ROOM = {"direct": 0.0149, "bounced": 0.0441, "indirect_share": 0.66, "shadowed_indirect_share": 0.87}


def reference_path(scene: str, obj: str, kind: str, out_dir: Path | None = None) -> Path:
    return Path(out_dir or references.REFERENCES) / f"{scene}.{obj}.irradiance.{kind}.exr"


def box_blur(values: np.ndarray, mask: np.ndarray, width: int = BLUR) -> np.ndarray:
    """(H, W, C) mean of ``values`` over the covered texels (``mask``) of the width x width box
    about each texel, clipped at the image's edges (0 where the box covers nothing)."""
    r = width // 2
    weights = mask.astype(np.float64)
    padded_w = np.pad(weights, r)
    padded_v = np.pad(values * weights[..., None], ((r, r), (r, r), (0, 0)))

    def window_sum(a):
        c = np.cumsum(np.cumsum(a, axis=0), axis=1)
        c = np.pad(c, ((1, 0), (1, 0)) + ((0, 0),) * (a.ndim - 2))
        h, w = values.shape[:2]
        return c[width:width + h, width:width + w] - c[:h, width:width + w] - c[width:width + h, :w] + c[:h, :w]

    count = window_sum(padded_w)
    total = window_sum(padded_v)
    return np.where(count[..., None] > 0, total / np.maximum(count, 1.0)[..., None], 0.0)


def high_frequency(values: np.ndarray, mask: np.ndarray, width: int = BLUR) -> float:
    """RMS over the covered texels and channels of ``values`` minus its width x width box blur."""
    values = np.asarray(values, np.float64)
    detail = values - box_blur(values, mask, width)
    return float(np.sqrt(np.mean(detail[mask] ** 2)))


def bake_halves(obj: str, kind: str, samples: int):
    """The two half-sample bakes of one kind ((H, W, 4) each) and their seconds."""
    bake_type, bounces = KINDS[kind]
    cycles = bpy.context.scene.cycles
    saved = cycles.diffuse_bounces
    halves, seconds = [], 0.0
    try:
        if bounces is not None:
            cycles.diffuse_bounces = bounces
        for seed in references.SEEDS:
            pixels, sec, _ = cycles_bake.bake_image(obj, bake_type, size=SIZE, samples=samples // 2, seed=seed,
                                                    margin=0)
            halves.append(pixels)
            seconds += sec
    finally:
        cycles.diffuse_bounces = saved
    return halves, seconds


def bake_scene(scene_name: str, samples: int | None = None, out_dir: Path | None = None,
               scenes_dir: Path | None = None) -> Path:
    """Bake and store one scene's references; returns its JSON record's path."""
    out = Path(out_dir or references.REFERENCES)
    out.mkdir(parents=True, exist_ok=True)
    (blend,) = generate.ensure_scenes([scene_name], scenes_dir)
    cycles_bake.open_blend(blend)
    record = references.record_header(scene_name, blend)
    cycles = bpy.context.scene.cycles
    record["cycles"].update(diffuse_bounces=cycles.diffuse_bounces, max_bounces=cycles.max_bounces)
    started = time.perf_counter()
    for obj, kinds in SPECS[scene_name]:
        for kind, n in kinds.items():
            n = samples or n
            n += n % 2
            (a, b), seconds = bake_halves(obj, kind, n)
            mask = (a[..., 3] > 0.5) & (b[..., 3] > 0.5)
            if not np.array_equal(a[..., 3] > 0.5, b[..., 3] > 0.5):
                raise RuntimeError(f"{scene_name}/{obj}: the two halves baked different texels")
            mean = (a + b) / 2.0
            path = reference_path(scene_name, obj, kind, out)
            references.write_exr(path, mean)
            bake_type, bounces = KINDS[kind]
            noise = references.noise_estimate(a, b, mask)
            level = float(mean[mask][:, :3].mean())
            entry = {"object": obj, "kind": kind, "bake_type": bake_type,
                     "diffuse_bounces": cycles.diffuse_bounces if bounces is None else bounces,
                     "samples": n, "samples_per_half": n // 2, "seconds": round(seconds, 2), "target": "IMAGE",
                     "size": [SIZE, SIZE], "uv_map": "UVMap", "margin": 0, "covered_texels": int(mask.sum()),
                     "file": path.name, "mean": level, "noise": noise,
                     "noise_high_frequency": high_frequency((a[..., :3] - b[..., :3]) / 2.0, mask)}
            record["bakes"].append(entry)
            print(f"[bounce references] {scene_name}/{obj} {kind}: {n} spp, {seconds:.1f} s, mean {level:.5f}, "
                  f"noise {noise['rmse']:.5f} ({100 * noise['rmse'] / level:.2f} %), high-frequency "
                  f"{100 * entry['noise_high_frequency'] / level:.2f} %", flush=True)
    record["seconds_total"] = round(time.perf_counter() - started, 2)
    path = out / f"{scene_name}.json"
    path.write_text(json.dumps(record, indent=1) + "\n")
    return path


def load(scene: str, obj: str, kind: str, ref_dir: Path | None = None):
    """(pixels (H, W, 4) row 0 at the bottom, entry) of a stored bounce reference."""
    ref_dir = Path(ref_dir or references.REFERENCES)
    record = json.loads((ref_dir / f"{scene}.json").read_text())
    entry = next((b for b in record["bakes"] if b["object"] == obj and b["kind"] == kind), None)
    if entry is None:
        raise KeyError(f"no {kind} bounce reference for {scene}/{obj}")
    return references.read_exr(ref_dir / entry["file"]), entry


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", nargs="+", metavar="NAME", choices=sorted(SPECS))
    parser.add_argument("--samples", type=int, default=None, help="override every sample count (trial runs)")
    parser.add_argument("--out", type=Path, default=None, help=f"output folder (default {references.REFERENCES})")
    parser.add_argument("--scenes", type=Path, default=None, help="folder of the .blend files")
    args = parser.parse_args(argv)
    for name in args.only or list(SPECS):
        print(bake_scene(name, args.samples, args.out, args.scenes))
    return 0


if __name__ == "__main__":
    sys.exit(main())
