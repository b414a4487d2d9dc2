"""Properties: the bake settings on each Scene, the running state on the WindowManager.

``scene.silhouette_bake`` (:class:`SILHOUETTE_BAKE_PG_settings`) is saved with the file and is
what :meth:`addon.settings.BakeSettings.from_properties` reads.  ``window_manager.silhouette_bake``
(:class:`SILHOUETTE_BAKE_PG_state`) holds the progress of a running bake and the last plan; it is
never saved.
"""
from __future__ import annotations

import bpy
from bpy.props import BoolProperty, EnumProperty, FloatProperty, IntProperty, PointerProperty, StringProperty

from .. import image_formats, outputs, planning
from ..settings import MAX_IMAGE_SIZE


def quality_items() -> list[tuple[str, str, str]]:
    """Enum items of the quality presets, each stating what it costs (measured figures)."""
    items = []
    for name in planning.preset_names():
        p = planning.preset(name)
        items.append((name, p["label"], f"K = {p['resolution']}: {cost_text(p['resolution'])}"))
    items.append(("CUSTOM", "Custom", "Choose the resolution K yourself; cost and error are interpolated "
                  "between the presets"))
    return items


def cost_text(resolution: int) -> str:
    """One line: time per point and expected error at resolution K (discretisation, and the
    measured distance from Cycles)."""
    ao = planning.figure(resolution, "seconds_per_point_thread")
    sky = planning.figure(resolution, "seconds_per_point_thread_environment")
    return (f"{ao * 1e6:.0f} us per point per thread ({sky * 1e6:.0f} with an HDR world); "
            + planning.expected_error(("ao", "irradiance"), resolution, textured=True))


_QUALITY_ITEMS = quality_items()


def _is_mesh(_settings, obj) -> bool:
    return obj.type == "MESH"

class SILHOUETTE_BAKE_PG_settings(bpy.types.PropertyGroup):
    """Silhouette Bake settings of a scene (the outputs' switches ``use_<output>`` come first,
    from the output registry: :func:`add_output_switches`)."""

    quality: EnumProperty(name="Quality", items=_QUALITY_ITEMS, default=planning.default_preset(),
                          description="Resolution of the visibility integration: higher is more accurate and "
                                      "a little slower (no noise at any setting)")
    resolution: IntProperty(name="Resolution K", default=64, min=2, max=4096, soft_max=1024,
                            description="Isolines per hemisphere (Custom quality); the error falls about as 1/K^1.5")

    target: EnumProperty(name="Target", default="IMAGE", items=(
        ("IMAGE", "Image", "Bake into images through a UV map"),
        ("ATTRIBUTE", "Attributes", "Bake into mesh attributes (colour attributes for AO and irradiance)")))
    image_source: EnumProperty(name="Images", default="NEW", items=(
        ("NEW", "New Images", "Create (or reuse) float images named <object>_<output>"),
        ("ACTIVE_NODE", "Active Image Node", "Bake into the image of each material's active Image Texture "
                                             "node, as Cycles does (one output only)")))
    use_udim: BoolProperty(name="UDIM Tiles", default=False,
                           description="New images become UDIM tile sets: one Width x Height tile for every UDIM "
                                       "tile (1001, 1002, ...) that the UV map reaches")
    image_layout: EnumProperty(name="Layout", default="PER_OBJECT", items=(
        ("PER_OBJECT", "Per Object", "New images for each object"),
        ("ATLAS", "Atlas", "One set of new images shared by the selected objects, each in a rectangle of its own "
                           "(written as the UV map sb_atlas)"),
        ("SHARED_UV", "Shared UV Map", "One set of new images shared through the objects' UV map as it is (a "
                                       "lightmap UV map laid out over all of them)")),
        description="Whether the selected objects get images of their own or share one")
    atlas_name: StringProperty(name="Atlas Name", default="Atlas",
                               description="The shared images are <name>_<output>, the files <name>.<output>.<ext>")
    texel_density: FloatProperty(name="Texel Density", default=0.0, min=0.0, soft_max=4096.0,
                                 description="Texels per metre along the surface: each object's image (or part of the "
                                             "atlas) is sized from its surface area; 0: Width x Height as given")
    width: IntProperty(name="Width", default=1024, min=1, max=MAX_IMAGE_SIZE, soft_max=8192, subtype="PIXEL")
    height: IntProperty(name="Height", default=1024, min=1, max=MAX_IMAGE_SIZE, soft_max=8192, subtype="PIXEL")
    uv_map: StringProperty(name="UV Map", default="", description="UV map to bake through; empty = the active one")
    margin: IntProperty(name="Margin", default=16, min=0, max=256, subtype="PIXEL",
                        description="Texels filled around each UV island")
    margin_type: EnumProperty(
        name="Margin Type", default="SCENE",
        description="How the margin is filled, as Blender's bake margin types",
        items=(("SCENE", "As Bake Settings", "Properties > Render > Bake > Margin > Type (Adjacent Faces unless "
                                             "changed)"),
               ("ADJACENT_FACES", "Adjacent Faces", "The surface's continuation across each seam, from the face on "
                                                    "the other side wherever it lies in the UV map"),
               ("EXTEND", "Extend", "Each ring repeats the texels inside it")))
    antialiasing: EnumProperty(
        name="Anti-Aliasing", default="ADAPTIVE",
        description="Which texels get Texel Samples x Texel Samples shade points",
        items=(("ADAPTIVE", "Adaptive", "One point per texel, then n x n points in Cycles' footprint only where the "
                                        "result changes within a texel faster than the quality's error allows "
                                        "(shadow and silhouette edges, contact, thin geometry)"),
               ("EVERY_TEXEL", "Every Texel", "n x n points in every texel (n^2 times the cost)")))
    samples_per_axis: IntProperty(name="Texel Samples", default=4, min=1, max=8,
                                  description="n x n shade points per anti-aliased texel (1 = one point per texel, "
                                              "where Cycles samples)")
    texel_footprint: EnumProperty(
        name="Texel Footprint", default="TEXEL",
        description="Where a texel's n x n shade points lie (Every Texel; Adaptive uses Cycles' footprint)",
        items=(("TEXEL", "Whole Texel", "Spread over the whole texel: anti-aliases island edges"),
               ("CYCLES", "As Cycles", "Over Cycles' jitter box (a quarter texel around the sample point, on the "
                                       "triangle that owns it): what a multi-sample Cycles bake averages")))
    write_exr: BoolProperty(name="Write Files", default=False,
                            description="Also write one file per output (OpenEXR: named channels) in File Format")
    file_format: EnumProperty(
        name="File Format", default=image_formats.DEFAULT,
        description="The files' format (colour data sRGB-encoded in 8 bits only; AO, normals and packed channels "
                    "linear data)",
        items=[(f.key, f.label, f.description) for f in image_formats.FORMATS.values()])
    exr_directory: StringProperty(name="Folder", default="//bakes", subtype="DIR_PATH",
                                  description="Where the files go (// = beside the .blend file)")
    bent_normal_encoding: EnumProperty(name="Bent Normal Encoding", default="SIGNED", items=(
        ("SIGNED", "Signed", "xyz as they are (float images and files)"),
        ("OPENGL", "OpenGL Normal Map", "0.5 + 0.5 xyz, green Y up: what Blender's Normal Map node takes"),
        ("DIRECTX", "DirectX Normal Map", "0.5 + 0.5 xyz, green flipped (Y down), as DirectX engines take")),
        description="How bent normals are stored in images and files (integer formats always as a normal map)")
    pack: StringProperty(name="Pack Channels", default="",
                         description="Channel packing, e.g. R=ao,G=keep,B=0: each of R, G, B, A takes an output (ao, "
                                     "or one value such as irradiance.G), a number in [0, 1] or keep; empty: none")
    pack_into: StringProperty(name="Pack Into", default="",
                              description="The existing image (or colour attribute) packed into, keeping the channels "
                                          "not named; empty: a new one, <object>_packed")

    attribute_domain: EnumProperty(name="Domain", default="POINT", items=(
        ("POINT", "Vertex", "One value per vertex: the mean of its face corners, as Cycles bakes"),
        ("CORNER", "Face Corner", "One value per face corner (keeps hard edges)")))
    attribute_prefix: StringProperty(name="Prefix", default="sb_",
                                     description="Attribute names are <prefix><output>[_<group>]")
    bent_normal_space: EnumProperty(name="Bent Normal Space", default="WORLD", items=(
        ("WORLD", "World", "World-space unit vectors"),
        ("OBJECT", "Object", "Object-space unit vectors (follow the object when it moves)"),
        ("TANGENT", "Tangent", "Tangent space of the UV map (MikkTSpace), as Blender's tangent-space normal maps")))
    irradiance_space: EnumProperty(name="Irradiance Directions", default="WORLD", items=(
        ("WORLD", "World", "Vector irradiance and SH directions in world axes"),
        ("TANGENT", "Tangent", "Along the surface's orthonormal tangent frame of the UV map, so that a tangent-space "
                               "normal n lights as E = n . v")),
        description="Axes of the vector irradiance and band-1 SH outputs")
    ao_distance_mode: EnumProperty(
        name="AO Distance", default="WORLD",
        description="How far occluders count for ambient occlusion and bent normals (irradiance and SH always "
                    "see the whole scene, as Cycles' Diffuse bake does)",
        items=(("WORLD", "From the World", "World > Ambient Occlusion > Distance, which Cycles' AO bake uses"),
               ("CUSTOM", "Custom", "Occluders farther than Distance along a direction do not count"),
               ("UNBOUNDED", "Unbounded", "Occluders count at any distance")))
    ao_distance: FloatProperty(name="Distance", default=10.0, min=0.0, soft_max=100.0, subtype="DISTANCE",
                               unit="LENGTH", description="Occluders farther than this along a direction do not "
                                                          "count (0: nothing occludes, as in Cycles)")
    bounces_mode: EnumProperty(
        name="Bounces", default="CYCLES",
        description="Diffuse bounces of indirect light added to irradiance, vector irradiance and band-1 SH",
        items=(("CYCLES", "From Cycles", "Render > Light Paths > Max Bounces > Diffuse, as Cycles' Diffuse bake "
                                          "with Indirect"),
               ("CUSTOM", "Custom", "The number of bounces below (0: direct light only)")))
    bounces: IntProperty(name="Diffuse Bounces", default=4, min=0, max=1024, soft_max=16,
                         description="Diffuse bounces of indirect light (0: direct light only)")
    threads: IntProperty(name="Threads", default=0, min=0, max=1024,
                         description="Worker threads for the core (0 = Blender's Performance > Threads: its fixed "
                                     "count, else all cores)")
    lights: EnumProperty(name="Lights", default="SCENE", items=(
        ("SCENE", "Scene", "The scene's lamps and emissive materials add to irradiance, vector irradiance and SH "
                           "(with soft shadows and no noise), as in Cycles' Diffuse bake"),
        ("NONE", "None", "The world's light alone")),
        description="Which light the irradiance, vector irradiance and SH outputs include")
    shading_normals: EnumProperty(name="Shading Normals", default="MATERIAL", items=(
        ("MATERIAL", "Material", "Where a material tilts the normal (Bump, Normal Map, any node tree into a "
                                         "shader's Normal), integrate around that normal, as Cycles' bakes do "
                                         "(Blender's baker evaluates it)"),
        ("MESH", "Mesh", "The mesh's own (interpolated) normal, whatever the materials do")),
        description="Which normal the outputs are integrated around")
    transparency: EnumProperty(name="Transparency", default="MATERIAL", items=(
        ("MATERIAL", "Material", "Occluders let light through as their materials' Alpha and Transparent "
                                              "BSDFs do in Cycles' shadows: alpha 0 does not occlude, alpha in "
                                              "between attenuates, alpha textures are cut out as exact geometry"),
        ("OPAQUE", "Opaque", "Every occluder blocks light, whatever its material")),
        description="How the occluders' materials let light through")

    sh_bands: IntProperty(name="SH Order", default=2, min=2, max=16,
                          description="Bands of the PRT transfer and SH outputs: order N holds bands l = 0 .. N-1, "
                                      "N x N coefficients (2 = L0 + L1, 3 = L2)")
    sh_layout: EnumProperty(
        name="SH Layout", default="SLOAN",
        description="How the SH output is stored: Sloan's real SH in Blender's axes, or an engine's order, "
                    "normalisation and axes",
        items=(("SLOAN", "Blender (Sloan)", "Real SH with the Condon-Shortley phase, Blender's world axes, any order"),
               ("UNITY", "Unity L2", "UnityEngine.Rendering.SphericalHarmonicsL2 (order 3), Unity's axes"),
               ("UNREAL", "Unreal L2", "FSHVectorRGB3 (order 3), Unreal's axes"),
               ("GODOT", "Godot L1", "LightmapGI's four SH layers as Godot packs them (order 2), Godot's axes")))
    strip_rule: EnumProperty(
        name="Strip Rule", default="EXACT",
        description="How PRT transfer and SH of order 3 or more are integrated across each strip of the map "
                    "under a uniform world (the band-1 outputs are the same under either)",
        items=(("EXACT", "Exact", "Exact in u as well (to about 1e-9): about 13x AO's time on an occluded scene"),
               ("CENTRE", "Centre", "The strip's centre isoline: error O(1/K^2) (about 1e-4 at K = 128), "
                                    "about AO's time")))
    glossy_roughness_source: EnumProperty(
        name="Roughness", default="MATERIAL",
        description="Which roughness the Glossy output shades each face with",
        items=(("MATERIAL", "From Material", "The Roughness of the face's Principled or Glossy BSDF (the value "
                                             "below where it has none, or where it is driven by a texture)"),
               ("SETTING", "Setting", "The value below on every face")))
    glossy_roughness: FloatProperty(name="Glossy Roughness", default=0.5, min=0.0, max=1.0, subtype="FACTOR",
                                    description="Roughness of the Glossy output where it is not the material's "
                                                "(Blender's: GGX alpha = roughness^2)")

    # Selected to Active, with the names and meaning of Cycles' bake settings.
    use_selected_to_active: BoolProperty(
        name="Selected to Active", default=False,
        description="Bake the other selected objects onto the surface of the active one: each texel's ray goes "
                    "back from the extruded surface (or the cage) to them")
    use_cage: BoolProperty(name="Cage", default=False,
                           description="Cast the rays from a cage: the cage object, or the active object inflated "
                                       "by Extrusion along its smooth normals")
    cage_object: PointerProperty(name="Cage Object", type=bpy.types.Object, poll=_is_mesh,
                                 description="A copy of the active object with the same faces, moved outward, that "
                                             "the rays start from (Extrusion is then not used)")
    cage_extrusion: FloatProperty(name="Extrusion", default=0.0, min=0.0, soft_max=1.0, subtype="DISTANCE",
                                  description="How far outside the active object the rays start, along its "
                                              "normals, so that they find source surfaces that lie above it")
    max_ray_distance: FloatProperty(name="Max Ray Distance", default=0.0, min=0.0, soft_max=1.0,
                                    subtype="DISTANCE",
                                    description="The farthest a ray looks for a source (0 = no limit); a texel "
                                                "whose ray finds none is left out and reported")


_SETTINGS = dict(SILHOUETTE_BAKE_PG_settings.__annotations__)


def add_output_switches() -> None:
    """One switch ``use_<output>`` per output of the registry (``addon/outputs.py``), before the
    other settings; run again before the class is registered, so the switches follow the registry."""
    switches = {output.property_name: BoolProperty(name=output.label, default=output.default,
                                                   description=output.description)
                for output in outputs.REGISTRY.values()}
    SILHOUETTE_BAKE_PG_settings.__annotations__ = {**switches, **_SETTINGS}


add_output_switches()


class SILHOUETTE_BAKE_PG_state(bpy.types.PropertyGroup):
    """A running bake's progress and the last plan (not saved)."""

    is_baking: BoolProperty(name="Baking", default=False)
    progress: FloatProperty(name="Progress", default=0.0, min=0.0, max=1.0, subtype="FACTOR")
    status: StringProperty(name="Status", default="")
    plan_text: StringProperty(name="Plan", default="")
    plan_scene: StringProperty(name="Plan Scene", default="")
    plan_key: StringProperty(name="Plan Settings", default="")


classes = (SILHOUETTE_BAKE_PG_settings, SILHOUETTE_BAKE_PG_state)


def register_properties() -> None:
    bpy.types.Scene.silhouette_bake = PointerProperty(type=SILHOUETTE_BAKE_PG_settings)
    bpy.types.WindowManager.silhouette_bake = PointerProperty(type=SILHOUETTE_BAKE_PG_state)


def unregister_properties() -> None:
    del bpy.types.WindowManager.silhouette_bake
    del bpy.types.Scene.silhouette_bake
