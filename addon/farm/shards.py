"""``--shard I/N``: bake one part of a request's shade points and write it as a shard.

A shard runs what a whole bake runs up to the core (open the file, resolve the settings, export
the occluders and the targets, cut them into tiles, build the core's scene), then cuts the
bake's tiles (``addon/tiles.py``) into N runs balanced by expected cost (``partition.py``) and
makes and integrates the shade points of run I only, tile by tile.  It writes no final file: its
results and a manifest go into ``DIR/shards/`` (``manifest.py``), all or nothing, and ``merge
DIR`` turns the N shards into exactly the files one run would have written.  A shard that failed
can be run again alone.
"""
from __future__ import annotations

import platform
import time

from ..cli.errors import EXIT_OK, BatchError, UsageError, one_line
from ..cli.files import write_failure
from ..cli.progress import Progress
from ..cli.run import Run
from . import manifest
from .partition import SAMPLE_RUN, SAMPLE_RUNS, point_cost, tile_bounds, tile_shares

#: The farm's flags and whether each takes a value (they are not part of the request).
FARM_FLAGS = ("--shard", "--shards", "--openjd", "--farm-worker")


def farm_free(argv: list[str]) -> list[str]:
    """The arguments without the farm's flags (``--shard I/N``, ``--shards N``, ``--openjd P``,
    ``--farm-worker W``)."""
    out, skip = [], False
    for token in argv:
        if skip:
            skip = False
            continue
        if token in FARM_FLAGS:
            skip = True
            continue
        if any(token.startswith(flag + "=") for flag in FARM_FLAGS):
            continue
        out.append(token)
    return out


def check_spelled_out(options, argv: list[str]) -> None:
    """The farm's flags must be written in full (argparse would take ``--openj``): they are
    removed from the request by name."""
    for flag, value in (("--shard", options.shard), ("--shards", options.shards), ("--openjd", options.openjd),
                        ("--farm-worker", options.farm_worker)):
        if value is not None and not any(t == flag or t.startswith(flag + "=") for t in argv):
            raise UsageError(f"write {flag} in full")


def identity(run: Run, request, blend_sha256: str) -> dict:
    """What a shard's request is (``manifest.request_id`` hashes it): what is baked, whatever the
    spelling of the command line and wherever a worker sees the files (farms map paths: the same
    .blend is /mnt/projects/a.blend on one worker and P:\\a.blend on another), so the file by
    its name and content; the thread count does not change results."""
    values = {k: v for k, v in request.resolved.values.items() if k not in ("threads", "exr_directory")}
    return {"blend_name": request.blend.name, "blend_sha256": blend_sha256, "scene": request.scene.name,
            "objects": [ob.name for ob in request.objects], "sources": request.sources, "properties": values,
            "save_blend": request.save_blend.name if request.save_blend else None, "write_exr": request.write_exr,
            "previews": bool(run.options.previews)}


def request_record(run: Run, request, blend_sha256: str) -> dict:
    """The manifest's ``request``: its id and what a merge needs to bake it again up to the core."""
    return {"id": manifest.request_id(identity(run, request, blend_sha256)), "blend_file": str(request.blend),
            "blend_sha256": blend_sha256, "scene": request.scene.name, "arguments": farm_free(run.argv),
            "out_dir": str(request.out_dir), "save_blend": str(request.save_blend) if request.save_blend else None,
            "given_out": run.options.out is not None, "given_save_blend": run.options.save_blend is not None}


def refined_sample_arrays(samples: list) -> dict:
    """Adaptive anti-aliasing: a shard's image tiles' samples after their refinement (one-point
    samples kept, then the footprints' points used, ``antialiasing.merged_samples``), tile after
    tile, as arrays (the merge puts them in place of the one-point samples it makes again)."""
    import numpy as np

    if not samples:
        return {}
    return {"sample_pixel": np.concatenate([s.pixel for s in samples]),
            "sample_triangle": np.concatenate([s.triangle for s in samples]),
            "sample_barycentric": np.concatenate([s.barycentric for s in samples]),
            "sample_weight": np.concatenate([np.ones(len(s)) if s.weight is None else s.weight for s in samples])}


def _extra_points(prepared) -> int:
    """Adaptive anti-aliasing's footprint points a shard integrated (a report counts them as shade points)."""
    counts = prepared.tile_counts
    return sum(counts.extra_points.values()) if counts is not None else 0


def tile_counts_record(counts) -> dict | None:
    """The manifest's ``antialiasing``: what a shard's refinement did (``tile_antialiasing.TileCounts``)."""
    if counts is None:
        return None
    return {"texels": counts.texels, "candidates": counts.candidates, "refined": counts.refined,
            "extra_points": {str(k): v for k, v in counts.extra_points.items()}}


class ShardRun(Run):
    """One shard of a bake (see the module docstring)."""

    def execute(self) -> int:
        from .. import staging as staging_files
        from ..blender import bake as engine

        index, count = self.options.shard
        request = self._resolve()
        t0 = time.perf_counter()
        blend_sha256 = manifest.file_sha256(request.blend)
        self.timings["open"] += time.perf_counter() - t0
        staging, _ = self._open_output_folder(request)
        try:
            settings = self._settings(request)
            self.say(f"{request.blend.name}, scene '{request.scene.name}': shard {index} of {count} "
                     f"(0-based) of baking {', '.join(settings.outputs)} of "
                     f"{', '.join(ob.name for ob in request.objects)} -> {request.out_dir}")
            try:
                prepared = engine.prepare(request.scene, settings, request.objects, request.sources,
                                          blender_images=False)
                try:
                    for line in prepared.plan.lines():
                        self.say("  " + line)
                    results, counts, share, core_path = self._integrate_part(prepared, index, count)
                finally:
                    prepared.close()
            except engine.BakeError as error:
                raise BatchError(one_line(error)) from None
            except (NotImplementedError, MemoryError, engine.core.CoreLibraryError) as error:
                raise BatchError(one_line(engine.describe_error(error))) from None
            for key in ("prepare", "world"):
                self.timings[key] = prepared.seconds.get(key, 0.0)
            record = request_record(self, request, blend_sha256)
            stem = manifest.shard_stem(record["id"], index, count)
            folder = manifest.shard_folder(request.out_dir)
            t0 = time.perf_counter()
            try:
                data_name, data_sha256, data_bytes = self._stage_data(staging, stem, counts, results)
                self.timings["write"] = time.perf_counter() - t0
                self.timings["total"] = time.perf_counter() - self.clock0
                entry = self._manifest(request, record, prepared, index, count, counts, share, core_path,
                                       {"file": data_name, "sha256": data_sha256, "bytes": data_bytes})
                staging_files.write_json_atomic(staging.path(f"{stem}.json"), entry)
                folder.mkdir(exist_ok=True)
            except OSError as error:
                raise write_failure(error, request.out_dir, 8 * int(counts.sum()) * 64, "the shard") from None
            self._pause_before_commit()
            moves = [(staging.path(data_name), folder / data_name),
                     (staging.path(f"{stem}.json"), folder / f"{stem}.json")]
            with self.signals.deferred(raise_after=False):
                try:
                    staging.commit(moves)
                except OSError as error:
                    raise write_failure(error, request.out_dir, 1 << 16, "the shard (renaming it)") from None
        except BaseException:
            self.cleanup()
            raise
        self.signals.pending = None
        print(f"Baked shard {index} of {count}: {int(counts.sum()):,} of about {prepared.stream.expected_points:,} "
              f"shade points "
              f"({100 * share:.1f} % of the expected work) in {self.timings['total']:.1f} s "
              f"(core {self.timings['integrate']:.1f} s):\n  {folder / data_name}\n  {folder / (stem + '.json')}\n"
              f"merge them when all {count} are done: python3 -m addon.batch merge {request.out_dir}",
              file=self.stdout, flush=True)
        return EXIT_OK

    def _integrate_part(self, prepared, index: int, count: int):
        """Build the core's scene, partition the tiles, make and integrate this shard's: (results,
        points per tile, expected share of the work, the core's path)."""
        import numpy as np

        settings = prepared.settings
        self.bounds = (0, 0)
        shard_tiles(prepared, count)
        tiles = prepared.stream.tiles
        t0 = time.perf_counter()
        with prepared.core_scene() as scene:
            self.timings["scene"] = time.perf_counter() - t0
            t0 = time.perf_counter()
            bounds, shares, sampled = partition_tiles(prepared, scene, count)
            self.timings["partition"] = time.perf_counter() - t0
            self.bounds = (int(bounds[index]), int(bounds[index + 1]))
            mine = tiles[self.bounds[0]:self.bounds[1]]
            expected = sum(t.expected for t in mine)
            self.say(f"  Shard {index} of {count}: tiles {self.bounds[0]}-{self.bounds[1]} of {len(tiles)}, about "
                     f"{expected:,} of {prepared.stream.expected_points:,} shade points, {100 * shares[index]:.1f} % "
                     f"of the expected work (partition sampled on {sampled:,} points in "
                     f"{self.timings['partition']:.2f} s)")
            found = {name: [] for name in settings.outputs}
            counts, digest, values, refined = [], manifest.PointsDigest(), [], []

            def keep(tile, part, results):
                counts.append(len(part))
                digest.add(part.points.position, part.points.normal)
                for name in settings.outputs:
                    found[name].append(np.asarray(results[name]))
                values.append(len(found[settings.outputs[0]][-1]))
                if prepared.adaptive is not None and tile.window is not None:
                    refined.append(part.samples)  # the tile's samples after its refinement

            t0, cpu0 = time.perf_counter(), time.process_time()
            progress = Progress(self.stderr)
            try:
                with prepared.sessions(scene) as sessions:
                    prepared.solve_bounce_cache(scene, progress, mine)
                    scales = prepared.lattice_scales(sessions)
                    prepared.stream.run(prepared.core_integrator(sessions, scales), keep, progress, tiles=mine)
            finally:
                progress.finish()
            self.timings["integrate"] = time.perf_counter() - t0
            # CPU seconds of all the process's threads: less disturbed by other work on the machine.
            self.timings["integrate_cpu"] = time.process_time() - cpu0
        results = {name: np.concatenate(parts) if parts else np.zeros(0) for name, parts in found.items()}
        self.points_sha256 = digest.hexdigest()
        self.tile_values = np.asarray(values, np.int64)
        self.refined_samples = refined_sample_arrays(refined)
        return results, np.asarray(counts, np.int64), float(shares[index]), prepared.core_path

    def _stage_data(self, staging, stem: str, counts, results) -> tuple[str, str, int]:
        import numpy as np

        name = f"{stem}.npz"
        path = staging.path(name)
        with open(path, "wb") as handle:
            np.savez(handle, tile_points=counts, tile_values=self.tile_values, **self.refined_samples,
                     **{f"output_{k}": np.asarray(v) for k, v in results.items()})
        return name, manifest.file_sha256(path), path.stat().st_size

    def _manifest(self, request, record, prepared, index, count, counts, share, core_path, data) -> dict:
        from ..cli.report import iso_time, versions

        points_of = {work.object_name: stop - start
                     for work, (start, stop) in zip(prepared.works, prepared.stream.ranges, strict=True)}
        return {
            "format": manifest.FORMAT, "kind": manifest.KIND, "request": record,
            "shard": {"index": index, "count": count, "points": int(counts.sum()) + _extra_points(prepared),
                      "start": self.bounds[0],
                      "stop": self.bounds[1], "tiles": len(prepared.stream.tiles),
                      "tile_budget": prepared.stream.targets[0].budget if prepared.stream.targets else 0,
                      "expected_points": prepared.stream.expected_points, "expected_share": share},
            "inputs_sha256": manifest.inputs_sha256(prepared), "points_sha256": self.points_sha256,
            "outputs": list(prepared.settings.outputs), "data": data, "core_path": core_path,
            "antialiasing": tile_counts_record(prepared.tile_counts),
            "objects": points_of, "timings": dict(self.timings), "versions": versions(),
            "host": platform.node(), "started": iso_time(self.started), "finished": iso_time(time.time()),
        }


def shard_tiles(prepared, count: int) -> None:
    """Cut the bake into tiles for N shards: about 16 tiles per shard at least, so that even a
    small bake splits evenly (the shards and the merge cut alike; the results do not depend on it)."""
    from ..tiles import TILE_ALIGN, TILE_POINTS

    budget = prepared.stream.expected_points // (16 * max(1, count))
    prepared.stream.retile(int(min(TILE_POINTS, max(TILE_ALIGN * TILE_ALIGN, budget))))


def partition_tiles(prepared, scene, count: int):
    """(tile bounds of the N shards, their shares of the expected cost, points sampled): the cost
    of runs of SAMPLE_RUN points spread over the bake, from the core's per-point work counters
    (deterministic: every shard computes the same cuts)."""
    import numpy as np

    stream = prepared.stream
    tiles = stream.tiles
    expected = np.array([t.expected for t in tiles], np.int64)
    if count == 1 or not len(tiles):
        bounds = np.array([0] + [len(tiles)] * count, np.int64)
        return bounds, np.ones(count) / count, 0
    edges = np.concatenate([[0], np.cumsum(expected)])
    arguments = prepared.integrate_arguments()
    positions, costs, sampled = [], [], 0
    for index, target in enumerate(stream.targets):
        share = max(SAMPLE_RUNS, 4 * count) * target.expected_points // max(1, stream.expected_points)
        for run in target.sample_tiles(index, int(share), SAMPLE_RUN):
            part = target.make(run)
            if not len(part):
                continue
            stats = scene.integrate(part.points.position, part.points.normal, return_stats=True, **arguments)["stats"]
            home = _home_tile(tiles, run)
            positions.append(edges[home] + expected[home] / 2.0)
            costs.append(float(point_cost(stats, prepared.settings.core_resolution).mean()))
            sampled += len(part)
    order = np.argsort(positions, kind="stable")
    positions, costs = np.asarray(positions, np.float64)[order], np.asarray(costs, np.float64)[order]
    # Runs that share a tile share its position: spread them apart a little (np.interp wants order).
    positions = positions + np.arange(len(positions)) * 1e-6
    bounds = tile_bounds(expected, positions, costs, count)
    return bounds, tile_shares(expected, positions, costs, bounds), sampled


def _home_tile(tiles, run) -> int:
    """The index of the tile that holds the start of the sample run ``run``."""
    for k, tile in enumerate(tiles):
        if tile.target != run.target or tile.texture_set != run.texture_set:
            continue
        if run.window is None:
            if tile.corners[0] <= run.corners[0] < tile.corners[1]:
                return k
            continue
        x0, y0, w, h = tile.window
        if x0 <= run.window[0] < x0 + w and y0 <= run.window[1] < y0 + h:
            return k
    return 0
