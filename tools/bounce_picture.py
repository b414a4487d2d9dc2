"""The README's picture of bounced light: the room's floor lightmap, ours beside Cycles'.

    .venv/bin/python -m tools.bounce_picture [--out docs/screenshots/bounce_room_lightmap.png]

Three panels of blend_scenes' bounce_room / Floor (64 x 64 texels, the floor of a closed room lit
through one window by a low sun and a blue sky): Cycles' Diffuse bake with Direct + Indirect light
(the stored reference, 32768 spp), ours with ``bounces=None`` (the scene's diffuse bounce limit),
and ours with ``bounces=0`` (direct light only, what the add-on baked before bounced light). All
three share one exposure (the reference's mean mapped to mid grey) and the sRGB curve; texels are
drawn as squares (nearest neighbour), so the picture shows what the lightmap holds. The titles give
each bake's time and its relative RMSE against the reference.

Needs the bounced-light engine (``BakeSettings.bounces``); without it the script says so and
exits with status 2, writing nothing.
"""
from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_OUT = ROOT / "docs" / "screenshots" / "bounce_room_lightmap.png"
SCENE, TARGET = "bounce_room", "Floor"
RESOLUTION = 128
FOOTPRINT = 2


def _tone(rgb: np.ndarray, exposure: float) -> np.ndarray:
    """Linear E/pi to display sRGB: scaled by ``exposure``, clipped, the sRGB transfer curve."""
    x = np.clip(rgb * exposure, 0.0, 1.0)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)


def _bake(bounces) -> tuple[np.ndarray, float]:
    import bpy

    from addon.blender import bake as engine
    from addon.settings import BakeSettings
    from blend_scenes import bounce_references
    from tests.addon_support import image_pixels

    size = bounce_references.SIZE
    settings = BakeSettings(outputs=("irradiance",), quality="CUSTOM", resolution=RESOLUTION, width=size,
                            height=size, uv_map="UVMap", margin=0, samples_per_axis=FOOTPRINT,
                            texel_footprint="CYCLES", antialiasing="EVERY_TEXEL", bounces=bounces)
    started = time.perf_counter()
    engine.bake(bpy.context.scene, settings, targets=[TARGET])
    return image_pixels(f"{TARGET}_irradiance").copy(), time.perf_counter() - started


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    args = parser.parse_args(argv)

    import bpy  # noqa: F401  (before blend_scenes, which needs it first)

    from addon.settings import BakeSettings
    from blend_scenes import bounce_references, cycles_bake, generate

    if "bounces" not in {field.name for field in dataclasses.fields(BakeSettings)}:
        print("tools.bounce_picture: the bounced-light engine is not merged (BakeSettings has no 'bounces'); "
              "nothing written", file=sys.stderr)
        return 2
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    reference, entry = bounce_references.load(SCENE, TARGET, "bounced")
    covered = reference[..., 3] > 0.5
    (path,) = generate.ensure_scenes([SCENE])
    cycles_bake.open_blend(path)
    ours, ours_seconds = _bake(None)
    direct, direct_seconds = _bake(0)
    mean = float(reference[covered][:, :3].mean())
    exposure = 0.18 / mean

    def error(pixels):
        return float(np.sqrt(np.mean((pixels[covered][:, :3] - reference[covered][:, :3]) ** 2)) / mean)

    panels = [(reference, f"Cycles, {entry['samples']} spp ({entry['seconds']:.0f} s)"),
              (ours, f"Silhouette Bake, bounces = scene's ({ours_seconds:.1f} s)\nRMSE {100 * error(ours):.1f} %"),
              (direct, f"Silhouette Bake, direct only ({direct_seconds:.1f} s)\nRMSE {100 * error(direct):.0f} %")]
    figure, axes = plt.subplots(1, 3, figsize=(12, 4.4), dpi=100)
    for axis, (pixels, title) in zip(axes, panels, strict=True):
        # Row 0 is the bottom (Blender's order): draw with origin "lower" so +Y (the sunlit back wall) is up.
        axis.imshow(_tone(pixels[..., :3], exposure), origin="lower", interpolation="nearest")
        axis.set_title(title, fontsize=10)
        axis.set_xticks([])
        axis.set_yticks([])
    figure.suptitle("bounce_room: the floor's lightmap (64 x 64 texels), E/pi with the light that bounced", fontsize=11)
    figure.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.out)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
