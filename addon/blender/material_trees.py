"""What a material's node tree does to a bake, read from the tree without evaluating it: whether it
tilts the shading normal, and how transparent it is.

The values themselves (normals, transmittance per texel) are Blender's, from its baker
(``material_bakes.py``); this module only decides which materials need it and names them for the
plan:

- :func:`normal_inputs`: the linked Normal inputs of the shaders the material's output reaches
  (through Mix and Add Shader nodes, reroutes and node groups), and a displacement used as bump.
  Cycles shades AO and the Diffuse bake around that normal.
- :func:`transparency`: a :class:`Transparency` from the shaders' transparent weight (what Cycles'
  shadow rays pass through: 1 - Alpha of a Principled BSDF, the colour of a Transparent BSDF,
  mixed by Mix Shader factors): a constant (opaque, invisible or partial), a texture (baked per
  texel by ``material_bakes.py`` and cut out by ``addon/alpha_cutout.py``), or something a bake
  cannot take (coloured transparency, transparency inside node groups, alpha from coordinates other
  than a UV map), which the plan names.
"""
from __future__ import annotations

from dataclasses import dataclass, field

from .world import linked_from

# Shader nodes that pass shaders through (their shader inputs are followed).
_MIXERS = ("MIX_SHADER", "ADD_SHADER")
# Texture nodes that read UVs when their Vector input is not linked (the others read Generated).
_UV_TEXTURES = ("TEX_IMAGE",)
# Nodes whose output depends on where on the surface it is evaluated through something other than UVs.
_NOT_UV = ("NEW_GEOMETRY", "ATTRIBUTE", "VERTEX_COLOR", "OBJECT_INFO", "PARTICLE_INFO", "LAYER_WEIGHT",
           "FRESNEL", "LIGHT_PATH", "CAMERA", "WIREFRAME", "AMBIENT_OCCLUSION", "BEVEL", "TANGENT",
           "POINT_INFO", "CURVES_INFO", "VOLUME_INFO", "SCRIPT", "RAYCAST")
#: Resolution of the transmittance bake of a texture-driven transparency without an image in it.
DEFAULT_ALPHA_SIZE = 512


def output_node(tree):
    """The material output Cycles renders with: the active one for Cycles or all, else the first."""
    outputs = [n for n in tree.nodes if n.type == "OUTPUT_MATERIAL"]
    for node in outputs:
        if node.is_active_output and node.target in ("ALL", "CYCLES"):
            return node
    return outputs[0] if outputs else None


def _group_output(node, socket):
    """The input of a group's output node that feeds ``socket`` of the group node ``node``."""
    tree = node.node_tree
    if tree is None:
        return None
    for inner in tree.nodes:
        if inner.type == "GROUP_OUTPUT" and inner.is_active_output:
            for candidate in inner.inputs:
                if candidate.identifier == socket.identifier:
                    return candidate
    return None


def shaders(material) -> list:
    """The shader nodes (BSDFs, emission, ...) the material's Surface output reaches."""
    tree = getattr(material, "node_tree", None)
    out = output_node(tree) if tree is not None else None
    if out is None:
        return []
    found, stack, seen = [], [out.inputs["Surface"]], set()
    while stack:
        node, socket = linked_from(stack.pop())
        if node is None or node.as_pointer() in seen:
            continue
        seen.add(node.as_pointer())
        if node.type in _MIXERS:
            stack.extend(s for s in node.inputs if s.type == "SHADER")
        elif node.type == "GROUP":
            inner = _group_output(node, socket)
            if inner is not None:
                stack.append(inner)
        else:
            found.append(node)
    return found


def normal_inputs(material) -> list[str]:
    """What tilts the material's shading normal, in words ([] if nothing): each shader whose Normal
    input is linked, with the node that drives it, and a displacement used as bump."""
    if material is None:
        return []
    found = []
    for node in shaders(material):
        socket = node.inputs.get("Normal")
        if socket is not None and socket.is_linked:
            source, _ = linked_from(socket)
            if source is not None:
                found.append(f"{source.bl_label} -> {node.bl_label} Normal")
    tree = material.node_tree
    out = output_node(tree) if tree is not None else None
    method = getattr(material, "displacement_method", getattr(getattr(material, "cycles", None),
                                                              "displacement_method", "BUMP"))
    if out is not None and "Displacement" in out.inputs and out.inputs["Displacement"].is_linked \
            and method in ("BUMP", "BOTH"):
        found.append("Displacement (as bump)")
    return list(dict.fromkeys(found))


# --------------------------------------------------------------------------- transparency

@dataclass
class Transparency:
    """How much of the light a material lets through its surface (Cycles' transparent shadows).

    ``kind``: OPAQUE, INVISIBLE (lets everything through), CONSTANT (``transmittance`` in (0, 1)),
    TEXTURE (varies over the surface: baked through UV map ``uv_map`` at ``size``) or UNSUPPORTED
    (``reason`` says why).  ``what``: the nodes it comes from, in words.
    """

    kind: str
    transmittance: float = 0.0
    what: str = ""
    uv_map: str = ""          # TEXTURE: the UV map its textures read ("": the render-active one)
    size: tuple[int, int] = (DEFAULT_ALPHA_SIZE, DEFAULT_ALPHA_SIZE)
    reason: str = ""
    sockets: list = field(default_factory=list)   # TEXTURE: the linked sockets it depends on

    @property
    def occludes(self) -> bool:
        return self.kind != "INVISIBLE"


class _Unsupported(Exception):
    pass


def transparency(material) -> Transparency:
    """The material's transparency (an empty slot or no node tree: opaque)."""
    tree = getattr(material, "node_tree", None)
    out = output_node(tree) if tree is not None else None
    if out is None:
        return Transparency("OPAQUE")
    walk = _TransparencyWalk()
    try:
        weight = walk.weight(out.inputs["Surface"])
    except _Unsupported as error:
        return Transparency("UNSUPPORTED", reason=str(error))
    what = ", ".join(dict.fromkeys(walk.parts)) or "opaque shaders"
    if walk.linked:
        return _texture_transparency(walk, what)
    weight = min(max(weight, 0.0), 1.0)
    if weight <= 0.0:
        return Transparency("OPAQUE", what=what)
    if weight >= 1.0:
        return Transparency("INVISIBLE", 1.0, what=what)
    return Transparency("CONSTANT", weight, what=what)


class _TransparencyWalk:
    """The transparent weight of a shader socket, with constants where nothing is linked; the
    linked sockets it depends on are collected instead (then it is a texture)."""

    def __init__(self):
        self.linked, self.parts = [], []

    def weight(self, socket) -> float:
        node, out_socket = linked_from(socket)
        if node is None:
            return 0.0
        if node.type == "BSDF_PRINCIPLED":
            alpha = node.inputs["Alpha"]
            if alpha.is_linked:
                self.linked.append(alpha)
                self.parts.append(f"{node.bl_label} Alpha from {linked_from(alpha)[0].bl_label}")
                return 0.5
            if alpha.default_value < 1.0:
                self.parts.append(f"{node.bl_label} Alpha {alpha.default_value:g}")
            return 1.0 - float(alpha.default_value)
        if node.type == "BSDF_TRANSPARENT":
            colour = node.inputs["Color"]
            if colour.is_linked:
                raise _Unsupported("a Transparent BSDF whose Color is linked (coloured transparency)")
            r, g, b = tuple(colour.default_value)[:3]
            if max(r, g, b) - min(r, g, b) > 1e-6:
                raise _Unsupported(f"a Transparent BSDF of colour ({r:.3g}, {g:.3g}, {b:.3g}): coloured "
                                   "shadows need a visibility per colour channel")
            self.parts.append("Transparent BSDF" + ("" if r >= 1.0 else f" of {r:g}"))
            return float(r)
        if node.type == "MIX_SHADER":
            factor = node.inputs["Fac"]
            first, second = self.weight(node.inputs[1]), self.weight(node.inputs[2])
            if first == second and not factor.is_linked:
                return first
            if factor.is_linked:
                if first != second:
                    self.linked.append(factor)
                    self.parts.append(f"Mix Shader factor from {linked_from(factor)[0].bl_label}")
                return 0.5 * (first + second)
            f = float(factor.default_value)
            self.parts.append(f"Mix Shader factor {f:g}")
            return (1.0 - f) * first + f * second
        if node.type == "ADD_SHADER":
            return self.weight(node.inputs[0]) + self.weight(node.inputs[1])
        if node.type == "GROUP":
            inner = _group_output(node, out_socket)
            if inner is not None and _transparent_inside(node.node_tree):
                raise _Unsupported(f"transparency inside the node group '{node.node_tree.name}'")
            return 0.0
        if node.type == "HOLDOUT":
            return 0.0
        return 0.0


def _transparent_inside(tree, seen=None) -> bool:
    seen = set() if seen is None else seen
    if tree is None or tree.as_pointer() in seen:
        return False
    seen.add(tree.as_pointer())
    for node in tree.nodes:
        if node.type == "BSDF_TRANSPARENT":
            return True
        alpha = node.inputs.get("Alpha") if node.type == "BSDF_PRINCIPLED" else None
        if alpha is not None and (alpha.is_linked or alpha.default_value < 1.0):
            return True
        if node.type == "GROUP" and _transparent_inside(node.node_tree, seen):
            return True
    return False


def _texture_transparency(walk: _TransparencyWalk, what: str) -> Transparency:
    """A transparency that textures drive: the UV map and resolution to bake it at, or UNSUPPORTED
    when it depends on anything but UV coordinates."""
    uv_maps, sizes = set(), []
    stack, seen = list(walk.linked), set()
    while stack:
        node, out_socket = linked_from(stack.pop())
        if node is None or node.as_pointer() in seen:
            continue
        seen.add(node.as_pointer())
        if node.type in _NOT_UV or (node.type == "TEX_COORD" and out_socket.name != "UV"):
            return Transparency("UNSUPPORTED", what=what,
                                reason=f"alpha from {node.bl_label}"
                                       + (f" {out_socket.name}" if node.type == "TEX_COORD" else "")
                                       + ": only alpha that depends on a UV map can be cut out")
        if node.type == "GROUP":
            return Transparency("UNSUPPORTED", what=what,
                                reason=f"alpha through the node group '{getattr(node.node_tree, 'name', '?')}'")
        if node.type == "UVMAP":
            uv_maps.add(node.uv_map)
        if node.type.startswith("TEX_") and node.type not in _UV_TEXTURES and "Vector" in node.inputs \
                and not node.inputs["Vector"].is_linked:
            return Transparency("UNSUPPORTED", what=what,
                                reason=f"alpha from a {node.bl_label} on its default (Generated) coordinates: only "
                                       "alpha that depends on a UV map can be cut out")
        if node.type == "TEX_IMAGE" and node.image is not None and node.image.size[0] > 0:
            sizes.append(tuple(node.image.size))
        stack.extend(s for s in node.inputs if s.is_linked)
    if len(uv_maps) > 1:
        return Transparency("UNSUPPORTED", what=what,
                            reason=f"alpha from several UV maps ({', '.join(sorted(uv_maps))})")
    size = max(sizes, key=lambda s: s[0] * s[1]) if sizes else (DEFAULT_ALPHA_SIZE, DEFAULT_ALPHA_SIZE)
    return Transparency("TEXTURE", what=what, uv_map=next(iter(uv_maps), ""), size=(int(size[0]), int(size[1])),
                        sockets=list(walk.linked))
