"""8-bit PNG previews of baked outputs (numpy and OpenImageIO, no ``bpy``).

A preview is for looking at, not for shading: the OpenEXR file holds the values.  Each output's
channels (named as in :mod:`addon.outputs`) become one RGB image, top-down like any image file,
as its registry entry's ``preview`` says (``ao``: grey = AO, sRGB-encoded; ``bent_normal``: 0.5 +
0.5 xyz, data; ``irradiance``: E/pi, sRGB-encoded; ``vector_irradiance``: |v_c| / pi, the largest
E/pi over all normal directions; ``sh1``: L00_c / sqrt(pi), the mean of L V H over the
hemisphere).  Texels that hold no value (alpha 0) are black.

The same display values colour the model in the viewport preview and in the rendered picture of
``--previews`` (``addon/blender/preview.py``): :func:`channels_from_groups` turns an output's
Blender images (one per group) back into the OpenEXR channels that :func:`preview_rgb` reads.
"""
from __future__ import annotations

import numpy as np

from .exr import openimageio, write_image
from .outputs import REGISTRY


def srgb_encode(linear: np.ndarray) -> np.ndarray:
    """Linear values -> sRGB-encoded values in [0, 1] (the IEC 61966-2-1 curve, clipped), in the
    precision given (float32 stays float32; anything else becomes float64)."""
    v = np.asarray(linear)
    v = np.clip(v if v.dtype == np.float32 else np.asarray(v, dtype=np.float64), 0.0, 1.0)
    return np.where(v <= 0.0031308, 12.92 * v, 1.055 * np.power(v, 1.0 / 2.4) - 0.055)


def is_srgb(output: str) -> bool:
    """Whether the preview of ``output`` is sRGB-encoded (colours; data such as a bent normal is not)."""
    return REGISTRY[output].preview.srgb


def preview_rgb(output: str, pixels: np.ndarray, channels) -> np.ndarray:
    """(H, W, C) pixels of one output's OpenEXR file with channel names ``channels`` ->
    (H, W, 3) display values in [0, 1] (same row order as given)."""
    index = {name: i for i, name in enumerate(channels)}

    def channel(name):
        return np.asarray(pixels[..., index[name]], dtype=np.float64)

    preview = REGISTRY[output].preview
    shown = preview.display(channel)
    rgb = srgb_encode(shown) if preview.srgb else preview.encoding.encode(shown)
    if "A" in index:
        rgb[channel("A") <= 0] = 0.0
    return rgb


def quantise(values: np.ndarray) -> np.ndarray:
    """Values in [0, 1] -> uint8 (rounded to nearest)."""
    return np.round(np.clip(values, 0.0, 1.0) * 255.0).astype(np.uint8)


def write_png(path, rgb_top_down: np.ndarray, srgb: bool = True) -> None:
    """Write (H, W, 3) values in [0, 1], row 0 at the top, as an 8-bit RGB PNG (tagged sRGB, or
    untagged data with ``srgb=False``)."""
    oiio = openimageio()
    pixels = np.ascontiguousarray(quantise(rgb_top_down))
    height, width, count = pixels.shape
    spec = oiio.ImageSpec(width, height, count, "uint8")
    if srgb:
        spec.attribute("oiio:ColorSpace", "sRGB")
    write_image(path, spec, pixels)


def channels_from_groups(output: str, groups: dict, settings=None) -> tuple[np.ndarray, tuple[str, ...]]:
    """An output's images, {group: (H, W, 4) RGBA as ``addon.outputs`` lays them out}, as the
    (H, W, C + 1) pixels and channel names (plus ``A``) of its OpenEXR file (``settings``: the
    bake's, for an output whose length they choose)."""
    entry = REGISTRY[output]
    first = groups[entry.groups(settings)[0]]
    height, width = first.shape[:2]
    sources = entry.channel_sources(settings)
    names = tuple(name for name, _, _ in sources) + ("A",)
    pixels = np.empty((height, width, len(names)), np.float32)
    for k, (_, group, index) in enumerate(sources):
        pixels[..., k] = groups[group][..., index]
    pixels[..., -1] = first[..., 3]
    return pixels, names


def srgb_decode(encoded: np.ndarray) -> np.ndarray:
    """sRGB-encoded values in [0, 1] -> linear (the inverse of :func:`srgb_encode`)."""
    v = np.clip(np.asarray(encoded, dtype=np.float64), 0.0, 1.0)
    return np.where(v <= 0.04045, v / 12.92, np.power((v + 0.055) / 1.055, 2.4))
