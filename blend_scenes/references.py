"""Cycles reference bakes of the scenes, stored under blend_scenes/references/.

    python -m blend_scenes.references [--only NAME ...] [--samples N] [--out DIR]

From code: ``bake_references(names=None, samples=None) -> list[Path]`` (the JSON files written)
and ``load_reference(scene, obj, kind, attribute=None) -> (array, record)``.

For each scene, ``SPECS`` names the objects to bake, the image size (or the colour attributes,
for vertex references) and the sample counts. Each reference is the mean of two independent
Cycles bakes with half the samples each (seeds 1 and 2), so the remaining Monte Carlo noise is
measured for free: with a and b the two halves, the per-texel standard error of the mean is
estimated by RMSE(a - b) / 2 over the baked texels (the difference of two independent
half-sample estimates has twice the variance of one half, which has twice that of the mean).

``DISTANCE_SPECS`` lists scenes whose references are AO within a distance: each object is baked
at every distance of ``DISTANCES`` (Cycles' world AO distance set to it), AO only (Cycles'
Diffuse bake ignores the distance). ``load_reference(..., distance=d)`` reads those.

Files, per scene:
- ``<scene>.<object>.ao.d<distance>.exr``: the same for AO within that distance.
- ``<scene>.<object>.<ao|irradiance>.exr``: float32 RGBA, ZIP-compressed, written top row first
  as image files are (``load_reference`` flips it back to Blender's bottom-row-first order).
  RGB is the bake (AO in all three channels; irradiance = E/pi per channel, what Cycles' DIFFUSE
  bake with pass_filter {'DIRECT'} writes); alpha is 1 on baked texels and 0 on the others
  (margin 0, so alpha is the coverage mask).
- ``<scene>.<object>.<ao|irradiance>.<attribute>.npy``: vertex references, float32 (N, 4), one
  row per vertex or per face corner of the colour attribute's domain.
- ``<scene>.<object>.<kind>.<variant>.exr``: bakes with other Cycles settings (``VARIANT_SPECS``:
  Selected to Active with an extrusion or a cage), stored as the images above.
- ``<scene>.json``: the settings (samples, seeds, size, margin, UV map, AO distance, Blender
  version, wall time of each bake, noise estimates) and checksums of the scene's geometry, so a
  regenerated scene can be checked against the one the references were baked from.
"""
from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
from pathlib import Path

import bpy  # isort: skip  (bmesh/mathutils, used by generate, exist only after bpy)
import numpy as np

from . import cycles_bake, generate

HERE = Path(__file__).resolve().parent
REFERENCES = HERE / "references"
KINDS = {"ao": "AO", "irradiance": "DIFFUSE_DIRECT"}
SEEDS = (1, 2)

# scene -> list of (object, image size or ("VERTEX", attribute), samples for ao, for irradiance);
# 0 samples: no reference of that kind
SPECS = {
    "sphere_plane": [("Ground", 256, 1024, 1024), ("Sphere", 128, 1024, 1024)],
    "suzanne_sunset": [("Suzanne", 128, 2048, 2048), ("Ground", 128, 1024, 2048)],
    "room_window": [("Room", 256, 1024, 1024), ("Table", 128, 1024, 1024)],
    "instanced_cluster": [("Ground", 256, 1024, 1024)],
    "cad_part": [("Part", 256, 1024, 1024)],
    "vertex_scene": [("Target", ("VERTEX", "AO"), 1024, 1024),
                     ("Target", ("VERTEX", "AO_corner"), 2048, 2048)],
    "demo": [("Suzanne", 256, 1024, 1024), ("Ground", 128, 1024, 1024)],
    "contact": [("Floor", 128, 1024, 1024), ("Wall", 64, 1024, 1024), ("Crate", 64, 1024, 1024),
                ("Top", 64, 1024, 1024), ("Block", 64, 1024, 1024), ("Ball", 64, 1024, 1024),
                ("Post", 64, 1024, 1024)],
    # Lamps light only the radiance outputs (AO ignores them): irradiance references alone.
    "lamp_sun": [("Ground", 96, 0, 1024), ("Card", 48, 0, 1024)],
    "lamp_point": [("Ground", 96, 0, 1024), ("Card", 48, 0, 1024)],
    "lamp_spot": [("Ground", 96, 0, 1024), ("Card", 48, 0, 1024)],
    "lamp_area": [("Ground", 96, 0, 1024), ("Card", 48, 0, 1024)],
    "lamp_emission": [("Ground", 96, 0, 1024), ("Card", 48, 0, 1024)],
    # Materials (issue 25): a bump map, an image normal map (tangent space), alpha-cutout cards.
    "bump_suzanne": [("Suzanne", 128, 1024, 2048)],
    "normal_map": [("Sphere", 128, 1024, 2048)],
    "foliage": [("Ground", 128, 1024, 1024)],
}
# scene -> list of (object, image size, samples): AO at each of DISTANCES (metres)
DISTANCE_SPECS = {
    "local_ao": [("Suzanne", 128, 1024), ("Ground", 128, 1024)],
}
DISTANCES = (0.25, 1.0, 10.0)


# Bakes with other Cycles settings: scene -> list of (object, image size, variant, Cycles options,
# {kind: samples}).  Variant "extrusion" / "cage": Selected to Active from the scene's sources
# (``scene["sb_sources"]``) with those options.  Files <scene>.<object>.<kind>.<variant>.exr.
VARIANT_SPECS = {
    "selected_to_active": [
        ("Low", 128, "extrusion", {"extrusion": generate.S2A_EXTRUSION,
                                   "max_ray_distance": generate.S2A_MAX_RAY_DISTANCE},
         {"ao": 1024, "irradiance": 2048}),
        ("Low", 128, "cage", {"cage": "Cage", "max_ray_distance": generate.S2A_MAX_RAY_DISTANCE}, {"ao": 1024}),
    ],
    # Variant "udim": into the tiled image of the object's material, margin 2 in every tile; one
    # file per tile, <scene>.<object>.<kind>.udim.<tile>.exr.
    "udim_strip": [("Strip", None, "udim", {"margin": 2}, {"ao": 1024})],
}


def reference_path(scene: str, obj: str, kind: str, attribute: str | None = None,
                   out_dir: Path | None = None, distance: float | None = None) -> Path:
    name = f"{scene}.{obj}.{kind}." + (f"d{distance:g}." if distance is not None else "") + \
        (f"{attribute}.npy" if attribute else "exr")
    return Path(out_dir or REFERENCES) / name


def write_exr(path: Path, pixels: np.ndarray) -> None:
    """float32 RGBA EXR, top row first (pixels are in Blender's bottom-first order)."""
    import OpenImageIO as oiio

    height, width, channels = pixels.shape
    spec = oiio.ImageSpec(width, height, channels, "float")
    spec.channelnames = ("R", "G", "B", "A")[:channels]
    spec.attribute("compression", "zip")
    out = oiio.ImageOutput.create(str(path))
    if out is None or not out.open(str(path), spec):
        raise OSError(f"cannot write {path}: {oiio.geterror()}")
    ok = out.write_image(np.ascontiguousarray(pixels[::-1], dtype=np.float32))
    out.close()
    if not ok:
        raise OSError(f"cannot write {path}: {oiio.geterror()}")


def read_exr(path: Path) -> np.ndarray:
    """The inverse of write_exr: float32 (H, W, C) with row 0 at the bottom."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    if inp is None:
        raise OSError(f"cannot read {path}: {oiio.geterror()}")
    pixels = inp.read_image("float")
    inp.close()
    return np.ascontiguousarray(pixels[::-1])


def noise_estimate(a: np.ndarray, b: np.ndarray, mask: np.ndarray) -> dict:
    """Noise of mean((a, b)) from the difference of two independent half-sample bakes, over the
    texels where both are finite.

    Note: Cycles can write NaN: a spot lamp with blend 0 turns a sample that falls exactly on its
    cone into 0 x inf (lamp_spot / Ground, seed 1: one texel; other seeds, or blend 1e-4, none)."""
    mask = mask & np.all(np.isfinite(a[..., :3]), axis=-1) & np.all(np.isfinite(b[..., :3]), axis=-1)
    d = (a[mask][:, :3] - b[mask][:, :3]) / 2.0
    mean = ((a[mask][:, :3] + b[mask][:, :3]) / 2.0).mean(axis=0)
    rmse = np.sqrt((d**2).mean(axis=0))
    return {
        "rmse": float(np.sqrt((d**2).mean())),
        "rmse_rgb": [float(x) for x in rmse],
        "relative_rmse_rgb": [float(r / m) if m > 0 else None for r, m in zip(rmse, mean)],
        "p99_abs": float(np.percentile(np.abs(d), 99.0)),
        "mean_rgb": [float(x) for x in mean],
        "method": "|a - b| / 2 of two independent half-sample bakes (seeds 1, 2)",
    }


def _bake_halves(obj: str, kind: str, target, samples: int, ao_distance: float | None = None):
    bake_type = KINDS[kind]
    halves, seconds, distance, domain = [], 0.0, None, None
    for seed in SEEDS:
        if isinstance(target, tuple):
            values, sec, distance, domain = cycles_bake.bake_vertex_colors(
                obj, bake_type, attribute=target[1], samples=samples // 2, seed=seed, ao_distance=ao_distance)
        else:
            values, sec, distance = cycles_bake.bake_image(
                obj, bake_type, size=target, samples=samples // 2, seed=seed, margin=0, ao_distance=ao_distance)
        halves.append(values)
        seconds += sec
    return halves, seconds, distance, domain


def record_header(scene_name: str, blend: Path) -> dict:
    """The start of a scene's JSON record, from the open file: where and with what it was baked,
    and the checksums of its geometry (``bakes`` empty, to be filled)."""
    scene = bpy.context.scene
    return {
        "scene": scene_name,
        "blend": blend.name,
        "blender_version": bpy.app.version_string,
        "platform": f"{platform.system()} {platform.machine()}, {os.cpu_count()} CPU threads",
        "cycles": {
            "device": "CPU",
            "adaptive_sampling": False,
            "denoising": False,
            "sample_clamp": 0.0,
            "sampling_pattern": scene.cycles.sampling_pattern,
            "seeds": list(SEEDS),
        },
        "geometry_checksums": generate.scene_checksums(),
        "bakes": [],
    }


def bake_scene_references(scene_name: str, samples: int | None = None,
                          out_dir: Path | None = None, scenes_dir: Path | None = None) -> Path:
    out = Path(out_dir or REFERENCES)
    out.mkdir(parents=True, exist_ok=True)
    (blend,) = generate.ensure_scenes([scene_name], scenes_dir)
    cycles_bake.open_blend(blend)
    record = record_header(scene_name, blend)
    started = time.perf_counter()
    # (object, target, kind, samples, distance case or None)
    bakes = [(obj, target, kind, n, None) for obj, target, ao_samples, irr_samples in SPECS.get(scene_name, [])
             for kind, n in (("ao", ao_samples), ("irradiance", irr_samples))]
    bakes += [(obj, size, "ao", n, d) for obj, size, n in DISTANCE_SPECS.get(scene_name, []) for d in DISTANCES]
    for obj, target, kind, n, case in bakes:
        if not n:  # not stored (the lamp scenes store irradiance alone)
            continue
        n = samples or n
        n += n % 2
        (a, b), seconds, distance, domain = _bake_halves(obj, kind, target, n, case)
        mean = (a + b) / 2.0
        entry = {"object": obj, "kind": kind, "bake_type": KINDS[kind], "samples": n,
                 "samples_per_half": n // 2, "ao_distance": distance,
                 "seconds": round(seconds, 2)}
        if case is not None:
            entry["distance_case"] = case
        if isinstance(target, tuple):
            path = reference_path(scene_name, obj, kind, target[1], out)
            np.save(path, mean.astype(np.float32))
            mask = np.ones(len(mean), dtype=bool)
            entry.update(target="VERTEX_COLORS", attribute=target[1], domain=domain,
                         count=len(mean))
        else:
            path = reference_path(scene_name, obj, kind, None, out, case)
            mask = (a[..., 3] > 0.5) & (b[..., 3] > 0.5)
            if not np.array_equal(a[..., 3] > 0.5, b[..., 3] > 0.5):
                raise RuntimeError(f"{scene_name}/{obj}: the two halves baked different texels")
            write_exr(path, mean)
            entry.update(target="IMAGE", size=[target, target], uv_map="UVMap", margin=0,
                         covered_texels=int(mask.sum()),
                         non_finite_texels=int((mask & ~np.all(np.isfinite(mean[..., :3]), axis=-1)).sum()))
        entry.update(file=path.name, noise=noise_estimate(a, b, mask))
        record["bakes"].append(entry)
        print(f"[references] {scene_name}/{obj} {kind}" + (f" within {case:g} m" if case is not None else "") +
              f": {n} spp, {seconds:.1f} s, "
              f"noise rmse {entry['noise']['rmse']:.5f}", flush=True)
    record["seconds_total"] = round(time.perf_counter() - started, 2)
    path = out / f"{scene_name}.json"
    path.write_text(json.dumps(record, indent=1) + "\n")
    return path


def variant_path(scene: str, obj: str, kind: str, variant: str, out_dir: Path | None = None) -> Path:
    return Path(out_dir or REFERENCES) / f"{scene}.{obj}.{kind}.{variant}.exr"


def bake_variant_references(scene_name: str, samples: int | None = None, out_dir: Path | None = None,
                            scenes_dir: Path | None = None) -> Path:
    """The references of VARIANT_SPECS[scene_name], recorded as bake_scene_references records them
    (each entry also has "variant" and "options")."""
    out = Path(out_dir or REFERENCES)
    out.mkdir(parents=True, exist_ok=True)
    (blend,) = generate.ensure_scenes([scene_name], scenes_dir)
    cycles_bake.open_blend(blend)
    record = record_header(scene_name, blend)
    started = time.perf_counter()
    for obj, size, variant, options, kinds in VARIANT_SPECS[scene_name]:
        options = dict(options)
        if variant == "udim":
            for kind, n in kinds.items():
                record["bakes"].append(_bake_udim(blend, scene_name, obj, kind, samples or n, options, out))
            continue
        if variant in ("extrusion", "cage"):
            options["sources"] = list(bpy.context.scene["sb_sources"])
        for kind, n in kinds.items():
            n = samples or n
            n += n % 2
            halves, seconds = [], 0.0
            for seed in SEEDS:
                pixels, sec, distance = cycles_bake.bake_image(obj, KINDS[kind], size=size, samples=n // 2, seed=seed,
                                                               margin=0, selected_to_active=options)
                halves.append(pixels)
                seconds += sec
            a, b = halves
            if not np.array_equal(a[..., 3] > 0.5, b[..., 3] > 0.5):
                raise RuntimeError(f"{scene_name}/{obj} {variant}: the two halves baked different texels")
            mask = a[..., 3] > 0.5
            path = variant_path(scene_name, obj, kind, variant, out)
            write_exr(path, (a + b) / 2.0)
            entry = {"object": obj, "kind": kind, "variant": variant, "options": options,
                     "bake_type": KINDS[kind], "samples": n, "samples_per_half": n // 2, "ao_distance": distance,
                     "seconds": round(seconds, 2), "target": "IMAGE", "size": [size, size], "uv_map": "UVMap",
                     "margin": 0, "covered_texels": int(mask.sum()), "file": path.name,
                     "noise": noise_estimate(a, b, mask)}
            record["bakes"].append(entry)
            print(f"[references] {scene_name}/{obj} {kind} ({variant}): {n} spp, {seconds:.1f} s, "
                  f"noise rmse {entry['noise']['rmse']:.5f}", flush=True)
    record["seconds_total"] = round(time.perf_counter() - started, 2)
    path = out / f"{scene_name}.json"
    path.write_text(json.dumps(record, indent=1) + "\n")
    return path


def _bake_udim(blend: Path, scene_name: str, obj: str, kind: str, n: int, options: dict, out: Path) -> dict:
    """A UDIM reference: both halves into the file's tile set (reopened for each), per tile."""
    n += n % 2
    halves, seconds = [], 0.0
    for seed in SEEDS:
        cycles_bake.open_blend(blend)
        tiles, sec, distance = cycles_bake.bake_tiled_image(obj, KINDS[kind], samples=n // 2, seed=seed,
                                                            margin=options["margin"])
        halves.append(tiles)
        seconds += sec
    a, b = halves
    files, noise_parts = {}, []
    for tile in sorted(a):
        if not np.array_equal(a[tile][..., 3] > 0.5, b[tile][..., 3] > 0.5):
            raise RuntimeError(f"{scene_name}/{obj} tile {tile}: the two halves baked different texels")
        path = variant_path(scene_name, obj, kind, f"udim.{tile}", out)
        write_exr(path, (a[tile] + b[tile]) / 2.0)
        files[str(tile)] = {"file": path.name, "size": [a[tile].shape[1], a[tile].shape[0]],
                            "covered_texels": int((a[tile][..., 3] > 0.5).sum())}
        noise_parts.append((a[tile][a[tile][..., 3] > 0.5][:, :3], b[tile][a[tile][..., 3] > 0.5][:, :3]))
    flat_a = np.concatenate([x for x, _ in noise_parts])[:, None, :]
    flat_b = np.concatenate([y for _, y in noise_parts])[:, None, :]
    mask = np.ones(flat_a.shape[:2], bool)
    entry = {"object": obj, "kind": kind, "variant": "udim", "options": options, "bake_type": KINDS[kind],
             "samples": n, "samples_per_half": n // 2, "ao_distance": distance, "seconds": round(seconds, 2),
             "target": "IMAGE_TILES", "uv_map": "UVMap", "margin": options["margin"], "tiles": files,
             "noise": noise_estimate(np.concatenate([flat_a, np.ones_like(flat_a[..., :1])], axis=2),
                             np.concatenate([flat_b, np.ones_like(flat_b[..., :1])], axis=2), mask)}
    print(f"[references] {scene_name}/{obj} {kind} (udim, tiles {', '.join(files)}): {n} spp, {seconds:.1f} s, "
          f"noise rmse {entry['noise']['rmse']:.5f}", flush=True)
    return entry


def load_tiles(scene: str, obj: str, kind: str, ref_dir: Path | None = None):
    """({tile: float32 (H, W, 4), row 0 at the bottom}, entry) of a UDIM reference."""
    ref_dir = Path(ref_dir or REFERENCES)
    record = json.loads((ref_dir / f"{scene}.json").read_text())
    entry = next(b for b in record["bakes"] if b["object"] == obj and b["kind"] == kind and b["variant"] == "udim")
    return {int(tile): read_exr(ref_dir / info["file"]) for tile, info in entry["tiles"].items()}, entry


def bake_references(names=None, samples: int | None = None, out_dir=None, scenes_dir=None) -> list[Path]:
    """Bake the references of the named scenes (default: all); returns the JSON paths written.

    samples=None uses the counts in SPECS (the stored references); an int overrides them all
    (for quick trial runs into another out_dir).
    """
    known = list(SPECS) + list(DISTANCE_SPECS) + list(VARIANT_SPECS)
    names = list(SPECS) + list(DISTANCE_SPECS) + list(VARIANT_SPECS) if names is None else list(names)
    unknown = [n for n in names if n not in known]
    if unknown:
        raise ValueError(f"no reference spec for {unknown}; known: {sorted(known)}")
    # A scene of SPECS or DISTANCE_SPECS bakes its own references; a VARIANT_SPECS one its variants.
    return [bake_scene_references(n, samples, out_dir, scenes_dir) if n in SPECS or n in DISTANCE_SPECS
            else bake_variant_references(n, samples, out_dir, scenes_dir) for n in names]


def load_reference(scene: str, obj: str, kind: str, attribute: str | None = None,
                   ref_dir: Path | None = None, distance: float | None = None, variant: str | None = None):
    """(array, record): the stored reference and its JSON entry (``distance``: the AO distance of
    a DISTANCE_SPECS reference; ``variant``: a VARIANT_SPECS bake). Images come back as float32
    (H, W, 4) with row 0 at the bottom, as Blender's Image.pixels and bake_cycles use."""
    ref_dir = Path(ref_dir or REFERENCES)
    record = json.loads((ref_dir / f"{scene}.json").read_text())
    entry = next((b for b in record["bakes"] if b["object"] == obj and b["kind"] == kind
                  and b.get("attribute") == attribute and b.get("distance_case") == distance
                  and b.get("variant") == variant), None)
    if entry is None:
        raise KeyError(f"no {kind} reference for {scene}/{obj} attribute={attribute} distance={distance}")
    path = ref_dir / entry["file"]
    array = np.load(path) if path.suffix == ".npy" else read_exr(path)
    return array, entry


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="Bake the Cycles references of the scenes.")
    parser.add_argument("--only", nargs="+", metavar="NAME",
                        choices=sorted(list(SPECS) + list(DISTANCE_SPECS) + list(VARIANT_SPECS)))
    parser.add_argument("--samples", type=int, default=None,
                        help="override every sample count (trial runs)")
    parser.add_argument("--out", type=Path, default=None, help=f"output folder (default {REFERENCES})")
    parser.add_argument("--scenes", type=Path, default=None, help="folder of the .blend files")
    args = parser.parse_args(argv)
    for path in bake_references(args.only, args.samples, args.out, args.scenes):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
