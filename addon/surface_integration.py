"""Shade points on surfaces, integrated as Cycles' bakes integrate them (pure numpy, no ``bpy``).

The core integrates a point's visibility over the hemisphere of the normal it is given, from the
side of its face that normal points to, so the point's own face hides whatever lies behind its
plane.  Cycles' bakes treat the directions below the geometric surface differently for AO and for
the Diffuse bake, and a shading normal that leans (a material's bump or normal map, custom or
interpolated normals) reaches there.  Measured with bpy 5.0.1 under a white world (see
tests/test_material_normals.py and blend_scenes/cycles_bake.py):

- **AO**: rays below the geometric surface pass through their own face and go on (Cycles skips
  the face a ray starts on): a lone quad with its normals tilted 45 degrees bakes AO 1.0, and 0.858
  over a ground 0.1 below it; a bump-mapped plane bakes 1.0 everywhere.  Where Cycles lifts the ray
  origin onto the smooth surface (smooth triangles, Shadow Terminator > Geometry Offset > 0, which
  the shade points' ``position`` models), such rays may meet the face itself (the same quad with
  the default offset 0.1 over the ground: 0.868).  So AO and bent normals add, for the points that
  are not lifted, the visibility *behind* the face: one more pass from just below the surface
  (:data:`BELOW`), over the same hemisphere of n, in which the face hides the directions above
  its plane.  The two passes' moments sum to Cycles' visibility exactly, up to the sliver of
  directions within (offset / distance to the triangle's edge) of its plane.
- **Diffuse** (irradiance): no light from below the geometric surface, lifted or not (the quad
  above bakes 0.8541 = (1 + cos 45)/2 with either offset, where a lifted point would see 1.0);
  where a material tilts the normal, also none from below the smooth surface, and the rest
  weighted by the bump shadowing term (``addon/bump_shadowing.py``).  So the radiance outputs
  (irradiance, vector irradiance, SH) are integrated from the point on its face
  (``surface_position``), whose own face is exactly that cut-off.

:func:`integrate` runs those passes for every occluder set of ``addon/transparency.py`` and sums
the moments (every output is linear in them) before deriving the outputs through the output
registry (``addon/outputs.py``).  With flat faces and no material normal there is one pass, as
before.
"""
from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from . import bump_shadowing, core
from .outputs import REGISTRY, Moments
from .transparency import OccluderSet

#: A leaning normal's lune below the face adds at most (1 - |n . n_g|) / 2 to AO; below this the
#: pass behind the face is left out.
LUNE_THRESHOLD = 1e-5
#: The point behind the face lies this fraction of its distance to the triangle's nearest edge
#: below the face (the sliver above), at least BELOW_FLOOR of the coordinates' magnitude (far
#: beyond the core's touch tolerance, 32 units of 2^-52).
BELOW = 1e-4
BELOW_FLOOR = 2.0 ** -38
#: A material normal tilted past the face's plane is brought back to this cosine with n_g (the core
#: integrates from the side the normal points to).
MIN_FACING = 1e-3


@dataclass(frozen=True)
class SurfacePoints:
    """Shade points with what their surface says about them (Q rows each, world space).

    - ``position``: where visibility for AO and bent normals is integrated from (on the face, or
      lifted onto the smooth surface where Cycles lifts rays: ``ShadePoints.position``);
    - ``normal``: the shading normal the bake integrates around (the material's, or the mesh's);
    - ``surface_position``: the point on its face, where the radiance outputs are integrated from;
    - ``geometric_normal``: the face's unit normal (zero for a degenerate face);
    - ``mesh_normal``: the mesh's interpolated normal where a material changed ``normal`` (Cycles'
      smooth normal, which the bump shadowing term measures from); None: ``normal`` itself;
    - ``edge_distance``: distance to the nearest edge of the point's triangle, or None;
    - ``roughness``: the glossy output's roughness at each point (its material's), or None;
    - ``stratum``: each point's place among the ``strata`` points of its texel's footprint (a grid
      slot, ``texels.TexelSamples.slot``; -1 for a texel's one point), or None: which share of a
      bounce gather's stratified ray set the point traces (``addon/bounce.py``), so that a texel's
      points together trace ``strata`` times the rays of one.
    """

    position: np.ndarray
    normal: np.ndarray
    surface_position: np.ndarray
    geometric_normal: np.ndarray
    mesh_normal: np.ndarray | None = None
    edge_distance: np.ndarray | None = None
    roughness: np.ndarray | None = None
    stratum: np.ndarray | None = None
    strata: int = 1

    def __len__(self) -> int:
        return len(self.position)

    def with_footprint_strata(self, samples) -> SurfacePoints:
        """These points (one per sample of ``samples``, a ``texels.TexelSamples``) with each one's
        place in its texel's n x n footprint as its stratum (as they are where it has no slots)."""
        n = int(samples.samples_per_axis)
        if samples.slot is None or n < 2:
            return self
        if len(samples.slot) != len(self):
            raise ValueError(f"{len(samples.slot)} footprint slots for {len(self)} points")
        return replace(self, stratum=np.asarray(samples.slot, np.int64), strata=n * n)

    @classmethod
    def from_shade_points(cls, points, normal=None, edge_distance=None, roughness=None) -> SurfacePoints:
        """From ``addon.shade_points.ShadePoints``; ``normal`` (Q, 3) replaces its shading normal
        (a material's), which then stays as ``mesh_normal``."""
        if normal is None:
            return cls(points.position, points.normal, points.surface_position, points.geometric_normal,
                       edge_distance=edge_distance, roughness=roughness)
        return cls(points.position, facing_normals(normal, points.geometric_normal), points.surface_position,
                   points.geometric_normal, mesh_normal=points.normal, edge_distance=edge_distance,
                   roughness=roughness)

    @classmethod
    def concatenate(cls, parts: list[SurfacePoints]) -> SurfacePoints:
        """One record of several (a part without ``mesh_normal`` fills in its ``normal``, one
        without ``edge_distance`` NaN)."""
        if not parts:
            empty = np.zeros((0, 3))
            return cls(empty, empty, empty, empty)
        joined = [np.concatenate([getattr(p, name) for p in parts])
                  for name in ("position", "normal", "surface_position", "geometric_normal")]
        mesh = None
        if any(p.mesh_normal is not None for p in parts):
            mesh = np.concatenate([p.normal if p.mesh_normal is None else p.mesh_normal for p in parts])
        edges = None
        if any(p.edge_distance is not None for p in parts):
            edges = np.concatenate([np.full(len(p), np.nan) if p.edge_distance is None else p.edge_distance
                                    for p in parts])
        rough = None
        if any(p.roughness is not None for p in parts):
            rough = np.concatenate([np.full(len(p), np.nan) if p.roughness is None else p.roughness for p in parts])
        stratum, strata = None, max(p.strata for p in parts)
        if any(p.stratum is not None for p in parts):
            if len({p.strata for p in parts if p.stratum is not None}) > 1:
                raise ValueError("points of footprints with different numbers of strata cannot be joined")
            stratum = np.concatenate([np.full(len(p), -1, np.int64) if p.stratum is None else p.stratum
                                      for p in parts])
        return cls(*joined, mesh_normal=mesh, edge_distance=edges, roughness=rough, stratum=stratum, strata=strata)

    def subset(self, rows) -> SurfacePoints:
        def pick(values):
            return None if values is None else values[rows]
        return SurfacePoints(self.position[rows], self.normal[rows], self.surface_position[rows],
                             self.geometric_normal[rows], pick(self.mesh_normal), pick(self.edge_distance),
                             pick(self.roughness), pick(self.stratum), self.strata)

    @property
    def lifted(self) -> np.ndarray:
        """(Q,) bool: integrated for AO from off the face (the terminator lift)."""
        return np.any(self.position != self.surface_position, axis=1)

    def behind_face(self) -> np.ndarray:
        """(Q,) bool: points whose AO needs the pass from behind their face (not lifted, and the
        normal's hemisphere reaches more than LUNE_THRESHOLD below the face)."""
        facing = np.abs(np.einsum("qj,qj->q", unit(self.normal), self.geometric_normal))
        has_face = np.einsum("qj,qj->q", self.geometric_normal, self.geometric_normal) > 0.5
        return ~self.lifted & has_face & (0.5 * (1.0 - facing) > LUNE_THRESHOLD)

    def below_points(self, rows, extent: float) -> np.ndarray:
        """Points just behind the face, on the side away from the normal, for ``rows``."""
        p = self.surface_position[rows]
        g = self.geometric_normal[rows]
        side = np.sign(np.einsum("qj,qj->q", self.normal[rows], g))
        side[side == 0] = 1.0
        floor = BELOW_FLOOR * (np.abs(p).max(axis=1) + extent)
        offset = 1e6 * floor                      # no edge distance known (selected to active)
        if self.edge_distance is not None:
            known = np.isfinite(self.edge_distance[rows])
            offset[known] = np.maximum(BELOW * self.edge_distance[rows][known], floor[known])
        return p - (side * offset)[:, None] * g

    @property
    def tilted(self) -> np.ndarray:
        """(Q,) bool: a material tilted the normal off the mesh's (the bump shadowing term applies)."""
        if self.mesh_normal is None:
            return np.zeros(len(self), bool)
        return np.any(self.normal != self.mesh_normal, axis=1)


def point_roughness(roughness_of, points) -> np.ndarray | None:
    """Glossy: the roughness at shade points (``points.triangle``) from ``roughness_of``, one value
    per triangle or a number (None: no glossy output, None)."""
    if roughness_of is None:
        return None
    per_triangle = np.asarray(roughness_of, np.float64)
    return per_triangle[points.triangle] if per_triangle.ndim else np.full(len(points.triangle), float(per_triangle))


def unit(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


def facing_normals(normal, geometric_normal) -> np.ndarray:
    """Unit normals, each brought to at least MIN_FACING in front of its face (n . n_g)."""
    n = unit(np.asarray(normal, dtype=np.float64))
    g = np.asarray(geometric_normal, dtype=np.float64)
    facing = np.einsum("qj,qj->q", n, g)
    low = facing < MIN_FACING
    n[low] = unit(n[low] + (MIN_FACING - facing[low])[:, None] * g[low])
    return n


def edge_distances(positions: np.ndarray, triangle_vertices: np.ndarray, triangle, barycentric) -> np.ndarray:
    """(Q,) distance from points (triangle, barycentric) to their triangle's nearest edge."""
    corners = positions[triangle_vertices[np.asarray(triangle)]]
    double_area = np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1)
    heights = []
    for k in range(3):
        opposite = np.linalg.norm(corners[:, (k + 2) % 3] - corners[:, (k + 1) % 3], axis=1)
        heights.append(np.divide(double_area, opposite, out=np.zeros_like(opposite), where=opposite > 0))
    return np.min(np.asarray(barycentric) * np.stack(heights, axis=1), axis=1)


# --------------------------------------------------------------------------- the passes

@dataclass
class _Call:
    """One call of the core: which points, from where, for which outputs."""

    kind: str                 # "all", "visibility", "radiance", "behind"
    rows: np.ndarray          # indices into the points
    origins: np.ndarray
    outputs: tuple[str, ...]


@dataclass
class Integration:
    """What :func:`integrate` did: the core's paths, its calls and points, and the seconds."""

    paths: list = field(default_factory=list)
    calls: int = 0
    points: int = 0
    behind_face: int = 0      # points integrated from behind their faces, over every set (as `points`)
    seconds: float = 0.0

    @property
    def path(self) -> str:
        return "; ".join(dict.fromkeys(self.paths))


def plan_calls(points: SurfacePoints, outputs, extent: float, together: bool | None = None) -> list[_Call]:
    """The core's calls for one occluder set (the pass behind the face comes after the first).

    ``together``: whether the visibility and radiance outputs of the points on their faces are
    integrated in one call (the core then takes one path for both; apart, visibility may take the
    tangent frame's closed form, whose discretisation differs).  A bake decides it once for all
    its points (None: from these points, none lifted), so that a part of them (a farm's shard,
    adaptive anti-aliasing's footprints) takes the path the whole bake takes."""
    visibility = tuple(o for o in outputs if not REGISTRY[o].radiance)
    radiance = tuple(o for o in outputs if REGISTRY[o].radiance)
    lifted = points.lifted
    together = not lifted.any() if together is None else together
    calls = []
    apart = np.arange(len(points))
    if visibility and radiance and together:
        on_face = np.flatnonzero(~lifted)
        if len(on_face):
            calls.append(_Call("all", on_face, points.position[on_face], tuple(outputs)))
        apart = np.flatnonzero(lifted)  # lifted points integrate radiance from their faces, apart
    if len(apart):
        if visibility:
            calls.append(_Call("visibility", apart, points.position[apart], visibility))
        if radiance:
            calls.append(_Call("radiance", apart, points.surface_position[apart], radiance))
    if visibility:
        behind = np.flatnonzero(points.behind_face())
        if len(behind):
            calls.append(_Call("behind", behind, points.below_points(behind, extent), visibility))
    return calls


class Sessions:
    """The core set up once for a whole bake, as a streamed bake's tiles need it: a ``core.Scene``
    per occluder set of ``occluders`` (the opaque one may be given: ``opaque_scene``, left open)
    and a ``core.Scene.session`` per set and kind of call, opened on first use, over
    ``points_within`` (a box (lo, hi) that holds every point and origin the bake integrates from,
    those behind the faces included).  So each transparency combination's scene is built once,
    and every tile takes the core's pass plan of the whole bake.  Close it (or use ``with``)."""

    def __init__(self, occluders: OccluderSet, arguments: dict, points_within, opaque_scene=None):
        self.occluders = occluders
        self.outputs = tuple(arguments["outputs"])
        self.options = {k: v for k, v in arguments.items() if k != "outputs"}
        self.points_within = points_within
        self.sets = occluders.combinations()
        self.opaque_scene = opaque_scene
        self.scenes: dict = {}
        self.sessions: dict = {}

    def scene(self, index: int):
        """The core Scene of occluder set ``index`` (0: the opaque one)."""
        if index == 0 and self.opaque_scene is not None:
            return self.opaque_scene
        if index not in self.scenes:
            _, vertices, triangles = self.sets[index]
            self.scenes[index] = core.Scene(vertices, triangles, threads=self.options.get("threads"))
        return self.scenes[index]

    def session(self, index: int, kind: str, outputs):
        """The open session of occluder set ``index`` for calls of ``kind`` ("all", "visibility",
        "radiance", "behind") with ``outputs``."""
        key = (index, kind, tuple(outputs))
        if key not in self.sessions:
            self.sessions[key] = self.scene(index).session(outputs=tuple(outputs), points_within=self.points_within,
                                                           **self.options)
        return self.sessions[key]

    def close(self) -> None:
        for session in self.sessions.values():
            session.close()
        for scene in self.scenes.values():
            scene.close()
        self.sessions, self.scenes = {}, {}

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def integrate(occluders: OccluderSet, points: SurfacePoints, arguments: dict, progress=None,
              integration: Integration | None = None, opaque_scene=None, together: bool | None = None,
              sessions: Sessions | None = None) -> dict:
    """The outputs at ``points`` (``arguments``: ``core.Scene.integrate``'s keyword arguments but
    points, normals and progress; ``progress(done, total)`` over all passes; False cancels with
    ``core.Cancelled``).  ``integration``, if given, is filled in with what was done.
    ``opaque_scene``: a ``core.Scene`` already built of ``occluders``' opaque triangles (the set
    without partial occluders), used for that pass and left open; None: one is built.
    ``together``: as :func:`plan_calls`.  ``sessions``: the bake's :class:`Sessions` (of these
    occluders and arguments), through which a tile integrates as the whole bake would; then
    ``together`` should be the whole bake's decision too."""
    integration = integration if integration is not None else Integration()
    started = time.perf_counter()
    outputs = tuple(arguments["outputs"])
    options = {k: v for k, v in arguments.items() if k != "outputs"}
    sets = occluders.combinations()
    if not len(points):  # the core still gives each output its shape
        with _scene(occluders.vertices, occluders.triangles, opaque_scene, options.get("threads")) as scene:
            results = scene.integrate(points.position, points.normal, outputs=outputs,
                                      **_per_point(points, outputs, None), **options)
            integration.paths.append(scene.last_integration["path"])
        integration.seconds = time.perf_counter() - started
        return results
    extent = _extent(occluders)
    calls = plan_calls(points, outputs, extent, together)
    # The contact flags only sort the points of a pass behind the faces: asked for alone (not the
    # core's counters, for which it counts every contour edge) and only when that pass is planned.
    contact_needed = any(call.kind == "behind" for call in calls)
    count = len(points)
    total = len(sets) * sum(len(c.rows) for c in calls)
    done = 0
    combined: dict[str, Moments] = {}
    summed: dict[str, np.ndarray] = {}  # the outputs summed as values (VALUE_OUTPUTS)
    for index, (weight, vertices, triangles) in enumerate(sets):
        # The first set is the opaque one (no partial occluder taken; its weight is never 0).
        built = sessions.scene(index) if sessions is not None else opaque_scene if index == 0 else None
        with _scene(vertices, triangles, built, options.get("threads")) as scene:
            found, values = {}, {}
            contact = np.zeros(count, np.int32)
            for call in calls:
                rows = call.rows
                if call.kind == "behind":
                    rows = rows[contact[rows] != 2]          # points resting on a surface stay dark
                if not len(rows):
                    continue
                origins = call.origins[np.searchsorted(call.rows, rows)]
                each = {"progress": _offset(progress, done, total), "return_moments": True,
                        "return_contact": contact_needed and call.kind != "behind",
                        **_per_point(points, call.outputs, rows)}
                if sessions is None:
                    result = scene.integrate(origins, points.normal[rows], outputs=call.outputs, **each, **options)
                    last = scene.last_integration
                else:
                    session = sessions.session(index, call.kind, call.outputs)
                    result = session.integrate(origins, points.normal[rows], **each)
                    last = session.last_integration
                done += len(call.rows)
                integration.paths.append(last["path"])
                integration.calls += 1
                integration.points += len(rows)
                if call.kind == "behind":
                    integration.behind_face += len(rows)  # added up over the sets and a bake's tiles
                    _add_behind(found, result["moments"], rows)
                    for name in values.keys() & set(call.outputs):  # values' arrays are this loop's own
                        values[name][rows] += result[name]
                    continue
                if contact_needed:
                    contact[rows] = result["contact"]
                for name in call.outputs:  # a call over some of the points fills in their rows
                    if name in VALUE_OUTPUTS:
                        value = np.asarray(result[name], np.float64)
                        if name not in values:
                            values[name] = np.zeros((count,) + value.shape[1:])
                        values[name][rows] = value
                    else:
                        _place(found, name, result["moments"][name], rows, count)
        for name in outputs:
            if name in VALUE_OUTPUTS:
                summed[name] = weight * values[name] + summed.get(name, 0.0)
            else:
                _accumulate(combined, name, found[name], weight, len(points))
    integration.seconds = time.perf_counter() - started
    derived = derive(combined, points, [o for o in outputs if o not in VALUE_OUTPUTS]) | summed
    return {name: derived[name] for name in outputs}


#: Outputs linear in the moments, with no term of their own here (the SH family and glossy):
#: summed over the passes as values, as integrating the summed moments would give (glossy's
#: orders integrate in separate core passes, with no single record of moments).
VALUE_OUTPUTS = frozenset(("transfer", "transfer_cosine", "sh", "glossy"))


def _per_point(points: SurfacePoints, outputs, rows) -> dict:
    """The core's per-point arguments for ``outputs`` at ``rows`` of ``points`` (None: all):
    glossy's roughness."""
    if "glossy" not in outputs or points.roughness is None:
        return {}
    return {"roughness": points.roughness if rows is None else points.roughness[rows]}


@contextlib.contextmanager
def _scene(vertices, triangles, built=None, threads=None):
    """``built`` as it is (left open), or a core Scene of the triangles built on ``threads``, closed after."""
    if built is not None:
        yield built
        return
    with core.Scene(vertices, triangles, threads=threads) as scene:
        yield scene


def _offset(progress, done: int, total: int):
    if progress is None:
        return None
    return lambda d, _count: progress(done + d, total)


def _extent(occluders: OccluderSet) -> float:
    v = occluders.vertices
    return float(np.linalg.norm(v.max(axis=0) - v.min(axis=0))) if len(v) else 1.0


def _place(found: dict, name: str, moments: Moments, rows: np.ndarray, count: int) -> None:
    """found[name] = ``moments`` of the points ``rows`` (of ``count``): the record itself when it
    covers them all, else its rows of a record over all of them (made on first use)."""
    if name not in found:
        if len(rows) == count:
            found[name] = moments
            return
        found[name] = Moments.zeros(count)
    found[name].put_rows(moments, rows)


def _add_behind(found: dict, moments: dict, rows: np.ndarray) -> None:
    """Adds the visibility behind the face to the visibility outputs' moments (copies them first:
    outputs of one pass share their record)."""
    for name, behind in moments.items():
        if name in VALUE_OUTPUTS:  # added as values
            continue
        front = found[name]
        solid_angle = front.solid_angle.copy()
        first = front.first_moment.copy()
        solid_angle[rows] += behind.solid_angle
        first[rows] += behind.first_moment
        found[name] = replace(front, solid_angle=solid_angle, first_moment=first)


_FIELDS = ("solid_angle", "first_moment", "radiance", "first_radiance", "lamp_radiance", "lamp_first_radiance")


def _accumulate(combined: dict, name: str, moments: Moments, weight: float, count: int) -> None:
    """combined[name] += weight * moments, field by field."""
    if name not in combined:
        combined[name] = Moments(normal=moments.normal, solid_angle=np.zeros(count),
                                 first_moment=np.zeros((count, 3)))
    target = combined[name]
    for f in _FIELDS:
        value = getattr(moments, f)
        if value is None:
            continue
        current = getattr(target, f)
        setattr(target, f, weight * value if current is None else current + weight * value)


def derive(combined: dict, points: SurfacePoints, outputs) -> dict:
    """The outputs from the summed moments; irradiance with the bump shadowing term where a
    material tilted the normal."""
    out = {}
    for name in outputs:
        moments = combined[name]
        if REGISTRY[name].radiance:
            moments.irradiance = diffuse_irradiance(moments, points)
        out[name] = REGISTRY[name].derive(moments)
    return out


def diffuse_irradiance(moments: Moments, points: SurfacePoints) -> np.ndarray:
    """E/pi as Cycles' Diffuse bake: n . (first radiance moment) / pi, the world's part times the
    open-sky bump shadowing factor and each lamp channel's times G at its mean direction, where a
    material tilted the normal (``addon/bump_shadowing.py``)."""
    n = moments.normal
    first = moments.first_radiance
    lamp = moments.lamp_first_radiance
    world = first if lamp is None else first - lamp
    irradiance = np.einsum("qcj,qj->qc", world, n) / math.pi
    tilted = points.tilted
    if not tilted.any():
        return irradiance + (0.0 if lamp is None else np.einsum("qcj,qj->qc", lamp, n) / math.pi)
    smooth = unit(points.mesh_normal)
    cos_tilt = np.einsum("qj,qj->q", smooth, n)
    factor = np.where(tilted, bump_shadowing.open_sky_factor(cos_tilt), 1.0)
    irradiance = irradiance * factor[:, None]
    if lamp is not None:
        lamp_irradiance = np.einsum("qcj,qj->qc", lamp, n) / math.pi
        direction = lamp / np.maximum(np.linalg.norm(lamp, axis=2, keepdims=True), 1e-300)
        g = bump_shadowing.shadowing(np.einsum("qcj,qj->qc", direction, smooth), cos_tilt[:, None])
        irradiance = irradiance + np.where(tilted[:, None], g, 1.0) * lamp_irradiance
    return irradiance


def estimate(occluders: OccluderSet, points: SurfacePoints, arguments: dict, opaque_scene=None,
             together: bool | None = None) -> dict:
    """``core.Scene.estimate`` over the passes :func:`integrate` would run: {"seconds",
    "sample_points"} for the whole integration (``opaque_scene`` and ``together`` as in
    :func:`integrate`)."""
    outputs = tuple(arguments["outputs"])
    options = {k: v for k, v in arguments.items() if k != "outputs"}
    sets = occluders.combinations()
    calls = plan_calls(points, outputs, _extent(occluders), together)
    seconds, sample = 0.0, 0
    for index, (_weight, vertices, triangles) in enumerate(sets):
        with _scene(vertices, triangles, opaque_scene if index == 0 else None, options.get("threads")) as scene:
            for call in calls:
                timed = scene.estimate(call.origins, points.normal[call.rows], outputs=call.outputs,
                                       **_per_point(points, call.outputs, call.rows), **options)
                seconds += timed["seconds"]
                sample += timed["sample_points"]
    return {"seconds": seconds, "sample_points": sample}
