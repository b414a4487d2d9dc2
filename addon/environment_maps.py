"""Equirectangular environment maps as the core wants them, from what a Blender world holds.

Pure numpy (no ``bpy``).  The core's convention (:mod:`addon.core`) is the file layout of an
equirectangular image: an (H, W, 3) array, row 0 looking up (+Z), pixel centres at
``azimuth = 2 pi (0.5 - (c + 0.5) / W)`` (the column grows with decreasing ``atan2(y, x)``, the
image centre looks along +X) and ``polar angle = pi (r + 0.5) / H``.

Cycles' Environment Texture (equirectangular) reads an image at
``u = 0.5 - atan2(y, x) / (2 pi)``, ``v = 0.5 + asin(z) / pi`` with v = 0 at the bottom of
Blender's (bottom-up) pixel buffer, i.e. at the last row of the file, and filters bilinearly
with pixel centres at ``(i + 0.5) / W``: the same map.  So an unrotated image is used as it is;
a Mapping node in front of it is resampled here (:func:`resample`).

Image pixels come from ``Image.pixels``: float images are already scene linear, byte images hold
their encoded values, which :func:`to_linear` decodes for the colour spaces it knows.
"""
from __future__ import annotations

import math

import numpy as np

#: Colour spaces whose byte-image values are decoded here (others need the panorama render).
LINEAR_SPACES = frozenset({"Linear Rec.709", "Linear", "scene_linear", "Non-Color", "Raw", "Linear BT.709"})
SRGB_SPACES = frozenset({"sRGB"})


def srgb_to_linear(values: np.ndarray) -> np.ndarray:
    """The sRGB transfer function's inverse (IEC 61966-2-1), as OpenColorIO's sRGB space."""
    v = np.asarray(values, dtype=np.float64)
    return np.where(v <= 0.04045, v / 12.92, ((np.maximum(v, 0.04045) + 0.055) / 1.055) ** 2.4)


def to_linear(pixels: np.ndarray, colour_space: str, is_float: bool) -> np.ndarray:
    """Scene-linear radiance from ``Image.pixels`` values of an image in ``colour_space``.

    Blender converts float images to scene linear on load, so their pixels are returned as they
    are; byte images keep their encoded values.  Raises ValueError for a byte image in a colour
    space this module cannot decode (the caller then renders the world instead).
    """
    pixels = np.asarray(pixels, dtype=np.float32)
    if is_float or colour_space in LINEAR_SPACES:
        return pixels
    if colour_space in SRGB_SPACES:
        return srgb_to_linear(pixels).astype(np.float32)
    raise ValueError(f"cannot decode a byte image in colour space {colour_space!r}")


def pixel_directions(height: int, width: int) -> np.ndarray:
    """(H, W, 3) unit directions of the pixel centres of a map in the core's convention."""
    polar = math.pi * (np.arange(height) + 0.5) / height
    azimuth = 2.0 * math.pi * (0.5 - (np.arange(width) + 0.5) / width)
    sin_polar = np.sin(polar)[:, None]
    return np.stack(np.broadcast_arrays(sin_polar * np.cos(azimuth)[None, :], sin_polar * np.sin(azimuth)[None, :],
                                        np.cos(polar)[:, None]), axis=-1)


def lookup(image: np.ndarray, directions: np.ndarray, interpolation: str = "Linear") -> np.ndarray:
    """Cycles' Environment Texture lookup of an (H, W, C) top-down image along ``directions``
    (..., 3), which need not be unit length: bilinear ('Linear', also used for 'Cubic' and
    'Smart') or nearest ('Closest'), periodic in azimuth, clamped at the poles."""
    image = np.asarray(image, dtype=np.float32)
    height, width = image.shape[:2]
    d = np.asarray(directions, dtype=np.float64)
    length = np.linalg.norm(d, axis=-1)
    safe = np.where(length > 0, length, 1.0)
    azimuth = np.arctan2(d[..., 1], d[..., 0])
    polar = np.arccos(np.clip(d[..., 2] / safe, -1.0, 1.0))
    col = (0.5 - azimuth / (2.0 * math.pi)) * width - 0.5
    row = polar / math.pi * height - 0.5
    if interpolation == "Closest":
        c = np.mod(np.floor(col + 0.5).astype(np.int64), width)
        r = np.clip(np.floor(row + 0.5).astype(np.int64), 0, height - 1)
        return image[r, c]
    c0 = np.floor(col)
    r0 = np.floor(row)
    fc = (col - c0)[..., None]
    fr = (row - r0)[..., None]
    c0 = c0.astype(np.int64)
    r0 = r0.astype(np.int64)
    ca, cb = np.mod(c0, width), np.mod(c0 + 1, width)
    ra, rb = np.clip(r0, 0, height - 1), np.clip(r0 + 1, 0, height - 1)
    top = image[ra, ca] * (1 - fc) + image[ra, cb] * fc
    bottom = image[rb, ca] * (1 - fc) + image[rb, cb] * fc
    return (top * (1 - fr) + bottom * fr).astype(np.float32)


def euler_xyz_matrix(rotation) -> np.ndarray:
    """3x3 matrix of a Blender XYZ Euler rotation (radians): Rz @ Ry @ Rx, as mathutils."""
    x, y, z = (float(a) for a in rotation)
    cx, sx, cy, sy, cz, sz = math.cos(x), math.sin(x), math.cos(y), math.sin(y), math.cos(z), math.sin(z)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def mapping_transform(vector_type: str, location=(0, 0, 0), rotation=(0, 0, 0), scale=(1, 1, 1)):
    """The Mapping node as a function of (..., 3) vectors, as Blender's node defines it:
    POINT R (S v) + t, TEXTURE S^-1 R^-1 (v - t), VECTOR R (S v), NORMAL normalise(R (v / S))."""
    t = np.asarray(location, dtype=np.float64)
    s = np.asarray(scale, dtype=np.float64)
    r = euler_xyz_matrix(rotation)
    if vector_type == "POINT":
        return lambda v: (v * s) @ r.T + t
    if vector_type == "VECTOR":
        return lambda v: (v * s) @ r.T
    if vector_type == "TEXTURE":
        if np.any(s == 0):
            raise ValueError("a TEXTURE mapping with a zero scale has no inverse")
        return lambda v: ((v - t) @ r) / s

    if vector_type == "NORMAL":
        if np.any(s == 0):
            raise ValueError("a NORMAL mapping with a zero scale divides by zero")

        def normal(v):
            w = (v / s) @ r.T
            return w / np.maximum(np.linalg.norm(w, axis=-1, keepdims=True), 1e-300)
        return normal
    raise ValueError(f"unknown mapping type {vector_type!r}")


def box_downsample(image: np.ndarray, factor: int) -> np.ndarray:
    """Mean over factor x factor blocks (the image size must be a multiple; it is cropped if not).
    Keeps the integral of the radiance: small bright sources keep their energy."""
    factor = int(factor)
    if factor <= 1:
        return np.asarray(image, dtype=np.float32)
    height, width = image.shape[0] // factor, image.shape[1] // factor
    cropped = np.asarray(image, dtype=np.float64)[: height * factor, : width * factor]
    blocks = cropped.reshape(height, factor, width, factor, -1)
    return blocks.mean(axis=(1, 3)).astype(np.float32)


def map_size_for(width: int, height: int, max_width: int) -> int:
    """Integer downsampling factor that brings ``width`` to at most ``max_width``."""
    return max(1, math.ceil(width / max(1, max_width)))


def resample(image: np.ndarray, transform=None, interpolation: str = "Linear", max_width: int = 2048,
             supersample: int = 2) -> np.ndarray:
    """The core's environment array for ``image`` (an equirectangular (H, W, C>=3) top-down
    image) seen through ``transform`` (a Mapping node, see :func:`mapping_transform`; None for
    none): pixel d of the result holds the image's radiance at transform(d).

    Images wider than ``max_width`` are box-filtered down first.  Without a transform the image
    is returned as it is (already in the core's convention); with one, each output pixel averages
    ``supersample``^2 lookups over its footprint.
    """
    image = np.asarray(image, dtype=np.float32)[..., :3]
    if image.ndim != 3 or image.shape[2] != 3:
        raise ValueError(f"image must have shape (H, W, 3 or 4), got {np.shape(image)}")
    factor = map_size_for(image.shape[1], image.shape[0], max_width)
    image = box_downsample(image, factor)
    if transform is None:
        return np.ascontiguousarray(image)
    height, width = image.shape[:2]
    n = max(1, int(supersample))
    total = np.zeros((height, width, 3), np.float64)
    for a in range(n):
        for b in range(n):
            polar = math.pi * (np.arange(height) + (b + 0.5) / n) / height
            azimuth = 2.0 * math.pi * (0.5 - (np.arange(width) + (a + 0.5) / n) / width)
            sin_polar = np.sin(polar)[:, None]
            d = np.stack(np.broadcast_arrays(sin_polar * np.cos(azimuth)[None, :],
                                             sin_polar * np.sin(azimuth)[None, :], np.cos(polar)[:, None]), axis=-1)
            total += lookup(image, transform(d), interpolation)
    return (total / (n * n)).astype(np.float32)
