"""Texture sets: which texels of a target go to which image (new images, UDIM tiles, the images of
Active Image Nodes), read from the target's UV map and materials."""
from __future__ import annotations

import numpy as np

from ..results import TextureSet
from ..texels import udim_tiles as uv_udim_tiles
from . import export
from .errors import BakeError
from .images import active_image


def udim_tiles(obj, mesh, settings, triangles=None):
    """({UDIM tile: loop triangles reaching into it}, triangles outside every tile) of the bake's UV map."""
    uv = export.uv_layer_name(mesh, settings.uv_map)
    if uv is None:
        return {}, 0
    return uv_udim_tiles(export.triangle_uvs(mesh, uv), triangles)


def texture_sets(obj, mesh, settings) -> list[TextureSet]:
    """The texture sets of target ``obj`` (its evaluated ``mesh``); BakeError saying what is missing."""
    if settings.image_source == "NEW":
        if not settings.use_udim:
            return [TextureSet(obj.name, None, settings.width, settings.height)]
        tiles, _ = udim_tiles(obj, mesh, settings)
        if not tiles:
            raise BakeError(f"'{obj.name}': no UV triangle lies in a UDIM tile (UVs from 0 to 10 in u, >= 0 in v)")
        return [TextureSet(obj.name, None, settings.width, settings.height, triangles, tile=tile)
                for tile, triangles in tiles.items()]
    materials = [slot.material for slot in obj.material_slots]
    if not materials:
        raise BakeError(f"'{obj.name}' has no material: with 'Active Image Node' each material needs an active "
                        "Image Texture node; add one or bake into new images")
    per_triangle = export.triangle_materials(mesh)
    per_triangle = np.clip(per_triangle, 0, len(materials) - 1)
    found: dict[str, tuple] = {}
    for slot in np.unique(per_triangle):
        material = materials[int(slot)]
        image = active_image(material)
        if image is None:
            what = f"material '{material.name}'" if material is not None else f"material slot {int(slot) + 1} (empty)"
            raise BakeError(f"{what} of '{obj.name}' has no active Image Texture node with an image: select one "
                            "in the Shader Editor, or bake into new images")
        if image.source == "TILED":
            check_tiled_image(image)
        elif image.size[0] == 0 or image.size[1] == 0:
            raise BakeError(f"image '{image.name}' has no pixels (missing file?)")
        found.setdefault(image.name, (image, []))[1].append(np.flatnonzero(per_triangle == slot))
    sets = []
    for name, (image, parts) in found.items():
        triangles = np.concatenate(parts)
        if image.source != "TILED":
            sets.append(TextureSet(name, name, image.size[0], image.size[1], triangles))
            continue
        # Every tile of the image, each with the triangles that reach into it (Cycles' UDIM bake).
        reach, _ = udim_tiles(obj, mesh, settings, triangles)
        for tile in image.tiles:
            if tile.number in reach:
                sets.append(TextureSet(name, name, tile.size[0], tile.size[1], reach[tile.number], tile=tile.number))
    return sets


def check_tiled_image(image) -> None:
    """A UDIM tile set must be float and every tile must have pixels (BakeError)."""
    if not image.is_float:
        raise BakeError(f"image '{image.name}' is an 8-bit UDIM tile set: baking into UDIM tiles needs a 32-bit float "
                        "tiled image (Image > New, 32-bit Float, Tiled), or bake into new UDIM images")
    for tile in image.tiles:
        if tile.size[0] == 0 or tile.size[1] == 0:
            raise BakeError(f"tile {tile.number} of image '{image.name}' has no pixels: fill it (Image > Fill Tile) "
                            "or remove it")
