"""The scene's lamps and emissive materials, for the core (:mod:`addon.lights`) and for the plan.

Lamps are what Cycles renders: every LIGHT instance of the evaluated depsgraph (instances
included) whose object is rendered, is visible to diffuse rays (Object > Visibility > Ray
Visibility > Diffuse; the Diffuse bake sees nothing else) and has power. A lamp is described by its
Blender settings; :mod:`addon.lights` documents how Cycles turns them into radiance.

What is not supported is said, never dropped silently:

- *Light linking* (Object > Shading > Light Linking): ignored; the plan says that the lamp lights
  every target and every occluder shadows it.
- *Lamps with a node tree*: an Emission node with constant Color and Strength folds in exactly;
  anything else (an IES Texture, textures, blackbody nodes) is not supported: the lamp is baked as if
  it had no node tree, and the plan says so.
- *Portals* (area lamps with Portal on) emit nothing and are skipped.

Emissive materials: a mesh face whose material emits a constant colour (an Emission shader, or a
Principled BSDF's Emission Color x Emission Strength, through Add and Mix Shader nodes with
constant factors) is a polygonal lamp of that radiance on both sides (Cycles' emission is
two-sided): planar convex faces as one polygon, others as their triangles. Emission that depends on
a texture or any other linked input is listed in the plan as not baked.

Lamps that cannot reach any target are skipped and listed: an area lamp facing away from every
target, a spot whose cone misses them all. The plan lists each lamp and how it is computed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .. import lights as lamp_types
from .world import linked_from

#: Shader nodes whose emission the bake follows.
_PASS_THROUGH = ("ADD_SHADER", "MIX_SHADER")


@dataclass
class LightPlan:
    """The lamps of a bake and what the plan says about them."""

    lights: list = field(default_factory=list)        # addon.lights objects for the core (with arrays)
    lines: list = field(default_factory=list)         # one line per lamp or emissive material
    warnings: list = field(default_factory=list)      # what is not supported
    lamps: int = 0                                    # lamps baked
    region_lamps: int = 0                             # ... of which with an extent (soft shadows)
    emissive_faces: int = 0                           # emissive polygons baked

    @property
    def count(self) -> int:
        """Lamps and emissive polygons that light the bake."""
        return self.lamps + self.emissive_faces

    def summary(self) -> str:
        """One line for the plan."""
        if not self.count:
            return "none"
        parts = []
        if self.lamps:
            parts.append(f"{self.lamps} lamp{'s' if self.lamps != 1 else ''} ({self.region_lamps} with soft shadows, "
                         f"{self.lamps - self.region_lamps} with no extent)")
        if self.emissive_faces:
            parts.append(f"{self.emissive_faces} emissive polygon{'s' if self.emissive_faces != 1 else ''}")
        return ", ".join(parts)


def _matrix(inst) -> np.ndarray:
    return np.array(inst.matrix_world, dtype=np.float64)


def _fmt(value: float) -> str:
    return f"{value:.3g}"


def _colour_text(colour) -> str:
    c = [float(x) for x in colour]
    return "" if all(abs(x - 1.0) < 1e-6 for x in c) else f", colour ({_fmt(c[0])}, {_fmt(c[1])}, {_fmt(c[2])})"


def _node_emission(tree, output_types=("OUTPUT_LIGHT",)):
    """(RGB factor, None) for a tree whose output is a constant Emission, (None, why) otherwise;
    ((0, 0, 0), None) when the output is unlinked."""
    outputs = [n for n in tree.nodes if n.type in output_types and getattr(n, "target", "ALL") in ("ALL", "CYCLES")]
    output = next((n for n in outputs if n.is_active_output), outputs[0] if outputs else None)
    if output is None:
        return np.zeros(3), None
    shader, _ = linked_from(output.inputs["Surface"])
    if shader is None:
        return np.zeros(3), None
    if any(n.type == "TEX_IES" and not n.mute for n in tree.nodes):
        return None, "it has an IES profile (IES Texture node)"
    if shader.mute or shader.type != "EMISSION":
        return None, f"its node tree ends in a {shader.bl_label} node"
    for name in ("Color", "Strength"):
        if shader.inputs[name].is_linked:
            return None, f"its Emission node's {name} is linked"
    colour = np.asarray(shader.inputs["Color"].default_value[:3], float)
    return colour * float(shader.inputs["Strength"].default_value), None


def _lamp_radiance_factor(data):
    """Colour x 2^exposure x temperature colour x node tree factor; and a warning or None."""
    colour = np.asarray(data.color[:3], float) * 2.0 ** float(getattr(data, "exposure", 0.0))
    if getattr(data, "use_temperature", False):
        colour = colour * np.asarray(data.temperature_color[:3], float)
    warning = None
    if getattr(data, "use_nodes", False) and data.node_tree is not None:
        factor, why = _node_emission(data.node_tree)
        if factor is None:
            warning = f"{why}: node trees other than a constant Emission are not supported; baked as if it had none"
        else:
            colour = colour * factor
    return colour, warning


def _casts_shadow(data) -> bool:
    """Cast Shadow: Light.use_shadow since Blender 5.0, Cycles' own cast_shadow before."""
    cycles = getattr(data, "cycles", None)
    if cycles is not None and hasattr(cycles, "cast_shadow"):
        return bool(cycles.cast_shadow)
    return bool(getattr(data, "use_shadow", True))


def _target_sphere(targets, depsgraph):
    """(centre, radius) of a sphere around every target (from their bounding boxes)."""
    corners = []
    for ob in targets:
        evaluated = ob.evaluated_get(depsgraph)
        m = np.array(evaluated.matrix_world, dtype=np.float64)
        box = np.array(evaluated.bound_box, dtype=np.float64)
        corners.append(box @ m[:3, :3].T + m[:3, 3])
    if not corners:
        return None
    points = np.concatenate(corners)
    lo, hi = points.min(axis=0), points.max(axis=0)
    return 0.5 * (lo + hi), 0.5 * float(np.linalg.norm(hi - lo))


def _unreachable(lamp, sphere) -> str | None:
    """Why a lamp's light cannot reach the targets' bounding sphere, or None."""
    if sphere is None:
        return None
    centre, radius = sphere
    if isinstance(lamp, lamp_types.AreaLight):
        m = np.asarray(lamp.matrix, float)[:3, :3]
        emitting = -m[:, 2] / np.linalg.norm(m[:, 2])
        if (centre - np.asarray(lamp.position)) @ emitting < -radius:
            return "it faces away from every target"
    if isinstance(lamp, lamp_types.SpotLight):
        # The lit region lies inside the cone widened by the lamp's radius: test the sphere against it.
        m = np.asarray(lamp.matrix, float)[:3, :3]
        axis = -m[:, 2] / np.linalg.norm(m[:, 2])
        # A non-uniform scale stretches the cone: bound its half angle by the stretch.
        singular = np.linalg.svd(m, compute_uv=False)
        stretch = float(singular.max() / singular.min())
        half = min(math.pi / 2, math.atan(math.tan(min(0.5 * lamp.spot_size, 1.5607)) * stretch))
        to = centre - np.asarray(lamp.position)
        distance = float(np.linalg.norm(to))
        reach = radius + lamp.radius
        if distance > reach and half < math.pi / 2:
            angle = math.acos(np.clip(to @ axis / distance, -1, 1))
            if angle - math.asin(min(1.0, reach / distance)) > half:
                return "its cone misses every target"
    return None


def _describe_lamp(data, kind: str) -> str:
    if kind == "SUN":
        angle = math.degrees(data.angle)
        return f"sun, {_fmt(data.energy)} W/m^2" + (f", angle {_fmt(angle)} deg" if data.angle > 0 else "")
    radius = float(getattr(data, "shadow_soft_size", 0.0))
    if kind in ("POINT", "SPOT"):
        text = f"{kind.lower()}, {_fmt(data.energy)} W"
        if radius > 0:
            text += f", radius {_fmt(radius)} m" + ("" if data.use_soft_falloff else ", no soft falloff")
        if kind == "SPOT":
            text += f", size {_fmt(math.degrees(data.spot_size))} deg, blend {_fmt(data.spot_blend)}"
        return text
    size = f"{_fmt(data.size)} x {_fmt(data.size_y)}" if data.shape in ("RECTANGLE", "ELLIPSE") else _fmt(data.size)
    text = f"area {data.shape.lower()} {size} m, {_fmt(data.energy)} W"
    if data.spread < math.pi - 1e-6:
        text += f", spread {_fmt(math.degrees(data.spread))} deg"
    return text


def _lamp(data, kind: str, matrix: np.ndarray, colour: np.ndarray, cast_shadow: bool):
    """The addon.lights object for a Blender lamp."""
    position = tuple(matrix[:3, 3])
    linear = matrix[:3, :3]
    normalize = bool(getattr(data, "normalize", True))
    if kind == "SUN":
        direction = -linear[:, 2]
        return lamp_types.Sun(direction=tuple(direction), strength=float(data.energy), angle=float(data.angle),
                              colour=tuple(colour), cast_shadow=cast_shadow, normalize=normalize)
    if kind == "POINT":
        return lamp_types.PointLight(position=position, power=float(data.energy), radius=float(data.shadow_soft_size),
                                     soft_falloff=bool(data.use_soft_falloff), colour=tuple(colour),
                                     cast_shadow=cast_shadow, normalize=normalize)
    if kind == "SPOT":
        return lamp_types.SpotLight(position=position, power=float(data.energy), radius=float(data.shadow_soft_size),
                                    soft_falloff=bool(data.use_soft_falloff), colour=tuple(colour),
                                    cast_shadow=cast_shadow, normalize=normalize, matrix=linear.copy(),
                                    spot_size=float(data.spot_size), spot_blend=float(data.spot_blend))
    return lamp_types.AreaLight(position=position, matrix=linear.copy(), power=float(data.energy), shape=data.shape,
                                size=float(data.size), size_y=float(data.size_y), spread=float(data.spread),
                                colour=tuple(colour), cast_shadow=cast_shadow, normalize=normalize)


def _has_extent(lamp) -> bool:
    if isinstance(lamp, lamp_types.Sun):
        return lamp.angle > 0
    if isinstance(lamp, lamp_types.PointLight):
        return lamp.radius > 0
    if isinstance(lamp, lamp_types.AreaLight):
        return lamp.spread > 0
    return True


# --------------------------------------------------------------------------- emission

def _shader_emission(node, depth: int = 0):
    """(RGB radiance, None) of a shader node's emission if constant, (None, why) if not."""
    if node is None or depth > 32:
        return np.zeros(3), None
    if node.mute:
        return None, f"a muted {node.bl_label} node"
    if node.type == "EMISSION":
        for name in ("Color", "Strength"):
            if node.inputs[name].is_linked:
                return None, f"its Emission node's {name} is linked"
        colour = np.asarray(node.inputs["Color"].default_value[:3], float)
        return colour * float(node.inputs["Strength"].default_value), None
    if node.type == "BSDF_PRINCIPLED":
        colour, strength = node.inputs.get("Emission Color"), node.inputs.get("Emission Strength")
        if colour is None or strength is None:
            return np.zeros(3), None
        if not strength.is_linked and float(strength.default_value) == 0.0:
            return np.zeros(3), None
        if colour.is_linked or strength.is_linked:
            return None, "its Principled BSDF's emission is linked"
        return np.asarray(colour.default_value[:3], float) * float(strength.default_value), None
    if node.type == "ADD_SHADER":
        total = np.zeros(3)
        for socket in node.inputs:
            source, _ = linked_from(socket)
            value, why = _shader_emission(source, depth + 1)
            if value is None:
                return None, why
            total += value
        return total, None
    if node.type == "MIX_SHADER":
        fac = node.inputs[0]
        a, _ = linked_from(node.inputs[1])
        b, _ = linked_from(node.inputs[2])
        ea, why_a = _shader_emission(a, depth + 1)
        eb, why_b = _shader_emission(b, depth + 1)
        if ea is None or eb is None:
            return None, why_a or why_b
        if not np.any(ea) and not np.any(eb):
            return np.zeros(3), None
        if fac.is_linked:
            return None, "its Mix Shader's factor is linked"
        t = float(fac.default_value)
        return (1 - t) * ea + t * eb, None
    if node.type in ("GROUP",):
        return None, "a node group feeds its output"
    return np.zeros(3), None  # BSDFs and the like emit nothing


def material_emission(material):
    """(RGB radiance, None) if `material` emits a constant colour (zeros if nothing), else (None,
    why it cannot be baked)."""
    if material is None or material.node_tree is None:
        return np.zeros(3), None
    tree = material.node_tree
    outputs = [n for n in tree.nodes if n.type == "OUTPUT_MATERIAL" and n.target in ("ALL", "CYCLES")]
    output = next((n for n in outputs if n.is_active_output), outputs[0] if outputs else None)
    if output is None:
        return np.zeros(3), None
    shader, _ = linked_from(output.inputs["Surface"])
    return _shader_emission(shader)


def _read(collection, name, count, dtype, width=1):
    out = np.empty(count * width, dtype)
    if count:
        collection.foreach_get(name, out)
    return out.reshape(-1, width) if width > 1 else out


def _face_polygons(mesh, faces, matrix):
    """World-space vertex loops of the given polygons: planar convex ones whole, others as triangles."""
    co = _read(mesh.vertices, "co", len(mesh.vertices), np.float64, 3)
    co = co @ matrix[:3, :3].T + matrix[:3, 3]
    loop_start = _read(mesh.polygons, "loop_start", len(mesh.polygons), np.int64)
    loop_total = _read(mesh.polygons, "loop_total", len(mesh.polygons), np.int64)
    loop_vertex = _read(mesh.loops, "vertex_index", len(mesh.loops), np.int64)
    out = []
    for f in faces:
        ring = co[loop_vertex[loop_start[f]:loop_start[f] + loop_total[f]]]
        if len(ring) < 3:
            continue
        if len(ring) == 3 or _planar_convex(ring):
            out.append(ring)
        else:
            for k in range(1, len(ring) - 1):  # a fan: Blender's n-gons are close to convex
                out.append(np.array([ring[0], ring[k], ring[k + 1]]))
    return out


def _planar_convex(ring) -> bool:
    normal = np.zeros(3)
    for i in range(len(ring)):
        normal += np.cross(ring[i], ring[(i + 1) % len(ring)])
    size = np.linalg.norm(normal)
    if not size > 0:
        return False
    normal /= size
    extent = float(np.ptp(ring, axis=0).max())
    if np.abs((ring - ring[0]) @ normal).max() > 1e-6 * extent:
        return False
    for i in range(len(ring)):
        a, b, c = ring[i], ring[(i + 1) % len(ring)], ring[(i + 2) % len(ring)]
        if np.cross(b - a, c - b) @ normal <= 1e-12 * extent * extent:
            return False
    return True


# --------------------------------------------------------------------------- the scene

def collect(depsgraph, targets=(), arrays: bool = True, hidden=frozenset(), shown=frozenset()) -> LightPlan:
    """The lamps and emissive faces of the evaluated `depsgraph`; with ``arrays=False`` only the
    plan (no face vertex is read, ``lights`` holds the lamps but not the emissive polygons).
    `targets`: the objects the shade points lie on (a lamp that cannot reach them is skipped);
    meshes named in `hidden` emit nothing and those in `shown` emit even when hidden from render
    (a selected-to-active bake's target and cage, and its sources, as for the occluders)."""
    from .export import render_visible_objects

    plan = LightPlan()
    renderable = render_visible_objects(depsgraph.view_layer)
    sphere = _target_sphere(targets, depsgraph)
    skipped = []
    for inst in depsgraph.object_instances:
        ob = inst.object
        if ob.type == "LIGHT":
            _add_lamp(plan, inst, renderable, sphere, skipped)
    _add_emission(plan, depsgraph, renderable, arrays, hidden, shown)
    plan.lines.extend(skipped)
    return plan


def _label(inst) -> str:
    ob = inst.object
    if inst.is_instance and inst.parent is not None:
        return f"{inst.parent.name}/{ob.name}"
    return ob.name


def _add_lamp(plan: LightPlan, inst, renderable, sphere, skipped: list) -> None:
    ob = inst.object
    data = ob.data
    label = _label(inst)
    kind = data.type
    if ob.hide_render or (not inst.is_instance and ob.original.name not in renderable):
        skipped.append(f"Lamp '{label}': skipped (hidden from render)")
        return
    if not ob.visible_diffuse:
        skipped.append(f"Lamp '{label}': skipped (not visible to diffuse rays)")
        return
    if kind not in ("SUN", "POINT", "SPOT", "AREA"):
        skipped.append(f"Lamp '{label}': skipped (lamp type {kind} is not supported)")
        return
    if kind == "AREA" and getattr(data.cycles, "is_portal", False):
        skipped.append(f"Lamp '{label}': skipped (a portal emits no light)")
        return
    colour, warning = _lamp_radiance_factor(data)
    description = _describe_lamp(data, kind) + _colour_text(colour)
    if float(data.energy) <= 0.0 or not np.any(colour > 0):
        skipped.append(f"Lamp '{label}' ({description}): skipped (no power)")
        return
    if warning:
        plan.warnings.append(f"lamp '{label}': {warning}")
    linking = getattr(ob, "light_linking", None)
    if linking is not None and (linking.receiver_collection is not None or linking.blocker_collection is not None):
        plan.warnings.append(f"lamp '{label}' uses light linking, which is not supported: it lights every target "
                             "and every occluder shadows it")
    cast_shadow = _casts_shadow(data)
    lamp = _lamp(data, kind, _matrix(inst), colour, cast_shadow)
    why = _unreachable(lamp, sphere)
    if why:
        skipped.append(f"Lamp '{label}' ({description}): skipped ({why})")
        return
    plan.lights.append(lamp)
    plan.lamps += 1
    if _has_extent(lamp):
        plan.region_lamps += 1
        how = "soft shadows, integrated over its extent" if cast_shadow else "its extent integrated, no shadows"
    else:
        how = "one shadow ray per point" if cast_shadow else "no extent and no shadows"
    plan.lines.append(f"Lamp '{label}' ({description}): {how}")


def _renders(inst, renderable, hidden=frozenset(), shown=frozenset()) -> bool:
    """Whether Cycles renders this mesh instance at all (its shadow visibility aside), as
    export.collect_occluders decides (a preview's stand-in is no part of the scene)."""
    from .export import PREVIEW_TAG

    ob = inst.object
    name = ob.original.name
    if name in hidden or PREVIEW_TAG in ob.original:
        return False
    if name in shown and not inst.is_instance:
        return True
    if ob.hide_render or (not inst.is_instance and name not in renderable):
        return False
    return inst.is_instance or inst.show_self


def _add_emission(plan: LightPlan, depsgraph, renderable, arrays: bool, hidden=frozenset(),
                  shown=frozenset()) -> None:
    emission_by_material: dict[str, tuple] = {}
    for inst in depsgraph.object_instances:
        ob = inst.object
        if ob.type != "MESH" or not _renders(inst, renderable, hidden, shown):
            continue
        mesh = ob.data
        materials = list(mesh.materials)
        if not materials:
            continue
        found = []
        for slot, material in enumerate(materials):
            key = material.name if material is not None else ""
            if key not in emission_by_material:
                emission_by_material[key] = material_emission(material)
            value, why = emission_by_material[key]
            if value is None:
                found.append((slot, material, None, why))
            elif np.any(value > 0):
                found.append((slot, material, value, None))
        if not found:
            continue
        label = _label(inst)
        if not ob.visible_diffuse:
            plan.lines.append(f"Emission of '{label}': skipped (not visible to diffuse rays)")
            continue
        index = _read(mesh.polygons, "material_index", len(mesh.polygons), np.int64)
        index = np.clip(index, 0, len(materials) - 1)
        for slot, material, value, why in found:
            faces = np.flatnonzero(index == slot)
            if len(faces) == 0:
                continue
            name = material.name if material is not None else "(empty slot)"
            faces_text = f"{len(faces)} face{'s' if len(faces) != 1 else ''}"
            if value is None:
                plan.lines.append(f"Emission of '{label}' material '{name}' ({faces_text}): not baked ({why})")
                plan.warnings.append(f"the emission of material '{name}' on '{label}' is not constant and is not "
                                     f"baked ({why})")
                continue
            polygons = _face_polygons(mesh, faces, _matrix(inst)) if arrays else [None] * len(faces)
            if arrays:
                plan.lights.extend(lamp_types.EmissivePolygon(vertices=p, radiance=tuple(value), two_sided=True)
                                   for p in polygons)
            plan.emissive_faces += len(polygons)
            radiance = ", ".join(_fmt(x) for x in value)
            plan.lines.append(f"Emission of '{label}' material '{name}' ({faces_text}, radiance ({radiance})): "
                              "polygon lamps with soft shadows")
