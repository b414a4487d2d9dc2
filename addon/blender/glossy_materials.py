"""The glossy output's roughness per face, from the targets' materials (bpy layer).

A face's roughness is the Roughness of the Principled BSDF or Glossy BSDF that feeds its
material's active output (as an unlinked value); a material without one, a Roughness driven by a
node, a face without a material, or Roughness = Setting take the bake's ``glossy_roughness``.
What each material gave, and the SH order that roughness needs (``addon/glossy.py``), goes into
the plan.
"""
from __future__ import annotations

import bpy
import numpy as np

from .. import glossy, planning

_BSDFS = ("BSDF_PRINCIPLED", "BSDF_GLOSSY", "BSDF_ANISOTROPIC")


def material_roughness(material) -> tuple[float | None, str]:
    """(roughness or None, where it came from / why not) of a material."""
    if material is None:
        return None, "no material"
    # Blender 5 always uses nodes (and deprecates the flag); 4.x materials may have them off.
    tree = material.node_tree if bpy.app.version >= (5, 0, 0) or material.use_nodes else None
    if tree is None:
        return None, "no node tree"
    outputs = [n for n in tree.nodes if n.type == "OUTPUT_MATERIAL"]
    output = next((n for n in outputs if n.is_active_output), outputs[0] if outputs else None)
    if output is None or not output.inputs["Surface"].is_linked:
        return None, "nothing feeds its Material Output"
    node = output.inputs["Surface"].links[0].from_node
    if node.type not in _BSDFS:
        return None, f"its surface is a {node.bl_label}, not a Principled or Glossy BSDF"
    socket = node.inputs.get("Roughness")
    if socket is None:
        return None, f"its {node.bl_label} has no Roughness"
    if socket.is_linked:
        return None, f"its {node.bl_label}'s Roughness is driven by a node"
    return float(socket.default_value), f"its {node.bl_label}"


def slot_roughness(obj, settings) -> list[tuple[str, float, str]]:
    """(material name, roughness, source) for each material slot of `obj` (one entry for none)."""
    slots = list(obj.material_slots) or [None]
    out = []
    for slot in slots:
        material = slot.material if slot is not None else None
        name = material.name if material is not None else "(none)"
        value, source = (None, "Roughness = Setting") if settings.glossy_roughness_source == "SETTING" \
            else material_roughness(material)
        if value is None:
            out.append((name, settings.glossy_roughness, f"the setting ({source})"))
        else:
            out.append((name, min(max(value, 0.0), 1.0), source))
    return out


def triangle_roughness(obj, mesh, triangle_polygons: np.ndarray, settings) -> np.ndarray:
    """(T,) roughness of each loop triangle of the evaluated `mesh` of `obj`."""
    slots = slot_roughness(obj, settings)
    count = len(mesh.polygons)
    index = np.zeros(count, np.int32)
    if count:
        mesh.polygons.foreach_get("material_index", index)
    values = np.array([r for _, r, _ in slots])
    return values[np.clip(index, 0, len(values) - 1)][np.asarray(triangle_polygons, np.int64)]


def add_to_plan(result, selection, settings) -> None:
    """The plan's SH lines (the orders integrated, and why) and, with selected to active, its
    note on glossy's roughness."""
    result.sh_lines = planning.sh_plan_lines(settings)
    if "glossy" in settings.outputs:
        result.sh_lines.extend(plan_lines(selection.targets, settings))
        if selection.sources:
            result.warnings.append("selected to active: the glossy output takes the glossy roughness setting "
                                   "everywhere (the sources' materials are not read)")


def plan_lines(targets, settings) -> list[str]:
    """The plan's lines on the glossy output: each target material's roughness and its order."""
    lines = []
    seen = set()
    for obj in targets:
        for name, roughness, source in slot_roughness(obj, settings):
            if (name, roughness) in seen:
                continue
            seen.add((name, roughness))
            bands = glossy.bands_for(roughness)
            error = glossy.kernel_error(roughness, bands)
            reason = ("band 1 suffices: costs what irradiance costs" if bands == 2 else
                      f"the fewest bands whose GGX kernel is within {100 * glossy.KERNEL_TOLERANCE:.0f} %")
            if error > glossy.KERNEL_TOLERANCE:
                reason = (f"the most the core integrates; its kernel is {100 * error:.0f} % off (rougher than "
                          f"{_smoothest()} needs no more)")
            lines.append(f"glossy {name!r}: roughness {roughness:.2f} ({source}) -> SH order {bands} "
                         f"(bands 0-{bands - 1}; {reason}; kernel error {100 * error:.1f} %)")
    return lines


def _smoothest() -> str:
    """The lowest roughness that MAX_BANDS bands serve within the tolerance, in words."""
    for step in range(0, 101):
        roughness = step / 100
        if glossy.kernel_error(roughness, glossy.MAX_BANDS) <= glossy.KERNEL_TOLERANCE:
            return f"{roughness:.2f}"
    return "1.00"
