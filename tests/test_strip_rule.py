"""The user's choice of strip rule (issue 29: ``strip_rule``): "exact" (the default: transfer,
transfer_cosine and sh of order 3 or more are exact in u under a uniform world) or "centre" (main's
rule before it: each strip's centre isoline with the exact strip correction, O(1/K^2) in u, at
about AO's cost).

- "centre" is the old rule: bands 2+ against the isoline-level reference of tests/sh_reference.py
  (isoline_sh, the core's discretisation restated independently) to 1e-9; bands 0-1 are the
  default rule's moments, i.e. sh1 of a white world bit for bit; and its error against the lune of
  a roof at 50 degrees is the rule's O(1/K^2) (between 1e-6 and 1e-3 at K = 128, falling about 4x
  per doubling), where "exact" is within 1e-9;
- the band-1 outputs are the same under either rule, bit for bit;
- bad values are refused by integrate, session, estimate and BakeSettings, naming the argument.
"""
import numpy as np
import pytest

from addon.core import Scene
from addon.settings import BakeSettings
from tests import sh_reference as shr

NORMAL = np.array([0.1, 0.2, 1.0]) / np.linalg.norm([0.1, 0.2, 1.0])


def per_band_max(errors, bands):
    return [float(np.abs(errors[..., b * b:(b + 1) ** 2]).max()) for b in range(bands)]


def test_centre_is_the_isoline_rule_and_exact_the_closed_form():
    vertices, faces, _ = shr.roof(50.0, 0.3, size=1e3)
    scene = Scene(vertices, faces)
    res = scene.integrate([[0.0, 0.0, 0.0]], [NORMAL], outputs=("transfer",), sh_bands=6, resolution=32,
                          strip_rule="centre")
    expected = shr.isoline_sh(vertices, faces, [0, 0, 0], NORMAL, 32, 6)
    errors = per_band_max(np.concatenate([np.zeros(4), res["transfer"][0, 4:] - expected]), 6)[2:]
    print("centre: roof at 50 degrees, max error per band 2-5 against the isoline-level reference:",
          [f"{e:.1e}" for e in errors])
    assert max(errors) < 1e-9

    vertices, faces, m = shr.roof(50.0, 0.3, size=1e9)
    scene = Scene(vertices, faces)
    lune = shr.lune_sh(5, NORMAL, m)
    errors = {}
    for rule in ("centre", "exact"):
        for k in (128, 256):
            got = scene.integrate([[0, 0, 0]], [NORMAL], outputs=("transfer",), sh_bands=5, resolution=k,
                                  strip_rule=rule)["transfer"][0]
            errors[rule, k] = float(np.abs(got - lune).max())
    print("roof at 50 degrees against its lune, max error over bands 0-4:",
          {key: f"{e:.2e}" for key, e in errors.items()})
    assert 1e-6 < errors["centre", 128] < 1e-3
    assert 2.5 < errors["centre", 128] / errors["centre", 256] < 6  # O(1/K^2)
    assert errors["exact", 128] < 1e-9 and errors["exact", 256] < 1e-9


def test_centre_keeps_the_default_rule_for_bands_zero_and_one_and_band_one_outputs_are_unchanged():
    vertices, faces, points, normals = shr.sphere_over_ground(100)
    scene = Scene(vertices, faces)
    band_one = ("ao", "bent_normal", "irradiance", "vector_irradiance", "sh1")
    outputs = band_one + ("transfer", "transfer_cosine", "sh")
    results = {rule: scene.integrate(points, normals, outputs=outputs, sh_bands=4, resolution=32,
                                     environment=(1.0, 1.0, 1.0), strip_rule=rule) for rule in ("centre", "exact")}
    centre, exact = results["centre"], results["exact"]
    for name in band_one:
        assert np.array_equal(centre[name], exact[name]), name
    # Under a white world sh1 is the default rule's visibility moments in SH: so is centre's L0-L1.
    for channel in range(3):
        assert np.array_equal(centre["transfer"][:, :4], centre["sh1"][:, channel])
        assert np.array_equal(centre["sh"][:, channel, :4], centre["sh1"][:, channel])
    assert np.array_equal(centre["sh"][:, 0, 4:], centre["transfer"][:, 4:])
    # The rules differ where a contour cuts a strip, by about the centre rule's error at K = 32.
    for name in ("transfer", "transfer_cosine", "sh"):
        difference = np.abs(centre[name] - exact[name]).max()
        assert 1e-6 < difference < 2e-2 * np.abs(exact[name]).max(), name
    # The default is "exact".
    default = scene.integrate(points, normals, outputs=outputs, sh_bands=4, resolution=32, environment=(1.0, 1.0, 1.0))
    for name in outputs:
        assert np.array_equal(default[name], exact[name]), name


@pytest.mark.parametrize("value", ["Centre", "center", "fast", None, 1])
def test_bad_strip_rules_are_refused(value):
    vertices, faces, _ = shr.roof(50.0, 0.3, size=10.0)
    scene = Scene(vertices, faces)
    point, normal = [[0.0, 0.0, 0.0]], [NORMAL]
    for call in (lambda: scene.integrate(point, normal, outputs=("transfer",), sh_bands=3, strip_rule=value),
                 lambda: scene.session(outputs=("transfer",), sh_bands=3, strip_rule=value),
                 lambda: scene.estimate(point, normal, outputs=("transfer",), sh_bands=3, strip_rule=value)):
        with pytest.raises(ValueError, match="strip_rule must be one of"):
            call()
    with pytest.raises(ValueError, match="strip_rule must be one of"):
        BakeSettings(outputs=("transfer",), strip_rule=value)


def test_a_session_takes_the_strip_rule_as_integrate_does():
    vertices, faces, _ = shr.roof(50.0, 0.3, size=10.0)
    scene = Scene(vertices, faces)
    points = np.array([[0.0, 0.0, 0.0], [0.1, -0.2, 0.0]])
    normals = np.array([NORMAL, [0.0, 0.0, 1.0]])
    for rule in ("centre", "exact"):
        one = scene.integrate(points, normals, outputs=("transfer", "sh"), sh_bands=3, resolution=32,
                              environment=(0.2, 0.4, 0.8), strip_rule=rule)
        with scene.session(outputs=("transfer", "sh"), sh_bands=3, resolution=32, environment=(0.2, 0.4, 0.8),
                           points_within=(points.min(0), points.max(0)), strip_rule=rule) as session:
            many = session.integrate(points, normals)
        for name in ("transfer", "sh"):
            assert np.array_equal(one[name], many[name]), (rule, name)
