"""Refining the surface cache where its direct light has edges (pure numpy): a sun's patch on a
wall, a shadow's border, seen from nearby.

The cache's patches carry the direct light at their centroids, and the final gather reads it
linearly interpolated between the grid's vertices, so an edge sharper than a patch is smeared
over two.  A receiver far away does not see the difference; one beside the lit surface does (the
floor's last texels against a sunlit wall: the wall's smeared sun patch is most of what they see).

- **Which patches**: those whose direct light spans much of its own level around them: the patch's
  centroid and its three vertices' values (the smooth field) differ by more than
  :data:`CONTRAST` of the largest (relative, so a dim room's edges count as a bright facade's),
  the most contrasted first, at most :data:`CHILDREN` children in all (the budget's order is
  the contrast's, ties by index: deterministic).
- **Children**: a refined patch of level n is cut into r x r sub-triangles of the triangle's grid of
  level r n (:data:`FACTOR`), whose direct light is integrated as the cache's own.  Where another
  surface hovers over a refined patch (a ray from its centroid along its normal, on either side,
  meets one within the patch's size: a model resting on the ground), its triangle's children are
  :data:`NEAR_FACTOR` times finer: the receivers there are closer to it than a patch is wide, and
  the light under the other surface changes within a few of its children.
- **What the gather reads**: the coarse field plus a correction, each child's albedo x E/pi less
  the coarse field's value at its centroid, averaged onto the fine grid's vertices (the fine cells
  of patches not refined count as 0) and interpolated linearly: continuous, and 0 beyond the
  refined patches, so nothing steps at their border.  The bounces between patches keep the coarse
  patches (the indirect light is smooth; only the last bounce's near field needs the edges).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import bounce_grid as grid

#: A refined patch of level n becomes FACTOR x FACTOR children of level FACTOR x n.
FACTOR = 4
#: Finest grid level (a triangle's children never go below 1 / MAX_LEVEL of its edge).
MAX_LEVEL = 256
#: A patch is refined where its direct light varies by more than this share of its largest value.
CONTRAST = 0.25
#: Most children over the whole scene.
CHILDREN = 24000
#: Where another surface comes within a patch's size of a refined patch: its triangle's factor,
#: finest level and the extra children they may take.
NEAR_FACTOR = 16
NEAR_MAX_LEVEL = 1024
NEAR_CHILDREN = 200000
#: Values below this share of the scene's brightest patch count as dark (no relative contrast).
DARK = 1e-3


@dataclass(frozen=True)
class Refinement:
    """The children of the refined patches: per triangle its fine ``level`` (0: not refined), the
    first of its fine cells in ``child`` (each fine cell's child, -1 where its patch is not refined)
    and of its fine vertices; per child its triangle, barycentric centroid, position, the face's
    normal, albedo and the fine vertices of its cell."""

    level: np.ndarray            # (M,)
    cell_first: np.ndarray       # (M,)
    child: np.ndarray            # (F,)
    vertex_first: np.ndarray     # (M,)
    vertex_count: int
    uses: np.ndarray             # (Vf,) fine cells around each fine vertex
    triangle: np.ndarray         # (K,)
    barycentric: np.ndarray      # (K, 3)
    position: np.ndarray         # (K, 3)
    normal: np.ndarray           # (K, 3)
    albedo: np.ndarray           # (K, 3)
    child_vertices: np.ndarray   # (K, 3)
    patches: int                 # coarse patches refined

    def __len__(self) -> int:
        return len(self.triangle)

    def smooth(self, delta: np.ndarray, hidden: np.ndarray | None = None) -> np.ndarray:
        """(2Vf, 3) per fine vertex and side the mean of ``delta`` (2K, 3: child-side order
        2 * child + side) over the fine cells around it, 0 for cells not refined; where some of a
        vertex's children are ``hidden`` (2K,) bool, shut inside a solid, and some not, the mean
        of those that are not (as ``SurfaceCache.smooth``)."""
        total, children = grid.sums_at_vertices(self.child_vertices, self.vertex_count, delta)
        field = total / np.maximum(np.repeat(self.uses, 2), 1.0)[:, None]
        if hidden is None or not hidden.any():
            return field
        return grid.mean_of_visible(self.child_vertices, self.vertex_count, delta, hidden, field, children)

    def correction(self, triangle: np.ndarray, barycentric: np.ndarray, back: np.ndarray,
                   field: np.ndarray) -> np.ndarray:
        """(H, 3) the smooth correction ``field`` (:meth:`smooth`) at hits on ``triangle`` (side
        ``back``); 0 on triangles not refined."""
        out = np.zeros((len(triangle), field.shape[1]))
        refined = np.flatnonzero(self.level[triangle] > 0)
        if not len(refined):
            return out
        tri = triangle[refined]
        corners, weights = grid.cells(self.level[tri], barycentric[refined]).corners(self.vertex_first[tri])
        out[refined] = np.einsum("hk,hkc->hc", weights, field[2 * corners + back[refined, None]])
        return out


def contrast(cache, direct: np.ndarray) -> np.ndarray:
    """(C,) each patch's relative contrast of direct light (the larger of its two sides'):
    (largest - smallest) / largest over its centroid and its three vertices' smooth values."""
    brightness = direct.mean(axis=1)
    vertex = cache.smooth(direct).mean(axis=1)
    dark = DARK * max(float(brightness.max(initial=0.0)), 1e-300)
    result = np.zeros(len(cache))
    for side in (0, 1):
        values = np.column_stack([brightness[side::2]] + [vertex[2 * cache.patch_vertices[:, k] + side]
                                                          for k in range(3)])
        high = values.max(axis=1)
        share = (high - values.min(axis=1)) / np.maximum(high, dark)
        result = np.maximum(result, share)
    return result


def refine(cache, direct: np.ndarray, triangle_albedo, corners: np.ndarray,
           children: int = CHILDREN, near_children: int = NEAR_CHILDREN, near=None) -> Refinement | None:
    """The children of the patches whose direct light (``direct`` (2C, 3), node-side order) has
    edges; ``corners`` (M, 3, 3) the triangles' corner positions, ``triangle_albedo`` their corner
    albedo (None: the cache's own albedo); ``near(patches, reach) -> (len(patches),) bool``: whether
    another surface comes within ``reach`` (per patch) of each, whose triangles may then take
    ``near_children`` more children (None or 0: no near-field children).  None where no patch
    qualifies."""
    score = contrast(cache, direct)
    triangle_factor = np.clip(MAX_LEVEL // cache.level, 1, FACTOR)
    factor = triangle_factor[cache.triangle]
    candidates = np.flatnonzero((score > CONTRAST) & (factor > 1))
    if not len(candidates):
        return None
    if near is not None and near_children > 0:
        # A candidate patch's size: the square root of twice its triangle's area over its level.
        owner = cache.triangle[candidates]
        c = corners[owner]
        size = np.sqrt(np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1)) / cache.level[owner]
        touched = np.unique(owner[near(candidates, size)])
        triangle_factor[touched] = np.clip(NEAR_MAX_LEVEL // cache.level[touched], 1, NEAR_FACTOR)
        factor = triangle_factor[cache.triangle]
        children += near_children if len(touched) else 0
    ordered = candidates[np.argsort(-score[candidates], kind="stable")]
    spent = np.cumsum(factor[ordered] ** 2)
    chosen = np.zeros(len(cache), bool)
    chosen[ordered[spent <= children]] = True
    if not chosen.any():
        return None
    triangles = np.unique(cache.triangle[chosen])
    count = len(cache.level)
    level = np.zeros(count, np.int64)
    level[triangles] = cache.level[triangles] * triangle_factor[triangles]
    cells = level * level
    cell_first = np.concatenate([[0], np.cumsum(cells)[:-1]]).astype(np.int64)
    vertices = np.where(level > 0, grid.vertex_total(level), 0)
    vertex_first = np.concatenate([[0], np.cumsum(vertices)[:-1]]).astype(np.int64)
    child = np.full(int(cells.sum()), -1, np.int64)
    uses = np.zeros(int(vertices.sum()))
    kept_triangle, kept_barycentric, kept_vertices = [], [], []
    made = 0
    for t in triangles:
        n, fine = int(cache.level[t]), int(level[t])
        centroids = grid.sub_triangle_barycentrics(fine)
        parent = cache.first[t] + grid.cells(np.full(len(centroids), n), centroids).index()
        mine = np.flatnonzero(chosen[parent])
        local_vertices = grid.patch_vertices(fine)
        np.add.at(uses, vertex_first[t] + local_vertices.ravel(), 1.0)
        child[cell_first[t] + mine] = made + np.arange(len(mine))
        made += len(mine)
        kept_triangle.append(np.full(len(mine), t, np.int64))
        kept_barycentric.append(centroids[mine])
        kept_vertices.append(vertex_first[t] + local_vertices[mine])
    triangle = np.concatenate(kept_triangle)
    barycentric = np.concatenate(kept_barycentric)
    position = np.einsum("ck,ckj->cj", barycentric, corners[triangle])
    normal = cache.normal[cache.first[triangle]]
    if triangle_albedo is None:
        albedo = cache.albedo[cache.nodes_at(triangle, barycentric)]
    else:
        albedo = np.clip(np.einsum("ck,ckj->cj", barycentric, np.asarray(triangle_albedo, np.float64)[triangle]),
                         0.0, 1.0)
    return Refinement(level, cell_first, child, vertex_first, int(vertices.sum()), uses, triangle, barycentric,
                      position, normal, albedo, np.concatenate(kept_vertices), int(chosen.sum()))
