"""Ray-sampling baseline on Embree (the `embreex` package): AO and irradiance by Monte Carlo.

The comparison the paper makes (its QMC column), on the same shade points as our core:
- AO: cosine-weighted directions about the normal, AO = fraction of unoccluded rays (of length
  max_distance when given: Cycles' AO distance);
- irradiance E/pi: cosine-weighted directions, E/pi = mean of L(w) over unoccluded rays (L = 1 or a
  uniform colour for a uniform world, the equirectangular map otherwise, nearest texel).
Directions per point are a stratified sqrt(N) x sqrt(N) grid on the unit disk (concentric map,
lifted to the hemisphere), randomly rotated per point (Cranley-Patterson), so error falls like a
stratified estimator's.
- lamps (:meth:`EmbreeSampler.lights`): next-event estimation, as a path tracer lights a diffuse
  point: per lamp N jittered stratified samples, uniform over its area (rectangle, ellipse,
  polygon) or over its cap of directions (a sun's disk, a sphere lamp, a soft-falloff point lamp's
  disk), each with a shadow ray that stops at the lamp; one ray for a lamp with no extent.
  Radiance and attenuation (spot blend, spread) as the core's lamps (addon.lights.NativeLight).
Embree works in float32: the scene is centred first, and rays start a relative 1e-5 of the scene
size off the surface along the normal (their own offset, as any ray tracer needs).
"""
from __future__ import annotations

import math

import numpy as np


def _concentric_disk(u1, u2):
    """Shirley-Chiu concentric map from [0, 1)^2 to the unit disk."""
    a, b = 2 * u1 - 1, 2 * u2 - 1
    r = np.where(np.abs(a) > np.abs(b), a, b)
    phi = np.where(np.abs(a) > np.abs(b), (math.pi / 4) * b / np.where(a == 0, 1, a),
                   math.pi / 2 - (math.pi / 4) * a / np.where(b == 0, 1, b))
    phi = np.where((a == 0) & (b == 0), 0.0, phi)
    return r * np.cos(phi), r * np.sin(phi)


class EmbreeSampler:
    """Occlusion rays against a triangle soup with Embree."""

    def __init__(self, vertices, triangles):
        from embreex import rtcore_scene
        from embreex.mesh_construction import TriangleMesh

        vertices = np.asarray(vertices, np.float64)
        self.centre = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
        self.size = float(np.max(vertices.max(axis=0) - vertices.min(axis=0))) or 1.0
        self._scene = rtcore_scene.EmbreeScene()
        self._mesh = TriangleMesh(self._scene, (vertices - self.centre).astype(np.float32),
                                  np.asarray(triangles, np.int32))

    def _directions(self, normals, samples: int, rng):
        """(Q, S, 3) cosine-weighted directions about each normal."""
        side = max(1, int(round(math.sqrt(samples))))
        i, j = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")
        base_u = (i.ravel() + 0.5) / side
        base_v = (j.ravel() + 0.5) / side
        shift = rng.random((len(normals), 2))
        u1 = (base_u[None, :] + shift[:, :1]) % 1.0
        u2 = (base_v[None, :] + shift[:, 1:]) % 1.0
        x, y = _concentric_disk(u1, u2)
        z = np.sqrt(np.maximum(0.0, 1 - x * x - y * y))
        n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
        helper = np.where(np.abs(n[:, :1]) < 0.9, [[1.0, 0, 0]], [[0, 1.0, 0]])
        t = np.cross(helper, n)
        t /= np.linalg.norm(t, axis=1, keepdims=True)
        b = np.cross(n, t)
        return x[..., None] * t[:, None, :] + y[..., None] * b[:, None, :] + z[..., None] * n[:, None, :]

    def _visible(self, points, normals, dirs, max_distance=None):
        """(Q, S) bool: ray unoccluded (within max_distance along the unit directions, if given)."""
        q, s, _ = dirs.shape
        n = normals / np.linalg.norm(normals, axis=1, keepdims=True)
        origins = points - self.centre + 1e-5 * self.size * n
        origins = np.repeat(origins, s, axis=0).astype(np.float32)
        extra = {} if max_distance is None else {"dists": np.full(len(origins), max_distance, np.float32)}
        hit = self._scene.run(origins, dirs.reshape(-1, 3).astype(np.float32), query="OCCLUDED", **extra)
        return (np.asarray(hit) < 0).reshape(q, s)

    def ao(self, points, normals, samples: int, seed: int = 0, chunk: int = 4096, max_distance=None):
        """AO per point from `samples` cosine-weighted rays (of length max_distance, if given)."""
        rng = np.random.default_rng(seed)
        out = np.empty(len(points))
        step = max(1, chunk * 64 // max(1, samples))
        for start in range(0, len(points), step):
            p, n = points[start:start + step], normals[start:start + step]
            out[start:start + step] = self._visible(p, n, self._directions(n, samples, rng), max_distance).mean(axis=1)
        return out

    def irradiance(self, points, normals, samples: int, environment=None, seed: int = 0, chunk: int = 4096):
        """E/pi per point and channel (Q, 3); environment None (white), an RGB triple, or an
        equirectangular (H, W, 3) map in addon.core's layout."""
        rng = np.random.default_rng(seed)
        out = np.empty((len(points), 3))
        step = max(1, chunk * 64 // max(1, samples))
        colour = None
        if environment is None or np.ndim(environment) == 1:
            colour = np.ones(3) if environment is None else np.asarray(environment, float)
        for start in range(0, len(points), step):
            p, n = points[start:start + step], normals[start:start + step]
            dirs = self._directions(n, samples, rng)
            visible = self._visible(p, n, dirs)
            if colour is not None:
                out[start:start + step] = visible.mean(axis=1)[:, None] * colour
            else:
                radiance = equirect_nearest(environment, dirs.reshape(-1, 3)).reshape(dirs.shape[0], dirs.shape[1], 3)
                out[start:start + step] = (radiance * visible[..., None]).mean(axis=1)
        return out

    def lights(self, points, normals, lights, samples: int, seed: int = 0, chunk: int = 4096):
        """E/pi per point and channel (Q, 3) from ``lights`` (addon.lights.NativeLight), each with
        ``samples`` shadow rays per point (one for a lamp with no extent)."""
        from addon import lights as L

        rng = np.random.default_rng(seed)
        out = np.zeros((len(points), 3))
        n_all = normals / np.linalg.norm(normals, axis=1, keepdims=True)
        step = max(1, chunk * 64 // max(1, samples))
        for light in lights:
            delta = ((light.kind == L.DISTANT and light.radius == 0) or
                     (light.kind in (L.SPHERE, L.DISK) and light.radius == 0) or
                     (light.flags & L.SPREAD and light.spread_tan_half == 0))
            for start in range(0, len(points), step):
                p, n = points[start:start + step], n_all[start:start + step]
                if delta:
                    if light.kind == L.DISTANT:
                        w = np.broadcast_to(light.direction / np.linalg.norm(light.direction), p.shape)[:, None]
                        weight, length = np.ones((len(p), 1)), np.full((len(p), 1), np.inf)
                    elif light.kind in (L.SPHERE, L.DISK):
                        to = light.position - p
                        d = np.linalg.norm(to, axis=1)
                        w, weight, length = (to / d[:, None])[:, None], (1 / d ** 2)[:, None], (d * (1 - 1e-6))[:, None]
                    else:  # a collimated beam: along the lamp's normal, where the lamp covers the point
                        w = np.broadcast_to(-light.direction, p.shape)[:, None]
                        t = (light.position - p) @ -light.direction
                        hit = p + t[:, None] * -light.direction - light.position
                        su = hit @ light.axis_u / (light.axis_u @ light.axis_u)
                        sv = hit @ light.axis_v / (light.axis_v @ light.axis_v)
                        if light.kind == L.RECTANGLE:
                            inside = (np.abs(su) <= 1) & (np.abs(sv) <= 1)
                        else:
                            inside = su ** 2 + sv ** 2 <= 1
                        weight, length = (inside & (t > 0)).astype(float)[:, None], (t * (1 - 1e-6))[:, None]
                else:
                    w, weight, length = _lamp_samples(light, p, _stratified(len(p), samples, rng))
                cos = np.maximum((w * n[:, None]).sum(-1), 0.0)
                value = weight * cos * _attenuation(light, w)
                lit = value > 0
                if light.flags & L.CAST_SHADOW and lit.any():
                    origins = (p - self.centre + 1e-5 * self.size * n)[:, None].repeat(w.shape[1], 1)
                    rays = np.flatnonzero(lit)
                    dist = np.minimum(length.reshape(-1)[rays], 1e30).astype(np.float32)
                    hit = self._scene.run(origins.reshape(-1, 3)[rays].astype(np.float32),
                                          w.reshape(-1, 3)[rays].astype(np.float32), dists=dist, query="OCCLUDED")
                    visible = np.zeros(lit.size, bool)
                    visible[rays] = np.asarray(hit) < 0
                    value = value * visible.reshape(lit.shape)
                out[start:start + step] += value.sum(axis=1)[:, None] * light.radiance[None, :] / math.pi
        return out


def _stratified(count: int, samples: int, rng):
    """(count, S, 2) jittered stratified points of [0, 1)^2: one uniform point in each of
    sqrt(S) x sqrt(S) cells, independently for every row."""
    side = max(1, int(round(math.sqrt(samples))))
    i, j = np.meshgrid(np.arange(side), np.arange(side), indexing="ij")
    base = np.stack([i.ravel(), j.ravel()], -1).astype(np.float64)
    return (base[None] + rng.random((count, side * side, 2))) / side


def _basis(n):
    n = n / np.linalg.norm(n, axis=-1, keepdims=True)
    helper = np.where(np.abs(n[..., :1]) < 0.9, np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))
    t = np.cross(helper, n)
    t /= np.linalg.norm(t, axis=-1, keepdims=True)
    return t, np.cross(n, t), n


def _lamp_samples(light, points, uv):
    """Directions (Q, S, 3, unit), solid-angle weights (Q, S) and ray lengths (Q, S) for one lamp."""
    from addon import lights as L

    q, s = uv.shape[:2]
    if light.kind in (L.RECTANGLE, L.ELLIPSE, L.POLYGON):
        if light.kind == L.RECTANGLE:
            a, b = 2 * uv[..., 0] - 1, 2 * uv[..., 1] - 1
            x = light.position + a[..., None] * light.axis_u + b[..., None] * light.axis_v
            area = 4 * np.linalg.norm(light.axis_u) * np.linalg.norm(light.axis_v)
            normal = np.cross(light.axis_u, light.axis_v)
        elif light.kind == L.ELLIPSE:
            a, b = _concentric_disk(uv[..., 0], uv[..., 1])
            x = light.position + a[..., None] * light.axis_u + b[..., None] * light.axis_v
            area = math.pi * np.linalg.norm(light.axis_u) * np.linalg.norm(light.axis_v)
            normal = np.cross(light.axis_u, light.axis_v)
        else:
            v = light.vertices
            fans = [(v[0], v[k], v[k + 1]) for k in range(1, len(v) - 1)]
            areas = np.array([0.5 * np.linalg.norm(np.cross(b - a, c - a)) for a, b, c in fans])
            area = float(areas.sum())
            # The fan triangle by area (stratified along u), then uniform inside it.
            cumulative = np.concatenate([[0.0], np.cumsum(areas) / area])
            pick = np.clip(np.searchsorted(cumulative, uv[..., 0], side="right") - 1, 0, len(fans) - 1)
            u = (uv[..., 0] - cumulative[pick]) / (cumulative[pick + 1] - cumulative[pick])
            r1, r2 = np.sqrt(u), uv[..., 1]
            tri = np.array(fans)[pick]
            x = (1 - r1)[..., None] * tri[..., 0, :] + (r1 * (1 - r2))[..., None] * tri[..., 1, :] + \
                (r1 * r2)[..., None] * tri[..., 2, :]
            normal = np.cross(v[1] - v[0], v[2] - v[0])
        normal = normal / np.linalg.norm(normal)
        d = x - points[:, None, :]
        length = np.linalg.norm(d, axis=-1)
        w = d / length[..., None]
        cos_lamp = np.abs(w @ normal)
        if light.kind in (L.RECTANGLE, L.ELLIPSE):
            cos_lamp = np.maximum(-(w @ light.direction), 0.0)  # one-sided: emits along direction
        elif not light.flags & L.TWO_SIDED:
            cos_lamp = np.maximum(-(w @ normal), 0.0)
        weight = area / s * cos_lamp / np.maximum(length ** 2, 1e-300)
        return w, weight, length * (1 - 1e-6)
    # Caps: about the direction towards the lamp, uniform in solid angle.
    if light.kind == L.DISTANT:
        axis = np.broadcast_to(light.direction / np.linalg.norm(light.direction), (q, 3))
        cos_angle = np.full(q, math.cos(light.radius))
        distance = None
    else:
        to = light.position - points
        d = np.linalg.norm(to, axis=1)
        axis = to / d[:, None]
        r = light.radius
        cos_angle = (np.sqrt(np.maximum(0, 1 - (r / d) ** 2)) if light.kind == L.SPHERE else d / np.hypot(d, r))
        distance = d
    z = 1 - (1 - cos_angle)[:, None] * uv[..., 0]
    phi = 2 * math.pi * uv[..., 1]
    sin_z = np.sqrt(np.maximum(0, 1 - z * z))
    t, b, n = _basis(axis)
    w = (sin_z * np.cos(phi))[..., None] * t[:, None] + (sin_z * np.sin(phi))[..., None] * b[:, None] + \
        z[..., None] * n[:, None]
    weight = np.broadcast_to((2 * math.pi * (1 - cos_angle) / s)[:, None], (q, s))
    if distance is None:
        length = np.full((q, s), np.inf)
    elif light.kind == L.SPHERE:
        along = (w * (light.position - points)[:, None]).sum(-1)
        length = along - np.sqrt(np.maximum(along ** 2 - (distance ** 2 - light.radius ** 2)[:, None], 0))
    else:  # the disk through the centre, facing the point
        length = distance[:, None] ** 2 / (w * (light.position - points)[:, None]).sum(-1)
    return w, weight, length * (1 - 1e-6)


def _attenuation(light, w):
    from addon import lights as L

    out = np.ones(w.shape[:-1])
    if light.flags & L.SPOT:
        v = w @ np.asarray(light.spot_rows).T
        z = v[..., 2] / np.linalg.norm(v, axis=-1)
        if light.spot_smooth > 0:
            x = np.clip((z - light.spot_cos_half) * light.spot_smooth, 0, 1)
            out *= x * x * (3 - 2 * x)
        else:
            out *= z > light.spot_cos_half
    if light.flags & L.SPREAD and light.spread_tan_half > 0:
        c = np.clip(-(w @ light.direction), 1e-12, 1)
        out *= np.maximum((light.spread_tan_half - np.sqrt(1 - c * c) / c) * light.spread_normalisation, 0)
    return out


def equirect_nearest(image, dirs):
    """Nearest texel of an equirectangular map (row 0 = +Z, centre column = +X, columns grow with
    decreasing azimuth)."""
    height, width, _ = image.shape
    azimuth = np.arctan2(dirs[:, 1], dirs[:, 0])
    polar = np.arccos(np.clip(dirs[:, 2] / np.linalg.norm(dirs, axis=1), -1, 1))
    col = np.floor((0.5 - azimuth / (2 * math.pi)) * width).astype(int) % width
    row = np.clip(np.floor(polar / math.pi * height).astype(int), 0, height - 1)
    return image[row, col]


# --------------------------------------------------------------------------- several processes

# The embreex binding holds the GIL while it traces, so threads do not help; the benchmarks use
# one process per core instead, each with its own copy of the scene, built once when it starts.
_worker_sampler = None
_worker_build_seconds = 0.0


def _build_worker(vertices, triangles):
    import time

    global _worker_sampler, _worker_build_seconds
    started = time.perf_counter()
    _worker_sampler = EmbreeSampler(vertices, triangles)
    _worker_build_seconds = time.perf_counter() - started


def _run_worker(task):
    import time

    method, points, normals, samples, environment, seed, max_distance = task
    started = time.process_time()
    if method == "ao":
        values = _worker_sampler.ao(points, normals, samples, seed=seed, max_distance=max_distance)
    elif method == "lights":
        values = _worker_sampler.lights(points, normals, environment, samples, seed=seed)
    else:
        values = _worker_sampler.irradiance(points, normals, samples, environment=environment, seed=seed)
    return values, time.process_time() - started, _worker_build_seconds


class ParallelEmbree:
    """EmbreeSampler over ``processes`` worker processes (spawned: the parent may hold threads, as
    bpy does, that a fork would copy mid-flight).  After the first call ``build_seconds`` is the
    slowest worker's scene build; after each call ``cpu_seconds`` is the CPU time its workers
    spent tracing and shading.

        with ParallelEmbree(vertices, triangles, processes=2) as embree:
            ao = embree.ao(points, normals, samples=64)
    """

    def __init__(self, vertices, triangles, processes: int = 2):
        import multiprocessing

        self.processes = int(processes)
        vertices = np.ascontiguousarray(vertices, np.float64)
        triangles = np.ascontiguousarray(triangles, np.int64)
        self._pool = multiprocessing.get_context("spawn").Pool(
            self.processes, initializer=_build_worker, initargs=(vertices, triangles))
        self.build_seconds = 0.0
        self.cpu_seconds = 0.0

    def _map(self, method, points, normals, samples, environment, seed, max_distance=None):
        parts = np.array_split(np.arange(len(points)), 4 * self.processes)
        tasks = [(method, points[p], normals[p], samples, environment, seed + i, max_distance)
                 for i, p in enumerate(parts) if len(p)]
        results = self._pool.map(_run_worker, tasks, chunksize=1)
        self.cpu_seconds = sum(cpu for _, cpu, _ in results)
        self.build_seconds = max(build for _, _, build in results)
        return np.concatenate([values for values, _, _ in results])

    def ao(self, points, normals, samples: int, seed: int = 0, max_distance=None):
        return self._map("ao", points, normals, samples, None, seed, max_distance)

    def irradiance(self, points, normals, samples: int, environment=None, seed: int = 0):
        return self._map("irradiance", points, normals, samples, environment, seed)

    def lights(self, points, normals, lights, samples: int, seed: int = 0):
        return self._map("lights", points, normals, samples, lights, seed)

    def close(self):
        self._pool.close()
        self._pool.join()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
