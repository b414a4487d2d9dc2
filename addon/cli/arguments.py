"""The command line's flags: the argument parser and :func:`property_flags`, the table of which
flag sets each panel property (tests/test_cli_parity.py fails on a property without one).

A new panel setting needs its line in SETTING_FLAGS and its ``add_argument`` in :func:`parser`;
a flag whose argparse ``dest`` is the property's name needs no other code (``properties.py``
resolves it).  Only the standard library at import time.
"""
from __future__ import annotations

import argparse
import math

from .errors import UsageError

DESCRIPTION = "Bake from the command line, with the add-on's engine (``blender/bake.py``), headless."
MAX_RESOLUTION = 4096          # as the UI's Resolution K


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, and no SystemExit: main() decides the exit status
        raise UsageError(f"{message} (see --help)")


def _names(text: str) -> tuple[str, ...]:
    names = tuple(part.strip() for part in text.split(","))
    if not all(names):
        raise argparse.ArgumentTypeError(f"empty object name in {text!r}")
    return names


def _outputs(text: str) -> tuple[str, ...]:
    from ..outputs import REGISTRY

    by_name = {o.cli_name: o.key for o in REGISTRY.values()}
    names = tuple(part.strip().lower().replace("-", "_") for part in text.split(","))
    if names == ("all",):
        return tuple(REGISTRY)
    unknown = [n for n in names if n not in by_name]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"unknown output(s) {', '.join(unknown) or repr(text)}; choose from "
                                         f"{', '.join(by_name)} or all")
    return tuple(key for name, key in by_name.items() if name in names)


def _size(text: str) -> tuple[int, int]:
    from ..settings import MAX_IMAGE_SIZE

    parts = text.lower().split("x")
    try:
        values = [int(p) for p in parts]
    except ValueError:
        values = []
    if len(values) not in (1, 2) or not all(1 <= v <= MAX_IMAGE_SIZE for v in values):
        raise argparse.ArgumentTypeError(f"{text!r} is not a size: give N or WxH, each 1 to {MAX_IMAGE_SIZE}")
    return (values[0], values[-1])


def _resolution(text: str):
    from .. import planning

    name = text.strip().upper().replace("-", "_")
    if name in planning.preset_names():
        return name
    try:
        value = int(text)
    except ValueError:
        value = 0
    if not 2 <= value <= MAX_RESOLUTION:
        raise argparse.ArgumentTypeError(
            f"{text!r} is not a resolution: give K from 2 to {MAX_RESOLUTION} or one of "
            f"{', '.join(n.lower() for n in planning.preset_names())}")
    return value


def _bounces(text: str) -> int | str:
    """A whole number of bounces >= 0, or "cycles": the scene's Cycles diffuse bounce limit."""
    if text.strip().lower() == "cycles":
        return "cycles"
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number of bounces >= 0 or 'cycles', got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected a whole number of bounces >= 0 or 'cycles', got {text!r}")
    return value


def _ao_distance(text: str) -> float:
    value = text.strip().lower()
    if value in ("inf", "infinity", "unbounded"):
        return math.inf
    try:
        distance = float(value)
    except ValueError:
        distance = -1.0
    if not (distance >= 0.0 and math.isfinite(distance)):
        raise argparse.ArgumentTypeError(f"{text!r} is not a distance: give a number >= 0, or inf (unbounded)")
    return distance


def _count(minimum: int):
    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            value = minimum - 1
        if value < minimum:
            raise argparse.ArgumentTypeError(f"{text!r} is not an integer >= {minimum}")
        return value
    return parse


def _choice(values: dict):
    """A parser of one of ``values``' keys (lower case, ``-`` or ``_``) -> its property value."""
    def parse(text: str):
        key = text.strip().lower().replace("_", "-")
        if key not in values:
            raise argparse.ArgumentTypeError(f"{text!r}: choose from {', '.join(values)}")
        return values[key]
    return parse


def _identifiers(identifiers) -> dict:
    """{"active-node": "ACTIVE_NODE", ...} for an enum property's identifiers."""
    return {name.lower().replace("_", "-"): name for name in identifiers}


def _distance(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not (math.isfinite(value) and value >= 0.0):
        raise argparse.ArgumentTypeError(f"{text!r} is not a distance >= 0")
    return value


def _fraction(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = -1.0
    if not 0.0 <= value <= 1.0:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number in [0, 1]")
    return value


def _shard(text: str) -> tuple[int, int]:
    """``I/N`` (0-based) -> (I, N)."""
    index, _, count = text.partition("/")
    try:
        i, n = int(index), int(count)
    except ValueError:
        i, n = -1, 0
    if not (n >= 1 and 0 <= i < n):
        raise argparse.ArgumentTypeError(f"{text!r} is not a shard: give I/N with 0 <= I < N (0-based), e.g. 0/8")
    return i, n


_EPILOG = """\
every setting of the panel has a flag here (property_flags() in addon/cli/arguments.py); a flag not given
falls back to the file's Silhouette Bake settings (if the file set them), then to Blender's own
setting where it has one (Properties > Render > Bake: margin, target, selected to active; the
render threads), then to the default shown.  report.json says where each setting came from.
writes DIR/<object>.<output>.<exr|png|tif> (image), the --save-blend .blend (vertex), DIR/report.json;
all of them appear together at the end, or none does.
exit status: 0 done, 1 the bake failed (disk full included), 2 bad arguments, 128+N signal N.
More in the docstring of addon/batch.py."""


def parser() -> argparse.ArgumentParser:
    from ..image_formats import FORMATS
    from ..outputs import NORMAL_ENCODINGS, REGISTRY
    from ..settings import (ANTIALIASING_MODES, DOMAINS, FOOTPRINTS, IMAGE_LAYOUTS, IMAGE_SOURCES, IRRADIANCE_SPACES,
                            NORMAL_SPACES, ROUGHNESS_SOURCES, SH_LAYOUTS, STRIP_RULES)

    p = _Parser(prog="python3 -m addon.batch", description=DESCRIPTION, epilog=_EPILOG,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    # Defaults are None ("not given"): resolve_properties() then falls back to the file and Blender.
    p.add_argument("blend", nargs="?", metavar="SCENE.blend",
                   help="the .blend file (inside Blender: optional, default the open file)")
    p.add_argument("--objects", type=_names, metavar="A,B",
                   help="objects to bake (default: the selected meshes, else all meshes with the UV map)")
    p.add_argument("--outputs", type=_outputs, default=None, metavar="LIST",
                   help=f"{', '.join(o.cli_name for o in REGISTRY.values())} or all, comma-separated (default "
                        f"{','.join(o.cli_name for o in REGISTRY.values() if o.default)})")
    p.add_argument("--target", dest="target", default=None, metavar="image|vertex",
                   type=_choice({"image": "IMAGE", "vertex": "ATTRIBUTE", "attribute": "ATTRIBUTE"}),
                   help="image (OpenEXR files through a UV map) or vertex (attributes in a saved .blend; "
                        "'attribute' is the same). Default image")
    p.add_argument("--image-source", dest="image_source", default=None, metavar="new|active-node",
                   type=_choice(_identifiers(IMAGE_SOURCES)),
                   help="new images at --size, or the image of each material's active Image Texture node "
                        "(one output only). Default new")
    p.add_argument("--size", type=_size, default=None, metavar="N|WxH", help="image size (default 1024)")
    p.add_argument("--layout", dest="image_layout", default=None, metavar="per-object|atlas|shared-uv",
                   type=_choice(_identifiers(IMAGE_LAYOUTS)),
                   help="new images per object, one atlas shared by the objects (each in its own rectangle, written as "
                        "the UV map sb_atlas; files <atlas>.<output>.<ext>), or one image through the objects' shared "
                        "UV map as it is (default per-object)")
    p.add_argument("--atlas-name", dest="atlas_name", default=None, metavar="NAME",
                   help="the shared images' and files' name (default Atlas)")
    p.add_argument("--texel-density", dest="texel_density", type=_distance, default=None, metavar="T",
                   help="texels per metre along the surface: each image (or part of the atlas) sized from the "
                        "object's surface area; 0: --size as given (default 0)")
    p.add_argument("--udim", dest="use_udim", action=argparse.BooleanOptionalAction, default=None,
                   help="new images: one --size tile per UDIM tile the UV map reaches, written as "
                        "<object>.<output>.<tile>.exr (default no)")
    p.add_argument("--uv-map", dest="uv_map", default=None, metavar="NAME", help="UV map (default: the active one)")
    p.add_argument("--resolution", type=_resolution, default=None, metavar="K",
                   help="core resolution K or preset name (default: the scene's quality, else the panel's "
                        "default, high, K = 64)")
    p.add_argument("--margin", dest="margin", type=_count(0), default=None, metavar="N",
                   help="margin in texels (default: Blender's bake margin, 16 unless changed)")
    p.add_argument("--margin-type", dest="margin_type", default=None, metavar="adjacent-faces|extend|scene",
                   type=_choice({"adjacent-faces": "ADJACENT_FACES", "extend": "EXTEND", "scene": "SCENE"}),
                   help="adjacent-faces: the surface's continuation across each seam; extend: rings repeat the "
                        "texels inside (default: Blender's bake margin type, adjacent-faces unless changed)")
    p.add_argument("--anti-aliasing", dest="antialiasing", default=None, metavar="adaptive|every-texel",
                   type=_choice(_identifiers(ANTIALIASING_MODES)),
                   help="adaptive: one point per texel, then N x N points in Cycles' footprint where the result "
                        "changes within a texel faster than the quality's error allows; every-texel: N x N "
                        "points everywhere (default adaptive)")
    p.add_argument("--texel-samples", dest="samples_per_axis", type=_count(1), default=None, metavar="N",
                   help="N x N shade points per anti-aliased texel, 1 to 8; 1: one point per texel (default 4)")
    p.add_argument("--texel-footprint", dest="texel_footprint", default=None, metavar="texel|cycles",
                   type=_choice(_identifiers(FOOTPRINTS)),
                   help="every-texel: where a texel's N x N points lie, the whole texel or Cycles' quarter-texel "
                        "jitter box (default texel; adaptive uses Cycles')")
    p.add_argument("--write-exr", dest="write_exr", action=argparse.BooleanOptionalAction, default=None,
                   help="write the files (in --format; default yes; --no-write-exr needs --save-blend)")
    p.add_argument("--format", dest="file_format", default=None, metavar="|".join(f.cli_name for f in FORMATS.values()),
                   type=_choice({f.cli_name: f.key for f in FORMATS.values()}),
                   help="the files' format: 32- or 16-bit float OpenEXR, 8- or 16-bit PNG, 16-bit TIFF; integer "
                        "formats hold AO as one grey channel, RGB otherwise, colour data sRGB-encoded in 8 bits only "
                        "(README: what each output looks like in which format; default exr32)")
    p.add_argument("--bent-normal-encoding", dest="bent_normal_encoding", default=None, metavar="signed|opengl|directx",
                   type=_choice(_identifiers(NORMAL_ENCODINGS)),
                   help="bent normals in images and files: signed xyz, or a normal map's 0.5 + 0.5 xyz with "
                        "OpenGL's (Y up, Blender's) or DirectX's green; integer formats always encode (default "
                        "signed)")
    p.add_argument("--pack", dest="pack", default=None, metavar="R=ao,G=keep,...",
                   help="channel packing: each of R, G, B, A takes an output (ao, or one value such as "
                        "irradiance.G), a number in [0, 1] or keep; writes <object>.packed.<ext> and the image "
                        "<object>_packed, or the colour attribute <prefix>packed (vertex)")
    p.add_argument("--pack-into", dest="pack_into", default=None, metavar="NAME",
                   help="pack into this existing image (image targets; at its size) or colour attribute "
                        "(vertex), keeping the channels not named")
    p.add_argument("--ao-distance", dest="ao_distance_option", type=_ao_distance, default=None, metavar="D",
                   help="how far occluders count for AO and bent normal; inf = unbounded (default: the scene's "
                        "setting, else the world's AO distance, as Cycles' AO bake)")
    p.add_argument("--out", default=None, metavar="DIR", help="output folder (default: bake_output next to the .blend)")
    p.add_argument("--attribute-domain", dest="attribute_domain", default=None, metavar="point|corner",
                   type=_choice(_identifiers(DOMAINS)),
                   help="vertex target: one value per vertex (mean of its corners, as Cycles) or per face "
                        "corner (default point)")
    p.add_argument("--attribute-prefix", dest="attribute_prefix", default=None, metavar="PREFIX",
                   help="vertex target: attribute names are PREFIX<output>[_<group>] (default sb_)")
    p.add_argument("--bent-normal-space", dest="bent_normal_space", default=None,
                   metavar="|".join(n.lower() for n in NORMAL_SPACES), type=_choice(_identifiers(NORMAL_SPACES)),
                   help="space of the bent normals (default world)")
    p.add_argument("--irradiance-space", dest="irradiance_space", default=None, metavar="world|tangent",
                   type=_choice(_identifiers(IRRADIANCE_SPACES)),
                   help="axes of vector irradiance and SH: world, or the orthonormal tangent frame (default world)")
    p.add_argument("--save-blend", default=None, metavar="PATH",
                   help="where to save the .blend (vertex default: DIR/<name>.baked.blend)")
    p.add_argument("--threads", dest="threads", type=_count(0), default=None, metavar="N",
                   help="core threads (default, and 0: Blender's fixed render threads if set, else all cores, "
                        "as the panel's Threads)")
    p.add_argument("--lights", dest="lights", default=None, metavar="scene|none",
                   type=_choice({"scene": "SCENE", "none": "NONE"}),
                   help="scene: the lamps and emissive materials add to irradiance, vector irradiance and SH, as "
                        "in Cycles' Diffuse bake; none: the world alone (default scene)")
    p.add_argument("--bounces", dest="bounces_option", type=_bounces, default=None, metavar="N|cycles",
                   help="diffuse bounces of indirect light added to irradiance, vector irradiance and band-1 SH "
                        "(0: direct light only; cycles: Cycles' Light Paths > Max Bounces > Diffuse, as Cycles' "
                        "Diffuse bake with Indirect; default: the scene's setting, else cycles)")
    p.add_argument("--shading-normals", dest="shading_normals", default=None, metavar="material|mesh",
                   type=_choice({"material": "MATERIAL", "mesh": "MESH"}),
                   help="material: integrate around the normal a material's node tree gives (Bump, Normal Map), as "
                        "Cycles' bakes do; mesh: the mesh's own normal (default material)")
    p.add_argument("--transparency", dest="transparency", default=None, metavar="material|opaque",
                   type=_choice({"material": "MATERIAL", "opaque": "OPAQUE"}),
                   help="material: occluders let light through as their alpha and Transparent BSDFs do in Cycles' "
                        "shadows (alpha textures cut out as exact geometry); opaque: every occluder blocks light "
                        "(default material)")
    p.add_argument("--sh-order", dest="sh_bands", type=_count(2), default=None, metavar="N",
                   help="SH order of transfer, transfer_cosine and sh: bands l = 0 .. N-1, N^2 coefficients, "
                        "2 to 16 (default 2: L0 + L1)")
    p.add_argument("--sh-layout", dest="sh_layout", default=None, metavar="sloan|unity|unreal|godot",
                   type=_choice(_identifiers(SH_LAYOUTS)),
                   help="how sh is stored: Sloan's real SH in Blender's axes (any order), Unity's "
                        "SphericalHarmonicsL2 or Unreal's FSHVectorRGB3 (order 3), Godot's packed L1 (order 2); "
                        "default sloan")
    p.add_argument("--strip-rule", dest="strip_rule", default=None, metavar="exact|centre",
                   type=_choice(_identifiers(STRIP_RULES)),
                   help="how transfer, transfer_cosine and sh of order 3+ are integrated across each strip under "
                        "a uniform world: exact (exact in u too, about 13x AO's time on an occluded scene) or "
                        "centre (the strip's centre isoline, error O(1/K^2), about AO's time); band-1 outputs are "
                        "the same under either (default exact)")
    p.add_argument("--glossy-roughness-from", dest="glossy_roughness_source", default=None, metavar="material|setting",
                   type=_choice(_identifiers(ROUGHNESS_SOURCES)),
                   help="glossy: each face's material roughness (Principled or Glossy BSDF), or --glossy-roughness "
                        "everywhere (default material)")
    p.add_argument("--glossy-roughness", dest="glossy_roughness", type=_fraction, default=None, metavar="R",
                   help="glossy: the roughness in [0, 1] where the material has none, or everywhere (default 0.5)")
    p.add_argument("--previews", action="store_true",
                   help="also write 8-bit PNG previews of each file and a rendered picture of the model with "
                        "the bake on it (<object>.<output>.render.png)")
    s2a = p.add_argument_group("selected to active (as Cycles' Bake > Selected to Active)")
    s2a.add_argument("--selected-to-active", dest="use_selected_to_active", action=argparse.BooleanOptionalAction,
                     default=None, help="bake the --source objects into the target (--objects, default the active "
                                        "object). Default: Cycles' setting in the file")
    s2a.add_argument("--source", type=_names, default=None, metavar="A,B",
                     help="the objects baked into the target (default: the other selected meshes)")
    s2a.add_argument("--cage", dest="cage_object", default=None, metavar="OBJ",
                     help="cast the rays from this cage object (the target's faces, moved out); implies --use-cage")
    s2a.add_argument("--use-cage", dest="use_cage", action=argparse.BooleanOptionalAction, default=None,
                     help="rays from a cage: --cage's object, else the target inflated by --extrusion along its "
                          "smooth normals")
    s2a.add_argument("--extrusion", dest="cage_extrusion", type=_distance, default=None, metavar="D",
                     help="how far outside the target the rays start (default: Cycles' Extrusion, 0)")
    s2a.add_argument("--max-ray-distance", dest="max_ray_distance", type=_distance, default=None, metavar="D",
                     help="the farthest a ray looks for a source, 0 = no limit (default: Cycles' setting, 0)")
    farm = p.add_argument_group("farms (addon/farm/): a bake cut into shards that any farm runs as tasks, then merged")
    farm.add_argument("--shard", type=_shard, default=None, metavar="I/N",
                      help="bake shard I of N (0-based): a part of the shade points balanced by expected cost, "
                           "written into DIR/shards/; 'merge DIR' writes the files once all N are there")
    farm.add_argument("--shards", type=_count(1), default=None, metavar="N",
                      help="with --openjd: the number of shards of the job")
    farm.add_argument("--openjd", default=None, metavar="JOB.yaml",
                      help="write an Open Job Description template (a Bake step of --shards tasks and a Merge "
                           "step) for this bake instead of baking")
    farm.add_argument("--farm-worker", choices=("blender", "python"), default=None,
                      help="with --openjd: how workers start the bake: 'blender --background --python batch.py "
                           "-- ...' or 'python batch.py ...' with the bpy module (default: as this command runs)")
    return p


def script_arguments(argv: list[str], in_blender: bool) -> list[str]:
    """Our arguments: inside Blender those after ``--`` (the rest are Blender's); else all."""
    if "--" in argv:
        return argv[argv.index("--") + 1:]
    return [] if in_blender else argv


#: Every property of the panel's settings (``scene.silhouette_bake``, ``blender/props.py``) and
#: the flag that sets it.  tests/test_cli_parity.py walks the property group and fails on a
#: property missing here, so a new property needs its line here and its flag in parser(); a flag
#: whose argparse ``dest`` is the property's name needs no other code (resolve_properties).  The
#: outputs' switches (``use_<output>``, from the output registry) are all set by --outputs:
#: :func:`property_flags` adds them.
SETTING_FLAGS = {
    "quality": "--resolution",
    "resolution": "--resolution",
    "target": "--target",
    "image_source": "--image-source",
    "width": "--size",
    "height": "--size",
    "uv_map": "--uv-map",
    "margin": "--margin",
    "margin_type": "--margin-type",
    "antialiasing": "--anti-aliasing",
    "samples_per_axis": "--texel-samples",
    "texel_footprint": "--texel-footprint",
    "write_exr": "--write-exr",
    "file_format": "--format",
    "bent_normal_encoding": "--bent-normal-encoding",
    "pack": "--pack",
    "pack_into": "--pack-into",
    "exr_directory": "--out",
    "attribute_domain": "--attribute-domain",
    "attribute_prefix": "--attribute-prefix",
    "bent_normal_space": "--bent-normal-space",
    "threads": "--threads",
    "use_selected_to_active": "--selected-to-active",
    "use_cage": "--use-cage",
    "cage_object": "--cage",
    "cage_extrusion": "--extrusion",
    "max_ray_distance": "--max-ray-distance",
    "irradiance_space": "--irradiance-space",
    "use_udim": "--udim",
    "image_layout": "--layout",
    "atlas_name": "--atlas-name",
    "texel_density": "--texel-density",
    "ao_distance_mode": "--ao-distance",
    "ao_distance": "--ao-distance",
    "lights": "--lights",
    "bounces_mode": "--bounces",
    "bounces": "--bounces",
    "shading_normals": "--shading-normals",
    "transparency": "--transparency",
    "sh_bands": "--sh-order",
    "sh_layout": "--sh-layout",
    "strip_rule": "--strip-rule",
    "glossy_roughness_source": "--glossy-roughness-from",
    "glossy_roughness": "--glossy-roughness",
}


def property_flags() -> dict[str, str]:
    """Every panel property and its flag: the outputs' switches (the registry's now), then the rest."""
    from ..outputs import REGISTRY

    return {**{o.property_name: "--outputs" for o in REGISTRY.values()}, **SETTING_FLAGS}


# Flags that set several properties, or a property under another name (resolve_properties).
COMPOSITE_FLAGS = ("--outputs", "--resolution", "--size", "--out", "--ao-distance", "--bounces")
