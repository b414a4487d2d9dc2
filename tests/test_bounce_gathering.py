"""A bake's sparse final gather (``addon/bounce_interpolation.py``: Representatives, Spread): the
gathering points follow the cache's cubes, not the texels; every shade point's value depends on
itself and the bake, not on the points it is integrated with (tiles, chunks, a one-pass call), and
it stays close to the gather at every point."""
from __future__ import annotations

import numpy as np
import pytest

from addon import bounce_interpolation as interp


def _curved_sheet(n: int):
    x, y = np.meshgrid(np.linspace(0.0, 1.0, n), np.linspace(0.0, 1.0, n))
    positions = np.column_stack([x.ravel(), y.ravel(), 0.05 * np.sin(3.0 * x.ravel())])
    normals = np.tile([0.0, 0.0, 1.0], (n * n, 1))
    return positions, normals


def _chosen(positions, normals, h, split):
    grid = interp.grid_around(positions.min(axis=0), positions.max(axis=0), h)
    chosen = interp.Representatives(grid)
    for lo in range(0, len(positions), split):
        chosen.add(positions[lo:lo + split], normals[lo:lo + split], normals[lo:lo + split])
    return chosen


def test_the_choice_does_not_depend_on_how_the_candidates_were_split():
    positions, normals = _curved_sheet(120)
    whole = _chosen(positions, normals, 0.07, len(positions))
    tiles = _chosen(positions, normals, 0.07, 777)
    assert np.array_equal(whole.positions, tiles.positions) and np.array_equal(whole.key, tiles.key)
    # one per cube and lean: a 1 x 1 sheet in cubes of 0.07 (its bins, counted independently)
    cells = np.floor((positions - whole.grid.origin) / 0.07).astype(np.int64)
    assert len(whole) == len(np.unique(cells, axis=0))
    # each is the member of its cube nearest the cube's centre
    centre = whole.grid.origin + (np.floor((whole.positions - whole.grid.origin) / 0.07) + 0.5) * 0.07
    for k in range(0, len(whole), 17):
        same = np.all(cells == np.floor((whole.positions[k] - whole.grid.origin) / 0.07).astype(np.int64), axis=1)
        nearest = np.linalg.norm(positions[same] - centre[k], axis=1).min()
        assert np.linalg.norm(whole.positions[k] - centre[k]) == nearest


def test_a_field_linear_along_the_surface_is_reproduced_and_any_subset_gets_the_same_bits():
    positions, normals = _curved_sheet(150)
    chosen = _chosen(positions, normals, 0.06, 5000)
    assert len(chosen) < 0.03 * len(positions)

    def linear(p):
        return 0.3 + 2.0 * p[:, 0] - 1.5 * p[:, 1]
    values = np.column_stack([linear(chosen.positions)] * 3)
    spread = interp.Spread(chosen.grid, chosen.positions, chosen.normals, {"irradiance": values})
    found, own = interp.combine([spread], positions, normals)
    inside = np.all((positions[:, :2] > 0.1) & (positions[:, :2] < 0.9), axis=1)
    assert not own[inside].any() and own.max() < 0.5   # only near the sheet's edges a share of their own
    assert np.abs(found["irradiance"][:, 0] - linear(positions)).max() < 0.01 * np.abs(linear(positions)).max()
    rows = np.arange(4321, 9876)
    part, _ = interp.combine([spread], positions[rows], normals[rows])
    assert np.array_equal(part["irradiance"], found["irradiance"][rows])
    odd = np.arange(1, len(positions), 7)[::-1]
    part, _ = interp.combine([spread], positions[odd], normals[odd])
    assert np.array_equal(part["irradiance"], found["irradiance"][odd])


def test_surfaces_facing_apart_do_not_mix_and_a_point_far_from_any_gathers_itself():
    """A point under the sheet facing away, and one far above it, take nothing from it (their own
    gather, share 1); and a representative that sees a surface close by reaches no farther than
    half its harmonic mean distance to it."""
    positions, normals = _curved_sheet(60)
    chosen = _chosen(positions, normals, 0.1, len(positions))
    spread = interp.Spread(chosen.grid, chosen.positions, chosen.normals,
                           {"irradiance": np.ones((len(chosen), 3))})
    # the sheet's back, a point 0.01 below it, and a point far above it
    query = np.array([[0.5, 0.5, 0.0], [0.5, 0.5, -0.01], [0.5, 0.5, 0.9]])
    facing = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, -1.0], [0.0, 0.0, 1.0]])
    found, own = interp.combine([spread], query, facing)
    assert own.tolist() == [0.0, 1.0, 1.0]
    assert found["irradiance"][0] == pytest.approx([1.0, 1.0, 1.0])
    assert np.all(found["irradiance"][1:] == 0.0)
    short = interp.Spread(chosen.grid, chosen.positions, chosen.normals, {"irradiance": np.ones((len(chosen), 3))},
                          reach=np.full(len(chosen), 1e-3))
    _, own = interp.combine([short], positions[1830:1835] + [0.0, 0.0, 2e-3], normals[1830:1835])
    assert np.all(own == 1.0)


def test_the_candidates_lattice_keeps_a_bounded_share_of_the_texels():
    assert interp.candidate_stride(10_000) == 1
    assert interp.candidate_stride(1_200_000) == 1
    assert interp.candidate_stride(4_860_939) == 2          # the demo at 4096^2
    assert interp.candidate_stride(19_442_736) == 4         # and at 8192^2: 1.2 M candidates
    assert interp.candidate_stride(10 ** 12) == interp.MAX_STRIDE
