"""Texel footprints: the whole-texel grid and Cycles' +-1/4-texel jitter box (addon/texels.py).

What Cycles averages is checked against Cycles itself in tests/test_cycles_conventions.py
(``test_the_jitter_box_is_half_a_texel_wide``); here the ``"CYCLES"`` footprint must give the
same fractions on the same layout, keep to the owner triangle and the one-sample coverage mask.
"""
from __future__ import annotations

import numpy as np
import pytest

from addon.settings import BakeSettings
from addon.texels import CYCLES_SAMPLE_POSITION, rasterize_uv, texel_image

# The default plane's UV layout: the unit square split along its diagonal.
SQUARE = np.array([[[0, 0], [1, 0], [1, 1]], [[0, 0], [1, 1], [0, 1]]], float)


def _texel_positions(samples, uvs):
    """(S, 2) sample positions in texel units."""
    corners = uvs[samples.triangle] * (samples.width, samples.height)
    return np.einsum("sk,skd->sd", samples.barycentric, corners)


@pytest.mark.parametrize("n", [2, 3, 4, 7])
def test_cycles_footprint_stays_in_the_jitter_box_and_the_owner_triangle(n):
    size = 8
    one = rasterize_uv(SQUARE, size, size)
    box = rasterize_uv(SQUARE, size, size, samples_per_axis=n, footprint="CYCLES")
    np.testing.assert_array_equal(box.coverage, one.coverage)  # the mask is Cycles' mask
    assert box.samples_per_axis == n
    point = np.stack([box.pixel % size + CYCLES_SAMPLE_POSITION[0], box.pixel // size + CYCLES_SAMPLE_POSITION[1]], 1)
    offset = _texel_positions(box, SQUARE) - point
    assert np.abs(offset).max() <= 0.25 * (n - 1) / n + 1e-9
    assert np.all(box.barycentric > 0) and np.allclose(box.barycentric.sum(axis=1), 1.0)
    owner = dict(zip(one.pixel.tolist(), one.triangle.tolist(), strict=True))
    assert all(owner[p] == t for p, t in zip(box.pixel.tolist(), box.triangle.tolist(), strict=True))
    counts = np.bincount(box.pixel, minlength=size * size)
    off_diagonal = np.arange(size * size) % size != np.arange(size * size) // size
    assert np.all(counts[off_diagonal] == n * n)  # texels the diagonal does not cut keep every point
    np.testing.assert_allclose(box.weight[np.isin(box.pixel, np.flatnonzero(off_diagonal))], 1.0 / (n * n))
    # Cut texels: the grid points on the owner, plus the sample point with the weight of Cycles'
    # fallback after ten jitters off the owner, (1 - f)^10 with f the owner's share of the grid.
    np.testing.assert_allclose(np.bincount(box.pixel, box.weight, size * size)[one.pixel], 1.0)
    for texel in np.flatnonzero(~off_diagonal):
        mine = box.pixel == texel
        at_point = np.all(np.abs(offset[mine]) < 1e-9, axis=1)
        inside = int(mine.sum() - 1)
        fallback = (1.0 - inside / (n * n)) ** 10
        assert at_point.any() and 1 <= inside < n * n
        np.testing.assert_allclose(box.weight[mine][at_point].sum() - (1 - fallback) / inside * (at_point.sum() - 1),
                                   fallback, atol=1e-12)


def test_cycles_footprint_gives_cycles_step_fractions():
    # The convention test's figures: a step 0.1 texel past the sample point bakes 0.30, one 0.3
    # texel past it 0; the whole-texel grid gives 0.4 and 0.2.
    size, n = 8, 10
    for footprint, expected in (("CYCLES", (0.3, 0.0)), ("TEXEL", (0.4, 0.2))):
        samples = rasterize_uv(SQUARE, size, size, samples_per_axis=n, footprint=footprint)
        y = _texel_positions(samples, SQUARE)[:, 1]
        row = (samples.pixel // size == 3) & (samples.pixel % size != 3)
        for offset, fraction in zip((0.1, 0.3), expected, strict=True):
            lit = np.bincount(samples.pixel[row], (y[row] > 3.502 + offset).astype(float), size * size)
            count = np.bincount(samples.pixel[row], minlength=size * size)
            np.testing.assert_allclose((lit / np.maximum(count, 1))[count > 0], fraction, atol=1e-9)


def test_one_sample_is_the_same_for_both_footprints():
    rng = np.random.default_rng(5)
    uvs = rng.random((40, 3, 2))
    a = rasterize_uv(uvs, 32, 32)
    b = rasterize_uv(uvs, 32, 32, footprint="CYCLES")
    np.testing.assert_array_equal(a.pixel, b.pixel)
    np.testing.assert_array_equal(a.triangle, b.triangle)
    np.testing.assert_array_equal(a.barycentric, b.barycentric)


def test_sliver_owners_keep_their_sample_point():
    # A triangle far thinner than the grid spacing: no grid point lands in it, so its texels keep
    # the one sample (as Cycles falls back to the sample point after ten jitters outside).
    thin = np.array([[[0.0, 0.3046], [1.0, 0.3046], [0.5, 0.3049]]])  # around row 19 ((19.502) / 64)
    one = rasterize_uv(thin, 64, 64)
    box = rasterize_uv(thin, 64, 64, samples_per_axis=2, footprint="CYCLES")  # rows at +-1/8 texel
    assert len(one) > 0
    np.testing.assert_array_equal(np.sort(box.pixel), np.sort(one.pixel))


def test_settings_check_the_footprint():
    assert BakeSettings().texel_footprint == "TEXEL"
    assert BakeSettings(texel_footprint="CYCLES", samples_per_axis=3).texel_footprint == "CYCLES"
    with pytest.raises(ValueError, match="texel_footprint"):
        BakeSettings(texel_footprint="BOX")
    with pytest.raises(ValueError, match="footprint"):
        rasterize_uv(SQUARE, 4, 4, footprint="box")


def test_texel_image_takes_the_weighted_mean():
    box = rasterize_uv(SQUARE, 8, 8, samples_per_axis=3, footprint="CYCLES")
    values = _texel_positions(box, SQUARE)[:, 0]
    image, coverage = texel_image(values, box)
    expected = np.bincount(box.pixel, box.weight * values, 64) / np.bincount(box.pixel, box.weight, 64)
    np.testing.assert_allclose(image[..., 0].ravel(), expected, rtol=1e-6)
    assert np.all(coverage == 1.0)
    # Off the diagonal the mean is the sample point (the grid is symmetric about it).
    off = np.arange(64) % 8 != np.arange(64) // 8
    np.testing.assert_allclose(image[..., 0].ravel()[off], (np.arange(64) % 8 + CYCLES_SAMPLE_POSITION[0])[off],
                               atol=1e-5)
