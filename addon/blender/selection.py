"""Who takes part in a bake: the targets, and for selected to active the sources and the cage
(Cycles' rules: the target is the active object, the sources the other selected meshes)."""
from __future__ import annotations

from dataclasses import dataclass, field

import bpy

from . import export
from .errors import BakeError


def _targets(view_layer, targets):
    try:
        return export.resolve_targets(view_layer, targets)
    except ValueError as error:
        raise BakeError(str(error)) from None


@dataclass
class Selection:
    """Who takes part: the targets; for selected to active also the sources and the cage."""

    targets: list
    sources: list = field(default_factory=list)
    cage: object = None

    @property
    def hidden(self) -> set:
        """Objects the bake hides from the occluders (selected to active: the target and cage)."""
        if not self.sources:
            return set()
        return {ob.name for ob in self.targets} | ({self.cage.name} if self.cage is not None else set())

    @property
    def shown(self) -> set:
        return {ob.name for ob in self.sources}

    def describe(self, settings) -> str:
        """The plan's words for where a selected-to-active bake takes its values from."""
        names = ", ".join(ob.name for ob in self.sources)
        if self.cage is not None:
            start = f"from the cage {self.cage.name!r}"
        else:
            start = f"extruded {settings.cage_extrusion:g} m"
            if settings.use_cage:
                start += " along smooth normals (cage)"
        reach = (f"max ray distance {settings.max_ray_distance:g} m" if settings.max_ray_distance > 0
                 else "unlimited rays")
        return f"from {names} (selected to active: rays {start}, {reach})"


def _named_meshes(names, what: str) -> list:
    found = []
    for item in ([names] if isinstance(names, (str, bpy.types.Object)) else names):
        ob = bpy.data.objects.get(item) if isinstance(item, str) else item
        if ob is None:
            raise BakeError(f"no object named {item!r} (given as {what})")
        if ob.type != "MESH":
            raise BakeError(f"{ob.name!r} is a {ob.type.lower()} object; {what} must be meshes")
        if ob not in found:
            found.append(ob)
    return found


def select(view_layer, settings, targets, sources) -> Selection:
    """The targets (and sources and cage) of a bake; raises BakeError saying what is missing.

    Selected to active, as in Cycles: the target is the active object (or the one named), the
    sources the other selected meshes (or those named; a selected cage object is not one)."""
    if not settings.use_selected_to_active:
        if sources:
            raise BakeError("source objects were given but Selected to Active is off: turn it on, or leave the "
                            "sources out")
        return Selection(_targets(view_layer, targets))
    if targets is None:
        active = view_layer.objects.active
        if active is None or active.type != "MESH":
            raise BakeError("Selected to Active bakes into the active object: make the low-poly mesh active and "
                            "select the high-poly sources too")
        chosen = [active]
    else:
        chosen = _targets(view_layer, targets)
    if len(chosen) != 1:
        raise BakeError(f"Selected to Active bakes into one target (the active object), not {len(chosen)}: bake "
                        "the others one at a time")
    target = chosen[0]
    cage = None
    if settings.cage_in_use:
        cage = bpy.data.objects.get(settings.cage_object)
        if cage is None or cage.type != "MESH":
            raise BakeError(f"no valid cage object: {settings.cage_object!r} is not a mesh object; choose another "
                            "or clear Cage Object")
        if cage == target:
            raise BakeError(f"the cage object {cage.name!r} is the target itself; choose a copy of it")
    if sources is None:
        found = [ob for ob in export.selected_mesh_objects(view_layer) if ob != target and ob != cage]
    else:
        found = _named_meshes(sources, "sources")
    if target in found:
        raise BakeError(f"{target.name!r} is the target of the bake; it cannot also be one of its sources")
    if not found:
        raise BakeError(f"Selected to Active needs source objects to bake into {target.name!r}: select them as well "
                        "(the target stays active), or name them")
    return Selection([target], found, cage)


def check_cage(selection: Selection, depsgraph) -> None:
    """Cycles' rule: a cage object has the target's faces (after modifiers)."""
    if selection.cage is None:
        return
    target = selection.targets[0].evaluated_get(depsgraph).data
    cage = selection.cage.evaluated_get(depsgraph).data
    if len(target.polygons) != len(cage.polygons) or len(target.loops) != len(cage.loops):
        raise BakeError(f"invalid cage object {selection.cage.name!r}: it must have the same faces as the target "
                        f"{selection.targets[0].name!r} ({len(cage.polygons)} faces and {len(cage.loops)} corners, "
                        f"the target {len(target.polygons)} and {len(target.loops)}); use a moved copy of it")
