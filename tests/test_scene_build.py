"""addon/scene_build.py: the core's scene of the occluders built on a thread of its own while the
bake is prepared.  It must be the scene a build in place gives (the same info and the same
integration bits), raise the build's own error where the scene is taken, free a scene nobody
took, and leave a bake's images bit for bit as a bake that builds its scene when it computes."""
from __future__ import annotations

import numpy as np
import pytest

from addon import core
from addon import scene_build
from addon.scene_build import SceneBuild


def _bumpy_ground(n: int = 48):
    """A height field of 2 n^2 triangles, bumps that shadow one another."""
    x, y = np.meshgrid(np.linspace(-1.0, 1.0, n + 1), np.linspace(-1.0, 1.0, n + 1), indexing="ij")
    z = 0.15 * np.sin(5.0 * x) * np.cos(4.0 * y)
    vertices = np.stack([x, y, z], axis=-1).reshape(-1, 3)
    index = np.arange((n + 1) * (n + 1)).reshape(n + 1, n + 1)
    a, b, c, d = index[:-1, :-1], index[1:, :-1], index[1:, 1:], index[:-1, 1:]
    triangles = np.concatenate([np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)])
    return vertices, triangles


def _shade_points(count: int = 64):
    rng = np.random.default_rng(7)
    xy = rng.uniform(-0.8, 0.8, (count, 2))
    z = 0.15 * np.sin(5.0 * xy[:, 0]) * np.cos(4.0 * xy[:, 1]) + 0.02
    return np.column_stack([xy, z]), np.tile([0.0, 0.0, 1.0], (count, 1))


def test_a_scene_built_on_its_own_thread_is_the_scene_built_in_place():
    vertices, triangles = _bumpy_ground()
    points, normals = _shade_points()
    build = SceneBuild(vertices, triangles, threads=2)
    with build.take() as early, core.Scene(vertices, triangles, threads=2) as direct:
        assert early.info == direct.info and early.info["faces"] == len(triangles)
        ours = early.integrate(points, normals, outputs=("ao", "bent_normal"), resolution=24, threads=1)
        theirs = direct.integrate(points, normals, outputs=("ao", "bent_normal"), resolution=24, threads=1)
    for name in ("ao", "bent_normal"):
        assert ours[name].tobytes() == theirs[name].tobytes()
    assert 0.05 < float(ours["ao"].min()) < 0.95 and float(ours["ao"].max()) <= 1.0  # the bumps shadow points
    with pytest.raises(RuntimeError, match="taken already"):
        build.take()


def test_the_builds_error_is_raised_where_the_scene_is_taken():
    vertices, _ = _bumpy_ground(4)
    build = SceneBuild(vertices, np.zeros((0, 3), np.int64), threads=1)
    with pytest.raises(ValueError, match="triangles is empty"):
        build.take()
    build.close()  # nothing left to free


def test_a_scene_nobody_took_is_freed_by_close(monkeypatch):
    closed = []

    class Recorded(core.Scene):
        def close(self):
            if getattr(self, "_handle", None):
                closed.append(self)
            super().close()

    monkeypatch.setattr(scene_build.core, "Scene", Recorded)
    build = SceneBuild(*_bumpy_ground(8), threads=1)
    build.close()
    assert len(closed) == 1
    build.close()  # twice is harmless
    assert len(closed) == 1


bpy = pytest.importorskip("bpy")

from addon.blender import bake as engine  # noqa: E402
from addon.settings import BakeSettings  # noqa: E402
from tests.addon_support import blank, image_pixels  # noqa: E402

__all__ = ["blank"]


def test_a_selected_to_active_bake_is_the_same_with_its_scene_built_early(blank):
    """A sculpt-like source under its low poly: the bake whose scene built while the source was
    checked (the default) writes the bits of one that builds it when it computes; the early scene
    is the one the compute step uses, and a bake closed before it computes frees it."""
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=24, y_subdivisions=24, size=2.0)
    high = bpy.context.active_object
    high.name = "High"
    for vertex in high.data.vertices:
        vertex.co.z = 0.1 * np.sin(6.0 * vertex.co.x) * np.cos(5.0 * vertex.co.y)
    bpy.ops.mesh.primitive_plane_add(size=2.0, location=(0.0, 0.0, 0.05))
    low = bpy.context.active_object
    low.name = "Low"
    settings = BakeSettings(outputs=("ao",), quality="CUSTOM", resolution=24, width=16, height=16, margin=0,
                            use_selected_to_active=True, cage_extrusion=0.2, write_exr=False)
    pixels = {}
    for early in (True, False):
        prepared = engine.prepare(bpy.context.scene, settings, [low.name], [high.name], build_scene=early)
        try:
            assert (prepared.scene_build is not None) == early
            streamed = prepared.compute()
            assert prepared.scene_build is None  # taken by the compute step
            prepared.write(streamed)
        finally:
            prepared.close()
        pixels[early] = image_pixels("Low_ao").copy()
    assert pixels[True].tobytes() == pixels[False].tobytes()
    assert 0.2 < float(pixels[True][..., 0].min()) < float(pixels[True][..., 0].max()) <= 1.0
    unused = engine.prepare(bpy.context.scene, settings, [low.name], [high.name])
    build = unused.scene_build
    unused.close()
    assert unused.scene_build is None and build.taken
