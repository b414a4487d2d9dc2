"""From the core's results to what a bake writes (pure Python and numpy, no ``bpy``).

The bpy layer (``blender/bake.py``) describes each target as a :class:`TargetWork` (its shade
points' slice, its texture sets or mesh corners, its frames); this module turns the core's
outputs into typed records, which ``blender/images.py`` (images, attributes) and
``output_files.py`` (OpenEXR and PNG files) write:

1. :func:`tile_values`: one tile's core results (``addon/tiles.py``) in object or tangent space
   where asked for, as each output's registry entry turns them (``addon/outputs.py``), which
   :func:`add_tile` puts into the target's output buffers (``addon/output_buffers.py``);
2. :func:`assemble`: once every tile is in, per target and output, an :class:`ImageRecord` per
   image group (and UDIM tile), a :class:`FileRecord` per texture set (with ``write_exr``), or
   an :class:`AttributeRecord` per attribute group, read from the buffers;
3. :class:`BakeReport`: what a finished bake did, and :class:`BakedOutput`: what went where,
   for showing it (``blender/preview.py``).
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import channel_packing, margins, planning
from .channel_packing import PACKED
from .output_buffers import CornerBuffers, TexelBuffers, group_channels, rgba
from .outputs import DATA, REGISTRY
from .tangent_space import SurfaceFrames
from .texels import udim_tile_origin
from .vertex_samples import corners_to_vertices

# --------------------------------------------------------------------------- what is baked where


@dataclass
class TextureSet:
    """Texels of one target object that go to one image (or set of images)."""

    base: str                  # "<object>" (new images) or the existing image's name
    image_name: str | None     # ACTIVE_NODE: the image written into
    width: int
    height: int
    triangles: np.ndarray | None = None    # loop triangles baked into it (None = all)
    tile: int | None = None                # UDIM tile number (tiled images), else None
    owner: np.ndarray | None = None        # (H * W,) the polygon of each baked texel, -1 elsewhere (margins)
    shared: bool = False                   # a new image that other targets bake into too (atlas, shared UV map)
    buffers: TexelBuffers | None = None    # its outputs as the bake's tiles fill them
    samples: object = None                 # every sample (TexelSamples) in the bake's order: only
                                           # in the one-pass view (PreparedBake.parts)
    start: int = 0                         # ... and its shade points in the one-pass view's arrays
    stop: int = 0

    @property
    def uv_origin(self) -> tuple[int, int]:
        return (0, 0) if self.tile is None else udim_tile_origin(self.tile)


@dataclass
class TargetWork:
    """One target object of a bake: where its shade points are, and how results go back to it."""

    object_name: str
    kind: str                              # IMAGE or ATTRIBUTE
    matrix_world: np.ndarray
    start: int = 0                         # its shade points in the bake's order (known once made)
    stop: int = 0
    texture_sets: list = field(default_factory=list)
    loop_count: int = 0
    vertex_count: int = 0
    loop_vertex: np.ndarray | None = None
    sampled: int = 0                       # selected to active: texels (corners) that sent rays
    missed: int = 0                        # ... and those whose rays found no source
    uv_map: str = ""                       # IMAGE: the UV map baked through
    tangents: object = None                # TangentSpace, where an output is in tangent space
    topology: object = None                # margins.UVTopology of the UV map (adjacent-faces margins)
    corners: CornerBuffers | None = None   # ATTRIBUTE: its outputs per corner as the tiles fill them

    def surface_frames(self, part) -> SurfaceFrames:
        """Where one tile's shade points (``tiles.TilePoints``) lie on the target, for its object
        or tangent space."""
        if self.tangents is None:
            return SurfaceFrames(self.matrix_world)
        return SurfaceFrames(self.matrix_world, self.tangents, part.frame_triangle, part.frame_barycentric)

    def open_buffers(self, settings) -> None:
        """Empty output buffers for every output (before the first tile)."""
        channels = {key: REGISTRY[key].channel_count(settings) for key in settings.outputs}
        self.sampled = self.missed = 0
        if self.kind == "IMAGE":
            for texture_set in self.texture_sets:
                texture_set.buffers = TexelBuffers(texture_set.width, texture_set.height, channels, settings.margin)
                if settings.margin and settings.margin_type == "ADJACENT_FACES":
                    texture_set.owner = np.full(texture_set.width * texture_set.height, -1, np.int32)
        else:
            self.corners = CornerBuffers(self.loop_count, channels)

    @property
    def buffer_bytes(self) -> int:
        if self.kind == "IMAGE":
            return sum(t.buffers.nbytes for t in self.texture_sets if t.buffers is not None)
        return self.corners.nbytes if self.corners is not None else 0


# --------------------------------------------------------------------------- records


@dataclass
class ImageRecord:
    """One Blender image (or one UDIM tile of it) to write."""

    name: str                  # the image
    existing: bool             # an Active Image Node's image (its other texels are kept), else a new one
    source: Callable[[], np.ndarray]  # makes its pixels when they are written (one image at a time)
    output: str                # the registry's key (colour space, encoding), or channel_packing.PACKED
    tile: int | None = None    # UDIM tile number
    encoded: bool = False      # the values are already in [0, 1] as stored (a normal map's 0.5 + 0.5)
    filled: np.ndarray | None = None   # (H, W) bool texels written into an existing image (None: A > 0)
    shared: bool = False       # a new image that several targets' records write into (atlas, shared UV map)

    @property
    def colour_space(self) -> str:
        return DATA if self.output == PACKED else REGISTRY[self.output].colour_space

    @property
    def written(self) -> np.ndarray:
        """(H, W) bool: the texels that hold values."""
        return self.rgba[..., 3] > 0 if self.filled is None else self.filled

    @property
    def rgba(self) -> np.ndarray:
        """(H, W, 4) float32, bottom-up as Image.pixels; A = 1 where filled."""
        return self.source()


@dataclass
class AttributeRecord:
    """One mesh attribute to write."""

    object_name: str
    name: str
    output: str                # the registry's key, or channel_packing.PACKED (data: RGBA, written as it is)
    domain: str                # POINT or CORNER
    data: np.ndarray           # (V or L, group size)
    existing: bool = False     # packed into a colour attribute the mesh has (its type and domain are kept)

    @property
    def attribute_type(self) -> str:
        return "FLOAT_COLOR" if self.output == PACKED else REGISTRY[self.output].attribute_type


@dataclass
class FileRecord:
    """One OpenEXR file: one output of one texture set of one target (``output_files.py`` names
    and writes it)."""

    object_name: str
    output: str
    image: str                 # the image it stands for: the object's name (new images) or the existing image's
    tile: int | None
    pixels: np.ndarray         # (H, W, C + 1) float32, bottom-up; the last channel is A (coverage)
    channels: tuple[str, ...]  # C + 1 names, "A" last
    resolution: int            # the core's K, written into the header
    file_format: str = "EXR32"  # addon.image_formats.FORMATS
    colour_data: bool = False   # colour values (8-bit files sRGB-encode them)
    encoding: object = None     # outputs.Encoding that integer formats apply (None: values already in [0, 1])
    coverage_alpha: bool = True  # the last channel is coverage (integer formats leave it out), else data
    objects: tuple = ()          # the targets it holds (several for an atlas or shared UV map); () = object_name
    filled: np.ndarray | None = None   # (H, W) bool texels it holds values in (None: the last channel > 0)

    @property
    def holds(self) -> tuple:
        return self.objects or (self.object_name,)

    @property
    def written(self) -> np.ndarray:
        return self.pixels[..., -1] > 0 if self.filled is None else self.filled


@dataclass
class Records:
    """Everything one bake writes."""

    images: list[ImageRecord] = field(default_factory=list)
    attributes: list[AttributeRecord] = field(default_factory=list)
    files: list[FileRecord] = field(default_factory=list)


@dataclass
class BakedOutput:
    """One output of one target as written: its images ({group: [image names]}, new images or the
    Active Image Nodes' ones) and UV map, or its attributes ({group: name})."""

    object_name: str
    output: str
    target: str                     # IMAGE or ATTRIBUTE
    images: dict = field(default_factory=dict)
    attributes: dict = field(default_factory=dict)
    uv_map: str = ""
    image_source: str = "NEW"
    settings: object = None         # the bake's BakeSettings (an output's length may depend on them)


@dataclass
class BakeReport:
    """What a finished bake did."""

    plan: planning.Plan
    images: list[str] = field(default_factory=list)          # Blender image names written
    files: list[str] = field(default_factory=list)           # OpenEXR paths written
    attributes: list[str] = field(default_factory=list)      # "object: attribute" written
    shade_points: int = 0
    seconds: dict = field(default_factory=dict)              # per step, and "total"
    core_path: str = ""
    warnings: list[str] = field(default_factory=list)
    #: Selected to active: {target: (texels or corners whose ray found no source, all of them)}.
    misses: dict = field(default_factory=dict)
    #: What went where, for showing it (``addon/blender/preview.py``): a BakedOutput per target and output.
    baked: list = field(default_factory=list)
    #: The OpenEXR files (and their PNG previews) as ``output_files.OutputFile`` records.
    output_files: list = field(default_factory=list)

    def lines(self) -> list[str]:
        s = self.seconds
        out = [f"Baked {self.shade_points:,} shade points in {s.get('total', 0.0):.2f} s "
               f"(prepare {s.get('prepare', 0.0):.2f} s, core {s.get('compute', 0.0):.2f} s, "
               f"write {s.get('write', 0.0):.2f} s; {self.core_path})"]
        if self.images:
            out.append("Images: " + ", ".join(self.images))
        if self.files:
            out.append("Files: " + ", ".join(self.files))
        if self.attributes:
            out.append("Attributes: " + ", ".join(self.attributes))
        out.extend(f"Warning: {w}" for w in self.warnings)
        out.append("Plan was:")
        out.extend("  " + line for line in self.plan.lines())
        return out


# --------------------------------------------------------------------------- steps


def tile_values(results: dict, work: TargetWork, part, settings) -> dict[str, np.ndarray]:
    """One tile's core results as each output's (Q, C) float64 values in the order of its OpenEXR
    channels, in object or tangent space where asked for (bent normals, vector irradiance and SH
    directions), as each output's registry entry turns them, and encoded where the output's
    encoding asks (bent normals as a normal map)."""
    out = {}
    for key in settings.outputs:
        values = np.array(results[key], dtype=np.float64)
        space = settings.space(key)
        if space != "WORLD":
            values = REGISTRY[key].to_space(values, space, work.surface_frames(part))
        encoding = REGISTRY[key].encoding(settings)
        if encoding is not None:  # a normal map's 0.5 + 0.5 (and green), in images and files alike
            values = encoding.encode(values)
        out[key] = REGISTRY[key].exr_values(values, settings)
    return out


def add_tile(work: TargetWork, tile, part, values: dict[str, np.ndarray]) -> None:
    """Put one tile's values (:func:`tile_values`) into the target's buffers."""
    if work.kind == "IMAGE":
        texture_set = work.texture_sets[tile.texture_set]
        texture_set.buffers.add(part.samples, values)
        if part.owners is not None:
            pixels, polygons = part.owners
            texture_set.owner[pixels] = polygons
    else:
        work.corners.add(part.points.target, values)
    work.sampled += part.sampled
    work.missed += part.missed


def assemble(works, settings, bases: dict | None = None) -> Records:
    """The records of every target's outputs, from its filled buffers (their margins filled here).
    With a packing into an existing image or attribute, ``bases`` holds what it holds now:
    {image name: (H, W, 4) bottom-up pixels} or {object name: (V or L, 4)} (``blender/images.py``)."""
    records = Records()
    for work in works:
        if work.kind == "IMAGE":
            _assemble_images(work, settings, records, bases or {})
        else:
            _assemble_attributes(work, settings, records, bases or {})
    if settings.image_layout != "PER_OBJECT":
        records.files = _shared_files(records.files, settings.atlas_name)
    return records


def _shared_files(files: list, name: str) -> list:
    """The targets' files of one shared image as one file per output (``<atlas>.<output>.<ext>``):
    each target's texels (and margin) on the others'."""
    merged: dict = {}
    for record in files:
        key = (record.output, record.image, record.tile)
        if key not in merged:
            merged[key] = FileRecord(name, record.output, record.image, record.tile, record.pixels.copy(),
                                     record.channels, record.resolution, record.file_format, record.colour_data,
                                     record.encoding, record.coverage_alpha, (record.object_name,),
                                     record.written.copy())
            continue
        into = merged[key]
        mine = record.written
        into.pixels[mine] = record.pixels[mine]
        into.filled |= mine
        into.objects = into.objects + (record.object_name,)
    return list(merged.values())


def baked_outputs(works, settings) -> list[BakedOutput]:
    """What went where: a BakedOutput per target and output."""
    out = []
    for work in works:
        for key in settings.outputs:
            layout = REGISTRY[key]
            entry = BakedOutput(work.object_name, key, work.kind, uv_map=work.uv_map,
                                image_source=settings.image_source, settings=settings)
            for group in layout.groups(settings):
                if work.kind == "IMAGE":
                    names = [t.image_name or layout.image_name(t.base, group) for t in work.texture_sets]
                    entry.images[group] = list(dict.fromkeys(names))
                else:
                    entry.attributes[group] = layout.attribute_name(settings.attribute_prefix, group)
            out.append(entry)
    return out


def misses_note(work: TargetWork, settings) -> str:
    """Selected to active: what the texels (corners) whose rays found no source hold, and what to do."""
    what = "texels" if work.kind == "IMAGE" else "face corners"
    reach = (f"within the Max Ray Distance of {settings.max_ray_distance:g} m" if settings.max_ray_distance > 0
             else "along their rays")
    fill = ("they hold no value (alpha 0) and the margin fills them from their neighbours, as Cycles does"
            if work.kind == "IMAGE" else "their vertices average the corners that found one")
    return (f"selected to active: {work.missed:,} of {work.sampled:,} {what} of {work.object_name!r} found no "
            f"source {reach}; {fill}. Raise Extrusion or Max Ray Distance, or use a cage, to reach the sources")


class _AdjacentFaces:
    """A texture set's buffers with Blender's adjacent-faces margin (``addon/margins.py``), planned
    from its finished coverage and texel owners and applied to each output's buffer in place, one
    channel at a time (float64 values of the margin's texels only, no copy of the image).
    The margin reads the buffers' float32 texels (main's one-pass bake read float64 ones)."""

    def __init__(self, work: TargetWork, texture_set, settings):
        buffers = texture_set.buffers
        self.buffers = buffers
        owner = texture_set.owner.reshape(buffers.height, buffers.width)
        self.plan = margins.plan(buffers.covered, settings.margin, settings.margin_type, owner, work.topology,
                                 texture_set.uv_origin)
        self.filled = self.plan.filled
        self._done: set = set()

    def file_pixels(self, key: str) -> np.ndarray:
        """(H, W, C + 1) float32 of output ``key`` in OpenEXR channel order and A, margin filled
        (zero outside it): the buffer itself, finished the first time it is asked for."""
        pixels = self.buffers.pixels[key]
        if key not in self._done:
            for channel in range(pixels.shape[2] - 1):
                self.plan.apply_in_place(pixels[..., channel:channel + 1])
            pixels[..., -1] = self.filled
            self._done.add(key)
        return pixels

    def group_rgba(self, key: str, channels: list[int]) -> np.ndarray:
        return rgba(self.file_pixels(key)[..., channels], self.filled)


def _assemble_images(work: TargetWork, settings, records: Records, bases: dict) -> None:
    for texture_set in work.texture_sets:
        buffers = texture_set.buffers
        if settings.margin and settings.margin_type == "ADJACENT_FACES":
            source = _AdjacentFaces(work, texture_set, settings)
            pixels_of, filled = source.file_pixels, source.filled
        else:
            if buffers.filled is None:
                buffers.finish()
            source, filled = buffers, buffers.filled
            pixels_of = buffers.pixels.__getitem__
        for key in settings.outputs:
            layout = REGISTRY[key]
            encoded = layout.encoding(settings) is not None  # tile_values encoded it (a normal map's 0.5 + 0.5)
            for group, channels in group_channels(key, settings).items():
                name = texture_set.image_name or layout.image_name(texture_set.base, group)
                records.images.append(ImageRecord(name, texture_set.image_name is not None,
                                                  lambda b=source, k=key, c=channels: b.group_rgba(k, c), key,
                                                  texture_set.tile, encoded=encoded, shared=texture_set.shared))
            if settings.write_exr:
                records.files.append(FileRecord(work.object_name, key, texture_set.image_name or texture_set.base,
                                                texture_set.tile, pixels_of(key),
                                                layout.channels(settings) + ("A",), settings.core_resolution,
                                                settings.file_format, layout.colour_data,
                                                None if encoded else layout.integer_encoding))
        if settings.packing:
            texels = {key: pixels_of(key)[..., :-1] for key in settings.outputs}
            _assemble_packed(work, texture_set, texels, filled, settings, records, bases)


def _assemble_packed(work, texture_set, texels: dict, mask: np.ndarray, settings, records: Records,
                     bases: dict) -> None:
    """A texture set's packed image (``addon/channel_packing.py``) and file."""
    packing = settings.packing
    name = settings.pack_into or f"{texture_set.base}_{PACKED}"
    base = bases.get(settings.pack_into) if settings.pack_into else None
    if base is not None and base.shape[:2] != mask.shape:
        raise ValueError(f"image '{settings.pack_into}' is {base.shape[1]}x{base.shape[0]}, the bake "
                         f"{mask.shape[1]}x{mask.shape[0]}: bake at its size to pack into it")
    rgba = channel_packing.pack(packing, texels, mask, base)
    records.images.append(ImageRecord(name, bool(settings.pack_into), lambda: rgba, PACKED, texture_set.tile,
                                      encoded=True, filled=mask, shared=texture_set.shared))
    if settings.write_exr:
        channels = channel_packing.file_channels(packing)
        records.files.append(FileRecord(work.object_name, PACKED, settings.pack_into or texture_set.base,
                                        texture_set.tile, rgba[..., :len(channels)], channels,
                                        settings.core_resolution, settings.file_format, False, None,
                                        coverage_alpha=False, filled=mask))


def _assemble_attributes(work: TargetWork, settings, records: Records, bases: dict) -> None:
    for key in settings.outputs:
        layout = REGISTRY[key]
        for group, channels in group_channels(key, settings).items():
            records.attributes.append(AttributeRecord(work.object_name,
                                                      layout.attribute_name(settings.attribute_prefix, group), key,
                                                      settings.attribute_domain,
                                                      _per_domain(work, work.corners.values[key][:, channels],
                                                                  settings)))
    packing = settings.packing
    if packing:  # e.g. AO into the red channel of a colour attribute
        by_output = {key: _per_domain(work, work.corners.values[key], settings)
                     for key in channel_packing.outputs_needed(packing)}
        base = bases.get(work.object_name) if settings.pack_into else None
        filled = np.ones(len(next(iter(by_output.values()))), bool)
        data = channel_packing.pack(packing, by_output, filled, base)
        records.attributes.append(AttributeRecord(work.object_name, settings.pack_into or
                                                  f"{settings.attribute_prefix}{PACKED}", PACKED,
                                                  settings.attribute_domain, data, existing=bool(settings.pack_into)))


def _per_domain(work: TargetWork, corners: np.ndarray, settings) -> np.ndarray:
    """A target's per-corner values (L, C) per vertex (corners averaged, as Cycles) or per corner."""
    if settings.attribute_domain == "POINT":
        data, _ = corners_to_vertices(corners, work.loop_vertex, work.vertex_count, work.corners.present)
        return data
    return corners
