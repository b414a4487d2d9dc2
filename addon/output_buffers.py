"""Where a tiled bake's results accumulate until they are written (pure numpy, no ``bpy``).

A bake makes its shade points tile by tile (``addon/tiles.py``); each tile's results go into the
buffers of its target and are dropped.  The writers (``addon/results.py``'s records, then
``output_files.py`` and ``blender/images.py``) read the buffers once every tile is in:

- :class:`TexelBuffers`, per texture set (an image, or one UDIM tile of one): per output, the
  finished texels as 32-bit floats in the layout of its OpenEXR file (the output's channels and
  ``A``), 4 bytes per channel and texel; and, in float64, the values of the covered texels next
  to an uncovered one (or on a tile's edge, whose neighbours come later), which is all the margin
  reads.  :meth:`TexelBuffers.finish` fills the margin from them (``texels.margin_passes``).
- :class:`CornerBuffers`, per vertex-bake target: the per-corner values (float64) and which
  corners have one.

Every texel's value is the one ``texels.texel_image`` gives for the whole image at once, bit for
bit: its mean is summed over the same samples in the same order (all of a texel's samples are in
its tile), in float64, then rounded to float32; the margin reads the same float64 values.
"""
from __future__ import annotations

import numpy as np

from .outputs import REGISTRY


def group_channels(key: str, settings) -> dict[str, list[int]]:
    """{group: the indices of its values among the output's OpenEXR channels}, in the order of
    ``Output.groups`` and, within a group, of ``Output.split``."""
    layout = REGISTRY[key]
    found: dict[str, list[tuple[int, int]]] = {group: [] for group in layout.groups(settings)}
    for flat, (_, group, index) in enumerate(layout.channel_sources(settings)):
        found[group].append((index, flat))
    return {group: [flat for _, flat in sorted(pairs)] for group, pairs in found.items()}


def rgba(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """(H, W, C) texel values, C in (1, 3), and the filled mask -> (H, W, 4) RGBA, alpha = mask
    (as Blender fills an image from a bake of C channels)."""
    h, w, c = values.shape
    out = np.zeros((h, w, 4), np.float32)
    out[..., :3] = values if c == 3 else values[..., :1]
    out[..., 3] = mask
    out[~mask] = 0.0
    return out


class TexelBuffers:
    """Every output of one texture set, filled tile by tile (see the module docstring)."""

    def __init__(self, width: int, height: int, channels: dict[str, int], margin: int):
        self.width, self.height, self.margin = int(width), int(height), int(margin)
        self.covered = np.zeros((self.height, self.width), bool)
        #: {output: (H, W, C + 1) float32, bottom-up, the last channel A}: the OpenEXR file's pixels.
        self.pixels = {key: np.zeros((self.height, self.width, count + 1), np.float32)
                       for key, count in channels.items()}
        self.filled: np.ndarray | None = None      # after finish(): covered or margin
        self._edge_pixels: list[np.ndarray] = []
        self._edge_values: dict[str, list[np.ndarray]] = {key: [] for key in channels}
        self._margin: dict[tuple[str, tuple[int, ...]], tuple[np.ndarray, np.ndarray]] = {}

    @property
    def nbytes(self) -> int:
        return self.covered.nbytes + sum(p.nbytes for p in self.pixels.values()) + sum(
            a.nbytes for a in self._edge_pixels) + sum(a.nbytes for v in self._edge_values.values() for a in v)

    def add(self, samples, values: dict[str, np.ndarray]) -> None:
        """One tile's results: ``samples`` (its TexelSamples) and, per output, (S, C) float64 values
        in the order of the output's OpenEXR channels, one row per sample."""
        x0, y0, w, h = samples.block
        local = samples.local_pixel()
        share = np.ones(len(samples)) if samples.weight is None else samples.weight
        count = np.bincount(local, weights=share, minlength=w * h)
        covered = count > 0
        inside = np.flatnonzero(covered)
        rows, columns = np.divmod(inside, w)
        self.covered[y0 + rows, x0 + columns] = True
        edge = self._edge_texels(covered.reshape(h, w))[inside]
        self._edge_pixels.append((y0 + rows[edge]) * self.width + x0 + columns[edge])
        for key, v in values.items():
            v = np.asarray(v, dtype=np.float64)
            sums = np.stack([np.bincount(local, weights=v[:, c] * share, minlength=w * h)
                             for c in range(v.shape[1])], axis=1)
            mean = sums[covered] / count[covered, None]
            self.pixels[key][y0 + rows, x0 + columns, :-1] = mean
            self._edge_values[key].append(mean[edge])

    @staticmethod
    def _edge_texels(covered: np.ndarray) -> np.ndarray:
        """(h * w,) bool: texels of a tile whose float64 value the margin may read: covered ones
        with an uncovered 8-neighbour in the tile, or on the tile's edge (the tile is padded with
        uncovered texels: its neighbours' coverage is not known yet)."""
        h, w = covered.shape
        padded = np.zeros((h + 2, w + 2), bool)
        padded[1:-1, 1:-1] = covered
        surrounded = np.ones((h, w), bool)
        for dy in (0, 1, 2):
            for dx in (0, 1, 2):
                surrounded &= padded[dy:dy + h, dx:dx + w]
        return (covered & ~surrounded).ravel()

    def finish(self) -> None:
        """Fill the margin of every output and set A: after the last tile, before the writers read."""
        self.filled = self.covered.copy()
        for key, pixels in self.pixels.items():
            margin_pixels, values = self.margin_values(key, tuple(range(pixels.shape[2] - 1)))
            rows, columns = np.divmod(margin_pixels, self.width)
            pixels[rows, columns, :-1] = values
            self.filled[rows, columns] = True  # the same texels for every output
        for pixels in self.pixels.values():
            pixels[..., -1] = self.filled

    def margin_values(self, key: str, channels: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
        """(flat pixels, (M, len(channels)) float64 values) of the margin of output ``key``'s
        ``channels``, as ``texels.extend_margin`` fills it for an image of those channels."""
        cached = self._margin.get((key, channels))
        if cached is not None:
            return cached
        from .texels import margin_passes

        stride = self.width + 2
        edge = np.concatenate(self._edge_pixels) if self._edge_pixels else np.zeros(0, np.int64)
        edge_values = (np.concatenate(self._edge_values[key])[:, list(channels)] if self._edge_pixels
                       else np.zeros((0, len(channels))))
        padded = (edge // self.width + 1) * stride + edge % self.width + 1
        order = np.argsort(padded)
        store = _SparseTexels(padded[order], edge_values[order])
        filled = np.zeros((self.height + 2, stride), bool)
        filled[1:-1, 1:-1] = self.covered
        filled = filled.ravel()
        found, found_values = [], []
        for candidates, mean in margin_passes(filled, self.width, self.height, store.keys, self.margin, store.read):
            store.add(candidates, mean)
            found.append(candidates)
            found_values.append(mean)
        if found:
            padded_found = np.concatenate(found)
            rows, columns = np.divmod(padded_found, stride)
            result = ((rows - 1) * self.width + columns - 1, np.concatenate(found_values))
        else:
            result = (np.zeros(0, np.int64), np.zeros((0, len(channels))))
        self._margin[(key, channels)] = result
        return result

    def group_rgba(self, key: str, channels: list[int]) -> np.ndarray:
        """(H, W, 4) float32 RGBA of one image group of output ``key`` (its OpenEXR ``channels``),
        as the whole-image bake makes it: the margin filled from those channels alone."""
        pixels = self.pixels[key]
        values = pixels[..., channels]
        if len(channels) != pixels.shape[2] - 1:
            margin_pixels, margin = self.margin_values(key, tuple(channels))
            rows, columns = np.divmod(margin_pixels, self.width)
            values[rows, columns] = margin
        return rgba(values, self.filled)

    def release(self) -> None:
        """Drop the pixels once they are written."""
        self.pixels.clear()
        self._edge_pixels.clear()
        self._edge_values.clear()
        self._margin.clear()


class _SparseTexels:
    """float64 values of some texels of a padded image, by flat index (sorted), read as a dense
    image would be read: 0 where there is none."""

    def __init__(self, keys: np.ndarray, values: np.ndarray):
        self.keys = keys
        self.values = values

    def read(self, neighbours: np.ndarray) -> np.ndarray:
        if not len(self.keys):
            return np.zeros(neighbours.shape + (self.values.shape[1],))
        position = np.minimum(np.searchsorted(self.keys, neighbours), len(self.keys) - 1)
        found = self.keys[position] == neighbours
        return np.where(found[..., None], self.values[position], 0.0)

    def add(self, keys: np.ndarray, values: np.ndarray) -> None:
        merged = np.concatenate([self.keys, keys])
        order = np.argsort(merged, kind="stable")
        self.keys = merged[order]
        self.values = np.concatenate([self.values, values])[order]


class CornerBuffers:
    """Every output of one vertex-bake target, per face corner, filled tile by tile."""

    def __init__(self, loop_count: int, channels: dict[str, int]):
        self.present = np.zeros(loop_count, bool)
        self.values = {key: np.zeros((loop_count, count)) for key, count in channels.items()}

    @property
    def nbytes(self) -> int:
        return self.present.nbytes + sum(v.nbytes for v in self.values.values())

    def add(self, loops: np.ndarray, values: dict[str, np.ndarray]) -> None:
        """One tile's results: the corner (loop) of each point and, per output, (Q, C) values."""
        self.present[loops] = True
        for key, v in values.items():
            self.values[key][loops] = v
