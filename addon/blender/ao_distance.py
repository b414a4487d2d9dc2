"""The AO distance a bake uses: the scene's world (World > Ambient Occlusion > Distance, as Cycles'
AO bake) or the bake's own setting, and what a user comparing with Cycles should know about it."""
from __future__ import annotations

import math

from ..settings import BakeSettings


def cycles_ao_distance(scene) -> float | None:
    """World > Ambient Occlusion > Distance, which limits Cycles' AO rays (None without a world)."""
    world = scene.world
    return float(world.light_settings.distance) if world is not None else None


def ao_distance(scene, settings: BakeSettings) -> tuple[float, str]:
    """(the AO distance this bake uses, math.inf = unbounded; where it comes from, in words)."""
    if settings.ao_distance is not None:
        return settings.ao_distance, "set for this bake"
    world = cycles_ao_distance(scene)
    if world is None:
        return math.inf, "the scene has no world"
    return world, "World > Ambient Occlusion > Distance, which Cycles' AO bake uses"


def distance_notes(used: float, world: float | None, extent: float) -> list[str]:
    """What a user comparing with Cycles should know about the AO distance."""
    if world is None or used == world or min(used, world) >= extent:
        return []  # as Cycles, or both beyond every occluder
    used_text = "unbounded" if used == math.inf else f"{used:g} m"
    note = (f"Cycles' AO bake of this scene stops at the world's AO distance ({world:g} m) and this bake's AO "
            f"distance is {used_text}, with occluders spanning {extent:.3g} m: where occluders lie between the two "
            "distances the bakes differ (choose 'From the World' to match Cycles)")
    return [note]
