"""The exact strip rule (native/src/exact_strips.h; issue 29, item 5: "a plane at a known angle ...
to 1e-9 for every band").

- a plane at a known angle (a tilted roof over the point: the visible region is a lune) against the
  lune's closed-form projection (tests/sh_reference.py lune_sh, Gauss-Legendre in the lune's own
  polar coordinates, where every Y_lm is a trigonometric polynomial) to 1e-9 for bands 0-7, for
  transfer, transfer_cosine and sh, at K = 32 and the default K = 256 (the same error at both:
  it is the rule, not the resolution);
- tilted quads over random points against an independent reference that is exact in u as well
  (exact_sh: visibility from the triangles themselves, on another frame's octahedral map, split at
  its own events), with crossings of two contours among the events;
- the band-1 outputs stay those of the default rule bit for bit when the exact rule runs beside them.
"""
import math

import numpy as np
import pytest

from addon.core import Scene
from addon.lights import PointLight, Sun
from tests import reference as ref
from tests import sh_reference as shr

BANDS = 8  # order 8: bands 0-7


def per_band_max(errors, bands=BANDS):
    return [float(np.abs(errors[..., b * b:(b + 1) ** 2]).max()) for b in range(bands)]


@pytest.mark.parametrize("resolution", [32, 256])
@pytest.mark.parametrize("normal", [(0.1, 0.2, 1.0), (-0.6, 0.3, 0.7)])
def test_plane_at_a_known_angle_is_exact_for_every_band(resolution, normal):
    # 1e9 wide, 0.3 away: the finite roof leaves about 0.3 / 1e9 radians of the lune's plane open.
    vertices, faces, m = shr.roof(50.0, 0.3, size=1e9)
    n = np.array(normal) / np.linalg.norm(normal)
    colour = np.array([0.25, 0.5, 2.0])
    res = Scene(vertices, faces).integrate([[0.0, 0.0, 0.0]], [n], outputs=("transfer", "transfer_cosine", "sh"),
                                           sh_bands=BANDS, resolution=resolution, environment=tuple(colour))
    lune, lune_cosine = shr.lune_sh(BANDS, n, m), shr.lune_sh(BANDS, n, m, cosine=True)
    errors = per_band_max(res["transfer"][0] - lune)
    cosine_errors = per_band_max(res["transfer_cosine"][0] - lune_cosine)
    sh_errors = per_band_max(res["sh"][0] - colour[:, None] * lune[None, :])
    print(f"K = {resolution}, roof at 50 degrees against its lune, max error per band 0-7: transfer",
          [f"{e:.1e}" for e in errors], "transfer_cosine", [f"{e:.1e}" for e in cosine_errors],
          "sh", [f"{e:.1e}" for e in sh_errors])
    assert max(errors) < 1e-9 and max(cosine_errors) < 1e-9 and max(sh_errors) < 2e-9


def tilted_quads(rng, count):
    """`count` quads of random tilt and size over the origin (they overlap as seen from below)."""
    parts = []
    for _ in range(count):
        centre = np.append(rng.uniform(-0.6, 0.6, 2), rng.uniform(0.3, 1.0))
        e1, e2 = rng.normal(size=3), rng.normal(size=3)
        e1 *= rng.uniform(0.4, 0.9) / np.linalg.norm(e1)
        e2 *= rng.uniform(0.4, 0.9) / np.linalg.norm(e2)
        parts.append(ref.quad(list(centre - 0.5 * e1 - 0.5 * e2), list(e1), list(e2)))
    return ref.merge(*parts)


@pytest.mark.parametrize("seed", [7, 29])
def test_tilted_polygons_match_a_reference_exact_in_u(seed):
    rng = np.random.default_rng(seed)
    vertices, faces = tilted_quads(rng, 3)
    points = np.column_stack([rng.uniform(-0.3, 0.3, (3, 2)), rng.uniform(-0.2, 0.1, 3)])
    normals = rng.normal(size=(3, 3))
    normals[:, 2] = np.abs(normals[:, 2]) + 0.5
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    # The reference's own events include crossings of two contours (and the pieces' ends, the fold).
    crossings = [shr.exact_events(vertices, faces, p, q)[1] for p, q in zip(points, normals)]
    assert sum(crossings) > 0
    expected = np.array([shr.exact_sh(vertices, faces, p, q, BANDS) for p, q in zip(points, normals)])
    expected_cosine = np.array([shr.exact_sh(vertices, faces, p, q, BANDS, cosine=True)
                                for p, q in zip(points, normals)])
    scene = Scene(vertices, faces)
    for resolution in (32, 256):
        res = scene.integrate(points, normals, outputs=("transfer", "transfer_cosine"), sh_bands=BANDS,
                              resolution=resolution)
        errors = per_band_max(res["transfer"] - expected)
        cosine_errors = per_band_max(res["transfer_cosine"] - expected_cosine)
        print(f"seed {seed}, K = {resolution}, crossings per point {crossings}: max error per band 0-7, transfer",
              [f"{e:.1e}" for e in errors], "transfer_cosine", [f"{e:.1e}" for e in cosine_errors])
        assert max(errors) < 1e-9 and max(cosine_errors) < 1e-9


def test_band_one_outputs_stay_bit_for_bit_beside_the_exact_rule():
    vertices, faces, points, normals = shr.sphere_over_ground(200)
    scene = Scene(vertices, faces)
    lamps = [Sun(direction=(-0.2, 0.1, -1.0), strength=2.0, angle=math.radians(5)),
             PointLight(position=(0.5, -0.5, 2.0), power=300.0, radius=0.2)]
    band_one = ("ao", "bent_normal", "irradiance", "vector_irradiance", "sh1")
    for environment in (None, (0.5, 1.0, 2.0)):
        for lights in (None, lamps):
            alone = scene.integrate(points, normals, outputs=band_one, resolution=32, environment=environment,
                                    lights=lights)
            beside = scene.integrate(points, normals, outputs=band_one + ("transfer", "transfer_cosine", "sh"),
                                     sh_bands=4, resolution=32, environment=environment, lights=lights)
            for name in band_one:
                assert np.array_equal(alone[name], beside[name]), name
            # The exact rule did run beside them: its bands 0 and 1 are not the default rule's.
            assert not np.array_equal(beside["sh"][..., :4], alone["sh1"])
