"""Independent references for the SH bands (nothing here calls the core or addon.spherical_harmonics).

- :func:`real_sh`: Sloan's real SH (Condon-Shortley phase) from numpy's Legendre series: P_l^m as
  the m-th derivative of P_l, the azimuth by atan2 (the core and the add-on use recurrences in x,
  y, z instead).
- :func:`region_sh`: the integral of every Y_lm over a region of the sphere given by a predicate,
  by Gauss-Legendre in cos(theta) and equally spaced azimuths about an axis of its choosing, on a
  grid dense enough for the regions used here (lunes and caps about the axis: exact but for the
  boundary in azimuth, which the lune's parameterisation puts on grid edges).
- :func:`lune_sh`: the hemisphere of n cut by the half-space m . omega >= 0, in its own
  coordinates (polar axis along n x m), where both great circles are meridians: spectrally exact.
- :func:`cap_factor`: Funk-Hecke of a cap: the integral of Y_lm over the cap of half-angle alpha
  about a is cap_factor(l, cos alpha) Y_lm(a), 2 pi * integral from cos alpha to 1 of P_l.
- :func:`isoline_sh`: the core's discretisation (K u-isolines in the tangent frame or the fixed
  world frame) computed independently: each isoline's visible stretches from the triangles' cones
  (and, in the world frame, the hemisphere) as linear inequalities in t, the SH integrated along
  them by Gauss-Legendre, and the strip rule of native/src/sh_isolines.h (open strips exact, a
  partly visible one w_sa x line + share x (strip - w_sa x line)); the world frame's midpoint rule.
"""
from __future__ import annotations

import math

import numpy as np

from tests import hard_reference as hard
from tests import reference as ref


def real_sh(bands: int, directions) -> np.ndarray:
    """(..., bands^2) at unit directions (..., 3)."""
    d = np.asarray(directions, float)
    z = np.clip(d[..., 2], -1.0, 1.0)
    phi = np.arctan2(d[..., 1], d[..., 0])
    s = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    out = np.zeros(d.shape[:-1] + (bands * bands,))
    for l in range(bands):  # noqa: E741
        legendre = np.polynomial.legendre.Legendre.basis(l)
        for m in range(l + 1):
            k = math.sqrt((2 * l + 1) / (4 * math.pi) * math.factorial(l - m) / math.factorial(l + m))
            p = (-1) ** m * s ** m * legendre.deriv(m)(z) if m else legendre(z)
            if m == 0:
                out[..., l * l + l] = k * p
            else:
                out[..., l * l + l + m] = math.sqrt(2) * k * p * np.cos(m * phi)
                out[..., l * l + l - m] = math.sqrt(2) * k * p * np.sin(m * phi)
    return out


def _basis(axis):
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    helper = np.array([1.0, 0, 0]) if abs(a[0]) < 0.9 else np.array([0, 1.0, 0])
    e1 = np.cross(a, helper)
    e1 /= np.linalg.norm(e1)
    return a, e1, np.cross(a, e1)


def roof(angle_degrees, height, size=1e7):
    """A huge quad tilted by `angle_degrees` about the y axis, `height` above the origin (its normal
    towards the origin is m): from the origin it hides {omega : m . omega < 0} (the lune's plane),
    up to a sliver of about height / size radians at its far edges."""
    beta = math.radians(angle_degrees)
    m = np.array([math.sin(beta), 0.0, -math.cos(beta)])
    centre = -height * m
    along = np.array([math.cos(beta), 0.0, math.sin(beta)])
    across = np.array([0.0, 1.0, 0.0])
    vertices, faces = ref.quad(list(centre - size * along - size * across), list(2 * size * along),
                               list(2 * size * across))
    return vertices, faces, m


def lune_sh(bands: int, n, m, nodes: int = 96, cosine: bool = False) -> np.ndarray:
    """Integral of Y_lm (times n . omega with `cosine`) over the lune {n . omega > 0, m . omega > 0}:
    about the polar axis
    a = n x m both great circles are meridians, so the lune is an interval of azimuth. In the polar
    angle theta about a (d omega = sin theta d theta d phi) every Y_lm is a trigonometric polynomial
    of degree < bands + 1, so Gauss-Legendre in (theta, azimuth) is exact to rounding; in cos theta
    it would not be (odd powers of sin theta = sqrt(1 - cos^2) leave about 1e-6 at 96 nodes)."""
    n = np.asarray(n, float) / np.linalg.norm(n)
    m = np.asarray(m, float) / np.linalg.norm(m)
    a = np.cross(n, m)
    a /= np.linalg.norm(a)
    # In the plane normal to a: the lune spans the azimuths where both n . w > 0 and m . w > 0.
    e1 = np.cross(n, a)               # n . e1 = 0 and e1 at the edge of n's hemisphere
    e2 = np.cross(a, e1)              # = n
    # Directions w(phi) = cos(phi) e1 + sin(phi) e2: n . w = sin(phi) > 0 for phi in (0, pi);
    # m . w = cos(phi) m.e1 + sin(phi) m.e2 > 0 from phi0 on (or up to phi1).
    mx, my = float(m @ e1), float(m @ e2)
    root = math.atan2(-mx, my)        # m . w = 0 at phi = root (mod pi)
    edges = sorted({(root % math.pi), math.pi, 0.0})
    lo = hi = None
    for start, stop in zip(edges, edges[1:]):
        mid = 0.5 * (start + stop)
        if math.cos(mid) * mx + math.sin(mid) * my > 0:
            lo, hi = start, stop
    x, w = np.polynomial.legendre.leggauss(nodes)
    phi = 0.5 * (hi - lo) * x + 0.5 * (hi + lo)
    wphi = 0.5 * (hi - lo) * w
    theta, wt = np.polynomial.legendre.leggauss(nodes)   # polar angle about a, on [0, pi]
    theta, wt = 0.5 * math.pi * (theta + 1.0), 0.5 * math.pi * wt
    c, p = np.meshgrid(np.cos(theta), phi, indexing="ij")
    s = np.sqrt(1.0 - c * c)
    dirs = (c[..., None] * a + s[..., None] * (np.cos(p)[..., None] * e1 + np.sin(p)[..., None] * e2))
    weights = (wt * np.sin(theta))[:, None] * wphi[None, :]
    if cosine:
        weights = weights * (dirs @ n)
    return np.einsum("ij,ijk->k", weights, real_sh(bands, dirs))


def legendre_integral(l: int, lo: float, hi: float) -> float:  # noqa: E741
    """Integral of P_l from lo to hi."""
    antiderivative = np.polynomial.legendre.Legendre.basis(l).integ()
    return float(antiderivative(hi) - antiderivative(lo))


def cap_factor(l: int, cos_angle: float) -> float:  # noqa: E741
    """2 pi * integral of P_l over [cos alpha, 1]."""
    return 2.0 * math.pi * legendre_integral(l, cos_angle, 1.0)


def cap_sh(bands: int, axis, cos_angle: float) -> np.ndarray:
    """Integral of Y_lm over the cap (Funk-Hecke)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    y = real_sh(bands, a)
    factors = np.repeat([cap_factor(b, cos_angle) for b in range(bands)], [2 * b + 1 for b in range(bands)])
    return factors * y


def band_energy(coefficients, bands: int) -> np.ndarray:
    """Per band l the sum over m of c_lm^2 (..., bands): independent of the axes and signs."""
    c = np.asarray(coefficients, float)
    return np.stack([np.sum(c[..., b * b:(b + 1) * (b + 1)] ** 2, axis=-1) for b in range(bands)], axis=-1)


# --------------------------------------------------------------------------- the isoline level

def _visible_stretches(tri, a, b, w, hemisphere=None):
    """Visible [t0, t1] pieces of d(t) = a + t b, t in [0, w], among triangles (M, 3, 3) in frame
    coordinates relative to the point (and, if given, where hemisphere . d(t) > 0). Returns
    (stretches, hit): hit when some triangle covers a stretch of positive length."""
    lo, hi = 0.0, w
    if hemisphere is not None:
        ga, gb = float(hemisphere @ a), float(hemisphere @ b)
        if gb > 0:
            lo = max(lo, -ga / gb)
        elif gb < 0:
            hi = min(hi, -ga / gb)
        elif ga <= 0:
            return [], False
    if not hi > lo:
        return [], False
    g = [np.cross(tri[:, 0], tri[:, 1]), np.cross(tri[:, 1], tri[:, 2]), np.cross(tri[:, 2], tri[:, 0])]
    orientation = np.sign(np.einsum("mk,mk->m", g[0], tri[:, 2]))
    keep = orientation != 0
    g = [x[keep] * orientation[keep, None] for x in g]
    t_lo, t_hi = np.zeros(len(g[0])), np.full(len(g[0]), w)
    for plane in g:
        pa, pb = plane @ a, plane @ b
        with np.errstate(divide="ignore", invalid="ignore"):
            root = -pa / pb
        t_lo = np.where(pb > 0, np.maximum(t_lo, root), t_lo)
        t_hi = np.where(pb < 0, np.minimum(t_hi, root), t_hi)
        t_hi = np.where((pb == 0) & (pa <= 0), -1.0, t_hi)
    spans = sorted((s, e) for s, e in zip(t_lo, t_hi) if e > s)
    hit = any(e > s for s, e in spans)
    out, t = [], lo
    for s, e in spans:
        s, e = max(s, lo), min(e, hi)
        if e <= s:
            continue
        if s > t:
            out.append((t, s))
        t = max(t, e)
    if t < hi:
        out.append((t, hi))
    return out, hit


def _line_samples(frame_rows, a, b, t0, t1, nodes, weights, cosine=False):
    """Gauss-Legendre samples over t in [t0, t1] of d(t) = a + t b: the directions F^T d / |d| (world
    axes) and the weights of d omega = dt / |d|^3 (with `cosine`, times the frame's z of d / |d|:
    the normal's cosine in a tangent frame)."""
    t = 0.5 * (t1 - t0) * nodes + 0.5 * (t1 + t0)
    d = a[None, :] + t[:, None] * b[None, :]
    r = np.linalg.norm(d, axis=1)
    world = (d / r[:, None]) @ frame_rows          # rows F: world = F^T local
    g = 0.5 * (t1 - t0) * weights / r ** 3
    if cosine:
        g = g * d[:, 2] / r
    return world, g


def _line_integral(bands, frame_rows, a, b, t0, t1, nodes, weights, cosine=False):
    """Integral over t in [t0, t1] of Y(F^T d / |d|) / |d|^3, and of 1 / |d|^3 (the solid angle)."""
    world, g = _line_samples(frame_rows, a, b, t0, t1, nodes, weights, cosine)
    return g @ real_sh(bands, world), float(np.sum(g))


def isoline_sh(vertices, faces, point, normal, resolution: int, bands: int, frame: str = "tangent") -> np.ndarray:
    """Bands [2, bands) (bands^2 - 4 values, world axes) of the integral of V H Y_lm with the core's
    discretisation (see the module docstring)."""
    rows = np.array(hard.core_tangent_frame(normal) if frame == "tangent" else hard.core_world_frame(), float)
    centre, scale = hard.core_normalisation(vertices, faces)
    p = (np.asarray(point, float) - centre) / scale
    tri = (np.asarray(vertices, float)[np.asarray(faces)] - centre) / scale - p
    tri = tri @ rows.T
    n_frame = rows @ (np.asarray(normal, float) / np.linalg.norm(normal))
    nodes, weights = np.polynomial.legendre.leggauss(48)
    octants = [(1, 1), (-1, 1)] if frame == "tangent" else [(1, 1), (-1, 1), (1, -1), (-1, -1)]
    du = 2.0 / resolution
    total = np.zeros(bands * bands)
    for i, u in enumerate(hard.isoline_u(resolution)):
        w = 1.0 - abs(u)
        line = np.zeros(bands * bands)
        line_solid = 0.0
        visible = np.zeros(bands * bands)
        visible_solid = 0.0
        hit = False
        for sy, sz in octants:
            a = np.array([u, 0.0, sz * w])
            b = np.array([0.0, sy, -sz])
            whole, solid = _line_integral(bands, rows, a, b, 0.0, w, nodes, weights)
            line += whole
            line_solid += solid
            stretches, octant_hit = _visible_stretches(tri, a, b, w, None if frame == "tangent" else n_frame)
            hit |= octant_hit
            for t0, t1 in stretches:
                part, solid = _line_integral(bands, rows, a, b, t0, t1, nodes, weights)
                visible += part
                visible_solid += solid
        if frame == "world":
            total += du * visible
            continue
        strip, strip_solid = _strip_integral(bands, rows, i, resolution, nodes, weights)
        if not hit:
            total += strip
            continue
        w_sa = strip_solid / line_solid
        total += w_sa * visible + (visible_solid / line_solid) * (strip - w_sa * line)
    return total[4:]


def _strip_integral(bands, rows, i, resolution, nodes, weights):
    """Exact integral of the SH (and of 1) over strip i of the +z diamond: Gauss-Legendre in u on
    pieces of width <= 1/32, split at u = 0."""
    du = 2.0 / resolution
    lo_u, hi_u = -1.0 + i * du, -1.0 + (i + 1) * du
    parts = [(lo_u, 0.0), (0.0, hi_u)] if lo_u < 0.0 < hi_u else [(lo_u, hi_u)]
    x8, w8 = np.polynomial.legendre.leggauss(8)
    total, solid = np.zeros(bands * bands), 0.0
    for lo, hi in parts:
        pieces = max(1, math.ceil((hi - lo) * 32))
        for k in range(pieces):
            a_u, b_u = lo + (hi - lo) * k / pieces, lo + (hi - lo) * (k + 1) / pieces
            for x, wx in zip(x8, w8):
                u = 0.5 * (b_u - a_u) * x + 0.5 * (b_u + a_u)
                w = 1.0 - abs(u)
                for sy in (1, -1):
                    part, s = _line_integral(bands, rows, np.array([u, 0.0, w]), np.array([0.0, sy, -1.0]), 0.0, w,
                                             nodes, weights)
                    total += 0.5 * (b_u - a_u) * wx * part
                    solid += 0.5 * (b_u - a_u) * wx * s
    return total, solid


# --------------------------------------------------------------------------- exact in u as well

def _contour_edges(tri):
    """The edges (K, 2, 3) of triangles (M, 3, 3), relative to the point, where visibility may
    change: boundary and non-manifold edges, and those whose two faces the point sees from
    opposite sides. Edges are matched by their end points' coordinates."""
    faces = {}
    facing = np.sign(np.einsum("mk,mk->m", np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), -tri[:, 0]))
    for f, corners in enumerate(tri):
        for k in range(3):
            a, b = corners[k], corners[(k + 1) % 3]
            key = tuple(sorted((tuple(a), tuple(b))))
            faces.setdefault(key, []).append((f, tuple(a) == key[0]))
    edges = []
    for key, around in faces.items():
        # Two faces that traverse the edge in opposite directions, seen from the same side: no change.
        if len(around) == 2 and around[0][1] != around[1][1] and facing[around[0][0]] == facing[around[1][0]]:
            continue
        edges.append(np.array(key))
    return edges


def _octahedral_pieces(edges):
    """The +z diamond's straight pieces ((u0, v0), (u1, v1)) of the edges' arcs: each edge split where
    it crosses the planes x = 0, y = 0 and z = 0, and its parts below z = 0 dropped."""
    pieces = []
    for a, b in edges:
        cuts = [0.0, 1.0]
        for axis in range(3):
            if (a[axis] < 0) != (b[axis] < 0) and a[axis] != b[axis]:
                cuts.append(a[axis] / (a[axis] - b[axis]))
        cuts = sorted(c for c in cuts if 0.0 <= c <= 1.0)
        for c0, c1 in zip(cuts, cuts[1:]):
            if c1 <= c0:
                continue
            p0, p1 = a + c0 * (b - a), a + c1 * (b - a)
            if p0[2] + p1[2] <= 0.0 or min(p0[2], p1[2]) < -1e-12 * np.abs(b - a).max():
                continue
            ends = [p / np.abs(p).sum() for p in (p0, p1)]
            pieces.append(((ends[0][0], ends[0][1]), (ends[1][0], ends[1][1])))
    return pieces


def _events(pieces):
    """The u where the visible part of the isoline at u may stop being analytic: the pieces' ends,
    the crossings of two pieces on the same side of v = 0, the fold u = 0 and the diamond's ends."""
    events = {-1.0, 0.0, 1.0}
    for (u0, _), (u1, _) in pieces:
        events.update((u0, u1))

    def v_at(piece, u):
        (u0, v0), (u1, v1) = piece
        return v0 + (u - u0) * (v1 - v0) / (u1 - u0)

    for i, first in enumerate(pieces):
        (a0, b0), (a1, b1) = first
        for second in pieces[i + 1:]:
            (c0, d0), (c1, d1) = second
            if (b0 + b1 > 0) != (d0 + d1 > 0) or a0 == a1 or c0 == c1:
                continue
            lo, hi = max(min(a0, a1), min(c0, c1)), min(max(a0, a1), max(c0, c1))
            if not hi > lo:
                continue
            g_lo, g_hi = v_at(first, lo) - v_at(second, lo), v_at(first, hi) - v_at(second, hi)
            if g_lo * g_hi < 0:
                events.add(lo + (hi - lo) * g_lo / (g_lo - g_hi))
    return sorted(e for e in events if -1.0 <= e <= 1.0)


def _reference_frame(normal):
    """Rows of a frame with z = n (deliberately not the core's tangent frame)."""
    n = np.asarray(normal, float) / np.linalg.norm(normal)
    helper = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.6 else np.array([0.0, 1.0, 0.0])
    x = np.cross(helper, n)
    x /= np.linalg.norm(x)
    return np.array([x, np.cross(n, x), n])


def exact_events(vertices, faces, point, normal) -> tuple[list[float], int]:
    """The events in u of exact_sh's octahedral map, and how many of them are crossings of two pieces."""
    rows = _reference_frame(normal)
    tri = (np.asarray(vertices, float)[np.asarray(faces)] - np.asarray(point, float)) @ rows.T
    pieces = _octahedral_pieces(_contour_edges(tri))
    events = _events(pieces)
    ends = {-1.0, 0.0, 1.0} | {u for piece in pieces for u, _ in piece}
    return events, sum(1 for e in events if e not in ends)


def exact_sh(vertices, faces, point, normal, bands: int, cosine: bool = False, nodes: int = 32) -> np.ndarray:
    """The integral of V H Y_lm (times n . omega with `cosine`) over the sphere, world axes, every
    band 0 .. bands-1, to rounding: on the octahedral map of a frame with z = n (not the core's),
    each u-isoline's visible stretches come from the triangles themselves (_visible_stretches: any
    triangle covering a direction hides it), are integrated in t by Gauss-Legendre, and the result,
    analytic in u between the events of _events, by Gauss-Legendre on every panel between them."""
    rows = _reference_frame(normal)
    tri = (np.asarray(vertices, float)[np.asarray(faces)] - np.asarray(point, float)) @ rows.T
    events = _events(_octahedral_pieces(_contour_edges(tri)))
    t_nodes, t_weights = np.polynomial.legendre.leggauss(48)
    u_nodes, u_weights = np.polynomial.legendre.leggauss(nodes)
    directions, samples = [], []
    for lo, hi in zip(events, events[1:]):
        if not hi > lo:
            continue
        for xu, wu in zip(u_nodes, u_weights):
            u = 0.5 * (hi - lo) * xu + 0.5 * (hi + lo)
            w = 1.0 - abs(u)
            for sy in (1, -1):
                a, b = np.array([u, 0.0, w]), np.array([0.0, sy, -1.0])
                stretches, _ = _visible_stretches(tri, a, b, w)
                for t0, t1 in stretches:
                    world, g = _line_samples(rows, a, b, t0, t1, t_nodes, t_weights, cosine)
                    directions.append(world)
                    samples.append(0.5 * (hi - lo) * wu * g)
    if not samples:
        return np.zeros(bands * bands)
    return np.concatenate(samples) @ real_sh(bands, np.concatenate(directions))


def sphere_over_ground(count: int, seed: int = 3):
    """(vertices, faces, points, normals): a sphere above a ground quad and ``count`` random shade
    points among them with upward-leaning normals, the scene the strip-rule tests share."""
    rng = np.random.default_rng(seed)
    vertices, faces = ref.merge(ref.uv_sphere(0.5, [0.2, 0.1, 1.0], 24, 12),
                                ref.quad([-3, -3, -0.5], [6, 0, 0], [0, 6, 0]))
    points = rng.uniform(-1, 1, (count, 3)) * [1, 1, 0.2]
    normals = rng.normal(size=(count, 3))
    normals[:, 2] = np.abs(normals[:, 2]) + 0.5
    return vertices, faces, points, normals
