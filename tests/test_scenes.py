"""The generated scenes and the stored Cycles references (blend_scenes/)."""
from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

bpy = pytest.importorskip("bpy")

from addon.texels import udim_tiles  # noqa: E402
from blend_scenes import cycles_bake, generate, references  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]

# name -> {object: (triangles, extra checks)}; triangle counts are of the object's own mesh
# (Suzanne: 468 quads and 32 triangles, Subdivision level 2 -> 7,872 quads = 15,744 triangles).
EXPECTED = {
    "sphere_plane": {"Ground": 2, "Sphere": 128 * 62 * 2 + 2 * 128},
    "suzanne_sunset": {"Suzanne": 15744, "Ground": 2},
    "room_window": {"Room": 124, "Table": 60, "Box": 12, "Shelf": 84},
    "instanced_cluster": {"Ground": 2},
    "cad_part": {"Part": 1824},
    "vertex_scene": {"Target": 15744, "Ground": 2},
    "demo": {"Suzanne": 15744, "Ground": 2, "Sphere": 2208, "Cube": 12, "Torus": 1536,
             "Cylinder": 124},
    "contact": {"Floor": 2, "Wall": 2, "Crate": 12, "Top": 12, "Block": 12, "Ball": 2208, "Post": 92},
    "local_ao": {"Suzanne": 15744, "Ground": 2},
    "lamp_sun": {"Ground": 2, "Card": 2, "Block": 12},
    "lamp_point": {"Ground": 2, "Card": 2, "Ball": 32 * 14 * 2 + 2 * 32},
    "lamp_spot": {"Ground": 2, "Card": 2, "Block": 12},
    "lamp_area": {"Ground": 2, "Card": 2, "Block": 12, "Ceiling": 2},
    "lamp_emission": {"Ground": 2, "Card": 2, "Block": 12, "Panel": 2, "LightBox": 12},
    # Bounced light (issue 26): shells without a floor (the Floor plane closes them), walls as boxes;
    # an icosphere of subdivision 2 (80 triangles).
    "bounce_room": {"Floor": 2, "Room": 128},
    "bounce_courtyard": {"Ground": 2, "Walls": 5 * 12},
    "bounce_overhang": {"Ground": 2, "Shelter": 2 * 12, "Model": 80},
    "bounce_colour": {"Floor": 2, "Room": 28},
}
# The lamps of the lamp scenes: name -> (type, energy).
LAMPS = {
    "lamp_sun": {"Sun": ("SUN", 3.0)},
    "lamp_point": {"Warm": ("POINT", 150.0), "Cool": ("POINT", 80.0)},
    "lamp_spot": {"Soft": ("SPOT", 500.0), "Hard": ("SPOT", 200.0)},
    "lamp_area": {"Panel": ("AREA", 200.0), "Disk": ("AREA", 150.0), "Oval": ("AREA", 120.0)},
    "lamp_emission": {},
    "bounce_room": {"Sun": ("SUN", float(np.float32(1.1)))},
    "bounce_courtyard": {"Sun": ("SUN", 3.0)},
    "bounce_overhang": {"Sun": ("SUN", 3.0)},
    "bounce_colour": {"Panel": ("AREA", 60.0)},
}
# Everything Cycles renders, instances included.
RENDERED_TRIANGLES = {"instanced_cluster": 40 * 1280 + 32 * 1536 + 2}


@pytest.fixture(scope="module")
def scenes(tmp_path_factory):
    return generate.generate(out_dir=tmp_path_factory.mktemp("scenes_a"))


def _open(path):
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False)
    return bpy.context.scene


def _checksums(paths):
    out = {}
    for path in paths:
        _open(path)
        out[path.stem] = generate.scene_checksums()
    return out


def test_generation_is_deterministic(scenes, tmp_path):
    again = generate.generate(out_dir=tmp_path)
    assert [p.name for p in again] == [p.name for p in scenes]
    first, second = _checksums(scenes), _checksums(again)
    for name in first:
        assert first[name] == second[name], f"{name} differs between two generations"


def _rendered_triangles():
    depsgraph = bpy.context.evaluated_depsgraph_get()
    total = 0
    for inst in depsgraph.object_instances:
        if inst.object.type == "MESH":
            mesh = inst.object.data
            mesh.calc_loop_triangles()
            total += len(mesh.loop_triangles)
    return total


@pytest.mark.parametrize("name", sorted(EXPECTED))
def test_scene_contents(scenes, name):
    path = next(p for p in scenes if p.stem == name)
    scene = _open(path)
    assert list(scene["sb_targets"])[0] in EXPECTED[name]
    for obj_name, triangles in EXPECTED[name].items():
        obj = bpy.data.objects[obj_name]
        mesh = obj.data
        mesh.calc_loop_triangles()
        assert len(mesh.loop_triangles) == triangles, obj_name
        assert [uv.name for uv in mesh.uv_layers] == ["UVMap"], obj_name
        assert not obj.modifiers, f"{obj_name}: modifiers should be applied"
    for target in scene["sb_targets"]:
        assert target in EXPECTED[name]
    if name in RENDERED_TRIANGLES:
        assert _rendered_triangles() == RENDERED_TRIANGLES[name]
    lamps = {ob.name: (ob.data.type, ob.data.energy) for ob in scene.objects if ob.type == "LIGHT"}
    assert lamps == LAMPS.get(name, {})
    diagonal = cycles_bake.scene_diagonal(scene)
    if name == "local_ao":  # the scene of AO within a distance keeps Cycles' default
        assert scene.world.light_settings.distance == generate.LOCAL_AO_DISTANCE == 10.0
    else:
        assert scene.world.light_settings.distance >= 20 * diagonal, "AO distance must exceed the scene"


def test_scene_specifics(scenes):
    paths = {p.stem: p for p in scenes}
    scene = _open(paths["sphere_plane"])
    assert (scene["sphere_radius"], scene["sphere_centre_height"]) == (1.0, 1.5)
    zs = [v.co.z for v in bpy.data.objects["Sphere"].data.vertices]
    assert math.isclose(min(zs), 0.5, abs_tol=1e-5) and math.isclose(max(zs), 2.5, abs_tol=1e-5)

    _open(paths["suzanne_sunset"])
    env = [n for n in bpy.context.scene.world.node_tree.nodes if n.type == "TEX_ENVIRONMENT"]
    assert len(env) == 1 and env[0].image.packed_file is not None
    assert env[0].image.name == "sunset.exr"

    _open(paths["vertex_scene"])
    colors = bpy.data.objects["Target"].data.color_attributes
    assert [(a.name, a.domain, a.data_type) for a in colors] == [
        ("AO", "POINT", "FLOAT_COLOR"), ("AO_corner", "CORNER", "FLOAT_COLOR")]
    assert colors.active_color.name == "AO"

    _open(paths["demo"])
    active = bpy.context.view_layer.objects.active
    assert active.name == "Suzanne" and active.select_get()
    assert [o.name for o in bpy.context.selected_objects] == ["Suzanne"]

    _open(paths["room_window"])
    import bmesh

    bm = bmesh.new()
    bm.from_mesh(bpy.data.objects["Room"].data)
    assert all(e.is_manifold for e in bm.edges), "the room shell must be closed"
    bm.free()

    _open(paths["local_ao"])  # props (not targets): nothing lies on the ground, the backdrop is beyond 10 m
    for name, lowest in (("Suzanne", 0.02), ("Pillar", 0.02), ("Backdrop", 0.0)):
        zs = [v.co.z for v in bpy.data.objects[name].data.vertices]
        assert math.isclose(min(zs), lowest, abs_tol=1e-6), name
    assert len(bpy.data.objects["Pillar"].data.polygons) == len(bpy.data.objects["Backdrop"].data.polygons) == 6
    assert math.isclose(min(v.co.y for v in bpy.data.objects["Backdrop"].data.vertices), 11.5, abs_tol=1e-6)
    assert max(v.co.y for v in bpy.data.objects["Suzanne"].data.vertices) < 1.5

    _open(paths["cad_part"])
    part = bpy.data.objects["Part"].data
    assert any(e.use_edge_sharp for e in part.edges) and any(p.use_smooth for p in part.polygons)

    # Every contact of the contact scene is exact in the stored float32 coordinates.
    _open(paths["contact"])

    def bounds(name):
        co = np.array([v.co[:] for v in bpy.data.objects[name].data.vertices], np.float32)
        return co.min(axis=0), co.max(axis=0)

    assert all(float(bounds(name)[0][2]) == 0.0 for name in ("Floor", "Wall", "Crate", "Block", "Ball"))
    assert float(bounds("Top")[0][2]) == float(bounds("Crate")[1][2]) == 1.0
    assert float(bounds("Block")[0][0]) == float(bounds("Wall")[0][0]) == float(bounds("Wall")[1][0]) == -3.0
    assert math.isclose(float(bounds("Post")[0][2]), -0.02, abs_tol=1e-6)
    assert all(p.use_smooth for p in bpy.data.objects["Ball"].data.polygons)


def _diffuse_colour(material):
    (node,) = [n for n in material.node_tree.nodes if n.type == "BSDF_DIFFUSE"]
    return tuple(round(c, 6) for c in node.inputs["Color"].default_value[:3])


def test_bounce_scene_specifics(scenes):
    """The bounced-light scenes: closed rooms (the shell's open edges are the floor's edges), pure
    Diffuse BSDFs of the stated albedos, the coloured walls where the colour room says."""
    import bmesh

    paths = {p.stem: p for p in scenes}
    for name in ("bounce_room", "bounce_colour"):
        _open(paths[name])
        bm = bmesh.new()
        bm.from_mesh(bpy.data.objects["Room"].data)
        open_edges = [[tuple(v.co) for v in e.verts] for e in bm.edges if not e.is_manifold]
        bm.free()
        assert open_edges and all(z == 0.0 and max(abs(x), abs(y)) == 2.0 for edge in open_edges
                                  for x, y, z in edge), f"{name}: the shell must close on the 4 m floor"
        floor = np.array([v.co[:] for v in bpy.data.objects["Floor"].data.vertices])
        assert np.array_equal(np.abs(floor[:, :2]), np.full((4, 2), 2.0)) and not floor[:, 2].any()
        colours = {_diffuse_colour(m) for o in bpy.data.objects if o.type == "MESH" for m in o.data.materials}
        expected = {(0.8, 0.8, 0.8)} if name == "bounce_room" else {(0.8, 0.8, 0.8), (0.8, 0.1, 0.1), (0.1, 0.8, 0.1)}
        assert colours == expected | {(0.8, 0.8, 0.8) if name == "bounce_room" else (0.5, 0.5, 0.5)}
    room = bpy.data.objects["Room"].data
    for poly in room.polygons:  # inside faces of the side walls (normals facing into the room)
        if abs(poly.normal.x) > 0.99 and abs(abs(poly.center.x) - 2.0) < 1e-6:
            want = (0.8, 0.1, 0.1) if poly.center.x < 0 else (0.1, 0.8, 0.1)
            assert _diffuse_colour(room.materials[poly.material_index]) == want
    for name, targets in (("bounce_courtyard", ["Ground"]), ("bounce_overhang", ["Ground", "Model"])):
        scene = _open(paths[name])
        assert list(scene["sb_targets"]) == targets
        assert all(m is not None and _diffuse_colour(m) for o in bpy.data.objects if o.type == "MESH"
                   for m in o.data.materials)


def _uv_overlap_texels(mesh, res=256, tile=None):
    """Texels whose (slightly offset) centre lies inside two or more UV triangles (of the UDIM
    ``tile`` only, in its own [0, 1] square, where given)."""
    mesh.calc_loop_triangles()
    uv = np.empty(len(mesh.loops) * 2)
    mesh.uv_layers["UVMap"].data.foreach_get("uv", uv)
    uv = uv.reshape(-1, 2)
    tris = np.array([t.loops[:] for t in mesh.loop_triangles])
    if tile is not None:
        origin = np.array([(tile - 1001) % 10, (tile - 1001) // 10], float)
        uv = uv - origin
        corners = uv[tris]
        tris = tris[np.all((corners >= 0.0) & (corners <= 1.0), axis=(1, 2))]
    count = np.zeros((res, res), dtype=np.int32)
    # An irrational offset keeps sample points off the edges shared by neighbouring triangles.
    off = np.array([0.6234567, 0.2654322])
    for a, b, c in uv[tris]:
        lo = np.clip(np.floor(np.minimum(np.minimum(a, b), c) * res).astype(int), 0, res - 1)
        hi = np.clip(np.ceil(np.maximum(np.maximum(a, b), c) * res).astype(int), 0, res - 1)
        ys, xs = np.mgrid[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1]
        px, py = (xs + off[0]) / res, (ys + off[1]) / res

        def edge(p, q, px=px, py=py):
            return (q[0] - p[0]) * (py - p[1]) - (q[1] - p[1]) * (px - p[0])

        d1, d2, d3 = edge(a, b), edge(b, c), edge(c, a)
        inside = ((d1 > 0) & (d2 > 0) & (d3 > 0)) | ((d1 < 0) & (d2 < 0) & (d3 < 0))
        count[lo[1]:hi[1] + 1, lo[0]:hi[0] + 1] += inside
    used = uv[tris].reshape(-1, 2) if len(tris) else np.zeros((1, 2))
    return int((count > 1).sum()), float((count > 0).mean()), used.min(), used.max()


def test_uv_islands_do_not_overlap(scenes):
    for path in scenes:
        scene = _open(path)
        tiles = list(scene.get("sb_udim_tiles", [None]))
        for name in scene["sb_targets"]:
            mesh = bpy.data.objects[name].data
            if tiles != [None]:  # every triangle lies in one of the scene's UDIM tiles
                found, outside = udim_tiles(_triangle_uvs(mesh))
                assert outside == 0 and sorted(found) == sorted(tiles), (path.stem, sorted(found))
                assert sum(len(t) for t in found.values()) == len(mesh.loop_triangles), "a triangle across tiles"
            for tile in tiles:
                where = f"{path.stem}/{name}" + (f" tile {tile}" if tile else "")
                overlap, coverage, lo, hi = _uv_overlap_texels(mesh, tile=tile)
                assert overlap == 0, f"{where}: {overlap} texels covered twice"
                assert 0.0 <= lo and hi <= 1.0, f"{where}: UVs outside [0, 1]"
                assert coverage > 0.25, f"{where}: only {coverage:.0%} of the image used"


def _triangle_uvs(mesh):
    mesh.calc_loop_triangles()
    uv = np.empty(len(mesh.loops) * 2)
    mesh.uv_layers["UVMap"].data.foreach_get("uv", uv)
    return uv.reshape(-1, 2)[np.array([t.loops[:] for t in mesh.loop_triangles])]


def test_command_lines_and_ensure_scenes(tmp_path):
    # As `blender -b --python generate.py -- ...` passes it: our arguments after "--".
    script = ROOT / "blend_scenes" / "generate.py"
    run = subprocess.run([sys.executable, str(script), "--", "--only", "cad_part", "--out",
                          str(tmp_path)], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stderr
    made = tmp_path / "cad_part.blend"
    assert made.is_file()
    stamp = made.stat().st_mtime_ns
    paths = generate.ensure_scenes(["cad_part", "room_window"], tmp_path)
    assert [p.name for p in paths] == ["cad_part.blend", "room_window.blend"]
    assert made.stat().st_mtime_ns == stamp, "ensure_scenes must not rewrite existing scenes"
    assert (tmp_path / "room_window.blend").is_file()


# --------------------------------------------------------------------------- sphere over plane


def sphere_plane_ao(distance_to_foot, height, radius):
    """Closed-form AO at a point of the plane under a sphere (white world, unbounded, h >= R).

    The sphere subtends a cap of half-angle asin(R/D) around the direction to its centre, at
    angle theta from the normal with cos(theta) = h/D. While the cap is entirely above the
    horizon (h >= R), its cosine-weighted solid angle is pi sin^2(alpha) cos(theta), so
    AO = 1 - (R/D)^2 (h/D).
    """
    d = np.sqrt(np.square(distance_to_foot) + height**2)
    return 1.0 - radius**2 * height / d**3


def _numerical_sphere_plane_ao(x, height, radius, n=600):
    """Independent check: midpoint quadrature of the cosine-weighted hemisphere (Malley:
    uniform disk -> cosine-distributed directions), each direction ray-cast against the sphere."""
    u = (np.arange(n) + 0.5) / n
    r, phi = np.sqrt(u)[:, None], 2 * np.pi * u[None, :]
    d = np.stack([r * np.cos(phi), r * np.sin(phi), np.sqrt(1 - r**2) + 0 * phi], -1).reshape(-1, 3)
    oc = np.array([0.0, 0.0, height]) - np.array([x, 0.0, 0.0])
    b = d @ oc
    hit = (b > 0) & (b * b - (oc @ oc - radius**2) > 0)
    return 1.0 - hit.mean()


def test_sphere_plane_closed_form_against_quadrature():
    for x in (0.0, 0.7, 1.5, 3.0, 6.0):
        closed = sphere_plane_ao(x, 1.5, 1.0)
        assert abs(closed - _numerical_sphere_plane_ao(x, 1.5, 1.0)) < 2e-3, x


def test_live_cycles_bake_sphere_plane(scenes):
    path = next(p for p in scenes if p.stem == "sphere_plane")
    size, spp = 32, 16
    started = time.perf_counter()
    pixels, seconds = cycles_bake.bake_cycles(path, "Ground", "AO", size=size, samples=spp)
    outer = time.perf_counter() - started
    assert pixels.shape == (size, size, 4) and pixels.dtype == np.float32
    # The bake's own time is part of the call (which also opens the file and reads the image back).
    assert np.all(np.isfinite(pixels)) and 0 < seconds <= outer
    assert np.all(pixels[..., 3] == 1.0), "the plane's UVs cover the whole image"
    ao = pixels[..., 0]
    assert ao.min() >= 0.0 and ao.max() <= 1.0
    assert np.array_equal(ao, pixels[..., 1]) and np.array_equal(ao, pixels[..., 2])
    # Ground: 16 m plane, UVs [0, 1]^2 -> x, y in [-8, 8]; texel centres at (i + 0.5) / size.
    centres = -8.0 + 16.0 * (np.arange(size) + 0.5) / size
    x, y = np.meshgrid(centres, centres)  # row j is y, column i is x
    expected = sphere_plane_ao(np.hypot(x, y), 1.5, 1.0)
    for ring_lo, ring_hi in ((0.0, 0.8), (1.5, 2.5), (5.0, 8.0)):
        ring = (np.hypot(x, y) >= ring_lo) & (np.hypot(x, y) < ring_hi)
        err = (ao[ring] - expected[ring]).mean()
        sigma = 0.5 / math.sqrt(spp * ring.sum())  # worst-case binomial standard error
        assert abs(err) < 4 * sigma + 2e-3, (ring_lo, err)


# --------------------------------------------------------------------------- stored references


def _reference_records():
    return sorted(references.REFERENCES.glob("*.json"))


@pytest.mark.skipif(not _reference_records(), reason="no stored references")
def test_references_are_complete_small_and_converged():
    total = 0
    for name in list(references.SPECS) + list(references.DISTANCE_SPECS):
        record = json.loads((references.REFERENCES / f"{name}.json").read_text())
        assert record["scene"] == name
        expected = sum(bool(ao) + bool(irr) for *_, ao, irr in references.SPECS.get(name, [])) + \
            len(references.DISTANCES) * len(references.DISTANCE_SPECS.get(name, []))
        assert len(record["bakes"]) == expected
        for bake in record["bakes"]:
            if "distance_case" in bake:  # baked with the world's AO distance set to it
                assert bake["ao_distance"] == bake["distance_case"] in references.DISTANCES
            file = references.REFERENCES / bake["file"]
            assert file.is_file(), file
            total += file.stat().st_size
            assert bake["samples"] >= 1024
            noise = bake["noise"]
            if name.startswith("lamp_"):
                # Lamps are brighter than a world of radiance 1: relative to the level only.
                for rel, level in zip(noise["relative_rmse_rgb"], noise["mean_rgb"]):
                    assert level < 0.01 or rel < 0.01, (name, bake["object"], bake["kind"], rel)
                continue
            # AO, and E/pi under worlds of radiance <= 1: absolute; where the level is not tiny
            # (the table in the closed room sits at AO 0.01), also relative to it.
            assert noise["rmse"] < 0.005, (name, bake["object"], bake["kind"], noise["rmse"])
            for rel, level in zip(noise["relative_rmse_rgb"], noise["mean_rgb"]):
                assert level < 0.1 or rel < 0.01, (name, bake["object"], bake["kind"], rel)
    assert total < 20 * 2**20, f"references take {total / 2**20:.1f} MB"


@pytest.mark.skipif(not _reference_records(), reason="no stored references")
def test_references_match_the_generated_scenes(scenes):
    ours = _checksums(scenes)
    for name in list(references.SPECS) + list(references.DISTANCE_SPECS):
        record = json.loads((references.REFERENCES / f"{name}.json").read_text())
        assert record["geometry_checksums"] == ours[name], (
            f"{name}: the scene generator changed since its references were baked; "
            f"rebake with python -m blend_scenes.references --only {name}")


@pytest.mark.skipif(not _reference_records(), reason="no stored references")
def test_sphere_plane_reference_against_closed_form():
    pixels, entry = references.load_reference("sphere_plane", "Ground", "ao")
    size = pixels.shape[0]
    centres = -8.0 + 16.0 * (np.arange(size) + 0.5) / size
    x, y = np.meshgrid(centres, centres)
    err = pixels[..., 0] - sphere_plane_ao(np.hypot(x, y), 1.5, 1.0)
    rmse = float(np.sqrt(np.mean(err**2)))
    assert rmse < 2.0 * entry["noise"]["rmse"] + 5e-4, (rmse, entry["noise"]["rmse"])


@pytest.mark.skipif(not _reference_records(), reason="no stored references")
def test_a_fresh_bake_matches_the_stored_reference(scenes):
    """Catches a flipped row order and a scene that drifted from its reference."""
    reference, entry = references.load_reference("demo", "Ground", "ao")
    path = next(p for p in scenes if p.stem == "demo")
    spp = 64
    fresh, other = (cycles_bake.bake_cycles(path, "Ground", "AO", size=reference.shape[0],
                                            samples=spp, seed=seed)[0][..., 0] for seed in (7, 8))
    # Cycles' sampler converges faster than 1/sqrt(N), so measure the noise at 64 spp.
    noise_64 = float(np.sqrt(np.mean((fresh - other) ** 2) / 2.0))
    expected = math.hypot(noise_64, entry["noise"]["rmse"])
    rmse = float(np.sqrt(np.mean((fresh - reference[..., 0]) ** 2)))
    flipped = float(np.sqrt(np.mean((fresh[::-1] - reference[..., 0]) ** 2)))
    assert rmse < 1.2 * expected, (rmse, expected)
    assert flipped > 3 * rmse, "the demo's ground is not symmetric: a flip must show"


def test_unwrap_of_congruent_square_charts_ignores_last_bit_noise():
    """A yawed cube's six square faces: their principal axes are undefined and their sizes tie, so
    UVs taken from rounding noise would differ from CPU to CPU (and break the stored checksums)."""
    yaw = math.radians(20.0)
    rot = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0, 0, 1]])
    corners = np.array([[x, y, z] for x in (-0.25, 0.25) for y in (-0.25, 0.25) for z in (0.0, 0.5)])
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    loop_vert = np.array([v for q in quads for v in q])
    loop_start, loop_total = np.arange(0, 24, 4), np.full(6, 4)
    co = corners @ rot.T + np.array([2.0, 1.4, 0.0])
    normals = [np.cross(co[q[1]] - co[q[0]], co[q[2]] - co[q[0]]) for q in quads]
    charts = [(n / np.linalg.norm(n), [f]) for f, n in enumerate(normals)]

    def unwrap(coordinates):
        uv, chart_of = generate._project_and_pack(charts, coordinates, loop_vert, loop_start, loop_total, 6, 0.01)
        return uv.astype(np.float32), chart_of

    exact, chart_of = unwrap(co)
    assert np.all(chart_of == np.arange(6)) and np.all((exact >= 0.0) & (exact <= 1.0))
    rng = np.random.default_rng(7)
    for _ in range(20):  # noise of a few ulps, as another CPU's arithmetic gives
        noisy, _ = unwrap(co * (1.0 + rng.uniform(-4e-16, 4e-16, co.shape)))
        assert np.array_equal(noisy, exact)
