"""Adaptive anti-aliasing: one shade point per texel, then Cycles' n x n footprint only in the
texels whose result changes faster than the preset's error allows (pure numpy, no ``bpy``).

A Cycles bake averages each texel over a jittered footprint (+-1/4 texel around its sample
point, on the triangle that owns it: ``addon/texels.py``); one point per texel differs from that
mean only where the result bends within the footprint: along contact shadows, silhouettes and
shadow edges, creases, thin geometry, and where the footprint is cut by a triangle boundary.
Ours is noise-free, so those texels are found from the results themselves, in three passes:

1. **One point per texel**, where Cycles samples, integrated as usual.
2. **Candidates**: :func:`roughness` is, per texel, the largest *second difference* of any output
   across it, along the two axes, ``v(t - d) + v(t + d) - 2 v(t)``.  A
   straight gradient (which the footprint's mean reproduces) gives 0; a silhouette or shadow edge
   between the texel and a neighbour gives the size of its step, on both texels beside it; a
   crease, a contact curve or a thin object gives its change of slope.  At an island's border,
   where only one neighbour along a direction holds a value, the one-sided difference stands in,
   times :data:`BORDER_SHARE`.  Texels rougher than :attr:`Tolerances.candidate` are
   candidates, and the four corner points of their n x n footprint are integrated (the *probe*).
3. **Refinement**: where the probe's mean differs from the texel's one point by more than
   :attr:`Tolerances.texel` (the result changes within the footprint faster than the preset's
   error allows), or where a triangle boundary inside the texel cuts the footprint (a probe
   corner lies off the owner triangle, so the footprint's mean is not centred on the one point),
   the rest of the footprint is integrated, and the texel holds exactly what the *As Cycles*
   n x n bake gives it (Cycles' weights; the probe's points are among them).  A candidate whose
   probe agrees holds the mean of its one point and its probe.

Outputs of a bounded range (AO, bent normals) count in their own units; unbounded ones
(irradiance, vector irradiance, SH) relative to their mean magnitude over a fixed lattice of
texels of the texture set (:func:`scales`).  Both tolerances follow the quality preset
(:func:`tolerances`): a finer preset refines more.  The footprint is Cycles' (on the target, or
for selected to active on the source triangle each texel's ray hit: :class:`TexelRefiner`,
:class:`SourceRefiner`).

Every decision for a texel reads only the one-point results of its 3 x 3 neighbourhood, the scale
lattice and its own probe, so a bake refines tile by tile (``addon/tile_antialiasing.py``: a
tile, a one-texel ring around it and the lattice) exactly as one pass over the whole image does;
a farm's shard is a run of such tiles.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from . import surface_integration as surfaces
from .outputs import REGISTRY
from .texels import TexelSamples, cycles_footprint, select_samples

MODES = ("ADAPTIVE", "EVERY_TEXEL")
#: The directions of the second differences: the two axes (a step along a diagonal shows on both;
#: the diagonals' wider spacing doubles a smooth curvature's second difference and added probes
#: that found nothing on the held-out scenes).
DIRECTIONS = ((1, 0), (0, 1))
#: At an island's border the footprint's part on the owner triangle shifts by up to about a
#: quarter of the box (1/8 texel), where a gradient g moves the mean by g / 8: the share of the
#: one-sided difference that counts.
BORDER_SHARE = 0.125
#: Unbounded outputs are measured against their mean magnitude on a lattice of every
#: SCALE_STRIDE-th texel in each direction of their texture set.
SCALE_STRIDE = 16
#: The texel tolerance is this many times the preset's discretisation error (its AO RMSE against
#: K = 1024 in ``quality_presets.json``: below about ten times that, a difference between two
#: points is the discretisation's own), within TEXEL_TOLERANCE_RANGE; the candidates' roughness
#: tolerance is CANDIDATE_PER_TEXEL times it.  Chosen on the held-out scenes of
#: tests/benchmarks/antialiasing.py (docs/antialiasing.md has the figures).
TOLERANCE_PER_ERROR = 35.0
TEXEL_TOLERANCE_RANGE = (0.003, 0.08)
CANDIDATE_PER_TEXEL = 15.0


@dataclass(frozen=True)
class Tolerances:
    """How much a texel's result may change before it gets more points (AO units, or relative)."""

    candidate: float   # roughness (a second difference across the texel) that makes it a candidate
    texel: float       # difference between its probe's mean and its one point that refines it


def tolerances(resolution: int) -> Tolerances:
    """The tolerances at the core's resolution K (its preset's error, interpolated between presets)."""
    from . import planning

    low, high = TEXEL_TOLERANCE_RANGE
    texel = min(high, max(low, TOLERANCE_PER_ERROR * planning.figure(int(resolution), "ao_rmse")))
    return Tolerances(CANDIDATE_PER_TEXEL * texel, texel)


def describe(settings) -> str:
    """The plan's line about how texels are sampled."""
    n = settings.samples_per_axis
    if settings.adaptive:
        tol = tolerances(settings.core_resolution)
        return (f"Anti-aliasing: adaptive: one point per texel; {n} x {n} points in Cycles' footprint where the result "
                f"changes by more than {tol.texel:.3g} within it (probed in texels that bend by more than "
                f"{tol.candidate:.3g})")
    if n == 1:
        return "Anti-aliasing: none, one point per texel (where Cycles samples)"
    where = "Cycles' footprint" if settings.texel_footprint == "CYCLES" else "over the whole texel"
    return f"Anti-aliasing: {n} x {n} points in every texel ({where})"


# --------------------------------------------------------------------------- roughness


def _grid(samples: TexelSamples) -> np.ndarray:
    """(H * W,) index of the one-point sample of each texel, -1 where there is none."""
    index = np.full(samples.width * samples.height, -1, np.int64)
    index[samples.pixel] = np.arange(len(samples))
    return index


def _neighbour(samples: TexelSamples, grid: np.ndarray, which: np.ndarray, dx: int, dy: int) -> np.ndarray:
    """The sample of the texel (dx, dy) away from each of ``which``, -1 outside the image or uncovered."""
    x = samples.pixel[which] % samples.width + dx
    y = samples.pixel[which] // samples.width + dy
    inside = (x >= 0) & (x < samples.width) & (y >= 0) & (y < samples.height)
    out = np.full(len(which), -1, np.int64)
    out[inside] = grid[y[inside] * samples.width + x[inside]]
    return out


def _flat(values) -> np.ndarray:
    values = np.asarray(values, dtype=np.float64)
    return values.reshape(len(values), int(np.prod(values.shape[1:])))


def _largest(difference: np.ndarray) -> np.ndarray:
    return np.abs(difference).max(axis=1) if difference.size else np.zeros(len(difference))


def scale_lattice(samples: TexelSamples) -> np.ndarray:
    """The one-point samples on the lattice of every SCALE_STRIDE-th texel (indices into ``samples``)."""
    x, y = samples.pixel % samples.width, samples.pixel // samples.width
    middle = SCALE_STRIDE // 2
    return np.flatnonzero((x % SCALE_STRIDE == middle) & (y % SCALE_STRIDE == middle))


def scales(values: dict, samples: TexelSamples) -> dict:
    """{output: what its differences are divided by}: 1 for outputs of a bounded range (AO, bent
    normals), for unbounded ones (irradiance, SH) their mean magnitude (largest channel) on the
    scale lattice (:func:`scale_lattice`; every texel where the lattice misses the islands)."""
    lattice = scale_lattice(samples)
    if not len(lattice):
        lattice = np.arange(len(samples))
    out = {}
    for key, v in values.items():
        mean = float(np.abs(_flat(v)[lattice]).max(axis=1).mean()) if len(lattice) else 0.0
        out[key] = 1.0 if math.isfinite(REGISTRY[key].value_range[1]) or not mean > 0 else mean
    return out


def roughness(values: dict, samples: TexelSamples, which=None, scale: dict | None = None) -> np.ndarray:
    """How much the outputs ``values`` ({output key: (S, ...) one-point results of ``samples``})
    bend across each texel of ``which`` (indices into ``samples``; default all), each divided by
    its ``scale`` (default :func:`scales`); see the module docstring.  Only ``which``, their 3 x 3
    neighbours and the scale lattice are read."""
    which = np.arange(len(samples)) if which is None else np.asarray(which, dtype=np.int64)
    scale = scales(values, samples) if scale is None else scale
    grid = _grid(samples)
    rough = np.zeros(len(which))
    arrays = [(_flat(v), scale[key]) for key, v in values.items()]
    for dx, dy in DIRECTIONS:
        before = _neighbour(samples, grid, which, -dx, -dy)
        after = _neighbour(samples, grid, which, dx, dy)
        both = (before >= 0) & (after >= 0)
        one = (before >= 0) ^ (after >= 0)
        side = np.where(before >= 0, before, after)
        for array, size in arrays:
            centre = array[which]
            bend = np.zeros(len(which))
            bend[both] = _largest(array[before[both]] + array[after[both]] - 2.0 * centre[both]) / size
            bend[one] = BORDER_SHARE * _largest(array[side[one]] - centre[one]) / size
            rough = np.maximum(rough, bend)
    return rough


# --------------------------------------------------------------------------- footprints


class TexelRefiner:
    """Cycles' footprint of a target's own texels (``addon.texels.cycles_footprint``).
    ``material_normals(samples, points)``, if given, returns the material's shading normals of a
    footprint's shade points (None: the mesh's), as the one-point pass got them."""

    def __init__(self, surface, uv_origin=(0.0, 0.0), material_normals=None, roughness_of=None):
        self.surface = surface
        self.uv_origin = uv_origin
        self.material_normals = material_normals
        self.roughness_of = roughness_of  # glossy: per triangle or a number (surfaces.point_roughness)

    def refine(self, centre: TexelSamples, samples_per_axis: int, which: np.ndarray):
        """(the footprint's samples with Cycles' weights and grid slots, their SurfacePoints:
        faces, edge distances and material normals as the one-point pass's), texel by texel, for
        the one-point samples ``centre`` (``which``: their indices)."""
        from .shade_points import build_shade_points

        samples = cycles_footprint(centre, self.surface.triangle_uvs(), samples_per_axis, self.uv_origin)
        points = build_shade_points(self.surface, samples.triangle, samples.barycentric, samples.pixel)
        edges = surfaces.edge_distances(self.surface.positions, self.surface.triangle_vertices, points.triangle,
                                        points.barycentric)
        return samples, _surface_points(self, samples, points, edges)


class SourceRefiner:
    """Selected to active: Cycles' footprint on the source triangle each texel's ray hit
    (``addon.selected_to_active.cycles_source_footprint``), from the rays of the one-point pass;
    ``material_normals`` as :class:`TexelRefiner`'s."""

    #: Its footprints lie on the source faces the rays hit, where another surface may cut them
    #: unseen by the one-point pass (``cut_footprints``).
    cut_by_surfaces = True

    def __init__(self, sources, hits, directions, target, uv_origin=(0.0, 0.0), material_normals=None,
                 roughness_of=None):
        self.sources = sources          # the sources' SurfaceMeshes
        self.hits = hits                # SourceHits, one per one-point sample (all of them hits)
        self.directions = directions    # (S, 3) those rays' directions
        self.target = target            # the target's SurfaceMesh
        self.uv_origin = uv_origin
        self.material_normals = material_normals
        self.roughness_of = roughness_of

    def refine(self, centre: TexelSamples, samples_per_axis: int, which: np.ndarray):
        from .selected_to_active import SourceHits, cycles_source_footprint, source_shade_points

        hits = SourceHits(self.hits.source[which], self.hits.triangle[which], self.hits.barycentric[which],
                          self.hits.distance[which])
        samples, jittered = cycles_source_footprint(self.sources, hits, self.directions[which], self.target, centre,
                                                    samples_per_axis, self.uv_origin)
        points = source_shade_points(self.sources, jittered, samples.pixel)
        return samples, _surface_points(self, samples, points, None)  # no edge: as the first pass

    def of_texels(self, footprints: tuple, centre: TexelSamples, samples_per_axis: int, which: np.ndarray):
        """What :meth:`refine` returns for ``select_samples(centre, which)``, taken from
        ``footprints``, its result for every sample of ``centre`` (the cut test builds them all):
        each texel's footprint is made from its own ray and hit alone, row by row, so its rows are
        the same bits (``tests/test_tile_antialiasing.py`` checks it).  Made again where two samples
        share a texel (overlapping UVs), as their rows are then not told apart by their pixel."""
        if len(np.unique(centre.pixel)) < len(centre.pixel):
            return self.refine(select_samples(centre, which), samples_per_axis, which)
        samples, points = footprints
        rows = np.flatnonzero(np.isin(footprint_owners(samples.pixel, centre.pixel), which))
        chosen = select_samples(centre, which)
        return (replace(select_samples(samples, rows), coverage=chosen.coverage_of(chosen.pixel)),
                points.subset(rows))


def _surface_points(refiner, samples, points, edges) -> surfaces.SurfacePoints:
    """A footprint's SurfacePoints with the refiner's material normals and glossy roughness."""
    normals = refiner.material_normals(samples, points) if refiner.material_normals is not None else None
    return surfaces.SurfacePoints.from_shade_points(points, normals, edges, surfaces.point_roughness(
        refiner.roughness_of, points)).with_footprint_strata(samples)


@dataclass
class Footprint:
    """The candidates of one texture set: their one-point samples (``texels``, indices into the
    set's samples), the points of their footprints (``samples``, texel by texel, with Cycles'
    weights and grid slots), how many each has, and where they lie in the Footprints' arrays."""

    work: int
    texture_set: int
    texels: np.ndarray
    samples: TexelSamples
    counts: np.ndarray
    start: int = 0
    stop: int = 0
    texel_offset: int = 0      # the texture set's first one-point sample in the bake's arrays


@dataclass
class Footprints:
    """Every candidate's footprint: its points as ``addon/surface_integration.py`` integrates them
    (``points``: positions, shading normals, faces; the positions lifted by the shadow terminator
    offset are kept by :func:`refine` from passing through other surfaces), which of them are probe
    points (the grid's four corners), and per texture set a :class:`Footprint`."""

    points: surfaces.SurfacePoints
    probe: np.ndarray
    sets: list = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.points)

    @property
    def positions(self) -> np.ndarray:
        return self.points.position

    @property
    def normals(self) -> np.ndarray:
        return self.points.normal

    @property
    def surface_positions(self) -> np.ndarray:
        """The points on their faces, before the shadow terminator's lift."""
        return self.points.surface_position

    @property
    def candidates(self) -> int:
        return sum(len(f.texels) for f in self.sets)

    def owner(self) -> np.ndarray:
        """(len(self),) the candidate (0 .. candidates - 1, in order) each point belongs to."""
        if not self.sets:
            return np.zeros(0, np.int64)
        counts = np.concatenate([f.counts for f in self.sets])
        return np.repeat(np.arange(len(counts)), counts)


@dataclass
class Summary:
    """What a bake's adaptive anti-aliasing did, for the plan and the report."""

    texels: int            # texels with a one-point value (all adaptive texture sets)
    candidates: int        # texels probed
    refined: int           # texels that got the whole n x n footprint
    extra_points: int      # points integrated after the first pass
    samples_per_axis: int
    tolerances: Tolerances

    @property
    def share(self) -> float:
        return self.refined / self.texels if self.texels else 0.0

    def line(self) -> str:
        n = self.samples_per_axis
        return (f"Anti-aliasing: {self.refined:,} of {self.texels:,} texels ({100 * self.share:.1f} %) refined with "
                f"{n} x {n} points in Cycles' footprint, {self.candidates:,} probed; {self.extra_points:,} points "
                f"after the first pass (tolerance {self.tolerances.texel:.3g}, candidates above "
                f"{self.tolerances.candidate:.3g})")

    def record(self) -> dict:
        """Its entry in report.json."""
        return {"texels": self.texels, "probed": self.candidates, "refined": self.refined,
                "extra_points": self.extra_points, "samples_per_axis": self.samples_per_axis,
                "texel_tolerance": self.tolerances.texel, "candidate_tolerance": self.tolerances.candidate}


@dataclass
class Refinement:
    """The outcome of passes 2 and 3: the footprints, their points' values (NaN where a point was
    not integrated: the rest of a footprint whose probe agreed) and which candidates were refined."""

    footprints: Footprints
    values: dict
    refined: np.ndarray     # (candidates,) bool


class AdaptiveBake:
    """The adaptive anti-aliasing of a bake's image targets (see the module docstring).

    ``works`` are the bake's TargetWorks (``addon/results.py``) with one-point texture sets;
    ``refiners`` {(work index, texture set index): a TexelRefiner or SourceRefiner}.
    """

    def __init__(self, works, refiners: dict, samples_per_axis: int, tolerance: Tolerances):
        self.works = works
        self.refiners = refiners
        self.samples_per_axis = int(samples_per_axis)
        self.tolerances = tolerance

    def _sets(self):
        for (w, s), refiner in self.refiners.items():
            yield w, s, self.works[w].texture_sets[s], refiner

    def _values(self, results: dict, texture_set) -> dict:
        part = slice(texture_set.start, texture_set.stop)
        return {key: np.asarray(v)[part] for key, v in results.items()}

    def neighbourhood(self, points: np.ndarray) -> np.ndarray:
        """The one-point samples (bake indices) that deciding ``points`` reads: themselves, the
        3 x 3 neighbours of those that are texels of an adaptive texture set, and the scale
        lattice of those sets; sorted."""
        points = np.asarray(points, dtype=np.int64)
        found = [points]
        for _, _, texture_set, _ in self._sets():
            mine = points[(points >= texture_set.start) & (points < texture_set.stop)] - texture_set.start
            if not len(mine):
                continue
            samples = texture_set.samples
            grid = _grid(samples)
            for dx in (-1, 0, 1):
                for dy in (-1, 0, 1):
                    near = _neighbour(samples, grid, mine, dx, dy)
                    found.append(near[near >= 0] + texture_set.start)
            lattice = scale_lattice(samples)
            found.append((lattice if len(lattice) else np.arange(len(samples))) + texture_set.start)
        return np.unique(np.concatenate(found))

    def candidates(self, results: dict, points=None) -> dict:
        """{(work, texture set): its one-point samples rough enough to probe}, from the one-point
        ``results`` (the bake's arrays); with ``points`` (bake indices) only those are decided,
        and only :meth:`neighbourhood` of them is read."""
        chosen = {}
        for w, s, texture_set, _ in self._sets():
            which = np.arange(len(texture_set.samples))
            if points is not None:
                inside = points[(points >= texture_set.start) & (points < texture_set.stop)]
                which = inside - texture_set.start
            rough = roughness(self._values(results, texture_set), texture_set.samples, which)
            chosen[(w, s)] = which[rough > self.tolerances.candidate]
        return chosen

    def footprints(self, chosen: dict) -> Footprints:
        """The footprints of the chosen texels, texture set by texture set."""
        corners = corner_slots(self.samples_per_axis)
        parts, probe, sets, count = [], [], [], 0
        for w, s, texture_set, refiner in self._sets():
            texels = np.asarray(chosen.get((w, s), np.zeros(0, np.int64)), dtype=np.int64)
            if not len(texels):
                continue
            samples, points = refiner.refine(select_samples(texture_set.samples, texels), self.samples_per_axis,
                                             texels)
            owner = footprint_owners(samples.pixel, texture_set.samples.pixel[texels])
            counts = np.bincount(owner, minlength=len(texels))
            sets.append(Footprint(w, s, texels, samples, counts, count, count + len(points), texture_set.start))
            parts.append(points)
            probe.append(np.isin(samples.slot, corners))
            count += len(points)
        return Footprints(surfaces.SurfacePoints.concatenate(parts),
                          np.concatenate(probe) if probe else np.zeros(0, bool), sets)

    def refined(self, results: dict, footprints: Footprints, values: dict) -> np.ndarray:
        """(candidates,) whether each candidate's probe (``values`` at the probe points) differs
        from its one point by more than the texel tolerance (:func:`probe_disagrees`)."""
        out = []
        for part in footprints.sets:
            texture_set = self.works[part.work].texture_sets[part.texture_set]
            one = self._values(results, texture_set)
            at = {key: np.asarray(v)[part.start:part.stop] for key, v in values.items()}
            out.append(probe_disagrees(one, part.texels, part.counts, footprints.probe[part.start:part.stop], at,
                                       scales(one, texture_set.samples), self.tolerances, self.samples_per_axis))
        return np.concatenate(out) if out else np.zeros(0, bool)

    def summary(self, refinement: Refinement) -> Summary:
        texels = sum(len(texture_set.samples) for _, _, texture_set, _ in self._sets())
        computed = sum(int(np.isfinite(_flat(v)[:, 0]).sum()) for v in list(refinement.values.values())[:1])
        return Summary(texels, refinement.footprints.candidates, int(refinement.refined.sum()), computed,
                       self.samples_per_axis, self.tolerances)


def integrated_per_work(refinement: Refinement) -> dict:
    """{work index: points integrated after the first pass for its texels}."""
    first = next(iter(refinement.values.values()), None)
    out = {}
    for part in refinement.footprints.sets:
        done = int(np.isfinite(_flat(first)[part.start:part.stop, 0]).sum()) if first is not None else 0
        out[part.work] = out.get(part.work, 0) + done
    return out


def corner_slots(n: int) -> np.ndarray:
    """The grid slots of an n x n footprint's four corners: its probe points."""
    return np.unique([0, n - 1, n * (n - 1), n * n - 1])


def footprint_owners(footprint_pixels: np.ndarray, candidate_pixels: np.ndarray) -> np.ndarray:
    """Which candidate (by position in ``candidate_pixels``, one texel each) each footprint point is of."""
    order = np.argsort(candidate_pixels, kind="stable")
    return order[np.searchsorted(candidate_pixels[order], footprint_pixels)]


def probe_disagrees(one: dict, texels: np.ndarray, counts: np.ndarray, probe: np.ndarray, values: dict,
                    scale: dict, tolerance: Tolerances, samples_per_axis: int) -> np.ndarray:
    """(len(texels),) whether each candidate of one texture set is refined: its probe's mean
    (``values`` {output: (F, ...)} at its footprints' points, ``probe`` (F,) bool the probe points,
    ``counts`` points per candidate) differs from its one point (``one`` {output: one-point results},
    ``texels`` indices into them) by more than the texel tolerance, each output divided by its
    ``scale``; or a probe corner lies off the owner triangle."""
    owner = np.repeat(np.arange(len(texels)), counts)
    probes = np.bincount(owner[probe], minlength=len(texels))
    change = np.zeros(len(texels))
    for key, v in one.items():
        centre = _flat(v)[texels]
        at = _flat(values[key])[probe]
        mean = np.stack([np.bincount(owner[probe], at[:, c], len(texels)) for c in range(at.shape[1])],
                        axis=1) / np.maximum(probes, 1)[:, None]
        change = np.maximum(change, np.where(probes > 0, _largest(mean - centre), 0.0) / scale[key])
    # A footprint that the owner triangle's boundary cuts (a probe corner off the triangle) is
    # refined whole: its part on the triangle is not centred on the one point, and is small.
    return (change > tolerance.texel) | (probes < len(corner_slots(samples_per_axis)))


#: How far off its face a footprint point's segment back along the ray starts, as a share of the
#: segment's length: clear of the face's own rounding.
CUT_LIFT = 1e-4


def surface_crossings(scene, threads=None):
    """``crossing(origins, ends) -> (R,) bool`` for a ``core.Scene`` of the bake's occluders: whether
    any face lies on each segment from ``origins`` to ``ends`` (R, 3)."""
    def crossing(origins, ends):
        origins, ends = np.asarray(origins, dtype=np.float64), np.asarray(ends, dtype=np.float64)
        span = ends - origins
        length = np.linalg.norm(span, axis=1)
        out = np.zeros(len(origins), bool)
        real = np.flatnonzero(length > 0.0)
        if len(real):
            # Bounded by the longest segment (padded past the rounding of the core's local units): a
            # face beyond it is beyond every segment's end, and one within it is the closest hit
            # the unbounded ray finds (the same bits), but the walk stops there instead of
            # crossing the scene (a sculpt of millions of faces).
            reach = float(length[real].max()) * (1.0 + 1e-9)
            hits = scene.closest_hits(origins[real], span[real] / length[real, None],
                                      max_distance=reach if np.isfinite(reach) else None, threads=threads)
            out[real] = (hits["triangle"] >= 0) & (hits["distance"] <= length[real])
        return out
    return crossing


def cut_footprints(footprint: surfaces.SurfacePoints, owner: np.ndarray, directions: np.ndarray,
                   distances: np.ndarray, crossing) -> np.ndarray:
    """(len(directions),) bool: the texels whose footprint reaches a part of its source face that their
    ray could not have reached: another surface lies between it and where the ray started.

    In a selected-to-active bake a texel's footprint lies on the source face its ray hit (Cycles
    carries the jitter box onto that face), and part of that face may be hidden from every ray by
    another surface: one that crosses it (a sculpt's intersecting pieces, a spout entering a body)
    or hangs over it (a lid's rim).  No texel's one point lands there, so the roughness of the
    one-point results never sees it, yet it is dark and Cycles' mean over the footprint is too.
    The segment from each of the footprint's points (``footprint``, ``owner`` its texel) back
    along its texel's ray (``directions`` (T, 3) unit, ``distances`` (T,) from the ray's start),
    just off the face on the ray's side, meets that surface (``crossing``, :func:`surface_crossings`)."""
    count = len(directions)
    if not len(owner):
        return np.zeros(count, bool)
    back = -np.asarray(directions, dtype=np.float64)[owner]
    length = np.asarray(distances, dtype=np.float64)[owner]
    face = footprint.geometric_normal
    side = np.where(np.einsum("kj,kj->k", face, back) < 0.0, -1.0, 1.0)
    start = footprint.surface_position + (CUT_LIFT * side * length)[:, None] * face
    cut = crossing(start, start + length[:, None] * back)
    return np.bincount(owner[cut], minlength=count) > 0


def lift_clearer(scene, threads=None):
    """The ``clear_lifts`` of :func:`refine` for a ``core.Scene`` of the bake's occluders: what
    preparing does to the one-point pass (``blender/defects.cleared_lifts``)."""
    return lambda surface, lifted: scene.clear_lifts(surface, lifted, threads=threads)[0]


def refine(adaptive: AdaptiveBake, results: dict, integrate, points=None, clear_lifts=None) -> Refinement:
    """Passes 2 and 3 (module docstring) after the one-point ``results``: ``integrate(points)``
    returns the outputs at ``points`` (``surface_integration.SurfacePoints``, integrated as the
    one-point pass's are: ``surface_integration.integrate``); with ``points`` only those texels
    (bake indices) are decided and refined (a farm's shard).  ``clear_lifts(surface_positions,
    lifted) -> positions`` (:func:`lift_clearer`) keeps the footprints' points that the shadow
    terminator offset lifted from passing through another surface, as the one-point pass's were;
    point by point, so a shard gets what the one-shot bake does."""
    footprints = adaptive.footprints(adaptive.candidates(results, points))
    footprints.points = cleared_lifts(footprints.points, clear_lifts)
    values, refined = integrate_footprints(footprints.points, footprints.probe, footprints.owner(), results, integrate,
                                           lambda found: adaptive.refined(results, footprints, found))
    return Refinement(footprints, values, refined)


def cleared_lifts(points: surfaces.SurfacePoints, clear_lifts) -> surfaces.SurfacePoints:
    """``points`` (footprints') with those the shadow terminator offset lifted kept from passing
    through another surface by ``clear_lifts(surface_positions, lifted) -> positions``
    (:func:`lift_clearer`; None: as they are)."""
    if clear_lifts is not None and len(points) and np.any(points.position != points.surface_position):
        return replace(points, position=clear_lifts(points.surface_position, points.position))
    return points


def integrate_footprints(points: surfaces.SurfacePoints, probe: np.ndarray, owner: np.ndarray, like: dict, integrate,
                         decide):
    """Passes 2 and 3 over footprints' ``points`` (``owner``: each one's candidate): the ``probe``
    points integrated (``integrate(points) -> {output: values}``), ``decide(values) -> (candidates,)
    bool`` which candidates are refined, then the rest of their footprints integrated.  Returns
    ({output: (len(points), ...) values, NaN where not integrated} shaped as ``like``'s, refined)."""
    values = {key: np.full((len(points),) + np.asarray(v).shape[1:], np.nan) for key, v in like.items()}
    _integrate_into(values, points, probe, integrate)
    refined = decide(values)
    _integrate_into(values, points, refined[owner] & ~probe, integrate)
    return values, refined


def _integrate_into(values: dict, points: surfaces.SurfacePoints, which: np.ndarray, integrate) -> None:
    if not which.any():
        return
    found = integrate(points.subset(np.flatnonzero(which)))
    for key in values:
        values[key][which] = np.asarray(found[key]).reshape((int(which.sum()),) + values[key].shape[1:])


def combine(works, results: dict, refinement: Refinement):
    """The works and results with each candidate's points in place of its one point, texture set
    by texture set (its other samples first, then the candidates' points), weighted so that the
    write step gives a refined texel Cycles' mean over its footprint and a probed one the mean of
    its one point and probe.  Returns (new works, new results)."""
    footprints = refinement.footprints
    by_set = {(f.work, f.texture_set): f for f in footprints.sets}
    refined_of = dict(zip(((f.work, f.texture_set) for f in footprints.sets),
                          np.split(refinement.refined, np.cumsum([len(f.texels) for f in footprints.sets])[:-1]),
                          strict=False))
    first_count = len(next(iter(results.values()))) if results else 0
    order, new_works, position = [], [], 0
    for w, work in enumerate(works):
        if work.kind != "IMAGE":
            order.append(np.arange(work.start, work.stop))
            new_works.append(replace(work, start=position, stop=position + work.stop - work.start))
            position += work.stop - work.start
            continue
        sets, start = [], position
        for s, texture_set in enumerate(work.texture_sets):
            part = by_set.get((w, s))
            if part is None:
                index, merged = np.arange(texture_set.start, texture_set.stop), texture_set.samples
            else:
                index, merged = _merge_set(texture_set, part, refined_of[(w, s)], footprints.probe, first_count)
            order.append(index)
            sets.append(replace(texture_set, samples=merged, start=position, stop=position + len(index)))
            position += len(index)
        new_works.append(replace(work, texture_sets=sets, start=start, stop=position))
    index = np.concatenate(order) if order else np.zeros(0, np.int64)
    out = {}
    for key, values in results.items():
        values = np.asarray(values)
        more = refinement.values[key].astype(values.dtype, copy=False)
        out[key] = np.concatenate([values, more.reshape((len(more),) + values.shape[1:])])[index]
    return new_works, out


def _merge_set(texture_set, part: Footprint, refined: np.ndarray, probe: np.ndarray, first_count: int):
    """(indices into [one-point results, footprint values], merged samples) of one texture set."""
    kept, used, merged = merged_samples(texture_set.samples, part.texels, part.counts, part.samples, refined,
                                        probe[part.start:part.stop])
    index = np.concatenate([texture_set.start + kept, first_count + part.start + used])
    return index, merged


def merged_samples(samples: TexelSamples, texels: np.ndarray, counts: np.ndarray, footprint: TexelSamples,
                   refined: np.ndarray, probe: np.ndarray):
    """(the one-point samples kept, the footprint points used, the merged TexelSamples: those kept
    then those used, weighted) of one texture set's (or tile's) one-point ``samples`` whose
    candidates ``texels`` have the footprints ``footprint`` (``counts`` points each, ``probe`` its
    probe points) and were ``refined`` or not: a refined texel holds Cycles' weighted mean over its
    footprint, a probed one the mean of its one point and its probe."""
    owner = np.repeat(np.arange(len(texels)), counts)
    probes = np.bincount(owner[probe], minlength=len(texels))
    probed = ~refined & (probes > 0)              # the probe stands in with the one point
    # Footprint points used: every point of a refined texel, the probe points of a probed one.
    used = refined[owner] | (probed[owner] & probe)
    weight = np.where(refined[owner], footprint.weight, 1.0 / (1.0 + probes[owner]))[used]
    keep = np.ones(len(samples), bool)
    keep[texels[refined]] = False                # a refined texel's one point is dropped
    kept = np.flatnonzero(keep)
    one_weight = np.ones(len(samples))
    one_weight[texels[probed]] = 1.0 / (1.0 + probes[probed])
    chosen = select_samples(footprint, np.flatnonzero(used))
    merged = TexelSamples(width=samples.width, height=samples.height, samples_per_axis=samples.samples_per_axis,
                          pixel=np.concatenate([samples.pixel[kept], chosen.pixel]),
                          triangle=np.concatenate([samples.triangle[kept], chosen.triangle]),
                          barycentric=np.concatenate([samples.barycentric[kept], chosen.barycentric]),
                          coverage=samples.coverage, overlapping_samples=samples.overlapping_samples,
                          weight=np.concatenate([one_weight[kept], weight]), window=samples.window)
    return kept, np.flatnonzero(used), merged
