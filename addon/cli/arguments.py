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
writes DIR/<object>.<output>.exr (image), the --save-blend .blend (vertex), DIR/report.json;
all of them appear together at the end, or none does.
exit status: 0 done, 1 the bake failed (disk full included), 2 bad arguments, 128+N signal N.
More in the docstring of addon/batch.py."""


def parser() -> argparse.ArgumentParser:
    from ..outputs import REGISTRY
    from ..settings import DOMAINS, FOOTPRINTS, IMAGE_SOURCES, IRRADIANCE_SPACES, NORMAL_SPACES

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
    p.add_argument("--udim", dest="use_udim", action=argparse.BooleanOptionalAction, default=None,
                   help="new images: one --size tile per UDIM tile the UV map reaches, written as "
                        "<object>.<output>.<tile>.exr (default no)")
    p.add_argument("--uv-map", dest="uv_map", default=None, metavar="NAME", help="UV map (default: the active one)")
    p.add_argument("--resolution", type=_resolution, default=None, metavar="K",
                   help="core resolution K or preset name (default: the scene's quality, else the panel's "
                        "default, high, K = 64)")
    p.add_argument("--margin", dest="margin", type=_count(0), default=None, metavar="N",
                   help="margin in texels (default: Blender's bake margin, 16 unless changed)")
    p.add_argument("--texel-samples", dest="samples_per_axis", type=_count(1), default=None, metavar="N",
                   help="N x N shade points per texel, 1 to 8 (default 1)")
    p.add_argument("--texel-footprint", dest="texel_footprint", default=None, metavar="texel|cycles",
                   type=_choice(_identifiers(FOOTPRINTS)),
                   help="where a texel's N x N points lie: the whole texel, or Cycles' quarter-texel jitter "
                        "box (default texel)")
    p.add_argument("--write-exr", dest="write_exr", action=argparse.BooleanOptionalAction, default=None,
                   help="write the OpenEXR files (default yes; --no-write-exr needs --save-blend)")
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
    "samples_per_axis": "--texel-samples",
    "texel_footprint": "--texel-footprint",
    "write_exr": "--write-exr",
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
    "ao_distance_mode": "--ao-distance",
    "ao_distance": "--ao-distance",
    "lights": "--lights",
}


def property_flags() -> dict[str, str]:
    """Every panel property and its flag: the outputs' switches (the registry's now), then the rest."""
    from ..outputs import REGISTRY

    return {**{o.property_name: "--outputs" for o in REGISTRY.values()}, **SETTING_FLAGS}


# Flags that set several properties, or a property under another name (resolve_properties).
COMPOSITE_FLAGS = ("--outputs", "--resolution", "--size", "--out", "--ao-distance")
