"""Blender images and mesh attributes: writing a bake's records into them (``addon/results.py``
makes the records), and reading images back.

- :func:`write_images`: new float images (``<object>_<output>[_<group>]``, reused on a re-bake),
  the existing images of Active Image Nodes (only the baked texels change; an 8-bit image gets its
  colour space's encoding, values clipped), and UDIM tile sets (:func:`write_tiles`, through
  OpenEXR files, as Blender loads them);
- :func:`write_attributes`: colour attributes (FLOAT_COLOR outputs) and vector attributes;
- :func:`new_image`, :func:`new_tiled_image`, :func:`active_image`, :func:`tile_pixels`: the
  parts the viewport preview (``preview.py``) and the texture sets (``texture_sets.py``) use too.
"""
from __future__ import annotations

import os

import bpy
import numpy as np

from .. import exr
from ..outputs import LINEAR, REGISTRY
from ..previews import srgb_encode
from .errors import BakeError

#: Colour spaces whose values a float image holds as they are (linear, or data).
LINEAR_SPACES = ("Linear Rec.709", "Linear", "Non-Color", "Linear CIE-XYZ E", "Linear Rec.2020", "ACEScg")


def active_image(material):
    """The image of the material's active Image Texture node, or None."""
    if material is None or material.node_tree is None:
        return None
    node = material.node_tree.nodes.active
    if node is not None and node.type == "TEX_IMAGE" and node.image is not None:
        return node.image
    return None


def tile_pixels(image) -> dict:
    """{tile number: (H, W, 4) float32 bottom-up pixels} of a UDIM image, through its tiles saved
    as OpenEXR files into a temporary folder (``Image.pixels`` reaches only the first tile)."""
    import shutil
    import tempfile

    folder = tempfile.mkdtemp(prefix="silhouette-bake-tiles-")
    file_format = image.file_format
    try:
        image.file_format = "OPEN_EXR"
        image.save(filepath=os.path.join(folder, "tile.<UDIM>.exr"))
        return {tile.number: np.asarray(exr.read_exr(os.path.join(folder, f"tile.{tile.number}.exr"))[0], np.float32)
                for tile in image.tiles}
    finally:
        image.file_format = file_format
        shutil.rmtree(folder, ignore_errors=True)


def new_image(name: str, width: int, height: int, colour_space: str):
    """The image ``name`` to bake into: reused when it is a float image of this size (a re-bake,
    also after it was saved to a file) or a generated one (resized), else a new float image."""
    image = bpy.data.images.get(name)
    reusable = image is not None and image.source in ("FILE", "GENERATED") and image.type in ("IMAGE", "UV_TEST")
    if reusable and image.source == "GENERATED":
        if tuple(image.size) != (width, height) or not image.is_float:
            image.generated_width, image.generated_height = width, height
            image.use_generated_float = True
    elif not (reusable and image.is_float and tuple(image.size) == (width, height)):
        image = bpy.data.images.new(name, width, height, alpha=True, float_buffer=True, is_data=colour_space != LINEAR)
    image.colorspace_settings.name = colour_space
    return image


def write_images(records, warnings: list) -> list[str]:
    """Write the ImageRecords into Blender images; the names written (problems go to ``warnings``)."""
    written = []
    # Several objects may bake into one existing image: start from its pixels once.
    buffers: dict[str, np.ndarray] = {}
    tiled: dict[str, tuple] = {}
    for record in records:
        name, existing, rgba, tile = record.name, record.existing, record.rgba, record.tile
        colour_space = REGISTRY[record.output].colour_space
        if tile is not None:  # UDIM tiles go in together, per image (see write_tiles)
            entry = tiled.setdefault(name, (existing, colour_space, {}))
            tiles = entry[2]
            if tile in tiles:  # another object into the same tile: its baked texels on top
                filled = rgba[..., 3] > 0
                tiles[tile][filled] = rgba[filled]
            else:
                tiles[tile] = rgba.copy()
            continue
        height, width = rgba.shape[:2]
        if existing:
            image = bpy.data.images.get(name)
            if image is None:
                warnings.append(f"image '{name}' was removed during the bake; not written")
                continue
            if name not in buffers:
                current = np.empty(width * height * 4, np.float32)
                image.pixels.foreach_get(current)
                buffers[name] = current.reshape(height, width, 4)
            filled = rgba[..., 3] > 0
            out = rgba
            if not image.is_float:
                space = image.colorspace_settings.name
                if space == "sRGB":
                    out = rgba.copy()
                    out[..., :3] = srgb_encode(rgba[..., :3])
                if np.any((rgba[filled, :3] < 0) | (rgba[filled, :3] > 1)):
                    warnings.append(f"image '{name}' is 8-bit: values outside [0, 1] were clipped; use a float image")
            buffers[name][filled] = out[filled]
            continue
        image = new_image(name, width, height, colour_space)
        image.pixels.foreach_set(rgba.ravel())
        image.update()
        written.append(image.name)
    for name, pixels in buffers.items():
        image = bpy.data.images[name]
        image.pixels.foreach_set(pixels.ravel())
        image.update()
        written.append(name)
    for name, (existing, colour_space, tiles) in tiled.items():
        if existing:
            image = bpy.data.images.get(name)
            if image is None:
                warnings.append(f"image '{name}' was removed during the bake; not written")
                continue
            write_tiles(image, tiles, colour_space, merge=True, warnings=warnings)
        else:
            image = new_tiled_image(name, {t: (px.shape[1], px.shape[0]) for t, px in tiles.items()}, colour_space)
            write_tiles(image, tiles, colour_space, merge=False, warnings=warnings)
        written.append(image.name)
    return written


def new_tiled_image(name: str, sizes: dict, colour_space: str):
    """A float UDIM image ``name`` with exactly the tiles ``sizes`` ({number: (width, height)}):
    reused when it already is one (a re-bake), else new."""
    image = bpy.data.images.get(name)
    reusable = (image is not None and image.source == "TILED" and image.is_float
                and {t.number: tuple(t.size) for t in image.tiles} == sizes)
    if not reusable:
        first = min(sizes)
        image = bpy.data.images.new(name, *sizes[first], alpha=True, float_buffer=True, is_data=colour_space != LINEAR,
                                    tiled=True)
        image.tiles[0].number = first
        for number in sorted(sizes):
            if number != first:
                image.tiles.new(tile_number=number)
        image.filepath_raw = f"//{image.name}.<UDIM>.exr"  # where Unpack writes the tiles
    image.colorspace_settings.name = colour_space
    return image


def write_tiles(image, tiles: dict, colour_space: str, merge: bool, warnings: list) -> None:
    """Put RGBA pixels (bottom-up, per tile number) into the tiles of a float UDIM image.

    ``Image.pixels`` reaches only a tiled image's first tile, so the tiles go in through files, as
    Blender loads UDIM sets: every tile is written as an OpenEXR file into a temporary folder, the
    image loads them (``reload``) and packs them into the .blend, and its file path is set back.
    With ``merge`` the image's own tiles are saved there first and only the baked texels (alpha >
    0) change, as in a non-tiled existing image."""
    import tempfile

    space = image.colorspace_settings.name
    if not (image.colorspace_settings.is_data or space in LINEAR_SPACES):
        wanted = colour_space
        warnings.append(f"image '{image.name}' had colour space '{space}'; its tiles now hold linear values, so "
                        f"it is set to '{wanted}'")
        image.colorspace_settings.name = wanted
    folder = tempfile.mkdtemp(prefix="silhouette-bake-udim-")
    original_path, original_format = image.filepath_raw, image.file_format
    try:
        pattern = os.path.join(folder, "tile.<UDIM>.exr")
        current = {}
        if merge:
            image.file_format = "OPEN_EXR"
            image.save(filepath=os.path.join(folder, "current.<UDIM>.exr"))
            for tile in image.tiles:
                path = os.path.join(folder, f"current.{tile.number}.exr")
                if os.path.exists(path):
                    pixels, _ = exr.read_exr(path)  # bottom-up, as Image.pixels
                    current[tile.number] = np.asarray(pixels, np.float32)
        numbers = sorted(set(current) | set(tiles))
        for number in numbers:
            rgba = tiles.get(number)
            out = current.get(number)
            if out is None:
                out = rgba
            elif rgba is not None:
                if out.shape[:2] != rgba.shape[:2] or out.shape[2] < 4:
                    raise BakeError(f"tile {number} of image '{image.name}' changed size during the bake")
                out = out[..., :4].copy()
                filled = rgba[..., 3] > 0
                out[filled] = rgba[filled]
            exr.write_exr(os.path.join(folder, f"tile.{number}.exr"), out, ("R", "G", "B", "A"))
        image.filepath_raw = pattern
        image.reload()
        image.pack()
    except (OSError, RuntimeError) as error:
        raise BakeError(f"could not write the UDIM tiles of image '{image.name}': {error}") from None
    finally:
        image.filepath_raw = original_path
        image.file_format = original_format
        import shutil

        shutil.rmtree(folder, ignore_errors=True)


def write_attributes(records, warnings: list) -> list[str]:
    """Write the AttributeRecords into the meshes; "object: attribute" of each written."""
    written = []
    for record in records:
        object_name, name, domain, data = record.object_name, record.name, record.domain, record.data
        attribute_type = REGISTRY[record.output].attribute_type
        obj = bpy.data.objects.get(object_name)
        if obj is None or obj.type != "MESH":
            warnings.append(f"object '{object_name}' was removed during the bake; '{name}' not written")
            continue
        mesh = obj.data
        expected = len(mesh.vertices) if domain == "POINT" else len(mesh.loops)
        if len(data) != expected:
            warnings.append(f"'{object_name}' changed during the bake; '{name}' not written")
            continue
        attribute = mesh.attributes.get(name)
        if attribute is not None and (attribute.domain != domain or attribute.data_type != attribute_type):
            mesh.attributes.remove(attribute)
            attribute = None
        if attribute is None:
            attribute = mesh.attributes.new(name, attribute_type, domain)
        if attribute_type == "FLOAT_COLOR":
            rgba = np.ones((len(data), 4), np.float32)
            rgba[:, :3] = data if data.shape[1] == 3 else data[:, :1]
            attribute.data.foreach_set("color", rgba.ravel())
            if mesh.color_attributes.active_color is None:
                mesh.color_attributes.active_color = mesh.color_attributes[name]
        else:
            attribute.data.foreach_set("vector", np.asarray(data, np.float32).ravel())
        mesh.update()
        written.append(f"{object_name}: {name}")
    return written
