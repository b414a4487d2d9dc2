"""``merge DIR``: the files of a bake from its shards, exactly as one run writes them.

    python3 -m addon.batch merge DIR [--keep-shards] [--blend SCENE.blend]
    blender --background --python addon/batch.py -- merge DIR [--keep-shards] [--blend SCENE.blend]

It reads ``DIR/shards/`` (``manifest.py``) and refuses, with one line that names them and exit
status 2, shards that are missing, duplicate (two files for one shard), of another request
(foreign), of another shard count, scene file or set of shade points (mismatched), or whose
data is damaged; and a .blend that changed since the shards were baked.  Then it runs the bake
as one run would (``addon/cli/run.py``: open, resolve the same settings, export, shade points,
write, stage, report, commit) with the core's step replaced by the shards' results, so the
OpenEXR files, attributes and report.json hold the values a one-shot bake writes (the core's
result for a point does not depend on the points integrated with it, nor on the threads).
report.json adds ``farm``: the request, and each shard's points, share, host and timings.
The shard files are removed with the commit (``--keep-shards`` keeps them).
"""
from __future__ import annotations

import argparse
import os
import time
from collections import Counter
from pathlib import Path

from ..cli.arguments import _Parser, parser
from ..cli.errors import UsageError
from ..cli.run import Run
from . import manifest


def merge_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="python3 -m addon.batch merge",
                description="Write the files of a sharded bake (--shard I/N --out DIR) from its shards in DIR.")
    p.add_argument("folder", metavar="DIR", help="the --out folder the shards were baked into")
    p.add_argument("--keep-shards", action="store_true", help="keep DIR/shards/ after the merge (default: removed)")
    p.add_argument("--blend", metavar="SCENE.blend",
                   help="the .blend as this machine sees it (default: where the shards opened it; a farm whose "
                        "workers map paths gives it, as the job template's Merge step does)")
    return p


def _names(items) -> str:
    return ", ".join(items)


def collect(out_dir: Path) -> list[tuple[Path, dict]]:
    """The manifests of one complete request in ``out_dir``, sorted by shard; UsageError with
    one line naming every problem otherwise."""
    folder = manifest.shard_folder(out_dir)
    found, problems = manifest.read_all(folder)
    if not found and not problems:
        raise UsageError(f"no shards in {folder}: bake them first with --shard I/N --out {out_dir}")
    # The request: the one most shards belong to; the others are foreign.
    by_request = Counter(data["request"]["id"] for _, data in found)
    request = by_request.most_common(1)[0][0] if by_request else None
    foreign = [(p, d) for p, d in found if d["request"]["id"] != request]
    mine = [(p, d) for p, d in found if d["request"]["id"] == request]
    if foreign:
        problems.append(f"foreign shards of another request: {_names(manifest.describe(p, d) for p, d in foreign)}"
                        f" (this folder's request {request} has {len(mine)})")
    # Mismatched: another shard count, scene file or set of shade points than most of them.
    for key, what in ((lambda d: d["shard"]["count"], "shard count"),
                      (lambda d: d["request"]["blend_sha256"], "scene file (the .blend changed between shards)"),
                      (lambda d: d["inputs_sha256"], "set of shade points (another Blender or add-on version?)")):
        usual = Counter(key(d) for _, d in mine).most_common(1)[0][0] if mine else None
        odd = [(p, d) for p, d in mine if key(d) != usual]
        if odd:
            problems.append(f"mismatched {what}: {_names(manifest.describe(p, d) for p, d in odd)}")
            mine = [(p, d) for p, d in mine if key(d) == usual]
    if mine:
        count = mine[0][1]["shard"]["count"]
        seen = Counter(d["shard"]["index"] for _, d in mine)
        duplicates = sorted(i for i, n in seen.items() if n > 1)
        for index in duplicates:
            problems.append(f"duplicate shard {index}/{count}: "
                            f"{_names(p.name for p, d in mine if d['shard']['index'] == index)}")
        missing = [i for i in range(count) if i not in seen]
        if missing:
            problems.append(f"missing shard{'s' if len(missing) > 1 else ''} "
                            f"{_names(f'{i}/{count}' for i in missing)} (bake {'them' if len(missing) > 1 else 'it'} "
                            f"with --shard I/{count})")
        for path, data in mine:
            problems.extend(_data_problems(folder, path, data))
        if not problems:
            problems.extend(_tiling_problems(sorted(mine, key=lambda item: item[1]["shard"]["index"])))
    if problems:
        raise UsageError(f"cannot merge {folder}: {'; '.join(problems)}; nothing was written")
    return sorted(mine, key=lambda item: item[1]["shard"]["index"])


def _data_problems(folder: Path, path: Path, data: dict) -> list[str]:
    file = folder / data["data"]["file"]
    if not file.is_file():
        return [f"{manifest.describe(path, data)} has no data file {file.name}"]
    if file.stat().st_size != data["data"]["bytes"] or manifest.file_sha256(file) != data["data"]["sha256"]:
        return [f"{manifest.describe(path, data)}: its data file {file.name} is damaged (checksum)"]
    return []


def _tiling_problems(ordered) -> list[str]:
    """The shards' runs must tile the bake's tiles [0, total) in order (every shard computes the
    cuts itself; they agree unless the machines disagree on the cost sample)."""
    total = ordered[0][1]["shard"]["tiles"]
    position = 0
    for path, data in ordered:
        shard = data["shard"]
        if shard["start"] != position or shard["tiles"] != total:
            return [f"{manifest.describe(path, data)} covers tiles {shard['start']}-{shard['stop']} of "
                    f"{shard['tiles']}, the shards before it end at {position} of {total}: the machines "
                    "cut the bake differently; rebake the shards with the same build"]
        position = shard["stop"]
    if position != total:
        return [f"the shards cover {position} of {total} tiles"]
    return []


class ShardSeconds:
    """Stands in for the Progress in the report: the core seconds of points [start, stop) are
    each shard's integration time, shared among its points evenly."""

    def __init__(self, parts):
        self.parts = parts  # [(first point, end point, seconds)] in the bake's order

    def seconds_between(self, start: int, stop: int) -> float:
        total = 0.0
        for first, end, seconds in self.parts:
            if end > first:
                total += seconds * max(0, min(stop, end) - max(start, first)) / (end - first)
        return total


class ShardResults:
    """``results_of(tile, points, progress)`` for the bake's stream: each tile's results from the
    shard that baked it, one shard's data file in memory at a time; checks that the merge made
    the same points (counts per tile, and each shard's points' checksum)."""

    def __init__(self, folder: Path, shards):
        self.folder = folder
        self.shards = [data for _, data in shards]
        self.tile = 0
        self.current = -1
        self.stored = None
        self.offset = 0
        self.digest = None
        self.parts = []     # ShardSeconds' (first point, end point, seconds)
        self.points = 0

    def _open(self, index: int) -> None:
        import numpy as np

        self._close_shard()
        data = self.shards[index]
        with np.load(self.folder / data["data"]["file"]) as stored:
            self.stored = {key: stored[key] for key in stored.files}
        self.current, self.offset, self.first_tile = index, 0, data["shard"]["start"]
        self.sample_offset = 0
        self.digest, self.first_point = manifest.PointsDigest(), self.points

    def _close_shard(self) -> None:
        if self.current < 0:
            return
        data = self.shards[self.current]
        if self.digest.hexdigest() != data["points_sha256"]:
            raise UsageError(f"the shade points of shard {data['shard']['index']}/{data['shard']['count']} differ "
                             "from this bake's (another Blender or add-on version than the shards ran with?): rebake "
                             "them; nothing was written")
        self.parts.append((self.first_point, self.points, data["timings"].get("integrate", 0.0)))
        self.current, self.stored = -1, None

    def __call__(self, tile, part, _progress) -> dict:
        index = next(i for i, d in enumerate(self.shards) if d["shard"]["start"] <= self.tile < d["shard"]["stop"])
        if index != self.current:
            self._open(index)
        stored = self.stored["tile_points"][self.tile - self.first_tile]
        if stored != len(part):
            raise UsageError(f"tile {self.tile} has {len(part):,} shade points here and {int(stored):,} in its shard: "
                             "the shards were baked from other points; rebake them; nothing was written")
        self.digest.add(part.points.position, part.points.normal)
        count = int(self.stored["tile_values"][self.tile - self.first_tile])
        results = {name[len("output_"):]: values[self.offset:self.offset + count]
                   for name, values in self.stored.items() if name.startswith("output_")}
        if "sample_pixel" in self.stored and tile.window is not None:
            self._refined_samples(part, count)
        self.offset += count
        self.points += len(part)
        self.tile += 1
        return results

    def _refined_samples(self, part, count: int) -> None:
        """Adaptive anti-aliasing: the tile's samples after its refinement in the shard, in place
        of the one-point samples made here (and their frames)."""
        from ..texels import TexelSamples

        span = slice(self.sample_offset, self.sample_offset + count)
        made = part.samples
        part.samples = TexelSamples(width=made.width, height=made.height, samples_per_axis=made.samples_per_axis,
                                    pixel=self.stored["sample_pixel"][span],
                                    triangle=self.stored["sample_triangle"][span],
                                    barycentric=self.stored["sample_barycentric"][span], coverage=made.coverage,
                                    overlapping_samples=made.overlapping_samples,
                                    weight=self.stored["sample_weight"][span], window=made.window)
        part.frame_triangle, part.frame_barycentric = part.samples.triangle, part.samples.barycentric
        self.sample_offset += count

    def tile_counts(self):
        """Adaptive anti-aliasing: what the shards' refinements did, added up (None: not adaptive)."""
        from ..tile_antialiasing import TileCounts

        records = [d.get("antialiasing") for d in self.shards]
        if not any(records):
            return None
        total = TileCounts()
        for record in filter(None, records):
            total.texels += record["texels"]
            total.candidates += record["candidates"]
            total.refined += record["refined"]
            for key, value in record["extra_points"].items():
                total.extra_points[int(key)] = total.extra_points.get(int(key), 0) + value
        return total

    def finish(self) -> None:
        self._close_shard()


class MergeRun(Run):
    """The bake of a request whose core results come from its shards (module docstring)."""

    def __init__(self, options, argv, signals, stdout, stderr):
        self.merge_options = options
        self.merge_argv = argv
        self.out_dir = Path(options.folder).expanduser().absolute()
        self.shards = collect(self.out_dir)
        record = self.shards[0][1]["request"]
        bake_options = parser().parse_args(record["arguments"])
        # Paths as the shards resolved them (the shards ran elsewhere, perhaps in other folders),
        # except where this machine sees them: DIR itself, and --blend where given (workers that
        # map paths see the same files under other names).
        bake_options.blend = options.blend or record["blend_file"]
        if record["given_out"]:
            bake_options.out = str(self.out_dir)
        if record["given_save_blend"]:
            bake_options.save_blend = record["save_blend"]
        super().__init__(bake_options, list(record["arguments"]), signals, stdout, stderr)
        self.record = record

    def _resolve(self):
        from .shards import request_record

        request = super()._resolve()
        if request.out_dir.resolve() != self.out_dir.resolve():
            raise UsageError(f"the shards in {self.out_dir} were baked for --out {request.out_dir}, which this "
                             "file's settings now resolve to another folder; nothing was written")
        t0 = time.perf_counter()
        checksum = manifest.file_sha256(request.blend)
        self.timings["open"] += time.perf_counter() - t0
        if checksum != self.record["blend_sha256"]:
            raise UsageError(f"{request.blend} changed since its shards were baked (its checksum differs): rebake "
                             "the shards; nothing was written")
        if request_record(self, request, checksum)["id"] != self.record["id"]:
            raise UsageError(f"the shards' request no longer resolves to the same bake in {request.blend.name} "
                             "(its settings or objects changed): rebake the shards; nothing was written")
        count = self.shards[0][1]["shard"]["count"]
        self.say(f"merging {count} shard{'s' if count > 1 else ''} of request {self.record['id']} from "
                 f"{manifest.shard_folder(self.out_dir)}")
        return request

    def _compute(self, prepared):
        """The core's step: the bake streamed tile by tile (as the shards cut it), each tile's
        results read from the shard that baked it."""
        from .shards import shard_tiles

        folder = manifest.shard_folder(self.out_dir)
        first = self.shards[0][1]
        shard_tiles(prepared, first["shard"]["count"])
        if manifest.inputs_sha256(prepared) != first["inputs_sha256"]:
            raise UsageError("the shade points of this bake differ from the shards' (another Blender or add-on "
                             "version than the shards ran with?): rebake them; nothing was written")
        t0 = time.perf_counter()
        stored = ShardResults(folder, self.shards)
        streamed = prepared.compute(results_of=stored)
        stored.finish()
        prepared.note_refinement(stored.tile_counts())
        prepared.core_path = next((d["core_path"] for _, d in self.shards if d["core_path"]), "nothing to integrate")
        prepared.seconds["compute"] = sum(seconds for _, _, seconds in stored.parts)
        self.timings["read_shards"] = time.perf_counter() - t0
        return ShardSeconds(stored.parts), streamed

    def _report(self, request, settings, prepared, bake_report, progress, entries, recovered, run_id: str) -> dict:
        import sys

        report = super()._report(request, settings, prepared, bake_report, progress, entries, recovered, run_id)
        report["run"]["command"] = list(sys.argv)
        report["run"]["merge"] = list(self.merge_argv)
        shards = []
        for _, data in self.shards:
            shard = data["shard"]
            shards.append({"index": shard["index"], "points": shard["points"], "start": shard["start"],
                           "stop": shard["stop"], "expected_share": shard["expected_share"], "host": data["host"],
                           "started": data["started"], "finished": data["finished"], "timings": data["timings"],
                           "versions": data["versions"]})
        integrate = [s["timings"].get("integrate", 0.0) for s in shards]
        report["farm"] = {
            "request": self.record["id"], "shards": shards, "count": len(shards),
            "machine_seconds": sum(s["timings"].get("total", 0.0) for s in shards),
            "integrate_seconds": {"sum": sum(integrate), "max": max(integrate),
                                  "mean": sum(integrate) / len(integrate)},
            "kept_shards": bool(self.merge_options.keep_shards),
        }
        return report

    def _commit_plan(self, staging, out_dir, entries, blend_temporary, save_blend, write_exr=True):
        moves, removals = super()._commit_plan(staging, out_dir, entries, blend_temporary, save_blend, write_exr)
        if not self.merge_options.keep_shards:
            folder = manifest.shard_folder(self.out_dir)
            for path, data in self.shards:
                removals += [folder / data["data"]["file"], path]
        return moves, removals

    def execute(self) -> int:
        status = super().execute()
        if not self.merge_options.keep_shards:
            try:
                os.rmdir(manifest.shard_folder(self.out_dir))
            except OSError:  # other files in it (another request's shards): left alone
                pass
        return status
