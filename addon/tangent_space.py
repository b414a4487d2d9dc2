"""Tangent space: Blender's own (MikkTSpace) frames at shade points, and vectors expressed in them.

Pure numpy (no ``bpy``).  The frames come from ``Mesh.calc_tangents(uvmap=...)`` (per face corner:
``loops[i].tangent`` and ``bitangent_sign``, MikkTSpace) and the mesh's normals, combined as Blender
combines them when it writes a tangent-space normal map (``RE_bake_normal_world_to_tangent`` in
``render/intern/bake.cc``): at barycentrics (u, v, w) of a loop triangle

- T = the corners' tangents interpolated (not normalised), N = the corner normals interpolated
  on smooth faces, the polygon's normal on flat ones, and B = sign * (N x T), the sign that of the
  interpolated bitangent signs;
- a world-space vector n goes to object space as M^T n (M the object matrix), is solved for in
  the (not orthonormal) basis [T B N], and normalised: n_t = normalize([T B N]^-1 M^T n).

A normal-map decoder that rebuilds n = normalize(x T + y B + z N) from (x, y, z) therefore gets
the world (object) direction back; ``tests/test_tangent_space.py`` checks this convention against
Cycles' own tangent-space normal bake.  Bent normals use it (``bent_normal_space = "TANGENT"``).

Irradiance directions (vector irradiance, band-1 SH) are linear forms: E(n) = n . v.  Engines that
keep such data per texel and light it with a tangent-space normal map (Half-Life 2's radiosity
normal mapping, the H-basis of Habel and Wimmer 2010) express it in the surface's *orthonormal*
tangent frame, so that E = n_t . v_t holds for the decoded normal.  ``orthonormal_frames`` gives
that frame (Gram-Schmidt of the same T and N in world space: N' = N/|N|, T' = the part of T
normal to N', B' = +-N' x T' on the bitangent's side); ``to_orthonormal`` expresses vectors in it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TangentSpace:
    """One mesh's tangent-space data (object space) and its matrix.

    - ``loop_tangents`` (L, 3), ``loop_signs`` (L,): ``loops.tangent``, ``loops.bitangent_sign``
      after ``Mesh.calc_tangents``;
    - ``loop_normals`` (L, 3): ``Mesh.corner_normals``;
    - ``polygon_normals`` (F, 3), ``polygon_smooth`` (F,) bool;
    - ``triangle_loops`` (T, 3), ``triangle_polygons`` (T,): the loop triangles;
    - ``matrix_world`` (4, 4).
    """

    loop_tangents: np.ndarray
    loop_signs: np.ndarray
    loop_normals: np.ndarray
    polygon_normals: np.ndarray
    polygon_smooth: np.ndarray
    triangle_loops: np.ndarray
    triangle_polygons: np.ndarray
    matrix_world: np.ndarray

    def __post_init__(self):
        for name in ("loop_tangents", "loop_signs", "loop_normals", "polygon_normals", "matrix_world"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.float64))
        for name in ("triangle_loops", "triangle_polygons"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=np.int64))
        object.__setattr__(self, "polygon_smooth", np.asarray(self.polygon_smooth, dtype=bool))
        if self.loop_tangents.shape != self.loop_normals.shape or self.loop_signs.shape != self.loop_tangents.shape[:1]:
            raise ValueError("loop_tangents, loop_signs and loop_normals must describe the same loops")
        if self.matrix_world.shape != (4, 4):
            raise ValueError(f"matrix_world must be 4 x 4, got {self.matrix_world.shape}")

    def frames(self, triangle, barycentric) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(T, B, N), each (Q, 3), object space, at (triangle (Q,), barycentric (Q, 3)), as Blender
        builds them (not normalised)."""
        triangle = np.asarray(triangle, dtype=np.int64)
        b = np.asarray(barycentric, dtype=np.float64)
        loops = self.triangle_loops[triangle]
        tangent = np.einsum("qk,qkj->qj", b, self.loop_tangents[loops])
        normal = np.einsum("qk,qkj->qj", b, self.loop_normals[loops])
        polygons = self.triangle_polygons[triangle]
        flat = ~self.polygon_smooth[polygons]
        normal[flat] = self.polygon_normals[polygons[flat]]
        sign = np.where(np.einsum("qk,qk->q", b, self.loop_signs[loops]) < 0.0, -1.0, 1.0)
        bitangent = sign[:, None] * np.cross(normal, tangent)
        return tangent, bitangent, normal

    def to_tangent(self, world_vectors, triangle, barycentric) -> np.ndarray:
        """(Q, 3) unit vectors in tangent space for world-space ``world_vectors`` (Q, 3) at the
        given points; (0, 0, 1) where the frame is singular (no UV area, no tangent)."""
        world = np.asarray(world_vectors, dtype=np.float64)
        local = world @ self.matrix_world[:3, :3]            # M^T n, written for row vectors
        tangent, bitangent, normal = self.frames(triangle, barycentric)
        basis = np.stack([tangent, bitangent, normal], axis=2)  # columns T, B, N
        det = np.linalg.det(basis)
        scale = np.einsum("qij,qij->q", basis, basis)
        regular = np.abs(det) > 1e-12 * np.maximum(scale, 1e-300) ** 1.5
        out = np.tile([0.0, 0.0, 1.0], (len(world), 1))
        if np.any(regular):
            solved = np.linalg.solve(basis[regular], local[regular][:, :, None])[:, :, 0]
            length = np.linalg.norm(solved, axis=1, keepdims=True)
            ok = length[:, 0] > 0
            rows = np.flatnonzero(regular)[ok]
            out[rows] = solved[ok] / length[ok]
        return out

    def orthonormal_frames(self, triangle, barycentric) -> np.ndarray:
        """(Q, 3, 3) world-space orthonormal frames, rows T', B', N' (see the module notes); the
        identity where the frame is singular.  B' lies on the side of the mapped bitangent, so a
        mirroring object matrix keeps the frame's handedness what the UVs say."""
        tangent, bitangent, normal = self.frames(triangle, barycentric)
        linear = self.matrix_world[:3, :3]
        world_tangent = tangent @ linear.T                    # surface tangents map with M
        world_bitangent = bitangent @ linear.T
        world_normal = normal @ np.linalg.inv(linear)         # normals with M^-T
        n = _unit(world_normal)
        t = _unit(world_tangent - np.einsum("qj,qj->q", world_tangent, n)[:, None] * n)
        b = np.cross(n, t)
        b *= np.where(np.einsum("qj,qj->q", b, world_bitangent) < 0.0, -1.0, 1.0)[:, None]
        frames = np.stack([t, b, n], axis=1)
        singular = ~np.any(t != 0, axis=1) | ~np.any(n != 0, axis=1)
        frames[singular] = np.eye(3)
        return frames

    def to_orthonormal(self, world_vectors, triangle, barycentric) -> np.ndarray:
        """World-space vectors (Q, 3) (or (Q, C, 3)) as components along T', B', N'."""
        frames = self.orthonormal_frames(triangle, barycentric)
        vectors = np.asarray(world_vectors, dtype=np.float64)
        if vectors.ndim == 2:
            return np.einsum("qij,qj->qi", frames, vectors)
        return np.einsum("qij,qcj->qci", frames, vectors)


def _unit(v: np.ndarray) -> np.ndarray:
    length = np.linalg.norm(v, axis=1, keepdims=True)
    return np.divide(v, length, out=np.zeros_like(v), where=length > 0)


# --------------------------------------------------------------------------- outputs in other spaces

@dataclass(frozen=True)
class SurfaceFrames:
    """Where a target's shade points lie on it, for turning their values into its object or
    tangent space: its object matrix, and (where an output is in tangent space) its TangentSpace
    and the target's (triangle, barycentric) of each point."""

    matrix_world: np.ndarray
    tangents: TangentSpace | None = None
    triangle: np.ndarray | None = None
    barycentric: np.ndarray | None = None


def normal_in_space(values: np.ndarray, space: str, frames: SurfaceFrames) -> np.ndarray:
    """World-space unit vectors (Q, 3) in object space (``OBJECT``) or Blender's normal-map
    tangent space (``TANGENT``), unit length."""
    if space == "TANGENT":
        return frames.tangents.to_tangent(values, frames.triangle, frames.barycentric)
    # Normals map with the inverse transpose; back to object space is its inverse: M^T.
    part = values @ frames.matrix_world[:3, :3]
    length = np.linalg.norm(part, axis=1, keepdims=True)
    return np.divide(part, length, out=np.zeros_like(part), where=length > 0)


def vectors_in_space(values: np.ndarray, space: str, frames: SurfaceFrames) -> np.ndarray:
    """Vectors (Q, C, 3) (vector irradiance: one per colour) along the orthonormal tangent frame."""
    return frames.tangents.to_orthonormal(values, frames.triangle, frames.barycentric)


def sh1_in_space(values: np.ndarray, space: str, frames: SurfaceFrames) -> np.ndarray:
    """Band-1 SH (Q, C, 4) with its directions along the orthonormal tangent frame: band 1 is
    (-y, z, -x) times a constant, so it turns like a vector."""
    vectors = np.stack([-values[..., 3], -values[..., 1], values[..., 2]], axis=-1)   # (Q, C, xyz)
    turned = frames.tangents.to_orthonormal(vectors, frames.triangle, frames.barycentric)
    out = values.copy()
    out[..., 1], out[..., 2], out[..., 3] = -turned[..., 1], turned[..., 2], -turned[..., 0]
    return out
