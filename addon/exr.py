"""OpenEXR files with named channels, written with OpenImageIO (no ``bpy``).

The files of a bake are named and staged by ``addon/output_files.py`` (they appear together or
not at all); channel names are listed in :mod:`addon.outputs`.
"""
from __future__ import annotations


import numpy as np


def openimageio():
    """The OpenImageIO module, or RuntimeError saying how to get it."""
    try:
        import OpenImageIO
    except ImportError:
        raise RuntimeError("OpenEXR output needs the OpenImageIO Python module, which this Python does not "
                           "have (Blender's own Python bundles it from 4.0 on; else 'pip install OpenImageIO')"
                           ) from None
    return OpenImageIO


def available() -> bool:
    try:
        openimageio()
    except RuntimeError:
        return False
    return True


#: Rows written per call: the file's rows come from the bottom-up buffer band by band, so writing
#: an 8k image needs no flipped copy of it (a few MB instead of a GB).
BAND_ROWS = 256


def write_exr(path, pixels: np.ndarray, channels, attributes: dict | None = None, pixel_type: str = "float") -> None:
    """Write (H, W, C) float ``pixels`` in Blender's bottom-up row order (row 0 at the bottom,
    as ``Image.pixels``) to ``path`` as a ZIP-compressed OpenEXR file of 32-bit float
    (``pixel_type`` "float") or 16-bit half (``"half"``) channels named ``channels``.  The file
    is stored top-down, as every image file is."""
    oiio = openimageio()
    pixels = np.asarray(pixels)
    if pixels.ndim != 3 or pixels.shape[2] != len(channels):
        raise ValueError(f"pixels {pixels.shape} do not match {len(channels)} channel names")
    height, width, count = pixels.shape
    spec = oiio.ImageSpec(width, height, count, pixel_type)
    spec.channelnames = tuple(channels)
    if "A" in channels:
        spec.alpha_channel = list(channels).index("A")
    spec.attribute("compression", "zip")
    for key, value in (attributes or {}).items():
        spec.attribute(str(key), str(value))
    write_image(path, spec, pixels, bottom_up=True, dtype=np.float16 if pixel_type == "half" else np.float32)


def write_image(path, spec, pixels: np.ndarray, bottom_up: bool = False, dtype=None) -> None:
    """Write ``pixels`` (top-down, as files store them; ``bottom_up``: in Blender's row order) with
    OpenImageIO's ``spec`` to ``path`` (the format from its name), BAND_ROWS rows at a time, each
    band converted to ``dtype`` (None: as it is); RuntimeError with what OpenImageIO said."""
    oiio = openimageio()
    out = oiio.ImageOutput.create(str(path))
    if out is None:
        raise RuntimeError(f"OpenImageIO cannot write {path}: {oiio.geterror()}")
    try:
        if not out.open(str(path), spec):
            raise RuntimeError(f"cannot open {path} for writing: {out.geterror()}")
        height = pixels.shape[0]
        for top in range(0, height, BAND_ROWS):
            bottom = min(height, top + BAND_ROWS)
            # Bottom-up: file rows [top, bottom) are the buffer's rows [height - bottom, height - top), reversed.
            band = pixels[height - bottom:height - top][::-1] if bottom_up else pixels[top:bottom]
            band = np.ascontiguousarray(band, dtype=dtype if dtype is not None else band.dtype)
            if not out.write_scanlines(top, bottom, 0, band):
                raise RuntimeError(f"cannot write {path}: {out.geterror()}")
    finally:
        out.close()


def read_exr(path) -> tuple[np.ndarray, tuple[str, ...]]:
    """(H, W, C) float32 pixels in Blender's bottom-up order and the channel names of a file."""
    oiio = openimageio()
    reader = oiio.ImageInput.open(str(path))
    if reader is None:
        raise RuntimeError(f"cannot read {path}: {oiio.geterror()}")
    try:
        names = tuple(reader.spec().channelnames)
        pixels = reader.read_image("float")
    finally:
        reader.close()
    return np.ascontiguousarray(np.asarray(pixels)[::-1]), names


def read_metadata(path) -> dict[str, str]:
    """The string attributes of a file's header (e.g. ``SilhouetteBake/object``), pixels unread."""
    oiio = openimageio()
    reader = oiio.ImageInput.open(str(path))
    if reader is None:
        raise RuntimeError(f"cannot read {path}: {oiio.geterror()}")
    try:
        return {p.name: p.value for p in reader.spec().extra_attribs if isinstance(p.value, str)}
    finally:
        reader.close()
