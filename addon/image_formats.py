"""The file formats a bake writes, and what each holds (numpy and OpenImageIO, no ``bpy``).

| format | pixels | colour data (irradiance) | other data (AO, bent normals, packed channels) |
| --- | --- | --- | --- |
| ``EXR32`` | 32-bit float, ZIP | linear Rec.709, as baked | as baked (bent normals signed, or 0.5 + 0.5 encoded) |
| ``EXR16`` | 16-bit half float, ZIP | linear Rec.709 | as baked |
| ``PNG8`` | 8-bit | sRGB-encoded (tagged sRGB), clipped | linear (tagged linear), clipped; bent normals 0.5 + 0.5 |
| ``PNG16`` | 16-bit | linear (tagged linear), clipped | linear, clipped; bent normals 0.5 + 0.5 |
| ``TIFF16`` | 16-bit, ZIP | linear (tagged linear), clipped | linear, clipped; bent normals 0.5 + 0.5 |

OpenEXR files hold every channel of an output (named as in ``addon/outputs.py``) and ``A`` (1
where a texel holds a value).  The integer formats hold the values only: one channel (grey) for a
single value such as AO, RGB for three (no alpha: the margin fills around the islands); outputs
of more than three values, or signed and unbounded ones (vector irradiance, SH), need a float
format (:func:`check`).  Only colour data is sRGB-encoded, and only in 8 bits (what engines and
texture sets expect of an albedo-like map); AO, normals and packed channels (an ORM texture) are
linear data in every format, as Unreal's and Unity's AO and mask maps are read (sRGB off).

:func:`write` is the one function that writes a bake's file; ``addon/output_files.py`` names and
stages the files, so what writes them stays behind this boundary (image assembly may change).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .exr import openimageio


@dataclass(frozen=True)
class FileFormat:
    """One file format a bake writes."""

    key: str           # the setting's value (EXR32, ...)
    cli_name: str      # --format's name (exr32, ...)
    label: str
    suffix: str        # the file name's ending
    pixel_type: str    # OpenImageIO's type: float, half, uint8, uint16
    description: str

    @property
    def is_float(self) -> bool:
        return self.pixel_type in ("float", "half")

    @property
    def bits(self) -> int:
        return {"float": 32, "half": 16, "uint8": 8, "uint16": 16}[self.pixel_type]


FORMATS = {f.key: f for f in (
    FileFormat("EXR32", "exr32", "OpenEXR 32-bit", ".exr", "float", "32-bit float OpenEXR: every value as baked"),
    FileFormat("EXR16", "exr16", "OpenEXR 16-bit", ".exr", "half",
               "16-bit half-float OpenEXR (about 3 decimal digits)"),
    FileFormat("PNG8", "png8", "PNG 8-bit", ".png", "uint8",
               "8-bit PNG: colour data sRGB-encoded, other data linear, clipped to [0, 1]"),
    FileFormat("PNG16", "png16", "PNG 16-bit", ".png", "uint16", "16-bit PNG, linear, clipped to [0, 1]"),
    FileFormat("TIFF16", "tiff16", "TIFF 16-bit", ".tif", "uint16", "16-bit TIFF (ZIP), linear, clipped to [0, 1]"),
)}
DEFAULT = "EXR32"


def file_format(key: str) -> FileFormat:
    try:
        return FORMATS[key]
    except KeyError:
        raise ValueError(f"unknown file format {key!r}; choose from {', '.join(FORMATS)}") from None


def check(key: str, output) -> str | None:
    """What is wrong with writing ``output`` (a registry entry) in format ``key``, or None."""
    fmt = file_format(key)
    if fmt.is_float:
        return None
    if output.channel_count() > 3:
        return (f"{output.label} has {output.channel_count()} values per texel, more than a {fmt.label} file holds: "
                "write it as exr32 or exr16")
    low, high = output.value_range
    if not np.isfinite(high) and low < 0:
        return f"{output.label} is signed and unbounded: write it as exr32 or exr16"
    return None


def colour_space(key: str, colour_data: bool) -> str:
    """The colour space of a file of format ``key`` holding colour data (or other data), in words."""
    fmt = file_format(key)
    if colour_data and fmt.bits == 8:
        return "sRGB"
    return "Linear Rec.709" if colour_data else "Non-Color (linear data)"


@dataclass
class Encoded:
    """Pixels ready for a file: (H, W, C) in Blender's bottom-up order (files store them
    top-down), their channel names, the OpenImageIO colour-space tag ("" for none) and how many
    values were clipped to [0, 1]."""

    pixels: np.ndarray
    channels: tuple[str, ...]
    tag: str
    clipped: int = 0


def encode(pixels: np.ndarray, channels, key: str, colour_data: bool, encoding=None,
           coverage_alpha: bool = True) -> Encoded:
    """A bake's (H, W, C + 1) bottom-up pixels (the last channel ``A``, coverage) as format
    ``key`` stores them: float formats every channel as it is; integer formats the C values
    (coverage dropped; with ``coverage_alpha`` False every channel is data and kept), through
    ``encoding`` (an ``outputs.Encoding``, for values not already in [0, 1]) and, for colour
    data in 8 bits, the sRGB curve; quantised to nearest."""
    from .previews import srgb_encode

    fmt = file_format(key)
    pixels = np.asarray(pixels, dtype=np.float32)
    channels = tuple(channels)
    if fmt.is_float:
        return Encoded(pixels, channels, "")
    drop = coverage_alpha and channels[-1] == "A"
    values = pixels[..., :-1] if drop else pixels
    names = channels[:-1] if drop else channels
    names = _file_channel_names(names)
    if encoding is not None:
        values = encoding.encode(values)
    clipped = int(np.count_nonzero((values < 0.0) | (values > 1.0)))
    values = np.clip(values, 0.0, 1.0)
    if colour_data and fmt.bits == 8:
        values, tag = srgb_encode(values), "sRGB"
    else:  # linear (PNG: a gamma of 1.0; readers would take an untagged PNG for sRGB)
        tag = "lin_rec709"
    top = float(2 ** fmt.bits - 1)
    kind = np.uint8 if fmt.bits == 8 else np.uint16
    return Encoded(np.round(values * top).astype(kind), names, tag, clipped)


def _file_channel_names(names) -> tuple[str, ...]:
    """What an integer file calls its channels: Y for grey, R G B (A) for colour, as readers do."""
    return {1: ("Y",), 2: ("Y", "A"), 3: ("R", "G", "B"), 4: ("R", "G", "B", "A")}.get(len(names), tuple(names))


def write(path, encoded: Encoded, key: str, attributes: dict | None = None) -> None:
    """Write ``encoded`` (:func:`encode`) to ``path`` in format ``key``, with string header
    attributes where the format keeps them.  Raises RuntimeError naming what OpenImageIO said."""
    from . import exr

    fmt = file_format(key)
    if fmt.suffix == ".exr":  # one OpenEXR writer for every file and UDIM tile
        exr.write_exr(path, encoded.pixels, encoded.channels, attributes, fmt.pixel_type)
        return
    oiio = openimageio()
    pixels = np.ascontiguousarray(encoded.pixels[::-1])
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    height, width, count = pixels.shape
    if count != len(encoded.channels):
        raise ValueError(f"pixels {pixels.shape} do not match {len(encoded.channels)} channel names")
    spec = oiio.ImageSpec(int(width), int(height), int(count), fmt.pixel_type)
    spec.channelnames = tuple(encoded.channels)
    if "A" in encoded.channels:
        spec.alpha_channel = list(encoded.channels).index("A")
    if fmt.suffix == ".tif":
        spec.attribute("compression", "zip")
    if encoded.tag:
        spec.attribute("oiio:ColorSpace", encoded.tag)
    for name, value in (attributes or {}).items():
        spec.attribute(str(name), str(value))
    exr.write_image(path, spec, pixels)


def read(path) -> tuple[np.ndarray, tuple[str, ...], dict]:
    """(H, W, C) float32 pixels of any format in Blender's bottom-up order, scaled to [0, 1] for
    integer formats as stored (no curve undone), their channel names, and the header's
    attributes (``oiio:ColorSpace``, ``oiio:BitsPerSample``, ...)."""
    oiio = openimageio()
    reader = oiio.ImageInput.open(str(path))
    if reader is None:
        raise RuntimeError(f"cannot read {path}: {oiio.geterror()}")
    try:
        spec = reader.spec()
        names = tuple(spec.channelnames)
        pixels = reader.read_image("float")
        attributes = {p.name: p.value for p in spec.extra_attribs}
        attributes["format"] = str(spec.format)
    finally:
        reader.close()
    pixels = np.asarray(pixels, dtype=np.float32)
    if pixels.ndim == 2:
        pixels = pixels[..., None]
    return np.ascontiguousarray(pixels[::-1]), names, attributes
