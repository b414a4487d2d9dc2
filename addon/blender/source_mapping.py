"""Selected to active: the rays from a target's texels (or corners) to the sources, and the shade
points where they hit (``addon/selected_to_active.py`` does the geometry, bpy-free)."""
from __future__ import annotations

import numpy as np

from .. import core
from ..antialiasing import SourceRefiner
from .. import selected_to_active as s2a
from ..shade_points import ShadePointBuilder
from ..texels import keep_samples, rasterize_uv
from . import defects, export
from .errors import BakeError
from .selection import Selection


class SourceMapper:
    """Selected to active: the rays from a target's samples to the sources and the shade points
    where they hit (``addon/selected_to_active.py``).  Made on the main thread (it reads the
    sources from Blender), then used without ``bpy`` for every tile of the bake (``addon/tiles.py``)
    until :meth:`close`."""

    def __init__(self, selection: Selection, settings, depsgraph, limit=None, left_out=None, notes=None):
        """``limit``, ``left_out``, ``notes``: as ``defects.checked_surface`` (the sources' triangles
        that cannot be baked are left out and recorded; ``notes`` gets what shades otherwise)."""
        self.settings = settings
        self.surfaces = []
        left_out = {} if left_out is None else left_out
        for ob in selection.sources:
            with export.evaluated_mesh(ob, depsgraph) as mesh:
                self.surfaces.append(defects.checked_surface(ob, mesh, None, export.terminator_offset(ob), limit,
                                                             left_out, notes, "source"))
        self.builders = [ShadePointBuilder(surface) for surface in self.surfaces]
        # Triangles left out are collapsed in the soup, so a scene of the occluders (which leave
        # them out) is not shared for the rays then (``share``).
        self.vertices, self.triangles, self.first_triangle = s2a.source_soup(self.surfaces)
        if len(self.triangles) == 0:
            raise BakeError(f"the sources ({', '.join(ob.name for ob in selection.sources)}) have no faces to bake "
                            "from")
        self.scene = None       # the rays' scene: the occluders' (shared) or the sources' own, made when needed
        self._own_scene = False
        self.cage = None
        if selection.cage is not None:
            with export.evaluated_mesh(selection.cage, depsgraph) as mesh:
                self.cage = export.cage_mesh(mesh, selection.cage.matrix_world)

    def rays(self, target, triangle, barycentric):
        """(origins, directions) of the rays from samples (triangle, barycentric) of ``target``
        (a CageMesh)."""
        settings = self.settings
        if self.cage is not None:
            try:
                return s2a.cage_rays(target, self.cage, triangle, barycentric)
            except ValueError as error:
                raise BakeError(f"invalid cage object {settings.cage_object!r}: {error}; it must have the same "
                                "faces as the target") from None
        return s2a.extrusion_rays(target, triangle, barycentric, settings.cage_extrusion,
                                  smooth_everywhere=settings.use_cage)

    def share(self, scene, vertices, triangles) -> bool:
        """Cast the rays into the occluders' ``scene`` where its triangles are exactly the sources'
        (a sculpt baked onto its low poly: the target and cage never occlude), instead of building a
        second scene of the same millions of triangles; the hits are the same (the same triangles
        in the same order make the same scene).  Returns whether it does."""
        if self.scene is None and np.array_equal(vertices, self.vertices) and np.array_equal(triangles,
                                                                                              self.triangles):
            self.scene, self._own_scene = scene, False
            return True
        return False

    def unshare(self, scene) -> None:
        """The occluders' ``scene`` is closing: cast into it no more."""
        if self.scene is scene and not self._own_scene:
            self.scene = None

    def _rays_scene(self):
        if self.scene is None:
            try:
                self.scene, self._own_scene = core.Scene(self.vertices, self.triangles, self.settings.threads), True
            except ValueError as error:
                raise BakeError(f"the sources cannot be used: {error}") from None
        return self.scene

    def cast(self, origins, directions):
        return s2a.cast(self._rays_scene(), self.first_triangle, origins, directions, self.settings.max_ray_distance,
                        self.settings.threads)

    def map(self, target, triangle, barycentric, destinations):
        """(hits, shade points on the sources) for samples (triangle, barycentric) of ``target``
        whose results go to ``destinations`` (pixels or loops)."""
        hits = self.cast(*self.rays(target, triangle, barycentric))
        return hits, s2a.source_shade_points(self.surfaces, hits, destinations, self.builders)

    def texels(self, target, builder, texture_set, settings, window=None, triangles=None, only=None):
        """(every sample, the samples whose rays hit, shade points, refiner) of one texture set
        (``window``: of that block of its texels; ``triangles``: the target's triangles that may
        cover it, by default the texture set's): the texels' rays to the sources, misses left out;
        Cycles' footprint lies on the hit source triangle (see s2a.cycles_source_footprint); the
        whole-texel footprint sends a ray per sample.  ``builder`` is the target's
        ShadePointBuilder (its surface and UVs); ``only(samples) -> samples``, if given, keeps some
        of the texels' samples before their rays are cast.  With adaptive anti-aliasing the one-point pass
        is returned, with the refiner that spreads a texel over Cycles' footprint later
        (``addon.antialiasing.SourceRefiner``), else None."""
        n, footprint = settings.first_pass_samples, settings.first_pass_footprint
        cycles = footprint == "CYCLES" and n > 1
        samples = rasterize_uv(builder.triangle_uvs, texture_set.width, texture_set.height,
                               triangles=texture_set.triangles if triangles is None else triangles,
                               samples_per_axis=1 if cycles else n, uv_origin=texture_set.uv_origin,
                               footprint=footprint, window=window)
        if only is not None:
            samples = only(samples)
        origins, directions = self.rays(target, samples.triangle, samples.barycentric)
        hits = self.cast(origins, directions)
        if cycles:
            kept, jittered = s2a.cycles_source_footprint(self.surfaces, hits, directions, builder.mesh, samples, n,
                                                         texture_set.uv_origin)
            return samples, kept, s2a.source_shade_points(self.surfaces, jittered, kept.pixel, self.builders), None
        kept = keep_samples(samples, hits.hit)
        refiner = None
        if settings.adaptive:
            hit = hits.hit
            refiner = SourceRefiner(self.surfaces, s2a.SourceHits(hits.source[hit], hits.triangle[hit],
                                                                  hits.barycentric[hit], hits.distance[hit]),
                                    directions[hit], builder.mesh, texture_set.uv_origin)
        return samples, kept, s2a.source_shade_points(self.surfaces, hits, samples.pixel, self.builders), refiner

    def close(self) -> None:
        if self._own_scene and self.scene is not None:
            self.scene.close()
        self.scene, self._own_scene = None, False
