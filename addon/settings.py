"""What a bake is asked to do: :class:`BakeSettings` (pure Python, no ``bpy``).

The UI's property group (``scene.silhouette_bake``, see ``blender/props.py``) and a script
build the same object: ``BakeSettings.from_scene(scene)`` (the panel's settings and Blender's
Performance > Threads; the command line builds it the same way from its resolved settings) or
``BakeSettings(outputs=("ao",), target="ATTRIBUTE")``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace

from . import outputs as registry
from . import planning, sh_layouts, sh_moments
from .antialiasing import MODES as ANTIALIASING_MODES
from .atlas import LAYOUTS as IMAGE_LAYOUTS
from .margins import MARGIN_TYPES
from .texels import FOOTPRINTS

TARGETS = ("IMAGE", "ATTRIBUTE")
IMAGE_SOURCES = ("NEW", "ACTIVE_NODE")
DOMAINS = ("POINT", "CORNER")
NORMAL_SPACES = ("WORLD", "OBJECT", "TANGENT")
IRRADIANCE_SPACES = ("WORLD", "TANGENT")
LIGHTS = ("SCENE", "NONE")
SHADING_NORMALS = ("MATERIAL", "MESH")
TRANSPARENCY = ("MATERIAL", "OPAQUE")
SH_LAYOUTS = sh_layouts.LAYOUTS
ROUGHNESS_SOURCES = ("MATERIAL", "SETTING")
#: The strip rules of transfer, transfer_cosine and sh of order 3 or more (``Scene.integrate``'s
#: ``strip_rule``, in lower case).
STRIP_RULES = tuple(rule.upper() for rule in sh_moments.STRIP_RULES)
#: Largest image side the add-on accepts (Blender's own limit is 65536).
MAX_IMAGE_SIZE = 65536
#: Most diffuse bounces a bake takes (Cycles' own limit is 1024; beyond a few dozen nothing changes).
MAX_BOUNCES = 1024


@dataclass(frozen=True)
class BakeSettings:
    """Everything a bake needs besides the scene and the target objects.

    - ``outputs``: output keys of the registry (``addon.outputs.REGISTRY``), at least one.
    - ``quality``: a preset name from ``quality_presets.json`` or ``"CUSTOM"`` (then
      ``resolution`` is the core's K).
    - ``target``: ``"IMAGE"`` (texels through a UV map) or ``"ATTRIBUTE"`` (mesh attributes).
    - ``image_source``: ``"NEW"`` (images ``<object>_<output>[_<group>]``, ``width`` x
      ``height``) or ``"ACTIVE_NODE"`` (the image of the active Image Texture node of each
      material of the target, at its own size; one output with at most three values only; a
      UDIM tile set (tiled float image) gets every tile its UVs reach).
    - ``use_udim``: new images become UDIM tile sets with one ``width`` x ``height`` tile for each
      UDIM tile (1001 + u + 10 v) that the UV map reaches.
    - ``uv_map``: UV map name; empty = the mesh's active UV map.
    - ``margin``: texels filled around islands; ``margin_type``: ``"ADJACENT_FACES"`` (Blender's
      default: the surface's continuation across each seam) or ``"EXTEND"`` (``addon/margins.py``).
    - ``antialiasing``: ``"ADAPTIVE"`` (one shade point per texel where Cycles samples, then
      ``samples_per_axis`` x ``samples_per_axis`` points in Cycles' footprint only in the texels
      whose result changes faster than the preset's error allows: ``addon/antialiasing.py``) or
      ``"EVERY_TEXEL"`` (n x n points in every texel, where ``texel_footprint`` says).
    - ``samples_per_axis``: n x n shade points per anti-aliased texel (1: one point per texel,
      where Cycles samples, in either mode).
    - ``texel_footprint``: with ``EVERY_TEXEL``, where those n x n points lie (``addon.texels.FOOTPRINTS``):
      ``"TEXEL"`` over the whole texel, each on whatever triangle covers it (a box filter), or
      ``"CYCLES"`` over +-1/4 texel on the triangle that owns the texel's sample point, which is
      what a Cycles bake with more than one sample averages (to compare with Cycles texel by texel).
    - ``write_exr`` / ``exr_directory``: also write one file per output and texture set
      (``exr_directory`` absolute, or Blender-relative ``//...`` resolved by the bpy layer), in
      ``file_format`` (``addon.image_formats.FORMATS``: EXR32, EXR16, PNG8, PNG16, TIFF16).
    - ``bent_normal_encoding``: how bent normals are stored in images and files: ``"SIGNED"``
      (xyz as they are), ``"OPENGL"`` or ``"DIRECTX"`` (0.5 + 0.5 xyz, the green channel Y up
      or down, as normal maps; integer formats always encode, DirectX's green when chosen).
    - ``image_layout``: ``"PER_OBJECT"`` (new images per object), ``"ATLAS"`` (one set of new
      images ``<atlas_name>_<output>`` shared by the targets, each object's UV layout in a
      rectangle of its own, written as the UV map ``sb_atlas``) or ``"SHARED_UV"`` (the targets
      share the image through their UV map as it is: a lightmap UV map laid out over all of
      them); ``addon/atlas.py``.  ``atlas_name``: the shared images' and files' name.
    - ``texel_density``: texels per metre along the surface; each object's image (or its part of
      the atlas) is sized from its surface area; 0: ``width`` x ``height`` as given.
    - ``pack``: channel packing (``addon/channel_packing.py``), e.g. ``"R=ao,G=keep,B=0"``; ""
      none.  ``pack_into``: the existing image (image targets) or colour attribute (vertex
      targets) packed into, keeping the channels not named; "" a new one.
    - ``attribute_domain``: ``"POINT"`` (corner results averaged per vertex, as Cycles does) or
      ``"CORNER"``; ``attribute_prefix``: the attributes' name prefix.
    - ``bent_normal_space``: ``"WORLD"``, ``"OBJECT"`` or ``"TANGENT"`` (Blender's tangent space
      of the UV map, as its normal maps: ``addon/tangent_space.py``).
    - ``irradiance_space``: ``"WORLD"`` or ``"TANGENT"``: the directions of vector irradiance and
      of band-1 SH, in world axes or along the orthonormal tangent frame (T', B', N').
    - ``ao_distance``: how far occluders count for AO and bent normal: None = the world's AO
      distance (World > Ambient Occlusion > Distance, which Cycles' AO bake uses), ``math.inf`` =
      unbounded, else metres (>= 0; 0: nothing occludes, as in Cycles). Irradiance, vector
      irradiance and SH are unbounded, as Cycles' Diffuse bake is.
    - ``threads``: worker threads for the core, None = all cores (from the panel's properties:
      its Threads, or where that is 0 Blender's Performance > Threads when Fixed).
    - ``use_selected_to_active``: bake the *sources* (the other selected meshes, or those named)
      into the target (the active object), as Cycles' *Selected to Active*; ``use_cage``,
      ``cage_object`` (an object name, "" = none), ``cage_extrusion`` and ``max_ray_distance``
      (0 = unlimited) mean what Cycles' settings of those names mean (see
      ``addon/selected_to_active.py``).
    - ``lights``: ``"SCENE"`` (the scene's lamps and emissive materials add to irradiance, vector
      irradiance and SH, as in Cycles' Diffuse bake) or ``"NONE"`` (the world alone).
    - ``shading_normals``: ``"MATERIAL"`` (where a material's node tree tilts the normal -- Bump,
      Normal Map, any tree into a shader's Normal -- every output is integrated around that
      normal, as Cycles' bakes are; Blender's own baker evaluates it) or ``"MESH"`` (the mesh's
      interpolated normal).
    - ``transparency``: ``"MATERIAL"`` (occluders let light through as their materials' alpha and
      Transparent BSDFs say, as Cycles' shadows do: ``blender/materials.py``) or ``"OPAQUE"``
      (every occluder blocks light).
    - ``bounces``: diffuse bounces of indirect light added to irradiance, vector irradiance and
      band-1 SH (``addon/bounce.py``): None = the scene's Cycles limit (Light Paths > Max Bounces >
      Diffuse, ``scene.cycles.diffuse_bounces``), 0 = direct light only.
    - ``sh_bands``: the SH order N of ``transfer``, ``transfer_cosine`` and ``sh``: bands
      l = 0 .. N-1, N^2 coefficients (2: L0 + L1, as ``sh1``; 3: L2, nine per channel).
    - ``sh_layout``: how ``sh`` is stored (``addon/sh_layouts.py``): ``"SLOAN"`` (Blender's world
      axes, Sloan's normalisation), ``"UNITY"`` or ``"UNREAL"`` (order 3), ``"GODOT"`` (order 2).
    - ``strip_rule``: how ``transfer``, ``transfer_cosine`` and ``sh`` of order 3 or more are
      integrated in u under a uniform world: ``"EXACT"`` (exact in u too; about 13x AO's time on an
      occluded scene) or ``"CENTRE"`` (each strip's centre isoline, error O(1/K^2), about AO's
      time). The band-1 outputs are the same under either.
    - ``glossy_roughness_source``: ``"MATERIAL"`` (each face's material: its Principled or Glossy
      BSDF's Roughness, ``glossy_roughness`` where it has none) or ``"SETTING"`` (``glossy_roughness``
      everywhere); the order of each roughness follows ``addon/glossy.py``.
    """

    outputs: tuple[str, ...] = ("ao",)
    quality: str = field(default_factory=planning.default_preset)
    resolution: int = 64
    target: str = "IMAGE"
    image_source: str = "NEW"
    width: int = 1024
    height: int = 1024
    uv_map: str = ""
    margin: int = 16
    margin_type: str = "ADJACENT_FACES"
    antialiasing: str = "ADAPTIVE"
    samples_per_axis: int = 4
    texel_footprint: str = "TEXEL"
    write_exr: bool = False
    exr_directory: str = "//bakes"
    attribute_domain: str = "POINT"
    attribute_prefix: str = "sb_"
    bent_normal_space: str = "WORLD"
    ao_distance: float | None = None
    bounces: int | None = None
    threads: int | None = None
    use_selected_to_active: bool = False
    use_cage: bool = False
    cage_object: str = ""
    cage_extrusion: float = 0.0
    max_ray_distance: float = 0.0
    irradiance_space: str = "WORLD"
    use_udim: bool = False
    lights: str = "SCENE"
    file_format: str = "EXR32"
    bent_normal_encoding: str = "SIGNED"
    pack: str = ""
    pack_into: str = ""
    image_layout: str = "PER_OBJECT"
    atlas_name: str = "Atlas"
    texel_density: float = 0.0
    shading_normals: str = "MATERIAL"
    transparency: str = "MATERIAL"
    sh_bands: int = 2
    sh_layout: str = sh_layouts.DEFAULT
    strip_rule: str = "EXACT"
    glossy_roughness_source: str = "MATERIAL"
    glossy_roughness: float = 0.5

    def __post_init__(self):
        from . import channel_packing, image_formats

        packing = channel_packing.parse(self.pack)  # ValueError naming what is wrong
        ordered = registry.ordered(tuple(self.outputs) + tuple(channel_packing.outputs_needed(packing)))
        if not ordered:
            labels = [output.label for output in registry.REGISTRY.values()]
            raise ValueError(f"no output selected: tick at least one of {', '.join(labels[:-1])} or {labels[-1]}")
        object.__setattr__(self, "outputs", ordered)
        if self.quality != "CUSTOM" and self.quality not in planning.preset_names():
            raise ValueError(f"unknown quality {self.quality!r}; choose from {planning.preset_names() + ('CUSTOM',)}")
        for name, allowed in (("target", TARGETS), ("image_source", IMAGE_SOURCES),
                              ("attribute_domain", DOMAINS), ("bent_normal_space", NORMAL_SPACES),
                              ("irradiance_space", IRRADIANCE_SPACES),
                              ("texel_footprint", FOOTPRINTS), ("lights", LIGHTS),
                              ("antialiasing", ANTIALIASING_MODES), ("file_format", tuple(image_formats.FORMATS)),
                              ("margin_type", MARGIN_TYPES), ("image_layout", IMAGE_LAYOUTS),
                              ("bent_normal_encoding", tuple(registry.NORMAL_ENCODINGS)),
                              ("shading_normals", SHADING_NORMALS), ("transparency", TRANSPARENCY),
                              ("sh_layout", SH_LAYOUTS), ("strip_rule", STRIP_RULES),
                              ("glossy_roughness_source", ROUGHNESS_SOURCES)):
            if getattr(self, name) not in allowed:
                raise ValueError(f"{name} must be one of {allowed}, got {getattr(self, name)!r}")
        for name in ("width", "height"):
            value = getattr(self, name)
            if isinstance(value, bool) or int(value) != value or not 1 <= value <= MAX_IMAGE_SIZE:
                raise ValueError(f"{name} must be an integer in [1, {MAX_IMAGE_SIZE}], got {value!r}")
        if int(self.margin) != self.margin or self.margin < 0:
            raise ValueError(f"margin must be a non-negative integer, got {self.margin!r}")
        if int(self.samples_per_axis) != self.samples_per_axis or not 1 <= self.samples_per_axis <= 8:
            raise ValueError(f"samples_per_axis must be an integer in [1, 8], got {self.samples_per_axis!r}")
        if self.ao_distance is not None:
            if isinstance(self.ao_distance, bool) or not isinstance(self.ao_distance, (int, float)) \
                    or math.isnan(self.ao_distance) or self.ao_distance < 0:
                raise ValueError(f"ao_distance must be None (the world's), a distance >= 0 or inf, "
                                 f"got {self.ao_distance!r}")
            object.__setattr__(self, "ao_distance", float(self.ao_distance))
        if self.bounces is not None:
            whole = not isinstance(self.bounces, bool) and int(self.bounces) == self.bounces
            if not whole or not 0 <= self.bounces <= MAX_BOUNCES:
                raise ValueError(f"bounces must be None (the scene's Cycles diffuse bounces) or an integer in "
                                 f"[0, {MAX_BOUNCES}], got {self.bounces!r}")
            object.__setattr__(self, "bounces", int(self.bounces))
        object.__setattr__(self, "sh_bands", sh_moments.check_bands(self.sh_bands, "sh_bands (the SH order)"))
        if "transfer_cosine" in ordered and self.sh_bands >= sh_moments.MAX_BANDS:
            raise ValueError(f"transfer_cosine needs one band more than its order: the SH order must be at most "
                             f"{sh_moments.MAX_BANDS - 1}")
        if "sh" in ordered:
            sh_layouts.check(self.sh_layout, self.sh_bands)
        if isinstance(self.glossy_roughness, bool) or not isinstance(self.glossy_roughness, (int, float)) \
                or not 0.0 <= self.glossy_roughness <= 1.0:
            raise ValueError(f"glossy_roughness must be in [0, 1], got {self.glossy_roughness!r}")
        object.__setattr__(self, "glossy_roughness", float(self.glossy_roughness))
        if self.threads is not None and (int(self.threads) != self.threads or self.threads < 1):
            raise ValueError(f"threads must be None or a positive integer, got {self.threads!r}")
        if self.target == "IMAGE" and self.image_source == "ACTIVE_NODE":
            fitting = [o.label for o in registry.REGISTRY.values() if len(o.groups(self)) == 1]
            if len(ordered) != 1 or len(registry.REGISTRY[ordered[0]].groups(self)) != 1:
                raise ValueError(f"'Active Image Node' takes exactly one output that fits in one image "
                                 f"({', '.join(fitting)}); choose one, or bake into new images")
        for name in ("cage_extrusion", "max_ray_distance"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0.0 <= value < float("inf")):
                raise ValueError(f"{name} must be a distance >= 0, got {value!r}")
            object.__setattr__(self, name, float(value))
        object.__setattr__(self, "use_selected_to_active", bool(self.use_selected_to_active))
        object.__setattr__(self, "use_cage", bool(self.use_cage))
        object.__setattr__(self, "use_udim", bool(self.use_udim))
        if self.target == "IMAGE" and self.write_exr:
            for key in ordered:
                problem = image_formats.check(self.file_format, registry.REGISTRY[key])
                if problem:
                    raise ValueError(problem)
        density = self.texel_density
        if isinstance(density, bool) or not isinstance(density, (int, float)) or not (0.0 <= density < math.inf):
            raise ValueError(f"texel_density must be texels per metre >= 0 (0: the image size as given), "
                             f"got {density!r}")
        object.__setattr__(self, "texel_density", float(density))
        if self.image_layout != "PER_OBJECT":
            if self.target != "IMAGE" or self.image_source != "NEW" or self.use_udim:
                raise ValueError("a shared image (atlas or shared UV map) is a new image of an image bake without UDIM "
                                 "tiles: bake into new images")
            if self.use_selected_to_active:
                raise ValueError("selected to active bakes one target; an atlas shares an image among several")
            if not self.atlas_name or any(c in self.atlas_name for c in "/\\\0"):
                raise ValueError(f"atlas_name must be a name, got {self.atlas_name!r}")
        if self.pack_into and not packing:
            raise ValueError(f"pack_into {self.pack_into!r} needs a packing (pack, e.g. 'R=ao')")
        if not isinstance(self.pack_into, str):
            raise ValueError(f"pack_into must be an image or attribute name, got {self.pack_into!r}")
        if not isinstance(self.cage_object, str):
            raise ValueError(f"cage_object must be an object name ('' for none), got {self.cage_object!r}")
        if not self.attribute_prefix or any(c in self.attribute_prefix for c in ".\0"):
            raise ValueError(f"attribute_prefix must be a non-empty name without '.', got {self.attribute_prefix!r}")

    @property
    def core_resolution(self) -> int:
        """The core's K: the preset's, or ``resolution`` for CUSTOM."""
        if self.quality == "CUSTOM":
            return int(self.resolution)
        return planning.preset(self.quality)["resolution"]

    @property
    def packing(self) -> dict:
        """The parsed ``pack`` ({channel: PackSource}, ``addon/channel_packing.py``; {} for none)."""
        from . import channel_packing

        return channel_packing.parse(self.pack)

    @property
    def adaptive(self) -> bool:
        """Whether texels are anti-aliased adaptively (images, more than one point per texel)."""
        return self.antialiasing == "ADAPTIVE" and self.samples_per_axis > 1 and self.target == "IMAGE"

    @property
    def first_pass_samples(self) -> int:
        """Points per texel axis of the first (or only) pass: 1 when adaptive, else n."""
        return 1 if self.adaptive else int(self.samples_per_axis)

    @property
    def first_pass_footprint(self) -> str:
        return "CYCLES" if self.adaptive else self.texel_footprint

    @property
    def bounded_outputs(self) -> bool:
        """Whether any requested output depends on the AO distance (AO, bent normal)."""
        return registry.bounded(self.outputs)

    @property
    def radiance(self) -> bool:
        """Whether any requested output depends on the world's radiance."""
        return registry.radiance(self.outputs)

    def replace(self, **changes) -> BakeSettings:
        return replace(self, **changes)

    @classmethod
    def from_scene(cls, scene) -> BakeSettings:
        """The settings of a scene's Silhouette Bake panel (and its render threads)."""
        return cls.from_properties(scene.silhouette_bake, scene.render)

    @classmethod
    def from_properties(cls, props, render=None) -> BakeSettings:
        """From the add-on's property group (or any object with the same attribute names); a
        Threads of 0 takes Blender's Performance > Threads from ``render`` (``scene.render``)."""
        outputs = tuple(o.key for o in registry.REGISTRY.values() if getattr(props, o.property_name, False))
        threads = int(props.threads) or render_threads(render)
        mode = getattr(props, "ao_distance_mode", "WORLD")
        ao_distance = None if mode == "WORLD" else math.inf if mode == "UNBOUNDED" else float(props.ao_distance)
        bounces = int(props.bounces) if getattr(props, "bounces_mode", "CYCLES") == "CUSTOM" else None
        return cls(outputs=outputs, quality=props.quality, resolution=int(props.resolution), target=props.target,
                   image_source=props.image_source, width=int(props.width), height=int(props.height),
                   uv_map=props.uv_map, margin=int(props.margin), margin_type=margin_type(props, render),
                   samples_per_axis=int(props.samples_per_axis),
                   antialiasing=getattr(props, "antialiasing", "ADAPTIVE"),
                   texel_footprint=getattr(props, "texel_footprint", "TEXEL"),
                   write_exr=bool(props.write_exr), exr_directory=props.exr_directory,
                   attribute_domain=props.attribute_domain, attribute_prefix=props.attribute_prefix,
                   bent_normal_space=props.bent_normal_space, ao_distance=ao_distance, threads=threads,
                   bounces=bounces, lights=getattr(props, "lights", "SCENE"),
                   file_format=getattr(props, "file_format", "EXR32"),
                   bent_normal_encoding=getattr(props, "bent_normal_encoding", "SIGNED"),
                   pack=getattr(props, "pack", ""), pack_into=getattr(props, "pack_into", ""),
                   image_layout=getattr(props, "image_layout", "PER_OBJECT"),
                   atlas_name=getattr(props, "atlas_name", "Atlas"),
                   texel_density=float(getattr(props, "texel_density", 0.0)),
                   shading_normals=getattr(props, "shading_normals", "MATERIAL"),
                   transparency=getattr(props, "transparency", "MATERIAL"), **_selected_to_active_properties(props),
                   **_sh_properties(props))

    def space(self, output: str) -> str:
        """The space ``output`` is written in: its space setting's value, else ``WORLD``."""
        setting = registry.REGISTRY[output].space_setting
        return getattr(self, setting) if setting else "WORLD"

    @property
    def needs_tangents(self) -> bool:
        """Whether some output is written in tangent space."""
        return any(self.space(o) == "TANGENT" for o in self.outputs)

    @property
    def cage_in_use(self) -> str:
        """The cage object's name when a selected-to-active bake uses one, else ""."""
        return self.cage_object if self.use_selected_to_active and self.use_cage else ""

    def key(self) -> tuple:
        """A hashable summary: a plan made for settings with another key is stale."""
        return tuple(getattr(self, f.name) for f in fields(self))


def margin_type(props, render=None) -> str:
    """The panel's Margin Type: its own, or where it is "SCENE" Blender's bake setting
    (``render.bake.margin_type``, ADJACENT_FACES unless changed) as for the bake's margin."""
    chosen = getattr(props, "margin_type", "SCENE")
    if chosen != "SCENE":
        return chosen
    bake = getattr(render, "bake", None)
    return getattr(bake, "margin_type", "ADJACENT_FACES") if bake is not None else "ADJACENT_FACES"


def render_threads(render) -> int | None:
    """Blender's Performance > Threads (``scene.render``): its count when Fixed, else None (all cores)."""
    if render is None or render.threads_mode != "FIXED":
        return None
    return int(render.threads)


def _sh_properties(props) -> dict:
    """The SH order, layout, strip rule and glossy roughness of a property group (absent in older files: defaults)."""
    return {"sh_bands": int(getattr(props, "sh_bands", 2)),
            "sh_layout": getattr(props, "sh_layout", sh_layouts.DEFAULT),
            "strip_rule": getattr(props, "strip_rule", "EXACT"),
            "glossy_roughness_source": getattr(props, "glossy_roughness_source", "MATERIAL"),
            "glossy_roughness": float(getattr(props, "glossy_roughness", 0.5))}


def _selected_to_active_properties(props) -> dict:
    """The selected-to-active settings of a property group (absent in older files: defaults)."""
    cage = getattr(props, "cage_object", None)
    name = cage if isinstance(cage, str) else (getattr(cage, "name", "") if cage is not None else "")
    return {"use_selected_to_active": bool(getattr(props, "use_selected_to_active", False)),
            "use_cage": bool(getattr(props, "use_cage", False)), "cage_object": name or "",
            "cage_extrusion": float(getattr(props, "cage_extrusion", 0.0)),
            "max_ray_distance": float(getattr(props, "max_ray_distance", 0.0)),
            "irradiance_space": getattr(props, "irradiance_space", "WORLD"),
            "use_udim": bool(getattr(props, "use_udim", False))}
