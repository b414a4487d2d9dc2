"""Cycles' Glossy bakes, the reference of the glossy output (issue 29).

    python -m blend_scenes.glossy_references [--samples N]   # writes references/glossy_*.exr, glossy.json

A model resting on a 6 m ground plane under Blender's bundled sunset.exr (an Environment
Texture), its material a Glossy BSDF of distribution GGX (single scattering), colour white, at a
roughness; Cycles bakes type GLOSSY with pass filter {'DIRECT'} (no COLOR), view from above the
surface (Cycles' default: each point seen along its shading normal, integrator/init_from_bake.h),
into a 32 x 32 float image through the model's UV map, in two halves of different seeds so the
reference's own noise is measured (as blend_scenes/references.py does for the other references).

Models: ``suzanne`` (Blender's monkey, subdivided twice: 15.7k triangles) calibrates the order
rule of addon/glossy.py; ``spot`` (Keenan Crane's cow, ../shared/models/spot.obj, 5.9k triangles)
is held out: tests/test_glossy_cycles.py checks the rule on it. Two roughness values each.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import time
from pathlib import Path

import bpy
import numpy as np

from blend_scenes import cycles_bake, generate, references

ROOT = Path(__file__).resolve().parent.parent
MODELS_DIR = Path(os.environ.get("SILHOUETTE_BAKE_MODELS") or ROOT.parent / "shared" / "models")
MODELS = ("suzanne", "spot")
CALIBRATION, HELD_OUT = "suzanne", "spot"
ROUGHNESS = (0.4, 0.7)
SIZE = 32
SAMPLES = 8192           # both halves together
RECORD = references.REFERENCES / "glossy.json"


def reference_path(model: str, roughness: float) -> Path:
    return references.REFERENCES / f"glossy_{model}.r{roughness:.2f}.exr"


def glossy_material(roughness: float) -> bpy.types.Material:
    """A Glossy BSDF (GGX, white) of `roughness` into the Material Output."""
    material = bpy.data.materials.new(f"Glossy {roughness:.2f}")
    cycles_bake._ensure_nodes(material)
    tree = material.node_tree
    tree.nodes.clear()
    glossy = tree.nodes.new("ShaderNodeBsdfGlossy")
    glossy.distribution = "GGX"
    glossy.inputs["Color"].default_value = (1.0, 1.0, 1.0, 1.0)
    glossy.inputs["Roughness"].default_value = roughness
    output = tree.nodes.new("ShaderNodeOutputMaterial")
    tree.links.new(glossy.outputs["BSDF"], output.inputs["Surface"])
    return material


def build(model: str, roughness: float) -> bpy.types.Object:
    """The scene in a new empty file; returns the model (its material the glossy one)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    generate._world_hdri(scene, generate.SUN_HDRI)
    ground = generate._plane("Ground", 6.0)
    generate._assign(ground, generate._material("GroundMaterial", (0.8, 0.8, 0.8)))
    if model == "suzanne":
        obj = generate._suzanne("Model")
        obj.rotation_euler = (math.radians(-20.0), 0.0, math.radians(15.0))
    elif model == "spot":
        path = MODELS_DIR / "spot.obj"
        if not path.is_file():
            raise FileNotFoundError(f"the held-out model is missing: {path} (../shared/models)")
        bpy.ops.wm.obj_import(filepath=str(path))
        obj = bpy.context.selected_objects[0]
        obj.name = "Model"
        obj.data.shade_smooth()
        obj.rotation_euler = (obj.rotation_euler.x, 0.0, math.radians(30.0))
    else:
        raise ValueError(f"unknown model {model!r}; choose from {MODELS}")
    generate._bake_transform(obj)
    generate._rest_on(obj, 0.0, gap=0.02)
    generate._bake_transform(obj)
    if model == "suzanne":
        generate._unwrap(obj)
    obj.data.materials.clear()
    obj.data.materials.append(glossy_material(roughness))
    return obj


def geometry_checksum(obj) -> str:
    """A checksum of the model's world-space vertices (rounded to 1e-6) and faces: a scene built
    differently than when its references were baked shows as a different checksum."""
    import hashlib

    mesh = obj.data
    co = np.empty(len(mesh.vertices) * 3)
    mesh.vertices.foreach_get("co", co)
    world = co.reshape(-1, 3) @ np.array(obj.matrix_world)[:3, :3].T + np.array(obj.matrix_world)[:3, 3]
    faces = np.empty(len(mesh.loops), np.int64)
    mesh.loops.foreach_get("vertex_index", faces)
    digest = hashlib.sha256(np.round(world, 6).tobytes() + faces.tobytes())
    return digest.hexdigest()[:16]


def bake(model: str, roughness: float, samples: int = SAMPLES) -> dict:
    """Two half-sample bakes of the model: {"pixels" (H, W, 4) their mean, "noise", "seconds"}."""
    obj = build(model, roughness)
    uv = obj.data.uv_layers.active.name
    halves, seconds = [], 0.0
    for seed in (1, 2):
        pixels, spent, _ = cycles_bake.bake_image(obj.name, "GLOSSY_DIRECT", size=SIZE, samples=samples // 2,
                                                  uv_map=uv, seed=seed)
        halves.append(pixels)
        seconds += spent
    mask = (halves[0][..., 3] > 0) & (halves[1][..., 3] > 0)
    checksum = geometry_checksum(obj)
    mean = 0.5 * (halves[0] + halves[1])
    difference = (halves[0] - halves[1])[..., :3][mask]
    # The mean of two independent halves has half the variance of one half: sigma = rms(a - b) / 2.
    noise = float(np.sqrt(np.mean(difference ** 2)) / 2.0)
    return {"pixels": mean, "noise": noise, "seconds": seconds, "mask": mask, "checksum": checksum}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=SAMPLES)
    args = parser.parse_args(argv)
    record = {"size": SIZE, "samples": args.samples, "roughness": list(ROUGHNESS), "hdri": generate.SUN_HDRI,
              "bsdf": "Glossy BSDF, GGX, white", "pass": "GLOSSY, pass_filter {'DIRECT'}",
              "blender": bpy.app.version_string, "date": time.strftime("%Y-%m-%d"), "bakes": {}}
    for model in MODELS:
        for roughness in ROUGHNESS:
            result = bake(model, roughness, args.samples)
            references.write_exr(reference_path(model, roughness), result["pixels"])
            mean = float(result["pixels"][..., :3][result["mask"]].mean())
            record["bakes"][f"{model} {roughness:.2f}"] = {"noise": result["noise"], "mean": mean,
                                                          "relative_noise": result["noise"] / mean,
                                                          "seconds": result["seconds"],
                                                          "geometry_checksum": result["checksum"]}
            print(f"{model} roughness {roughness:.2f}: mean {mean:.4f}, noise {result['noise']:.2e} "
                  f"({100 * result['noise'] / mean:.2f} %), {result['seconds']:.1f} s")
    RECORD.write_text(json.dumps(record, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
