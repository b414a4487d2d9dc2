"""A shard's files, and what identifies the request it belongs to (standard library only).

A shard writes two files into ``DIR/shards/``, where DIR is the bake's ``--out`` folder:

    <request>.<I>-of-<N>.npz    its points' core results (float64, as the core returned them),
                                tile by tile, and the points of each of its tiles
    <request>.<I>-of-<N>.json   its manifest (below), renamed into place after the .npz

``<request>`` is the request's id: a hash of what is baked (the .blend's path, scene, objects and
every resolved setting), not of how the command line spelled it, so the shards of one request
from different working directories or flag orders agree.  Rerunning a shard replaces its files.

Manifest (``"format": 3``): format, kind ("silhouette-bake shard"), request {id, blend_file,
blend_sha256, scene, arguments, out_dir, save_blend}, shard {index, count, points, start, stop
(its run [start, stop) of the bake's tiles), tiles (how many the bake has), tile_budget,
expected_points, expected_share}, inputs_sha256 (of the occluders, the targets' surfaces and the
tiles, so that a merge refuses shards baked from other inputs), points_sha256 (of its own shade
points' positions and normals, which the merge makes again and checks), outputs, data {file,
sha256, bytes}, core_path, antialiasing (adaptive anti-aliasing: texels, candidates, refined,
extra_points {target: points}; else null), objects {name: points of this shard}, timings {open, prepare, world,
scene, partition, integrate, integrate_cpu (CPU seconds of all threads), write, total}, versions,
host, started, finished.  The data file holds each output's results of its points, tile after
tile, ``tile_points``, the points of each of its tiles, and ``tile_values``, the results of each
(more than its points where adaptive anti-aliasing refined texels: then ``sample_pixel``,
``sample_triangle``, ``sample_barycentric`` and ``sample_weight`` hold each image tile's samples
after its refinement, which the merge puts in place of the one-point samples it makes again).
"""
from __future__ import annotations

import hashlib
import json
import re
from pathlib import Path

FORMAT = 3
KIND = "silhouette-bake shard"
FOLDER = "shards"
_NAME = re.compile(r"^(?P<request>[0-9a-f]{16})\.(?P<index>\d+)-of-(?P<count>\d+)\.json$")


def shard_folder(out_dir: Path) -> Path:
    return Path(out_dir) / FOLDER


def shard_stem(request_id: str, index: int, count: int) -> str:
    width = max(4, len(str(count)))
    return f"{request_id}.{index:0{width}d}-of-{count:0{width}d}"


def request_id(identity: dict) -> str:
    """16 hex digits of the SHA-256 of the request's identity (canonical JSON)."""
    text = json.dumps(identity, sort_keys=True, separators=(",", ":"), default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def file_sha256(path: Path, block: int = 1 << 22) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while chunk := handle.read(block):
            digest.update(chunk)
    return digest.hexdigest()


class PointsDigest:
    """SHA-256 of shade points' float64 positions and normals, tile by tile in the bake's order."""

    def __init__(self):
        self._digest = hashlib.sha256()

    def add(self, positions, normals) -> None:
        import numpy as np

        for array in (positions, normals):
            self._digest.update(np.ascontiguousarray(array, np.float64).tobytes())

    def hexdigest(self) -> str:
        return self._digest.hexdigest()


def inputs_sha256(prepared) -> str:
    """SHA-256 of what every shard's shade points are made from: the occluders, the targets'
    surfaces and the bake's tiles (another Blender or add-on version changes it)."""
    import numpy as np

    digest = hashlib.sha256()
    for array in (prepared.vertices, prepared.triangles):
        digest.update(np.ascontiguousarray(array).tobytes())
    for target in prepared.stream.targets:
        surface = target.surface
        for array in (surface.positions, surface.triangle_vertices, surface.loop_normals, surface.loop_uvs):
            if array is not None:
                digest.update(np.ascontiguousarray(array).tobytes())
    digest.update(json.dumps([[t.target, t.texture_set, t.window, t.corners] for t in prepared.stream.tiles]).encode())
    return digest.hexdigest()


def read_all(folder: Path) -> tuple[list[tuple[Path, dict]], list[str]]:
    """([(manifest path, manifest)], [problems]) of every ``*.json`` in ``folder``: a file that is
    not a readable shard manifest is a problem, named."""
    found, problems = [], []
    if not folder.is_dir():
        return found, problems
    for path in sorted(folder.glob("*.json")):
        try:
            data = json.loads(path.read_text())
        except (OSError, ValueError) as error:
            problems.append(f"{path.name} is not readable ({error})")
            continue
        if not isinstance(data, dict) or data.get("kind") != KIND:
            problems.append(f"{path.name} is not a shard manifest")
            continue
        if data.get("format") != FORMAT:
            problems.append(f"{path.name} has manifest format {data.get('format')!r}, this add-on reads {FORMAT}")
            continue
        found.append((path, data))
    return found, problems


def describe(path: Path, data: dict) -> str:
    """'shard 3/8 of request 0123abcd... (NAME.json)', for messages."""
    shard = data.get("shard", {})
    return f"shard {shard.get('index')}/{shard.get('count')} ({path.name})"
