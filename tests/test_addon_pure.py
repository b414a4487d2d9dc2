"""The add-on's pure layers (no bpy): environment maps, output layouts, settings, the plan's
figures and OpenEXR staging.  mathutils (shipped with the pip bpy module) is the reference for
Blender's Euler convention where it is available."""
from __future__ import annotations

import math

import numpy as np
import pytest

from addon import environment_maps as em
from addon import exr, outputs, planning
from addon.settings import BakeSettings


def test_pixel_directions_and_lookup_agree():
    rng = np.random.default_rng(0)
    image = rng.uniform(size=(16, 32, 3)).astype(np.float32)
    d = em.pixel_directions(16, 32)
    np.testing.assert_allclose(np.linalg.norm(d, axis=-1), 1.0, atol=1e-12)
    # Pixel centres read back their own pixel, with either filter.
    np.testing.assert_allclose(em.lookup(image, d), image, atol=1e-6)
    np.testing.assert_array_equal(em.lookup(image, d, "Closest"), image)
    # The layout the core documents: row 0 up, the centre of the image along +X, +Y a quarter left.
    assert d[0, 0, 2] > 0.99 and d[-1, 0, 2] < -0.99
    centre = em.pixel_directions(1, 4)[0]  # azimuths 135, 45, -45, -135 degrees
    np.testing.assert_allclose(np.degrees(np.arctan2(centre[:, 1], centre[:, 0])), [135, 45, -45, -135])
    # Directions need not be unit length; between two pixel centres the filter is linear.
    polar, azimuth = math.pi * 5.5 / 16, 2 * math.pi * (0.5 - 8 / 32)  # between columns 7 and 8 of row 5
    between = [math.sin(polar) * math.cos(azimuth), math.sin(polar) * math.sin(azimuth), math.cos(polar)]
    halfway = em.lookup(image, 3.0 * np.array(between))
    np.testing.assert_allclose(halfway, (image[5, 7] + image[5, 8]) / 2, atol=1e-6)


def test_euler_matches_mathutils():
    pytest.importorskip("bpy")  # the pip module brings mathutils along
    import mathutils
    for angles in ((0.3, -1.1, 2.0), (math.pi / 2, 0.0, -math.pi / 2), (0.0, 0.7, 0.0)):
        expected = np.array(mathutils.Euler(angles, "XYZ").to_matrix())
        np.testing.assert_allclose(em.euler_xyz_matrix(angles), expected, atol=1e-6)  # mathutils is float32


def test_mapping_types():
    v = np.array([[1.0, 2.0, 3.0], [-0.5, 0.1, 0.9]])
    location, rotation, scale = (0.1, -0.2, 0.3), (0.4, 0.5, -0.6), (2.0, 0.5, 1.5)
    r = em.euler_xyz_matrix(rotation)
    point = em.mapping_transform("POINT", location, rotation, scale)
    np.testing.assert_allclose(point(v), (v * scale) @ r.T + location)
    texture = em.mapping_transform("TEXTURE", location, rotation, scale)
    np.testing.assert_allclose(texture(point(v)), v, atol=1e-12)  # TEXTURE is POINT's inverse
    vector = em.mapping_transform("VECTOR", location, rotation, scale)
    np.testing.assert_allclose(vector(v), (v * scale) @ r.T)
    normal = em.mapping_transform("NORMAL", location, rotation, scale)(v)
    np.testing.assert_allclose(np.linalg.norm(normal, axis=1), 1.0)
    with pytest.raises(ValueError, match="mapping type"):
        em.mapping_transform("SPIN")


def test_resample_rotation_and_energy():
    rng = np.random.default_rng(1)
    image = rng.uniform(0.1, 1.0, (32, 64, 3)).astype(np.float32)
    assert em.resample(image) is not image and np.array_equal(em.resample(image), image)
    # A quarter turn about +Z: the map shifts by a quarter of its width, exactly on pixel centres.
    turned = em.resample(image, em.mapping_transform("POINT", rotation=(0, 0, math.pi / 2)), supersample=1)
    np.testing.assert_allclose(turned, np.roll(image, 16, axis=1), atol=1e-5)
    # Box filtering keeps the mean radiance (a small bright source keeps its energy).
    big = np.zeros((64, 128, 3), np.float32)
    big[10, 20] = 1000.0
    small = em.resample(big, max_width=32)
    assert small.shape == (16, 32, 3)
    np.testing.assert_allclose(small.mean(), big.mean(), rtol=1e-6)


def test_colour_decoding():
    # The sRGB curve, as Blender converts a float image marked sRGB (0.5 -> 0.21404).
    np.testing.assert_allclose(em.srgb_to_linear(np.array([0.0, 0.04045, 0.5, 1.0])),
                               [0.0, 0.04045 / 12.92, 0.21404114, 1.0], rtol=1e-6)
    pixels = np.full((2, 2, 3), 0.5, np.float32)
    assert np.array_equal(em.to_linear(pixels, "sRGB", is_float=True), pixels)  # float: already linear
    assert np.array_equal(em.to_linear(pixels, "Non-Color", is_float=False), pixels)
    np.testing.assert_allclose(em.to_linear(pixels, "sRGB", is_float=False), 0.21404114, rtol=1e-6)
    with pytest.raises(ValueError, match="colour space"):
        em.to_linear(pixels, "Filmic Log", is_float=False)


def test_output_layouts():
    q = 5
    rng = np.random.default_rng(2)
    sh = rng.normal(size=(q, 3, 4))
    layout = outputs.layout("sh1")
    groups = layout.split(sh)
    assert list(groups) == ["L00", "L1m1", "L10", "L11"] == list(outputs.sh_coefficients(2))
    np.testing.assert_array_equal(groups["L10"], sh[:, :, 2])  # RGB of one coefficient
    flat = layout.exr_values(sh)
    assert flat.shape == (q, 12) and layout.channels()[5] == "G.L1m1"
    np.testing.assert_array_equal(flat[:, 5], sh[:, 1, 1])
    vector = rng.normal(size=(q, 3, 3))
    layout = outputs.layout("vector_irradiance")
    np.testing.assert_array_equal(layout.split(vector)["G"], vector[:, 1, :])  # XYZ of one colour
    assert layout.channels()[4] == "G.Y"
    np.testing.assert_array_equal(layout.exr_values(vector)[:, 4], vector[:, 1, 1])
    assert outputs.layout("ao").image_name("Cube", "") == "Cube_ao"
    assert outputs.layout("sh1").attribute_name("sb_", "L1m1") == "sb_sh1_l1m1"
    assert outputs.layout("vector_irradiance").image_name("Cube", "R") == "Cube_vector_irradiance_R"
    with pytest.raises(ValueError, match="unknown output"):
        outputs.layout("caustics")


def test_settings_validation():
    s = BakeSettings(outputs=("sh1", "ao"))
    assert s.outputs == ("ao", "sh1") and s.radiance and s.core_resolution == 64
    assert not BakeSettings(outputs=("ao", "bent_normal")).radiance
    assert BakeSettings(quality="CUSTOM", resolution=100).core_resolution == 100
    assert BakeSettings().key() != BakeSettings(margin=3).key()
    for kwargs, message in ((dict(outputs=()), "no output selected"), (dict(outputs=("caustics",)), "unknown output"),
                            (dict(quality="SUPER"), "unknown quality"), (dict(width=0), "width"),
                            (dict(height=70000), "height"), (dict(margin=-1), "margin"),
                            (dict(target="TEXTURE"), "target"), (dict(threads=0), "threads"),
                            (dict(outputs=("ao", "irradiance"), image_source="ACTIVE_NODE"), "exactly one output"),
                            (dict(outputs=("sh1",), image_source="ACTIVE_NODE"), "exactly one output"),
                            (dict(attribute_prefix="a.b"), "attribute_prefix"),
                            (dict(ao_distance=-1.0), "ao_distance"), (dict(ao_distance=math.nan), "ao_distance"),
                            (dict(ao_distance="far"), "ao_distance"), (dict(sh_bands=1), "SH order"),
                            (dict(sh_bands=17), "SH order"),
                            (dict(outputs=("transfer_cosine",), sh_bands=16), "at most"),
                            (dict(outputs=("sh",), sh_layout="UNITY"), "order 3"),
                            (dict(outputs=("sh",), sh_layout="GODOT", sh_bands=3), "order 2"),
                            (dict(sh_layout="FROSTBITE"), "sh_layout"), (dict(glossy_roughness=2.0), "roughness"),
                            (dict(glossy_roughness_source="TEXTURE"), "glossy_roughness_source")):
        with pytest.raises(ValueError, match=message):
            BakeSettings(**kwargs)


def test_ao_distance_settings_and_passes():
    """None = the world's distance; inf = unbounded; a number = metres. Two core passes only when a
    bounded output goes with a radiance output (those stay unbounded)."""
    assert BakeSettings().ao_distance is None and BakeSettings(ao_distance=2).ao_distance == 2.0
    assert BakeSettings(ao_distance=math.inf).key() != BakeSettings().key()

    class Props:
        use_ao, use_bent_normal, use_irradiance, use_vector_irradiance, use_sh1 = True, False, False, False, False
        quality, resolution, target, image_source, width, height, uv_map = "HIGH", 64, "IMAGE", "NEW", 8, 8, ""
        margin, samples_per_axis, write_exr, exr_directory = 0, 1, False, "//"
        attribute_domain, attribute_prefix, bent_normal_space, threads = "POINT", "sb_", "WORLD", 0
        ao_distance_mode, ao_distance = "WORLD", 3.0

    props = Props()
    assert BakeSettings.from_properties(props).ao_distance is None
    props.ao_distance_mode = "CUSTOM"
    assert BakeSettings.from_properties(props).ao_distance == 3.0
    props.ao_distance_mode = "UNBOUNDED"
    assert BakeSettings.from_properties(props).ao_distance == math.inf
    plan = planning.Plan(outputs=("ao", "irradiance"), quality="HIGH", resolution=64, world_kind="UNIFORM",
                         world_description="", occluder_objects=1, occluder_instances=1, occluder_triangles=10,
                         ao_distance=0.5, ao_distance_source="set for this bake")
    assert plan.core_passes(BakeSettings(outputs=("ao", "irradiance"))) == 2
    assert plan.core_passes(BakeSettings(outputs=("ao", "bent_normal"))) == 1
    assert "AO distance: 0.5 m (set for this bake)" in plan.lines()
    measured = planning.load_presets()["measured"]["triangles"]
    one = planning.estimate_seconds(1000, measured, 64, False, threads=1)
    build = measured * planning.load_presets()["scene_build_seconds_per_triangle"]
    assert planning.estimate_seconds(1000, measured, 64, False, threads=1, passes=2) == pytest.approx(2 * one - build)


def test_preset_figures():
    names = planning.preset_names()
    assert planning.default_preset() in names and "CUSTOM" not in names
    for name in names:
        p = planning.preset(name)
        assert planning.figure(p["resolution"], "ao_rmse") == p["ao_rmse"]  # exact at a preset
    ks = [planning.preset(n)["resolution"] for n in names]
    between = planning.figure(int(math.sqrt(ks[1] * ks[2])), "ao_rmse")
    assert planning.preset(names[2])["ao_rmse"] < between < planning.preset(names[1])["ao_rmse"]
    # A bigger scene costs more per point; the calibration scene costs exactly the table's figure.
    measured = planning.load_presets()["measured"]["triangles"]
    assert planning.scene_factor(measured) == 1.0 and planning.scene_factor(4 * measured) > 1.5
    one = planning.estimate_seconds(1000, measured, 64, False, threads=1)
    assert one == pytest.approx(1000 * planning.figure(64, "seconds_per_point_thread")
                                + measured * planning.load_presets()["scene_build_seconds_per_triangle"])
    assert planning.estimate_seconds(1000, measured, 64, True, threads=2) > one / 2
    assert "irradiance" in planning.expected_error(("irradiance",), 64, textured=True)


def test_output_files_appear_together_or_not_at_all(tmp_path):
    """One naming scheme and one staging: every file of a bake is renamed into place at the end,
    and a failure on the way leaves the folder as it was."""
    pytest.importorskip("OpenImageIO")
    from addon import output_files
    from addon.results import FileRecord

    pixels = np.arange(2 * 3 * 2, dtype=np.float32).reshape(2, 3, 2)
    records = [FileRecord("A B", "ao", "A B", None, pixels, ("Y", "A"), 16),
               FileRecord("Strip", "ao", "Tiles", 1002, pixels, ("Y", "A"), 16),
               FileRecord("Two", "ao", "first", None, pixels, ("Y", "A"), 16),
               FileRecord("Two", "ao", "second", None, pixels, ("Y", "A"), 16)]
    assert output_files.names(records) == ["A_B.ao.exr", "Strip.ao.1002.exr", "Two.ao.first.exr",
                                           "Two.ao.second.exr"]
    written, notes = output_files.write(records[:2], tmp_path / "sub", with_previews=True)
    assert notes == [] and [f.file for f in written] == ["A_B.ao.exr", "Strip.ao.1002.exr"]
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == ["A_B.ao.exr", "A_B.ao.png", "Strip.ao.1002.exr",
                                                                    "Strip.ao.1002.png"]
    back, names = exr.read_exr(tmp_path / "sub" / "A_B.ao.exr")
    assert names == ("Y", "A") and written[0].entry()["channels"] == ["Y", "A"]
    np.testing.assert_array_equal(back, pixels)  # rows come back in Blender's order
    assert exr.read_metadata(tmp_path / "sub" / "Strip.ao.1002.exr")["SilhouetteBake/tile"] == "1002"
    broken = FileRecord("C", "ao", "C", None, pixels, ("Y",), 16)  # one name for two channels: refused
    with pytest.raises(ValueError):
        output_files.write([records[2], broken], tmp_path / "sub")
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == ["A_B.ao.exr", "A_B.ao.png", "Strip.ao.1002.exr",
                                                                    "Strip.ao.1002.png"]
    assert output_files.name_collision(["A B", "A_B"]).startswith("objects 'A B' and 'A_B' would write the same")
    assert output_files.name_collision(["A B", "C", "A B"]) is None
