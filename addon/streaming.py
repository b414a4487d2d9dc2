"""A bake's shade points through the core, tile by tile (pure Python and numpy, no ``bpy``).

``blender/bake.py``'s compute step, a farm's shard and its merge all run :class:`Stream`: for each
tile (``addon/tiles.py``) make its points, integrate them (the core, or a shard's stored
results), hand the results on (into the output buffers, or into a shard's file), drop them.  A
bake's memory beyond the core's scene is then its outputs' buffers and one tile.

Progress goes over the bake's shade points: the points of finished tiles are counted exactly, the
rest as expected (a coarse rasterisation), so the total is exact once the last tile is made.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .tiles import Tile, TilePoints

#: Points per run of the sample that times a bake before it starts (as core.Scene.estimate's).
SAMPLE_RUN = 256
#: The sample's share of the expected points, and its fewest runs per thread.
SAMPLE_FRACTION = 0.03
SAMPLE_RUNS_PER_THREAD = 4


@dataclass
class Estimate:
    """How long the core will take, timed on a sample of the bake's own points."""

    seconds: float
    sample_points: int


@dataclass
class Stream:
    """The tiles of a bake and the targets that make their points (``tiles.TargetPoints``, one per
    target, in the order of the bake's targets)."""

    targets: list
    tiles: list[Tile] = field(default_factory=list)
    #: Made so far: shade points, and per target [start, stop) of its points in the bake's order.
    points_done: int = 0
    ranges: list = field(default_factory=list)
    #: ``place(points) -> points``: where a tile's points are integrated (the bake keeps lifted
    #: points off other surfaces); None: as made.
    place: Callable | None = None
    #: (tile, its placed points) made ahead of :meth:`run` (``keep``): its first :meth:`make` of
    #: that tile takes them instead of making them again.
    kept: tuple | None = None

    def __post_init__(self):
        if not self.tiles:
            self.tiles = [tile for index, target in enumerate(self.targets) for tile in target.tiles(index)]
        self.ranges = [[0, 0] for _ in self.targets]

    def retile(self, budget: int) -> None:
        """Cut every target into tiles of at most ``budget`` points (``TargetPoints.retile``)."""
        for target in self.targets:
            target.retile(budget)
        self.tiles = [tile for index, target in enumerate(self.targets) for tile in target.tiles(index)]

    @property
    def expected_points(self) -> int:
        return int(sum(tile.expected for tile in self.tiles))

    def keep(self, tile: Tile, part: TilePoints) -> None:
        """Hand ``part``, the points :meth:`make` made of ``tile``, to the next :meth:`make` of it
        (once: the stream holds at most this one tile's points beside the one being made)."""
        self.kept = (tile, part)

    def make(self, tile: Tile, only=None) -> TilePoints:
        """The points of ``tile`` (``only``: as ``TargetPoints.make``'s), placed (:attr:`place`); a
        kept tile is handed over only to a make of all its points (with ``only`` it stays kept)."""
        if only is None and self.kept is not None and self.kept[0] == tile:
            part, self.kept = self.kept[1], None
            return part
        part = self.targets[tile.target].make(tile, only)
        return self.place(part) if self.place is not None else part

    def run(self, integrate: Callable, consume: Callable, progress: Callable | None = None,
            tiles: list[Tile] | None = None) -> int:
        """For each tile (of ``tiles``, default all): ``consume(tile, points, integrate(tile, points,
        tile_progress))``.  ``progress(done, total) -> bool`` over all of them: False cancels (the
        core raises its Cancelled; between tiles this raises it).  Returns the points made."""
        from .core import Cancelled

        tiles = self.tiles if tiles is None else tiles
        remaining = sum(t.expected for t in tiles)
        done = 0
        self.ranges = [[0, 0] for _ in self.targets]
        for tile in tiles:
            remaining -= tile.expected
            part = self.make(tile)
            total = done + len(part) + remaining
            if progress is not None and progress(done, max(total, 1)) is False:
                raise Cancelled(f"cancelled after {done:,} shade points")

            points = len(part)

            def tile_progress(finished, count, before=done, total=total, points=points):
                # ``count`` may be more than the tile's points (its passes' rows together): its share.
                share = min(points, points * finished // max(count, 1))
                return progress(before + share, max(total, 1)) if progress is not None else True

            results = integrate(tile, part, tile_progress)
            consume(tile, part, results)
            span = self.ranges[tile.target]
            if span[1] == span[0]:
                span[0] = done
            done += len(part)
            span[1] = done
        self.points_done = done
        self.kept = None
        if progress is not None and progress(done, done) is False:
            raise Cancelled(f"cancelled after {done:,} shade points")
        return done

    def sample(self, threads: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """(positions, normals, glossy roughness or None) of runs of neighbouring points spread
        evenly over the bake: about SAMPLE_FRACTION of the expected points, at least
        SAMPLE_RUNS_PER_THREAD runs per thread."""
        expected = max(1, self.expected_points)
        blocks = -(-expected // SAMPLE_RUN)
        runs = min(blocks, max(SAMPLE_RUNS_PER_THREAD * threads, int(math.ceil(SAMPLE_FRACTION * blocks))))
        positions, normals, roughness = [], [], []
        for index, target in enumerate(self.targets):
            share = int(round(runs * target.expected_points / expected))
            for tile in target.sample_tiles(index, share, SAMPLE_RUN):
                part = target.make(tile)
                positions.append(part.points.position)
                normals.append(part.points.normal)
                surface = part.surface
                roughness.append(None if surface is None or surface.roughness is None else surface.roughness)
        if not positions:
            return np.zeros((0, 3)), np.zeros((0, 3)), None
        rough = None if any(r is None for r in roughness) else np.concatenate(roughness)
        return np.concatenate(positions), np.concatenate(normals), rough

    def estimate(self, scene, arguments: dict) -> Estimate | None:
        """Time the core on :meth:`sample` (``core.Scene.estimate`` on all of it) and scale it to
        the expected points; None without a sample."""
        from .planning import cpu_threads

        positions, normals, roughness = self.sample(arguments.get("threads") or cpu_threads())
        if not len(positions):
            return None
        glossy = {"roughness": roughness} if "glossy" in arguments["outputs"] and roughness is not None else {}
        timed = scene.estimate(positions, normals, fraction=1.0, **glossy, **arguments)
        per_point = timed["sample_seconds"] / len(positions)
        return Estimate(timed["setup_seconds"] + per_point * self.expected_points, len(positions))
