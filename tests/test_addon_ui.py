"""Registration, the operators' error reports and the panels, through the pip bpy module.

bpy raises RuntimeError carrying the text of an operator's ERROR report, so each error case
calls the real operator with ``bpy.ops`` and checks that text.  The pip module has no window, so
a panel cannot get a real UILayout here; ``CheckingLayout`` stands in for it and checks every
property, operator and icon the draw code names against Blender's RNA (the real UI is exercised
by tests/test_addon_real_blender.py).
"""
from __future__ import annotations

import subprocess
import sys
import types

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

import addon  # noqa: E402
from addon import core_library  # noqa: E402
from tests.addon_support import blank, box_on_ground, ensure_registered, ensure_unregistered, select_only  # noqa: E402

__all__ = ["blank"]

CLASS_NAMES = ("SILHOUETTE_BAKE_PG_settings", "SILHOUETTE_BAKE_PG_state", "SILHOUETTE_BAKE_OT_bake",
               "SILHOUETTE_BAKE_OT_cancel", "SILHOUETTE_BAKE_OT_plan", "SILHOUETTE_BAKE_OT_preview",
               "SILHOUETTE_BAKE_PT_render", "SILHOUETTE_BAKE_PT_view3d")


def _registered() -> set:
    from addon.blender import operators, panel, props

    return {cls.__name__ for cls in props.classes + operators.classes + panel.classes if cls.is_registered}


def test_register_and_unregister_twice():
    ensure_unregistered()
    try:
        for _ in range(2):
            assert _registered() == set() and not hasattr(bpy.types.Scene, "silhouette_bake")
            addon.register()
            assert _registered() == set(CLASS_NAMES)
            assert hasattr(bpy.types.Scene, "silhouette_bake") and hasattr(bpy.types.WindowManager, "silhouette_bake")
            assert bpy.context.scene.silhouette_bake.quality == "HIGH"
            assert "silhouette_bake" in dir(bpy.ops)
            addon.unregister()
        assert _registered() == set()
    finally:
        ensure_registered()


def test_core_imports_without_bpy():
    code = ("import sys; sys.modules['bpy'] = None\n"
            "from addon.core import Scene\n"
            "import addon, addon.settings, addon.planning, addon.outputs, addon.environment_maps, addon.exr\n"
            "addon.settings.BakeSettings(outputs=('ao', 'sh1'))\n"
            "print('ok')")
    result = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=str(_root()))
    assert result.returncode == 0 and result.stdout.strip() == "ok", result.stderr


def _root():
    from pathlib import Path

    return Path(__file__).resolve().parent.parent


# --------------------------------------------------------------------------- error reports

def _bake_error() -> str:
    with pytest.raises(RuntimeError) as caught:
        bpy.ops.silhouette_bake.bake()
    return str(caught.value)


def test_error_no_mesh_selected(blank):
    box_on_ground()
    select_only()
    assert "no mesh selected" in _bake_error()
    with pytest.raises(RuntimeError, match="no object named 'Nope'"):
        bpy.ops.silhouette_bake.bake(targets="Nope")
    bpy.ops.object.empty_add()
    with pytest.raises(RuntimeError, match="only meshes can be baked"):
        bpy.ops.silhouette_bake.bake(targets="Empty")


def test_error_no_uv_map(blank):
    ground, cube = box_on_ground()
    ground.data.uv_layers.remove(ground.data.uv_layers[0])
    ground.data.update()
    select_only(ground)
    message = _bake_error()
    assert "'Ground' has no UV map" in message and "colour attributes" in message
    props = bpy.context.scene.silhouette_bake
    props.uv_map = "Missing"
    select_only(cube)
    assert "no UV map 'Missing'" in _bake_error()


def test_error_image_too_large_for_memory(blank):
    ground, _ = box_on_ground()
    select_only(ground)
    props = bpy.context.scene.silhouette_bake
    props.width = props.height = 65536
    props.samples_per_axis = 8
    message = _bake_error()
    assert "too large for memory" in message and "GiB" in message and "65536x65536" in message
    assert not bpy.data.images


def test_error_library_not_built(blank, monkeypatch, tmp_path):
    ground, _ = box_on_ground()
    select_only(ground)
    monkeypatch.setattr(core_library, "_library", None)
    monkeypatch.setattr(core_library, "library_candidates", lambda: [tmp_path / "libsilhouette_core.so"])
    message = _bake_error()
    assert "core library is not built" in message and "build.py build" in message
    layout = CheckingLayout()
    bpy.types.SILHOUETTE_BAKE_PT_render.draw(types.SimpleNamespace(layout=layout), bpy.context)
    assert any("Core library not built" in text for text in layout.labels)


def test_error_settings_and_targets(blank):
    ground, cube = box_on_ground()
    select_only(ground)
    props = bpy.context.scene.silhouette_bake
    props.use_ao = False
    assert "no output selected" in _bake_error()
    props.use_ao = props.use_sh1 = True
    props.image_source = "ACTIVE_NODE"
    assert "exactly one output" in _bake_error()
    props.use_sh1 = False
    assert "has no material" in _bake_error()
    ground.data.materials.append(bpy.data.materials.new("Plain"))
    assert "has no active Image Texture node" in _bake_error()
    image = bpy.data.images.new("Tiles", 8, 8, tiled=True)
    node = ground.data.materials[0].node_tree.nodes.new("ShaderNodeTexImage")
    node.image = image
    ground.data.materials[0].node_tree.nodes.active = node
    assert "8-bit UDIM tile set" in _bake_error()  # float tile sets are baked (tests/test_udim.py)
    props.image_source = "NEW"
    props.target = "ATTRIBUTE"
    cube.modifiers.new("Subdivision", "SUBSURF")
    select_only(cube)
    assert "change the topology" in _bake_error()
    assert not bpy.data.images.get("Ground_ao") and "sb_ao" not in cube.data.attributes


def test_operator_bakes_and_reports(blank):
    ground, _ = box_on_ground()
    select_only(ground)
    props = bpy.context.scene.silhouette_bake
    props.width = props.height = 16
    assert bpy.ops.silhouette_bake.plan() == {"FINISHED"}
    state = bpy.context.window_manager.silhouette_bake
    assert state.plan_text.startswith("Outputs: Ambient Occlusion") and "Target Ground" in state.plan_text
    assert bpy.ops.silhouette_bake.bake() == {"FINISHED"}
    assert "Ground_ao" in bpy.data.images
    # One point per texel and, by default, Cycles' footprint in the texels that the box's contact bends.
    assert state.plan_text.startswith("Baked ") and "Plan was:" in state.plan_text
    assert "Anti-aliasing: " in state.plan_text and " of 256 texels " in state.plan_text
    assert not state.is_baking


# --------------------------------------------------------------------------- panels

def _enum_identifiers(function, parameter):
    return {item.identifier for item in
            bpy.types.UILayout.bl_rna.functions[function].parameters[parameter].enum_items}


class CheckingLayout:
    """A stand-in for UILayout that checks what the draw code asks for against Blender's RNA."""

    _icons = None

    def __init__(self, root=None):
        self.root = root or self
        if root is None:
            self.labels, self.props, self.operators, self.progress_bars = [], [], [], []
        self.use_property_split = self.use_property_decorate = self.alert = self.enabled = self.active = False
        self.scale_x = self.scale_y = 1.0

    def _icon(self, icon):
        if CheckingLayout._icons is None:
            CheckingLayout._icons = _enum_identifiers("label", "icon")
        assert icon in CheckingLayout._icons, f"unknown icon {icon!r}"

    def _child(self, *args, **kwargs):
        return CheckingLayout(self.root)

    row = column = box = split = column_flow = grid_flow = _child

    def separator(self, **kwargs):
        pass

    def label(self, text="", icon="NONE", **kwargs):
        self._icon(icon)
        self.root.labels.append(text)

    def prop(self, data, name, icon="NONE", expand=False, text=None, **kwargs):
        self._icon(icon)
        assert name in data.bl_rna.properties, f"{type(data).__name__} has no property {name!r}"
        self.root.props.append(name)

    def prop_search(self, data, name, search_data, search_name, icon="NONE", **kwargs):
        self._icon(icon)
        assert name in data.bl_rna.properties, f"{type(data).__name__} has no property {name!r}"
        assert search_name in search_data.bl_rna.properties, f"no collection {search_name!r} to search"
        self.root.props.append(name)

    def operator(self, idname, text=None, icon="NONE", **kwargs):
        self._icon(icon)
        module, name = idname.split(".")
        getattr(getattr(bpy.ops, module), name).get_rna_type()  # raises KeyError if not registered
        self.root.operators.append(idname)
        return types.SimpleNamespace()

    def progress(self, factor=0.0, type="BAR", text=""):
        assert type in _enum_identifiers("progress", "type")
        assert 0.0 <= factor <= 1.0
        self.root.progress_bars.append((factor, text))


@pytest.mark.parametrize("panel", ["SILHOUETTE_BAKE_PT_render", "SILHOUETTE_BAKE_PT_view3d"])
def test_panels_draw(blank, panel):
    cls = getattr(bpy.types, panel)
    assert cls.poll(bpy.context)
    assert (cls.bl_space_type, cls.bl_region_type) in (("PROPERTIES", "WINDOW"), ("VIEW_3D", "UI"))
    ground, _ = box_on_ground()
    select_only(ground)
    props = bpy.context.scene.silhouette_bake
    for target in ("IMAGE", "ATTRIBUTE"):
        props.target = target
        props.write_exr = props.use_bent_normal = True
        layout = CheckingLayout()
        cls.draw(types.SimpleNamespace(layout=layout), bpy.context)
        assert "silhouette_bake.bake" in layout.operators and "silhouette_bake.plan" in layout.operators
        assert {"use_ao", "use_sh1", "quality", "target", "bent_normal_space"} <= set(layout.props)
        assert ({"width", "uv_map", "margin", "exr_directory"} <= set(layout.props)) == (target == "IMAGE")
        assert ("attribute_domain" in layout.props) == (target == "ATTRIBUTE")
        assert any(text.startswith("K = 64:") for text in layout.labels)  # the preset's cost
    # The plan box shows the last plan, and says when the settings changed since.
    bpy.ops.silhouette_bake.plan()
    layout = CheckingLayout()
    cls.draw(types.SimpleNamespace(layout=layout), bpy.context)
    assert "Plan" in layout.labels and any(text.startswith("Occluders:") for text in layout.labels)
    props.margin = 3
    layout = CheckingLayout()
    cls.draw(types.SimpleNamespace(layout=layout), bpy.context)
    assert "Plan (settings changed)" in layout.labels
    # While a bake runs: a progress bar and a cancel button instead of Bake.
    state = bpy.context.window_manager.silhouette_bake
    state.is_baking, state.progress = True, 0.25
    try:
        layout = CheckingLayout()
        cls.draw(types.SimpleNamespace(layout=layout), bpy.context)
        assert layout.progress_bars == [(0.25, "25%")] and "silhouette_bake.cancel" in layout.operators
        assert not bpy.ops.silhouette_bake.bake.poll()
    finally:
        state.is_baking = False


def test_panel_offers_a_preview_of_each_baked_output(blank):
    ground, _ = box_on_ground()
    select_only(ground)
    props = bpy.context.scene.silhouette_bake
    props.use_ao = props.use_irradiance = True
    props.width = props.height = props.resolution = 16
    props.quality = "CUSTOM"
    assert bpy.ops.silhouette_bake.bake() == {"FINISHED"}
    layout = CheckingLayout()
    bpy.types.SILHOUETTE_BAKE_PT_render.draw(types.SimpleNamespace(layout=layout), bpy.context)
    assert "Preview on Model" in layout.labels
    assert layout.operators.count("silhouette_bake.preview") == 2  # one toggle per baked output


def test_quality_presets_state_their_cost(blank):
    from addon import planning

    items = bpy.context.scene.silhouette_bake.bl_rna.properties["quality"].enum_items
    assert [i.identifier for i in items] == list(planning.preset_names()) + ["CUSTOM"]
    for item in items[:-1]:
        assert "us per point per thread" in item.description and "AO RMSE" in item.description
    times = [planning.preset(n)["seconds_per_point_thread"] for n in planning.preset_names()]
    errors = [planning.preset(n)["ao_rmse"] for n in planning.preset_names()]
    assert errors == sorted(errors, reverse=True) and times[0] < times[-1]
    assert np.all(np.array(times) > 0)
