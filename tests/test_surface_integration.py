"""Shade points integrated as Cycles' bakes integrate them (addon/surface_integration.py), partial
transparency (addon/transparency.py) and the bump shadowing term (addon/bump_shadowing.py), without
Blender.

References computed independently: the brute-force ray caster of tests/reference.py (from a point
on a face the face is edge-on and hides nothing: what Cycles' rays do, which skip the face they
start on), closed forms for a plane's tilted hemisphere, and plain quadrature of the shadowing
term.  What Cycles itself bakes in these cases is measured in tests/test_materials_cycles.py.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from addon import bump_shadowing, core, surface_integration
from addon.surface_integration import SurfacePoints
from addon.transparency import OccluderSet, PartialOccluder, is_planar
from tests.reference import box, merge, occluded, quad, reference_moments, stratified_hemisphere

TILT = math.radians(45.0)
TILTED = np.array([math.sin(TILT), 0.0, math.cos(TILT)])
UP = np.array([0.0, 0.0, 1.0])
ARGS = {"outputs": ("ao", "bent_normal", "irradiance"), "resolution": 256, "environment": None,
        "max_distance": None, "threads": 2, "lights": None}


def _points(positions, normal, geometric=UP, lifted=None, mesh_normal=None) -> SurfacePoints:
    p = np.asarray(positions, float)
    n = np.tile(normal, (len(p), 1))
    g = np.tile(geometric, (len(p), 1))
    return SurfacePoints(p if lifted is None else lifted, n, p, g,
                         None if mesh_normal is None else np.tile(mesh_normal, (len(p), 1)),
                         edge_distance=np.full(len(p), 0.2))


def _lone_quad():
    return quad([-0.5, -0.5, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])


POINTS = [[0.0, 0.0, 0.0], [0.2, -0.1, 0.0], [-0.3, 0.25, 0.0]]


def test_ao_sees_through_its_own_face_and_irradiance_stops_at_it():
    """A lone quad, normal tilted 45 degrees: AO 1 (Cycles: 1.0), irradiance (1 + cos 45) / 2
    (Cycles: 0.8541)."""
    v, t = _lone_quad()
    out = surface_integration.integrate(OccluderSet(v, t), _points(POINTS, TILTED), ARGS)
    np.testing.assert_allclose(out["ao"], 1.0, atol=1e-6)
    np.testing.assert_allclose(out["irradiance"][:, 0], (1 + math.cos(TILT)) / 2, atol=5e-5)
    np.testing.assert_allclose(out["bent_normal"], np.tile(TILTED, (3, 1)), atol=5e-5)


def test_ao_behind_the_face_matches_rays_that_skip_it():
    """Beside a wall on the side the normal leans away from, over a patch of ground 0.6 below the
    side it leans to: the reference rays start on the quad itself (edge-on to them) and pass
    through it, as Cycles' do."""
    v, t = merge(_lone_quad(), quad([0.0, -1, -0.6], [2, 0, 0], [0, 2, 0]),
                 quad([-0.7, -3, -3.0], [0, 6, 0], [0, 0, 6]))
    points = _points(POINTS, TILTED)
    out = surface_integration.integrate(OccluderSet(v, t), points, ARGS)
    reference = [reference_moments(v, t, p, TILTED, strata=256)[1] @ TILTED / math.pi for p in POINTS]
    assert max(reference) < 0.95
    np.testing.assert_allclose(out["ao"], reference, atol=4e-3)
    # Without the pass behind the face its own face would hide everything below it.
    front = surface_integration.integrate(OccluderSet(v, t), _points(POINTS, TILTED, lifted=np.asarray(POINTS)
                                                                     + [0, 0, 1e-9]), ARGS)
    assert np.all(front["ao"] < np.asarray(reference) - 0.02)


def test_lifted_points_and_flat_normals_take_one_pass():
    v, t = _lone_quad()
    flat = surface_integration.plan_calls(_points(POINTS, UP), ("ao", "irradiance"), 1.0)
    assert [c.kind for c in flat] == ["all"]
    tilted = surface_integration.plan_calls(_points(POINTS, TILTED), ("ao", "irradiance"), 1.0)
    assert [c.kind for c in tilted] == ["all", "behind"]
    lifted = _points(POINTS, TILTED, lifted=np.asarray(POINTS) + [0, 0, 0.01])
    assert [c.kind for c in surface_integration.plan_calls(lifted, ("ao", "irradiance"), 1.0)] == \
        ["visibility", "radiance"]
    out = surface_integration.integrate(OccluderSet(v, t), lifted, ARGS)
    # AO from the lifted point (its own face below hides the steep part of the lune, not all);
    # irradiance from the face, as Cycles' Diffuse bake drops light from below it.
    np.testing.assert_allclose(out["irradiance"][:, 0], (1 + math.cos(TILT)) / 2, atol=5e-5)
    lifted_ref = [reference_moments(v, t, np.add(p, [0, 0, 0.01]), TILTED, strata=256)[1] @ TILTED / math.pi
                  for p in POINTS]
    np.testing.assert_allclose(out["ao"], lifted_ref, atol=4e-3)


def test_shading_normal_below_its_face_is_brought_back_in_front():
    normal = np.array([[1.0, 0.0, -0.2]])
    facing = surface_integration.facing_normals(normal, np.array([[0.0, 0.0, 1.0]]))
    assert surface_integration.MIN_FACING <= facing[0] @ UP < 2 * surface_integration.MIN_FACING
    assert np.linalg.norm(facing[0]) == pytest.approx(1.0)


# --------------------------------------------------------------------------- transparency

def test_partial_occluders_weigh_binary_visibilities_as_products_of_transmittances():
    """Two stacked planar cards of transmittance 0.5 and 0.75 over a point, against rays that
    multiply the transmittances of what they cross."""
    ground = quad([-3, -3, 0.0], [6, 0, 0], [0, 6, 0])
    card1 = quad([-0.6, -0.6, 0.3], [1.2, 0, 0], [0, 1.2, 0])
    card2 = quad([-0.2, -0.9, 0.6], [1.2, 0, 0], [0, 1.0, 0.2])
    occluders = OccluderSet(*ground, (PartialOccluder("one", *card1, 0.5), PartialOccluder("two", *card2, 0.75)))
    assert occluders.passes == 4 and len(occluders.combinations()) == 4
    points = np.array([[0.0, 0.0, 1e-9], [0.4, -0.2, 1e-9], [-0.5, 0.5, 1e-9]])
    out = surface_integration.integrate(occluders, _points(points, UP), ARGS)
    dirs, weight = stratified_hemisphere(UP, 256)
    for point, ao in zip(points, out["ao"]):
        through = np.ones(len(dirs))
        for (v, t), transmittance in ((card1, 0.5), (card2, 0.75)):
            through[occluded(v, t, point, dirs)] *= transmittance
        reference = weight * (through * dirs[:, 2]).sum() / math.pi
        assert ao == pytest.approx(reference, abs=4e-3)
    assert out["ao"].min() < 0.7


def test_planarity_and_the_limit_on_partial_occluders():
    card = quad([0, 0, 0], [1, 0, 0], [0, 1, 0])
    assert is_planar(*card)
    bent = (np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0.01], [0, 1, 0]], float), card[1])
    assert not is_planar(*bent)
    many = OccluderSet(*card, tuple(PartialOccluder(f"m{i}", *card, 0.5) for i in range(4)))
    with pytest.raises(NotImplementedError, match="at most 3"):
        many.combinations()


# --------------------------------------------------------------------------- bump shadowing

def _quadrature_factor(cos_tilt: float, strata: int = 400) -> float:
    """The open-sky factor by plain midpoint quadrature over the hemisphere of the smooth normal."""
    theta = (np.arange(strata) + 0.5) / strata * math.pi / 2
    phi = (np.arange(2 * strata) + 0.5) / (2 * strata) * 2 * math.pi
    t, p = np.meshgrid(theta, phi, indexing="ij")
    w = np.sin(t)
    s = math.sqrt(1 - cos_tilt ** 2)
    cos_n = np.maximum(s * np.sin(t) * np.cos(p) + cos_tilt * np.cos(t), 0.0)
    alpha2 = min(0.125 * (1 / cos_tilt ** 2 - 1), 1.0)
    g = 2.0 / (1.0 + np.sqrt(1.0 + alpha2 * np.tan(t) ** 2))
    return float((cos_n * g * w).sum() / (cos_n * w).sum())


@pytest.mark.parametrize("degrees", [0, 5, 18, 40, 70])
def test_open_sky_factor_against_quadrature(degrees):
    c = math.cos(math.radians(degrees))
    assert bump_shadowing.open_sky_factor(c) == pytest.approx(_quadrature_factor(c), abs=1e-4)


def test_a_tilted_material_normal_takes_the_bump_shadowing_term():
    v, t = _lone_quad()
    tilt = math.radians(20.0)
    normal = np.array([math.sin(tilt), 0.0, math.cos(tilt)])
    plain = surface_integration.integrate(OccluderSet(v, t), _points(POINTS, normal), ARGS)
    bumped = surface_integration.integrate(OccluderSet(v, t), _points(POINTS, normal, mesh_normal=UP), ARGS)
    factor = _quadrature_factor(math.cos(tilt))
    assert factor < 0.98
    np.testing.assert_allclose(bumped["irradiance"], plain["irradiance"] * factor, rtol=2e-4)
    np.testing.assert_allclose(bumped["ao"], plain["ao"], atol=1e-12)   # AO bakes do not use it


def test_sh_outputs_take_every_pass_that_ao_takes():
    """The SH family is summed over the passes as values (surface_integration.VALUE_OUTPUTS) while
    AO is derived from summed moments: both must see the same pass behind the face and the same
    partial occluders.  The clamped-cosine transfer's L00 is Y00 times the integral of V H cos,
    which is pi times AO, so the two agree to the default strip rule's error (AO's; transfer_cosine
    takes the exact strip rule: 3e-5 here, where a pass or an occluder missed would differ by more
    than 1e-3, as without the card below; glossy takes each point's roughness)."""
    wall = quad([-0.7, -3, -3.0], [0, 6, 0], [0, 0, 6])
    card = quad([-0.6, -0.6, 0.3], [1.2, 0, 0], [0, 1.2, 0])
    v, t = merge(_lone_quad(), quad([0.0, -1, -0.6], [2, 0, 0], [0, 2, 0]), wall)
    occluders = OccluderSet(v, t, (PartialOccluder("card", *card, 0.4),))
    points = _points(POINTS, TILTED)
    points = SurfacePoints(points.position, points.normal, points.surface_position, points.geometric_normal,
                           edge_distance=points.edge_distance, roughness=np.array([0.9, 0.5, 0.9]))
    arguments = ARGS | {"outputs": ("ao", "transfer_cosine", "glossy"), "sh_bands": 3}
    assert [c.kind for c in surface_integration.plan_calls(points, arguments["outputs"], 1.0)] == ["all", "behind"]
    out = surface_integration.integrate(occluders, points, arguments)
    y00 = 0.5 / math.sqrt(math.pi)
    np.testing.assert_allclose(out["transfer_cosine"][:, 0], y00 * math.pi * out["ao"], rtol=2e-4, atol=1e-15)
    assert out["ao"].min() < 0.9 and out["ao"].max() > 0.1       # both passes and the card matter
    without_card = surface_integration.integrate(OccluderSet(v, t), points, arguments)
    assert np.all(np.abs(without_card["ao"] - out["ao"]) > 1e-3)
    assert out["glossy"].shape == (3, 3) and np.all(np.isfinite(out["glossy"]))


def test_a_part_of_the_points_takes_the_core_calls_of_the_whole_bake():
    """Under a map, AO integrated with irradiance in one call takes the world-frame tables, apart
    the tangent frame's closed form, whose discretisation differs.  A bake with lifted points
    integrates apart; a part of it holding none of them (a farm's shard, adaptive anti-aliasing's
    footprints) must do the same (``together``), or its texels differ from their neighbours'."""
    v, t = merge(quad([-3, -3, 0.0], [6, 0, 0], [0, 6, 0]), quad([-0.6, -0.6, 0.3], [1.2, 0, 0], [0, 1.2, 0]),
                 quad([0.7, -2, 0.0], [0, 4, 0], [0, 0, 1.5]))
    rows = np.linspace(0.0, 1.0, 16)[:, None, None]
    sky = np.concatenate([0.2 + rows * np.ones((16, 32, 1)), 1.2 - rows * np.ones((16, 32, 1)),
                          0.5 + 0.4 * np.sin(np.linspace(0, 6.3, 32))[None, :, None] * np.ones((16, 32, 1))], axis=2)
    arguments = ARGS | {"outputs": ("ao", "irradiance"), "resolution": 32, "environment": sky}
    grid = np.array([[x, y, 0.0] for x in np.linspace(-0.5, 0.5, 6) for y in np.linspace(-0.5, 0.5, 6)])
    lifted = grid + [0.0, 0.0, 1e-3]
    lifted[::2] = grid[::2]                                  # half the points lie on their face
    points = SurfacePoints(lifted, np.tile(UP, (len(grid), 1)), grid, np.tile(UP, (len(grid), 1)),
                           edge_distance=np.full(len(grid), 0.2))
    on_face = np.flatnonzero(~points.lifted)
    whole = surface_integration.integrate(OccluderSet(v, t), points, arguments)
    part = surface_integration.integrate(OccluderSet(v, t), points.subset(on_face), arguments, together=False)
    for name in ("ao", "irradiance"):
        np.testing.assert_array_equal(part[name], whole[name][on_face])
    alone = surface_integration.integrate(OccluderSet(v, t), points.subset(on_face), arguments)
    assert np.abs(alone["ao"] - whole["ao"][on_face]).max() > 1e-4   # the paths do differ here
    # Together, the points on their faces take one call and the lifted ones theirs, row by row.
    mixed = surface_integration.integrate(OccluderSet(v, t), points, arguments, together=True)
    np.testing.assert_array_equal(mixed["ao"][on_face], alone["ao"])
    lifted_rows = np.flatnonzero(points.lifted)
    np.testing.assert_array_equal(mixed["irradiance"][lifted_rows], whole["irradiance"][lifted_rows])


def test_tiles_through_the_bake_sessions_integrate_as_the_whole_bake():
    """A streamed bake integrates its tiles through one set of Sessions (a scene per occluder set,
    a core session per set and call, planned for the box of every point): the tiles' results are
    the whole bake's, bit for bit, with a partial occluder, the pass behind tilted faces, bounded
    AO and an HDR sky; and the counters add up over the tiles."""
    wall = quad([-0.7, -3, -3.0], [0, 6, 0], [0, 0, 6])
    card = quad([-0.6, -0.6, 0.3], [1.2, 0, 0], [0, 1.2, 0])
    v, t = merge(_lone_quad(), quad([0.0, -1, -0.6], [2, 0, 0], [0, 2, 0]), wall)
    occluders = OccluderSet(v, t, (PartialOccluder("card", *card, 0.4),))
    grid = [[x, y, 0.0] for x in np.linspace(-0.45, 0.45, 5) for y in np.linspace(-0.45, 0.45, 4)]
    points = _points(grid, TILTED)
    sky = np.ones((8, 16, 3)) * np.linspace(0.2, 1.5, 16)[None, :, None]
    arguments = ARGS | {"resolution": 32, "environment": sky, "max_distance": 0.8}
    whole_count = surface_integration.Integration()
    whole = surface_integration.integrate(occluders, points, arguments, integration=whole_count, together=True)
    box = (np.array([-1.0, -1.0, -0.1]), np.array([1.0, 1.0, 0.1]))
    tiled_count = surface_integration.Integration()
    with surface_integration.Sessions(occluders, arguments, box) as sessions:
        cuts = [0, 3, 11, len(grid)]
        parts = [surface_integration.integrate(occluders, points.subset(np.arange(a, b)), arguments,
                                               integration=tiled_count, together=True, sessions=sessions)
                 for a, b in zip(cuts[:-1], cuts[1:])]
        assert len(sessions.scenes) == 2  # the opaque set and the one with the card, built once
    for name in arguments["outputs"]:
        np.testing.assert_array_equal(np.concatenate([p[name] for p in parts]), whole[name])
    assert tiled_count.behind_face == whole_count.behind_face > 0
    assert tiled_count.points == whole_count.points


# --------------------------------------------------------------------------- contact flags

def _spy(monkeypatch, through_counters: bool) -> list:
    """Wraps core.Scene.integrate and core.Integration.integrate (a bake's sessions) and records
    each call's return_contact.  With ``through_counters`` the flags are asked for as before
    contact_out: through the counters (return_stats), taking their moved_off_face."""
    asked = []

    def wrap(integrate):
        def spied(self, *args, return_contact=False, **kwargs):
            assert not kwargs.get("return_stats"), "surface integration asked for the core's counters"
            asked.append(return_contact)
            if not through_counters:
                return integrate(self, *args, return_contact=return_contact, **kwargs)
            result = integrate(self, *args, return_stats=return_contact, **kwargs)
            if return_contact:
                result["contact"] = result.pop("stats")["moved_off_face"]
            return result
        return spied

    monkeypatch.setattr(core.Scene, "integrate", wrap(core.Scene.integrate))
    monkeypatch.setattr(core.Integration, "integrate", wrap(core.Integration.integrate))
    return asked


def test_contact_flags_sort_the_pass_behind_the_faces_as_the_counters_did(monkeypatch):
    """Points with a leaning normal on a floor, some under a cube resting on it (two surfaces meet:
    fully occluded, so no pass behind the face) and some beside it: the contact flags, asked for
    alone, leave out of that pass exactly the points the counters' moved_off_face did, and every
    output is bit for bit what that path gives, in one call and through a bake's sessions."""
    v, t = merge(quad([-3, -3, 0.0], [6, 0, 0], [0, 6, 0]), box([-0.5, -0.5, 0.0], [0.5, 0.5, 1.0]))
    under = [[x, y, 0.0] for x in (-0.3, 0.0, 0.35) for y in (-0.2, 0.25)]
    beside = [[x, y, 0.0] for x in (-1.5, 0.9, 2.0) for y in (-0.8, 1.2)]
    points = _points(under + beside, TILTED)
    arguments = ARGS | {"resolution": 64}
    box_within = (np.array([-3.0, -3.0, -0.1]), np.array([3.0, 3.0, 0.1]))

    def bakes():
        counts = [surface_integration.Integration() for _ in range(2)]
        whole = surface_integration.integrate(OccluderSet(v, t), points, arguments, integration=counts[0])
        with surface_integration.Sessions(OccluderSet(v, t), arguments, box_within) as sessions:
            tiled = surface_integration.integrate(OccluderSet(v, t), points, arguments, integration=counts[1],
                                                  sessions=sessions)
        return (whole, tiled), counts

    asked = _spy(monkeypatch, through_counters=False)
    direct, direct_counts = bakes()
    assert True in asked                                   # the pass behind the faces was planned
    monkeypatch.undo()
    _spy(monkeypatch, through_counters=True)
    counted, counted_counts = bakes()
    for new, old in zip(direct, counted):
        for name in arguments["outputs"]:
            assert new[name].tobytes() == old[name].tobytes(), name
    for count in direct_counts + counted_counts:
        assert count.behind_face == len(beside)            # those under the cube were left out
    # Under the cube every output is 0 (the rule of native/src/surface_point.h); beside it the
    # pass behind the face adds what the floor's own face hid: the open lune below it.
    assert not np.any(direct[0]["ao"][:len(under)]) and not np.any(direct[0]["irradiance"][:len(under)])
    assert direct[0]["ao"][len(under):].min() > 0.5
