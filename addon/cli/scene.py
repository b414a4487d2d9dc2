"""The .blend side of a run: opening the file and choosing the objects to bake (UsageError for
what is wrong, naming it)."""
from __future__ import annotations

import os
import sys
from pathlib import Path

from .errors import UsageError, one_line


def bpy_module():
    """The bpy module (imported when first needed: the command line starts without it)."""
    import bpy

    return bpy


def in_blender_binary() -> bool:
    """True inside a real Blender (``blender --python``), False with the pip bpy module."""
    return bool(bpy_module().app.binary_path)


def blend_arguments(argv: list[str]) -> list[str]:
    """The .blend files Blender was asked to open (its arguments before ``--``)."""
    before = argv[:argv.index("--")] if "--" in argv else argv
    takes_value = {"--python", "-P", "--python-expr", "--python-text", "-o", "--render-output", "-S", "--scene",
                   "-E", "--engine", "-F", "--render-format", "-t", "--threads", "--app-template", "--addons"}
    found = []
    for i, arg in enumerate(before[1:], start=1):
        if arg.lower().endswith(".blend") and before[i - 1] not in takes_value:
            found.append(arg)
    return found


def open_blend(blend_argument: str | None) -> Path:
    """Make SCENE.blend the open file (opening it unless Blender already did); its path."""
    bpy = bpy_module()
    current = bpy.data.filepath
    if blend_argument is None:
        if in_blender_binary() and current:
            return Path(current)
        if in_blender_binary():
            given = blend_arguments(sys.argv)
            if given:
                raise UsageError(f"cannot read {given[0]}: Blender did not open it (see its message above)")
            raise UsageError("no .blend file: give SCENE.blend to Blender before --python, or after --")
        raise UsageError("the SCENE.blend argument is missing (see --help)")
    path = Path(blend_argument).expanduser().absolute()
    if current and os.path.exists(current) and path.exists() and os.path.samefile(current, path):
        return path
    if not path.exists():
        raise UsageError(f"cannot read {blend_argument}: no such file")
    if path.is_dir():
        raise UsageError(f"cannot read {blend_argument}: it is a folder, not a .blend file")
    try:
        with open(path, "rb") as handle:
            handle.read(1)
    except OSError as error:
        raise UsageError(f"cannot read {blend_argument}: {error.strerror}") from None
    try:
        bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False, use_scripts=False)
    except RuntimeError as error:
        raise UsageError(f"cannot read {blend_argument}: {one_line(error)}") from None
    return path



def _listing(names, limit: int = 8) -> str:
    names = list(names)
    shown = ", ".join(names[:limit]) + (f" and {len(names) - limit} more" if len(names) > limit else "")
    return shown or "none"


def choose_targets(view_layer, scene, blend: Path, objects, image: bool, uv_map: str):
    """(objects to bake, where the choice came from); raises UsageError naming the problem."""
    layer = {ob.name: ob for ob in view_layer.objects}
    meshes = sorted(name for name, ob in layer.items() if ob.type == "MESH")
    if objects:
        chosen = []
        for name in objects:
            ob = layer.get(name)
            if ob is None:
                where = "is not in the view layer of" if name in bpy_module().data.objects else "is not in"
                raise UsageError(f"unknown object '{name}': it {where} scene '{scene.name}' of {blend.name} "
                                 f"(its meshes: {_listing(meshes)})")
            if ob.type != "MESH":
                raise UsageError(f"'{name}' is a {ob.type.lower()} object, not a mesh: only meshes can be baked "
                                 f"(meshes in {blend.name}: {_listing(meshes)})")
            if ob not in chosen:
                chosen.append(ob)
        source = "--objects"
    else:
        chosen = [layer[n] for n in meshes if layer[n].select_get(view_layer=view_layer)]
        source = "the selected meshes"
        if not chosen and image:
            chosen = [layer[n] for n in meshes if _uv_layer(layer[n], uv_map) is not None]
            source = f"all meshes with the UV map '{uv_map}'" if uv_map else "all meshes with a UV map"
        elif not chosen:
            chosen = [layer[n] for n in meshes]
            source = "all meshes"
        if not chosen:
            what = f"the UV map '{uv_map}'" if uv_map else "a UV map"
            raise UsageError(f"nothing to bake: {blend.name} has no selected mesh and no mesh with "
                             f"{what if image else 'faces'}; name the objects with --objects")
    if image:
        for ob in chosen:
            if _uv_layer(ob, uv_map) is None:
                maps = [uv.name for uv in ob.data.uv_layers]
                if uv_map:
                    raise UsageError(f"'{ob.name}' has no UV map '{uv_map}' (its UV maps: {_listing(maps)}): "
                                     "choose another with --uv-map, or leave it out for the active one")
                raise UsageError(f"'{ob.name}' has no UV map: unwrap it in Blender, or bake it with --target vertex")
    return chosen, source


def choose_selected_to_active(view_layer, scene, blend: Path, objects, sources, cage: str):
    """(the target, where it came from, the sources or None) of a selected-to-active bake: the
    target is --objects (one) or the active object, the sources --source or (None) the other
    selected meshes; raises UsageError naming the problem."""
    layer = {ob.name: ob for ob in view_layer.objects}
    meshes = sorted(name for name, ob in layer.items() if ob.type == "MESH")
    if objects:
        if len(objects) != 1:
            raise UsageError(f"--selected-to-active bakes into one target, not {len(objects)} "
                             f"({', '.join(objects)}): bake them one at a time")
        target, how = objects[0], "--objects"
    else:
        active = view_layer.objects.active
        if active is None or active.type != "MESH":
            raise UsageError(f"--selected-to-active: {blend.name} has no active mesh to bake into; name the target "
                             "with --objects")
        target, how = active.name, "the active object"
    for name in (target, *(sources or ())) + ((cage,) if cage else ()):
        ob = layer.get(name)
        if ob is None or ob.type != "MESH":
            what = "not in" if ob is None else f"a {ob.type.lower()} object in"
            raise UsageError(f"'{name}' is {what} scene '{scene.name}' of {blend.name}, not a mesh there "
                             f"(its meshes: {_listing(meshes)})")
    if sources and target in sources:
        raise UsageError(f"'{target}' is the target; it cannot also be given with --source")
    return [layer[target]], how, (list(sources) if sources else None)


def _uv_layer(ob, uv_map: str):
    layers = ob.data.uv_layers
    if uv_map:
        return layers.get(uv_map)
    return layers.active
