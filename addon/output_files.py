"""The files a bake writes: one naming scheme, one sanitiser, one collision check, OpenEXR files
and their PNG previews written into one :class:`~addon.staging.Staging` (pure Python, numpy and
OpenImageIO; no ``bpy``).  The panel's *Write OpenEXR* and the command line write the same files.

Names: ``<object>.<output>.exr``; a UDIM tile adds ``.<tile>`` (``<object>.<output>.1001.exr``),
and where one object bakes one output into several images (Active Image Node, materials with
different images) each file adds ``.<image>`` before it.  ``<object>`` and ``<image>`` keep
letters, digits and ``._-+``; anything else becomes ``_``, and a name Windows keeps for a device
(``CON``, ``NUL``, ``COM1``...) gains a leading ``_`` (:func:`file_stem`), so two objects
whose names differ only there would write the same files: :func:`name_collision` refuses them.

A file holds every value of one output as 32-bit float channels named as in
``addon/outputs.py``, plus ``A`` (1 on texels that hold a value), and the header attributes
``SilhouetteBake/output``, ``/object``, ``/image``, ``/resolution`` (the core's K) and, for a tile,
``/tile``.  Its preview (``<object>.<output>.png``, on request) is an 8-bit PNG of the same
pixels (``addon/previews.py``).

Every file of a bake is staged first (:func:`stage`) and appears together with the others when
the staging commits, or not at all (:func:`write` commits a staging of its own; the command line
commits its own with report.json and the other outputs of the run).  Only the standard library
is imported at module level (the command line names files before it has numpy).
"""
from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from . import staging


#: Names Windows keeps for devices, whatever follows a dot ("CON.ao.exr" is the console).
WINDOWS_DEVICE_NAMES = frozenset({"CON", "PRN", "AUX", "NUL", *(f"COM{i}" for i in range(10)),
                                  *(f"LPT{i}" for i in range(10))})


def file_stem(name: str) -> str:
    """The ``<object>`` (or ``<image>``) part of file names: letters, digits and ``._-+`` kept, others
    ``_``, and a ``_`` before a name that Windows keeps for a device (the same names on every platform)."""
    stem = "".join(c if c.isalnum() or c in "._-+" else "_" for c in name)
    return "_" + stem if stem.split(".")[0].upper() in WINDOWS_DEVICE_NAMES else stem


def file_name(object_name: str, output: str, image: str = "", tile: int | None = None, suffix: str = ".exr") -> str:
    """``<object>.<output>[.<image>][.<tile>]<suffix>`` (see the module docstring)."""
    stem = f"{file_stem(object_name)}.{output}"
    if image:
        stem += f".{file_stem(image)}"
    if tile is not None:
        stem += f".{tile}"
    return stem + suffix


def name_collision(object_names) -> str | None:
    """What is wrong when two of these objects would write the same files ("A B" and "A_B"), else None."""
    stems: dict[str, str] = {}
    for name in object_names:
        stem = file_stem(name)
        if stem in stems and stems[stem] != name:
            return (f"objects '{stems[stem]}' and '{name}' would write the same files '{stem}.<output>.exr'; "
                    "rename one of them or bake them separately")
        stems.setdefault(stem, name)
    return None


@dataclass
class OutputFile:
    """One OpenEXR file of a bake, as staged or written (and its PNG preview, if any)."""

    object_name: str
    output: str
    file: str                   # its name
    path: Path                  # where it is now (the staging folder, or its folder once committed)
    channels: tuple[str, ...]
    image: str
    tile: int | None
    width: int
    height: int
    preview: str | None = None  # the PNG preview's name

    def entry(self) -> dict:
        """Its entry in report.json (``addon/batch.py`` documents the format)."""
        from .outputs import REGISTRY

        return {"output": self.output, "label": REGISTRY[self.output].label, "file": self.file,
                "channels": list(self.channels), "image": self.image, "tile": self.tile, "width": self.width,
                "height": self.height, "preview": self.preview}


def names(records) -> list[str]:
    """The file name of each FileRecord (``addon/results.py``), in order."""
    images: dict[tuple[str, str], set] = {}
    for record in records:
        images.setdefault((record.object_name, record.output), set()).add(record.image)
    return [file_name(r.object_name, r.output, r.image if len(images[(r.object_name, r.output)]) > 1 else "",
                      r.tile) for r in records]


def stage(records, into: staging.Staging, with_previews: bool = False) -> list[OutputFile]:
    """Write every record's OpenEXR file (and, ``with_previews``, its PNG preview) into the
    staging folder ``into`` under its final name.  Raises OSError or RuntimeError (OpenImageIO)."""
    from . import exr, previews
    from .texels import to_top_down

    written = []
    for record, name in zip(records, names(records), strict=True):
        attributes = {"SilhouetteBake/output": record.output, "SilhouetteBake/object": record.object_name,
                      "SilhouetteBake/resolution": record.resolution, "SilhouetteBake/image": record.image}
        if record.tile is not None:
            attributes["SilhouetteBake/tile"] = record.tile
        exr.write_exr(into.path(name), record.pixels, record.channels, attributes)
        height, width = record.pixels.shape[:2]
        out = OutputFile(record.object_name, record.output, name, into.path(name), tuple(record.channels),
                         record.image, record.tile, int(width), int(height))
        if with_previews:
            out.preview = name[:-len(".exr")] + ".png"
            rgb = to_top_down(previews.preview_rgb(record.output, record.pixels, record.channels))
            previews.write_png(into.path(out.preview), rgb, srgb=previews.is_srgb(record.output))
        written.append(out)
    return written


def write(records, directory, with_previews: bool = False) -> tuple[list[OutputFile], list[str]]:
    """Write the files into ``directory`` (created if missing) all together or not at all: staged
    in a staging folder of their own, then renamed into place.  Returns (the files, now in
    ``directory``; notes on what killed bakes had left there and was cleaned up).  Raises OSError
    or RuntimeError; then nothing was written."""
    directory = Path(directory)
    notes = staging.recover(directory)
    with staging.Staging(directory) as staged:
        written = stage(records, staged, with_previews)
        moves = [(staged.path(f.file), directory / f.file) for f in written]
        moves += [(staged.path(f.preview), directory / f.preview) for f in written if f.preview]
        staged.commit(moves)
    for f in written:
        f.path = directory / f.file
    return written, notes
