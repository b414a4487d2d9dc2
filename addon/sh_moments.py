"""The SH bands of a core pass (numpy only, no ``bpy``): the arrays the core writes for bands
[2, B) (``sb_integrate_exact``), and the full band vectors 0 .. B-1 that the outputs read.

Which rule in u: ``transfer`` and ``transfer_cosine`` (every order) and ``sh`` of 3 bands or more
under a uniform world take the core's exact strip rule (native/src/exact_strips.h: a strip that a
contour cuts is integrated exactly in u too), for all their bands, 0 and 1 included (the rule's own
moments, ``ShArrays.exact``). The band-1 outputs (ao, bent_normal, irradiance, vector_irradiance,
sh1) keep the default strip rule bit for bit, in the same pass, and so does ``sh`` with 2 bands
(``sh1`` bit for bit). Under an environment map (the world-frame tables) every output keeps the
default rule: the exact rule is the tangent frame's. The user's ``strip_rule`` "centre" gives them
the default rule too (about AO's cost, O(1/K^2) in u; bit for bit what they were before the exact rule).

How many bands a pass integrates: the most any of its outputs needs (``Output.sh_bands`` of the
registry for the requested order N: ``sh`` and ``transfer`` N, ``transfer_cosine`` N + 1); the
glossy output needs its material's order, so its points are grouped by order
(``glossy_groups``) and each group is its own pass.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import glossy
from . import outputs as registry
from .outputs import band_one

MIN_BANDS, MAX_BANDS = 2, 16
#: The strip rules in u of the outputs that take the exact one (``exact_rule``): "exact" (the
#: default) or "centre" (each strip's centre isoline, O(1/K^2) in u, at about AO's cost).
STRIP_RULES = ("exact", "centre")


@dataclass
class ShArrays:
    """What the core writes beyond bands 0 and 1 for Q points: (Q, S) of V H, and per channel
    (Q, 3, S) from the map and from the lamps (each None when not integrated), S = bands^2 - 4."""

    bands: int
    geometry: np.ndarray | None
    radiance: np.ndarray | None
    lights: np.ndarray | None
    #: (Q, 4): the exact strip rule's moments (integral of V H, of V H omega), or None (default rule).
    exact: np.ndarray | None = None


def check_bands(value, name: str = "sh_bands") -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not MIN_BANDS <= int(value) <= MAX_BANDS:
        raise ValueError(f"{name} must be an integer in [{MIN_BANDS}, {MAX_BANDS}] (bands l = 0 .. {name} - 1), "
                         f"got {value!r}")
    return int(value)


def check_strip_rule(value, name: str = "strip_rule") -> str:
    if value not in STRIP_RULES:
        raise ValueError(f"{name} must be one of {STRIP_RULES}, got {value!r}")
    return value


def has_visibility_outputs(outputs) -> bool:
    """Whether ``outputs`` hold a visibility SH output (transfer, transfer_cosine: SH bands, no radiance)."""
    return any(not registry.REGISTRY[o].radiance and registry.REGISTRY[o].sh_bands for o in outputs)


def exact_rule(bands: int, outputs, textured: bool, bounded: bool = False, strip_rule: str = "exact") -> bool:
    """Whether a pass takes the exact strip rule: asked for (`strip_rule` "exact"), a uniform world,
    unbounded, with a visibility output (transfer, transfer_cosine) or the ``sh`` output of 3 bands
    or more."""
    if textured or bounded or strip_rule != "exact":
        return False
    return has_visibility_outputs(outputs) or ("sh" in outputs and bands > MIN_BANDS)


def allocate(count: int, bands: int, outputs, textured: bool, lamps: bool, bounded: bool = False,
             strip_rule: str = "exact") -> ShArrays | None:
    """Arrays for a pass of `bands` bands over `outputs` (None for 2 bands under the default rule:
    the moments alone). The visibility bands are integrated only where an output reads them: the
    visibility outputs, and the radiance ones under a uniform world (its colour times them)."""
    exact = np.zeros((count, 4)) if exact_rule(bands, outputs, textured, bounded, strip_rule) else None
    if bands <= MIN_BANDS:
        return None if exact is None else ShArrays(bands, None, None, None, exact)
    size = bands * bands - 4
    geometry = has_visibility_outputs(outputs) or (registry.radiance(outputs) and not textured)
    return ShArrays(bands, np.zeros((count, size)) if geometry else None,
                    np.zeros((count, 3, size)) if textured else None, np.zeros((count, 3, size)) if lamps else None,
                    exact)


def visibility(moments: registry.Moments, arrays: ShArrays | None) -> np.ndarray:
    """(Q, B^2): the integral of V H Y_lm, world axes."""
    if arrays is not None and arrays.exact is not None:
        low = band_one(arrays.exact[:, 0], arrays.exact[:, 1:4])
    else:
        low = band_one(moments.solid_angle, moments.first_moment)
    return low if arrays is None or arrays.geometry is None else np.concatenate([low, arrays.geometry], axis=1)


def radiance(moments: registry.Moments, arrays: ShArrays | None, colour) -> np.ndarray:
    """(Q, 3, B^2): the integral of L V H Y_lm per channel (world and lamps), world axes; bands 0
    and 1 from the radiance moments (``_sh1``'s formula)."""
    if arrays is not None and arrays.exact is not None and arrays.bands > MIN_BANDS:
        # A uniform world: its colour times the exact rule's moments, plus the lamps' own.
        zeroth = np.asarray(colour)[None, :] * arrays.exact[:, None, 0]
        first = np.asarray(colour)[None, :, None] * arrays.exact[:, None, 1:4]
        if moments.lamp_radiance is not None:
            zeroth, first = zeroth + moments.lamp_radiance, first + moments.lamp_first_radiance
        low = band_one(zeroth, first)
    else:
        low = band_one(moments.radiance, moments.first_radiance)
    if arrays is None or arrays.bands <= MIN_BANDS:
        return low
    high = arrays.radiance if arrays.radiance is not None else \
        np.asarray(colour)[None, :, None] * arrays.geometry[:, None, :]
    if arrays.lights is not None:
        high = high + arrays.lights
    return np.concatenate([low, high], axis=2)


def pass_bands(outputs, sh_bands: int) -> int:
    """The bands the outputs other than glossy need from the core."""
    needs = [registry.REGISTRY[o].sh_bands(sh_bands) for o in outputs if registry.REGISTRY[o].sh_bands]
    return max(needs, default=MIN_BANDS)


def glossy_orders(roughness: np.ndarray, glossy_bands: int | None) -> np.ndarray:
    """Each point's glossy bands: `glossy_bands`, or its roughness's (glossy.bands_for)."""
    if glossy_bands is not None:
        return np.full(len(roughness), glossy_bands, np.int64)
    orders = {value: glossy.bands_for(value) for value in np.unique(roughness).tolist()}
    return np.array([orders[value] for value in roughness.tolist()], np.int64)


def glossy_groups(orders: np.ndarray, floor: int) -> list[tuple[int, np.ndarray]]:
    """(bands, point indices) per group of points that share the bands max(floor, their order)."""
    bands = np.maximum(orders, floor)
    return [(int(b), np.flatnonzero(bands == b)) for b in np.unique(bands)]


def check_roughness(roughness, count: int) -> np.ndarray:
    """(Q,) roughness in [0, 1] from a number or an array."""
    if roughness is None:
        raise ValueError("the glossy output needs roughness= (a number in [0, 1] or one per point)")
    try:
        values = np.broadcast_to(np.asarray(roughness, dtype=np.float64), (count,)).copy()
    except (TypeError, ValueError):
        raise ValueError(f"roughness must be a number in [0, 1] or an array of one per point ({count}), "
                         f"got {np.shape(roughness)}") from None
    if not np.all((values >= 0.0) & (values <= 1.0)):
        raise ValueError("roughness must lie in [0, 1]")
    return values
