"""What a bake needs in memory, and what is available (standard library only).

A bake streams its shade points tile by tile (``addon/tiles.py``), so what it holds at once is:

- the core's scenes: the occluders', and with selected to active the sources' (for the rays);
- the outputs' buffers (``addon/output_buffers.py``): per texel of every texture set, 4 bytes per
  OpenEXR channel of every output (its channels and A), and masks and the margin's temporaries;
  per corner of a vertex bake, 8 bytes per channel;
- one tile: at most ``tiles.TILE_POINTS`` shade points with their samples, the core's inputs,
  moments and results, and the rasteriser's temporaries;
- Blender's images, where the bake writes them (the panel; the command line with --save-blend or
  --previews): Blender keeps a float RGBA image at 16 bytes a texel, and one more image's pixels
  are made while it is written.

- the process itself (Python, bpy, numpy, the add-on).

The figures were measured, not guessed (``python3 build.py bench production``, docs/production.md:
the peak resident memory of the demo's bakes at 1024^2 to 8192^2 grows by 33 bytes a texel with
ao and irradiance, whose buffers are 24 of them; the core's scene per triangle from issue 22's
1M-triangle measurement); the refusal uses them, and says each part.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

#: The core's scene per triangle (mesh, dual BVH, ray BVH), measured on the 1M-triangle scene.
SCENE_BYTES_PER_TRIANGLE = 560
#: One tile's working set per shade point (samples, points, the core's copies and results).
TILE_BYTES_PER_POINT = 800
#: A texture set's masks per texel (covered, filled, the margin's padded ones) and the margin's and
#: the writers' temporaries: the measured 33 bytes a texel less the 24 of ao's and irradiance's buffers.
MASK_BYTES_PER_TEXEL = 9
#: The Adjacent Faces margin while it runs, per texel of the texture set: its walk's direction and
#: distance bytes, then a 4-byte slot per texel and its padded masks while each channel is finished
#: (the margin band's own arrays are small beside them).  The 8192^2 demo (ao, irradiance) peaks at
#: 3.08 GiB with it, which the estimate (3.3 GiB with this term) covers.
ADJACENT_FACES_BYTES_PER_TEXEL = 10
#: The process before it bakes anything: Python, bpy and numpy (a 1024^2 demo bake peaks at 0.44 GB).
PROCESS_BYTES = 350 << 20
#: A Blender float RGBA image per texel.
IMAGE_BYTES_PER_TEXEL = 16


def available() -> int | None:
    """Bytes of memory available now (Linux: MemAvailable), or None where unknown."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


@dataclass
class Need:
    """A bake's memory, in bytes, by part."""

    scene: int = 0
    buffers: int = 0
    tile: int = 0
    images: int = 0
    process: int = PROCESS_BYTES

    @property
    def total(self) -> int:
        return self.scene + self.buffers + self.tile + self.images + self.process

    def describe(self) -> str:
        parts = [("the outputs' buffers", self.buffers), ("one tile of shade points", self.tile),
                 ("the core's scene", self.scene), ("Blender's images", self.images), ("the process", self.process)]
        return ", ".join(f"{name} {value / 2**30:.1f}" for name, value in parts if value)


def scene_bytes(triangles: int) -> int:
    return int(triangles) * SCENE_BYTES_PER_TRIANGLE


def tile_bytes(points: int, tile_points: int) -> int:
    return min(int(points), int(tile_points)) * TILE_BYTES_PER_POINT


def texel_buffer_bytes(texels: int, channels: list[int], adjacent_faces: bool = False) -> int:
    """A texture set's buffers: ``channels`` is each output's OpenEXR channel count (A not included);
    ``adjacent_faces``: with the Adjacent Faces margin's working set."""
    margin = ADJACENT_FACES_BYTES_PER_TEXEL if adjacent_faces else 0
    return int(texels) * (MASK_BYTES_PER_TEXEL + margin + sum(4 * (c + 1) for c in channels))


def corner_buffer_bytes(corners: int, vertices: int, channels: list[int]) -> int:
    """A vertex bake's buffers and the attributes made from them."""
    return int(corners) * (1 + sum(8 * c for c in channels)) + int(vertices) * sum(8 * c for c in channels)


def image_bytes(texels: int, images: int) -> int:
    """Blender's images of a texture set (``images`` of them), and one more being written."""
    return int(texels) * IMAGE_BYTES_PER_TEXEL * (images + 1) if images else 0
