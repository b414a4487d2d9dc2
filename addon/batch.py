"""Bake from the command line, with the add-on's engine (``blender/bake.py``), headless.

    python3 -m addon.batch SCENE.blend [--objects A,B] [--outputs ao,irradiance,sh1,sh,transfer,glossy,...]
            [--target image|vertex] [--image-source new|active-node] [--size 1024] [--uv-map NAME]
            [--resolution K] [--margin 16] [--margin-type adjacent-faces|extend|scene]
            [--anti-aliasing adaptive|every-texel] [--texel-samples N] [--texel-footprint texel|cycles]
            [--layout per-object|atlas|shared-uv] [--atlas-name NAME] [--texel-density T]
            [--write-exr | --no-write-exr] [--format exr32|exr16|png8|png16|tiff16]
            [--bent-normal-encoding signed|opengl|directx] [--pack R=ao,G=keep,...] [--pack-into NAME]
            [--out DIR] [--attribute-domain point|corner]
            [--attribute-prefix sb_] [--bent-normal-space world|object|tangent]
            [--irradiance-space world|tangent] [--udim] [--save-blend PATH] [--threads N] [--previews]
            [--ao-distance D] [--lights scene|none] [--shading-normals material|mesh]
            [--transparency material|opaque]
            [--ao-distance D] [--lights scene|none] [--sh-order N] [--sh-layout LAYOUT]
            [--glossy-roughness-from material|setting] [--glossy-roughness R]
            [--selected-to-active --source A,B [--cage OBJ] [--extrusion D] [--max-ray-distance D]]
    blender --background SCENE.blend --python addon/batch.py -- <the same options>
    blender --background --python addon/batch.py -- SCENE.blend <the same options>

    python3 -m addon.batch SCENE.blend <options> --out DIR --shard I/N      one shard of the bake (farms)
    python3 -m addon.batch merge DIR [--keep-shards]                         the files, from all N shards
    python3 -m addon.batch SCENE.blend <options> --out DIR --shards N --openjd JOB.yaml   a farm job

With the pip ``bpy`` module this opens SCENE.blend itself (a ``python3`` without ``bpy`` re-runs
the command with the project's ``.venv``).  Inside Blender the file is already open (SCENE.blend
after ``--`` is then optional; a different one is opened).  The script makes its own package
importable, so it also runs from an installed extension's folder
(``blender -b SCENE.blend --python .../extensions/user_default/silhouette_bake/batch.py -- ...``).

Options and defaults
    Every setting of the panel has a flag (``property_flags()`` in ``addon/cli/arguments.py`` maps each property of
    ``scene.silhouette_bake`` to its flag; tests/test_cli_parity.py fails on a property without
    one).  A flag not given falls back to the file's Silhouette Bake setting where the file set it
    (``is_property_set``), then to Blender's own setting where it has one (``CYCLES_FALLBACKS``:
    Properties > Render > Bake margin, target and selected to active with its cage, extrusion and
    distance, Performance > Threads when fixed), then to the
    default below.  report.json's ``settings.sources`` says where each one came from.

    --objects A,B        the objects to bake.  Default: the selected meshes of the scene's view
                         layer; if none is selected, every mesh that has the UV map (--target
                         image) or every mesh (--target vertex)
    --outputs LIST       any of ao, bent_normal, irradiance, vector_irradiance, sh1, or all
                         (the panel's Outputs).  Default: ao
    --target image|vertex  image: float images through a UV map, written as OpenEXR files;
                         vertex (or attribute): point-domain mesh attributes (corners averaged per
                         vertex, as Cycles bakes), saved in a copy of the .blend.  Default: Cycles'
                         bake target (Image Textures, i.e. image, unless changed)
    --image-source new|active-node  new images at --size, or the image of each material's active
                         Image Texture node at its own size (one output only).  Default: new
    --size N or WxH      image size (of each tile with --udim).  Default: 1024
    --udim / --no-udim   new images: one tile per UDIM tile the UV map reaches, files
                         <object>.<output>.<tile>.exr.  Default: no (a tiled image of
                         --image-source active-node is always baked tile by tile)
    --uv-map NAME        the UV map to bake through.  Default: each mesh's active UV map
    --resolution K       the core's resolution K (2-4096) or a preset name (draft, medium, high,
                         very_high, ultra).  Default: the scene's Silhouette Bake quality if it
                         was set in the file, else the panel's default, High (K = 64)
    --margin N           texels filled around UV islands.  Default: Cycles' bake margin (16)
    --margin-type adjacent-faces|extend|scene  Blender's margin types (``addon/margins.py``).
                         Default: Cycles' bake margin type (adjacent-faces unless changed)
    --anti-aliasing adaptive|every-texel  adaptive: one point per texel, then N x N points in
                         Cycles' footprint where the result changes within a texel faster than
                         the quality allows (``addon/antialiasing.py``); every-texel: N x N points
                         in every texel.  Default: adaptive
    --texel-samples N    N x N shade points per anti-aliased texel (1 to 8; 1: one point per
                         texel).  Default: 4
    --texel-footprint texel|cycles  every-texel: where those points lie, over the whole texel or
                         over Cycles' quarter-texel jitter box.  Default: texel
    --layout per-object|atlas|shared-uv, --atlas-name NAME  new images per object, one atlas
                         shared by the objects (each in a rectangle of its own, written as the UV
                         map sb_atlas) or one image through their shared UV map, named NAME.
                         Default: per-object, Atlas
    --texel-density T    texels per metre: each image (or rectangle of the atlas) sized from the
                         object's surface area.  Default: 0 (--size as given)
    --format F           exr32, exr16, png8, png16 or tiff16 (``addon/image_formats.py``; the
                         README's table says what each output looks like in each).  Default: exr32
    --bent-normal-encoding signed|opengl|directx  bent normals in images and files: signed, or a
                         normal map's 0.5 + 0.5 with OpenGL's or DirectX's green.  Default: signed
    --pack R=ao,G=keep,B=0.5  channel packing (``addon/channel_packing.py``): each of R, G, B, A
                         takes an output (or one of its values, irradiance.G), a number or keep;
                         image targets write <object>.packed.<ext> and the image <object>_packed,
                         vertex targets the colour attribute <prefix>packed
    --pack-into NAME     pack into this existing image (at its size) or colour attribute,
                         keeping the channels not named
    --write-exr / --no-write-exr  whether the OpenEXR files are written.  Default: yes (the panel's
                         Write OpenEXR is ignored unless the file set it); --no-write-exr needs
                         --save-blend, where the images are packed
    --out DIR            where files go (the panel's OpenEXR Folder).  Default: bake_output/ next to
                         the .blend
    --attribute-domain point|corner, --attribute-prefix PREFIX  vertex targets: one value per vertex
                         or per face corner, attribute names PREFIX<output>.  Default: point, sb_
    --bent-normal-space world|object|tangent  tangent: the UV map's tangent space as Blender's
                         normal maps.  Default: world
    --irradiance-space world|tangent  axes of vector irradiance and SH (tangent: the orthonormal
                         tangent frame).  Default: world
    --selected-to-active / --no-selected-to-active  bake --source into the target (--objects, one,
                         default the active object).  Default: Cycles' Selected to Active
    --source A,B         the sources.  Default: the other selected meshes (a selected cage is not one)
    --cage OBJ, --use-cage / --no-use-cage, --extrusion D, --max-ray-distance D  Cycles' Cage,
                         Cage Object, Extrusion and Max Ray Distance (0 = unlimited).  Default:
                         Cycles' settings in the file
    --ao-distance D      how far occluders count for AO and bent normal, in scene units (inf or
                         unbounded: at any distance; 0: nothing occludes, as in Cycles).  Default:
                         the scene's Silhouette Bake AO Distance if it was set in the file, else
                         the world's AO distance (World > Ambient Occlusion > Distance), which
                         Cycles' AO bake uses.  Irradiance, vector irradiance and SH are unbounded
    --save-blend PATH    vertex: where the .blend with the attributes goes.  Default:
                         DIR/<name>.baked.blend (the input is never overwritten unless PATH is the
                         input, given explicitly).  image: also save a .blend with the baked
                         images packed into it (32-bit float), only when given
    --threads N          core threads.  Default (or 0): Blender's render threads if they are
                         fixed, else all cores (the panel's Threads means the same)
    --sh-order N         order of transfer, transfer_cosine and sh: bands l = 0 .. N-1, N^2 coefficients
                         (2 to 16, default 2); real SH, Sloan's normalisation, Condon-Shortley phase
    --sh-layout sloan|unity|unreal|godot  how sh is stored (docs/sh.md): Blender's axes and Sloan's
                         normalisation, or Unity's SphericalHarmonicsL2 / Unreal's FSHVectorRGB3
                         (order 3) / Godot's packed L1 (order 2) in the engine's axes
    --glossy-roughness-from material|setting, --glossy-roughness R  the glossy output's roughness:
                         each face's Principled or Glossy BSDF, or R everywhere (default 0.5)
    --lights scene|none  scene: the scene's lamps (sun, point, spot, area) and emissive materials add
                         to irradiance, vector irradiance and SH, with soft shadows, as in Cycles'
                         Diffuse bake; none: the world's light alone.  Default: the scene's
                         Silhouette Bake Lights if set in the file, else scene
    --shading-normals material|mesh   material: where a material tilts the normal (Bump, Normal
                         Map, any node tree into a shader's Normal), every output is integrated
                         around that normal, as Cycles' bakes are (Blender's one-sample Normal bake
                         evaluates it); mesh: the mesh's normal.  Default: the file's setting, else
                         material
    --transparency material|opaque    material: occluders let light through as their alpha and
                         Transparent BSDFs do in Cycles' shadows (alpha 0: not at all; alpha in
                         between: attenuated, for up to 3 planar occluders; alpha textures: cut
                         out as exact geometry); opaque: every occluder blocks.  Default: the
                         file's setting, else material
    --previews           also write DIR/<object>.<output>.png: 8-bit previews (``addon/previews.py``)

Farms (``addon/farm/``, docs/farm.md)
    --shard I/N          bake shard I of N (0-based): a run of the shade points along the core's
                         Morton curve, cut where the expected cost is even; writes
                         DIR/shards/<request>.<I>-of-<N>.npz and .json (a manifest naming the
                         request, the .blend's checksum and the shard), no final file
    merge DIR            once all N are there: the files and report.json exactly as one run writes
                         them (report.json adds ``farm``, per-shard timings); missing, duplicate,
                         foreign or mismatched shards are refused (exit 2, one line naming them).
                         The shards are removed with the commit unless --keep-shards
    --shards N --openjd JOB.yaml  write an Open Job Description template (a Bake step of N tasks,
                         a Merge step after it) instead of baking

What is written
    DIR/<object>.<output>.exr   image targets: 32-bit float, ZIP, channels as in ``addon/outputs.py``
                                plus A (1 where a texel holds a value), top-down as Blender's
                                Image.save_render stores a baked image.  <object> keeps letters,
                                digits and ``._-+``; other characters become ``_``.  Other formats:
                                .exr (half), .png, .tif (``addon/image_formats.py``); an atlas or
                                shared UV map: <atlas>.<output>.<ext>; a packing <object>.packed.<ext>
    DIR/<object>.<output>.<tile>.exr  UDIM tiles (--udim, or a tiled image with --image-source
                                active-node): one file per tile, 1001 + u + 10 v, each its own size
                                and margin; an object that bakes one output into several images
                                (materials with different images) adds .<image> before .<tile>/.exr
    DIR/<object>.<output>.png   with --previews (one per file, named alike; .preview.png beside a PNG file)
    DIR/<object>.<output>.render.png  with --previews: the model with the bake on it (its preview
                                colours, emission only), rendered by Cycles from the front right
    DIR/report.json             what the run did (below); written last, with the others
    the --save-blend .blend     vertex targets (attributes ``sb_<output>``, see ``addon/outputs.py``)

Exit status: 0 success; 2 bad arguments (unknown option or value, missing or unreadable .blend,
unknown object, not a mesh, no such UV map, output folder or --save-blend not writable, no mesh to
bake); 1 the bake failed (the engine's errors, disk full, anything unexpected); 128 + the signal
(130 SIGINT, 143 SIGTERM, 129 SIGHUP) when interrupted.  Every failure prints one line on stderr,
``silhouette-bake: error: ...``.  Progress goes to stderr (a bar on a terminal, else a line every
10 % or 2 s); the plan to stderr; the list of what was written to stdout.  Under a real Blender,
a SCENE.blend given to Blender itself (before --python) that it cannot read stops Blender before
this script runs (its own message on stdout, status 1); given after ``--``, the script opens it
and a missing or unreadable file gets status 2 and the line above.

All or nothing (``addon/staging.py``)
    Everything is written into DIR/.silhouette-bake-<pid>-<token>.tmp/ and renamed into place
    together at the end, so a failed or interrupted bake (SIGINT, SIGTERM, SIGHUP) leaves the
    previous outputs untouched and no temporary file.  Files of an earlier run are replaced only
    by a successful bake of the same object and output (its stale preview is removed when this
    run writes none); other files in DIR are left alone.  A SIGKILLed run leaves at most its
    staging folder (and a ``.<name>.silhouette-bake-<pid>-<token>.tmp.blend`` beside
    --save-blend, recorded in the staging folder); the next run into DIR removes them, or finishes
    the renames if the kill came during them (a journal is written first).  Signals that arrive
    during the renames take effect after them.

report.json (``"format": 1``)
    format, status ("complete"), run {id, started, finished, command, arguments, cwd},
    versions {blender, blender_binary, python, numpy, openimageio, core, addon},
    input {blend_file, scene}, output_folder, saved_blend,
    settings {outputs, target, width, height, uv_map, quality, resolution, quality_source, margin,
    margin_type, samples_per_axis, threads, attribute_domain, attribute_prefix, bent_normal_space, previews,
    ao_distance_source, image_source, texel_footprint, antialiasing, write_exr,
    properties {every panel property: its value},
    sources {every panel property: "--flag", "scene", "Blender (render.bake.margin)" or "default"}},
    objects_source, antialiasing {texels, probed, refined, extra_points, samples_per_axis,
    texel_tolerance, candidate_tolerance} (null unless adaptive), plan {outputs, quality, resolution,
    world_kind, world_description,
    occluder_objects, occluder_instances, occluder_triangles, skipped_objects, threads,
    ao_distance {value (scene units, null = unbounded), unbounded, source} (null without AO or bent normal),
    estimated_seconds, estimate_basis, estimated_seconds_from_triangles, expected_error,
    not_computed, warnings, lines, left_out [{object, role (occluder, target or source), left_out,
    triangles, instances, reasons {reason: triangles}, line}]: triangles that cannot be used
    (``addon/mesh_checks.py``), one record per object and role},
    expected_error {text, resolution, ao_rmse, irradiance_relative_rmse, source},
    objects [{name, shade_points, core_seconds, destination, outputs [{output, label,
    expected_error {metric, value, measured_for}, and file, path, channels, width, height,
    preview, render, files [{file, path, image, tile, width, height, preview, format}] (image: file, path, width,
    height and preview are those of the only file, null where there are several, as for UDIM
    tiles) or attributes, attribute_type, domain, blend_file (vertex)}; with --pack an entry
    {output: packed, label, pack, file, ...}], and for selected to
    active sources, missed_texels, sampled_texels (or _corners)}],
    shade_points, core_path, timings {open, prepare, world, compute, write, outputs, total},
    warnings, recovered; and after a merge, farm {request, count, shards [{index, points, start,
    stop, expected_share, host, started, finished, timings {open, prepare, world, scene,
    partition, integrate, write, total}, versions}], machine_seconds, integrate_seconds {sum, max,
    mean}, kept_shards} (timings.compute is then the shards' integration, summed).
    ``core_seconds`` is measured from the core's progress reports (one every ~0.15 s), linearly
    interpolated within the report in which one object's shade points end and the next begin.

Testing aid: SILHOUETTE_BAKE_PAUSE_BEFORE_COMMIT=S waits S seconds after everything is staged and
before the renames (tests kill the run there).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

# Only the standard library at import time: ``python3 -m addon.batch`` may run in a Python
# without bpy or numpy and then re-runs itself with the project's virtual environment.
if __package__:  # imported as a package's module; run as a plain script it imports itself (the end)
    from .cli.arguments import MAX_RESOLUTION, parser, property_flags, script_arguments  # noqa: F401
    from .cli.errors import (EXIT_FAILED, EXIT_OK, EXIT_USAGE, PROG, BatchError, Interrupted,  # noqa: F401
                             UsageError, one_line)
    from .cli.progress import Progress  # noqa: F401
    from .cli.properties import (CLI_DEFAULTS, CYCLES_FALLBACKS, DEFAULT_OUT,  # noqa: F401
                                 ResolvedSettings, resolve_properties)
    from .cli.report import REPORT_FORMAT, REPORT_NAME  # noqa: F401
    from .cli.run import PAUSE_ENV, Run  # noqa: F401
    from .cli.scene import blend_arguments, in_blender_binary, open_blend  # noqa: F401
    from .output_files import file_name, file_stem  # noqa: F401
    from .cli.signals import Signals

DEBUG_ENV = "SILHOUETTE_BAKE_DEBUG"
REEXEC_ENV = "SILHOUETTE_BAKE_BATCH_REEXEC"


def _ensure_bpy(argv: list[str]) -> None:
    """Without bpy in this Python, re-run with the project's .venv (once), else UsageError."""
    try:
        import bpy  # noqa: F401
        return
    except ImportError as error:
        problem = error
    root = Path(__file__).resolve().parent.parent
    venv_python = root / ".venv" / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
    if (venv_python.exists() and not os.environ.get(REEXEC_ENV)
            and Path(sys.prefix).resolve() != (root / ".venv").resolve()):
        os.environ[REEXEC_ENV] = "1"
        sys.stdout.flush()
        sys.stderr.flush()
        command = [str(venv_python), str(Path(__file__).resolve()), *argv]
        if os.name == "nt":  # Windows has no exec: os.execv would start a second process and return at once
            import subprocess

            sys.exit(subprocess.run(command).returncode)
        os.execv(str(venv_python), command)
    raise UsageError(f"this Python ({sys.executable}) cannot import bpy ({problem}); run "
                     "'python3 build.py setup' and use .venv/bin/python, or run inside Blender")


def main(argv: list[str] | None = None, stdout=None, stderr=None) -> int:
    """Run a batch bake; returns the exit status (see the module docstring)."""
    stdout = stdout if stdout is not None else sys.stdout
    stderr = stderr if stderr is not None else sys.stderr
    signals = Signals()
    signals.install()
    run = None
    try:
        if argv is None:
            try:
                in_blender = in_blender_binary()
            except ImportError:
                in_blender = False
            argv = script_arguments(sys.argv[1:] if not in_blender else sys.argv, in_blender)
        argv = list(argv)
        _ensure_bpy(argv)
        from . import farm

        try:
            if argv[:1] == ["merge"]:  # merge DIR: the files of a sharded bake (addon/farm/merge.py)
                run = farm.merge_run(argv, signals, stdout, stderr)
                return run.execute()
            options = parser().parse_args(argv)
        except SystemExit as done:  # --help
            return int(done.code or 0)
        run = farm.run_for(options, argv, signals, stdout, stderr) or Run(options, argv, signals, stdout, stderr)
        return run.execute()
    except UsageError as error:
        print(f"{PROG}: error: {one_line(error)}", file=stderr, flush=True)
        return EXIT_USAGE
    except BatchError as error:
        print(f"{PROG}: error: {one_line(error)}", file=stderr, flush=True)
        return EXIT_FAILED
    except Interrupted as interrupted:
        print(f"{PROG}: error: interrupted by {interrupted.name}; nothing was written", file=stderr, flush=True)
        return 128 + interrupted.signum
    except Exception as error:  # noqa: BLE001 - one line, not a traceback (unless asked for)
        if os.environ.get(DEBUG_ENV):
            import traceback

            traceback.print_exc()
        print(f"{PROG}: error: unexpected {type(error).__name__}: {one_line(error)} "
              f"(set {DEBUG_ENV}=1 for the traceback)", file=stderr, flush=True)
        return EXIT_FAILED
    finally:
        if run is not None:
            run.cleanup()
        signals.restore()


# --------------------------------------------------------------------------- as a script

def _import_own_package():
    """This file's package, imported as a package: an already imported one (an enabled
    extension, ``bl_ext.<repo>.silhouette_bake``), else this folder under its own name."""
    import importlib.util

    here = Path(__file__).resolve().parent
    for name, module in list(sys.modules.items()):
        paths = getattr(module, "__path__", None) or []
        if any(Path(p).resolve() == here for p in paths if isinstance(p, str)):
            return importlib.import_module(name + ".batch")
    name = here.name if here.name not in sys.modules and here.name.isidentifier() else "_silhouette_bake_batch"
    spec = importlib.util.spec_from_file_location(name, here / "__init__.py", submodule_search_locations=[str(here)])
    package = importlib.util.module_from_spec(spec)
    sys.modules[name] = package
    spec.loader.exec_module(package)
    return importlib.import_module(name + ".batch")


def _one_blas_thread() -> None:
    """One OpenBLAS thread in a bake process, unless the user chose a number.  The bake's numpy
    work is elementwise or products with 3 x 3 matrices, memory-bound, and batched small
    solves that call LAPACK once per matrix: OpenBLAS's threads do not speed those up, while they
    cost a hand-over per call and spin after it on the cores the core's own threads integrate on.
    OpenBLAS reads the variable once, when numpy loads, so this runs before anything imports
    numpy (inside Blender numpy is loaded already and this changes nothing)."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


if __name__ == "__main__":
    _one_blas_thread()
    if __package__:  # python3 -m addon.batch
        status = main()
    else:            # blender --python addon/batch.py, or python3 addon/batch.py
        status = _import_own_package().main()
    if status:       # inside Blender, 0 lets it go on with its other arguments
        sys.exit(status)
