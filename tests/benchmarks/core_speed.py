"""Speed of the visibility core on real and dense meshes, beside Embree ray sampling
(figures, not a test; `python3 build.py bench`, writes docs/core_speed.md).

Every mesh stands on a ground plane (the OBJ files of ../shared/models, their Loop subdivisions up
to a million triangles, and a smooth 65k-triangle sphere). Shade points are what a 1024 x 1024
bake has (tests/benchmarks/meshes.py): runs of 256 neighbouring texels, half on the model and half
on the ground around it. For each mesh, in one run and on one core each:

- ours (AO, K = 16, 32, 128, 256): microseconds per point, contour edges per point, and the AO
  RMSE against our own K = 512 at the same points;
- Embree through embreex (256-ray stratified cosine sampling, 64 / 256 / 1024 rays, its BVH built
  outside the timing), the same figures against the same reference;
- ours / Embree at equal time (Embree's error at our K = 32 time, interpolated in log-log) and
  at equal error (Embree's time to reach our K = 32 error);
- whether our results are bit-identical to a brute-force contour scan (every edge tested), on a
  subset of the points;
- the growth of our cost and Embree's with the triangle count: exponents fitted over each
  subdivision family and over every mesh from 6k to 1M triangles;
- the bake's expected time (Scene.estimate: a timed sample of the points) against the measured
  time of integrating a whole bake's worth of points on every core;
- scattered points (no two within many texels of each other: a low-poly prop's vertices in a dense
  scene, a small target), which the core searches alone (native/src/lone_search.cpp): ours at
  K = 32 beside Embree's 256 rays on the same points, bit-identical to the brute-force scan on a
  subset;
- the peak memory of building the scene (Scene(), measured in a fresh process: the growth of its
  resident memory, bytes per triangle).

With --distances it measures instead the time per point of AO within a maximum distance R
(Scene.integrate(max_distance=R)) against unbounded AO, on beast.obj on its ground plane (R a
fraction of the model's size) and on instanced_cluster's ground (R in metres; the scene comes from
blend_scenes/, through the add-on's engine, so this needs the bpy module). Each mode rewrites only
its own sections of docs/core_speed.md.
"""
from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from addon.core import Scene  # noqa: E402
from tests.benchmarks.embree_sampler import EmbreeSampler  # noqa: E402
from tests.benchmarks.meshes import bake_points, loop_subdivide, weld, with_ground  # noqa: E402
from tests.reference import load_obj, uv_sphere  # noqa: E402

MODELS = ROOT.parent / "shared" / "models"
OURS_K = (16, 32, 128, 256)
REFERENCE_K = 512
EMBREE_RAYS = (64, 256, 1024)
TARGET_US = 150.0  # issue 11: beast at K = 256, at most 150 us of one core per AO integral
DISTANCE_HEADING = "## AO within a distance"
BEAST_FRACTIONS = (0.1, 0.5)     # R as a fraction of the beast's largest dimension
CLUSTER_METRES = (0.1, 0.5)      # R on instanced_cluster (its rocks are 0.3-0.9 m across)
DISTANCE_K = 256
# (name, model, Loop levels): families of the same shape at growing density.
MESHES = (("teapot", "teapot", 0), ("spot", "spot", 0), ("beast", "beast", 0), ("smooth sphere", "sphere", 0),
          ("teapot L2", "teapot", 2), ("spot L2", "spot", 2), ("beast L1", "beast", 1), ("teapot L3", "teapot", 3),
          ("beast L2", "beast", 2), ("beast L3", "beast", 3))
SCATTERED_K = 32
SCATTERED_RAYS = 256
SCATTERED_BRUTE = 48  # scattered points checked against the brute-force scan
MEMORY_TARGET = 200   # issue 22: peak memory of the core scene, bytes per triangle


def load_model(model: str, levels: int):
    if model == "sphere":
        vertices, faces = uv_sphere(1.0, [0.0, 1.0, 0.0], segments=256, rings=128)
    else:
        vertices, faces = load_obj(MODELS / f"{model}.obj")
    return loop_subdivide(vertices, faces, levels) if levels else weld(vertices, faces)


_PEAK_MEMORY_PROBE = r"""
import sys
import numpy as np
sys.path.insert(0, sys.argv[1])
from addon.core import Scene
from addon.core_library import load_library

def resident(field):
    with open("/proc/self/status") as status:
        for line in status:
            if line.startswith(field):
                return int(line.split()[1]) * 1024

data = np.load(sys.argv[2])
vertices, triangles = data["vertices"], data["triangles"]
load_library()
with open("/proc/self/clear_refs", "w") as refs:
    refs.write("5")  # the peak so far becomes the current size
before = resident("VmRSS:")
scene = Scene(vertices, triangles)
print((resident("VmHWM:") - before) / len(triangles))
"""


def scene_peak_bytes(vertices, triangles, root: Path = ROOT) -> float:
    """Peak memory of Scene(vertices, triangles) in bytes per triangle: the growth of a fresh
    process's resident memory while it builds the scene (Linux; NaN elsewhere), with the binding of
    the project tree `root` (and the library $SILHOUETTE_CORE_LIBRARY names, if set)."""
    import subprocess
    import tempfile

    if not Path("/proc/self/clear_refs").exists():
        return float("nan")
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "mesh.npz"
        np.savez(path, vertices=np.asarray(vertices, np.float64), triangles=np.asarray(triangles, np.int64))
        done = subprocess.run([sys.executable, "-c", _PEAK_MEMORY_PROBE, str(root), str(path)], capture_output=True,
                              text=True)
    return float(done.stdout.strip()) if done.returncode == 0 else float("nan")


def ours(scene, points, normals, resolution, return_stats=False):
    """(AO, microseconds of one core per point, stats)."""
    started = time.process_time()
    result = scene.integrate(points, normals, outputs=("ao",), resolution=resolution, threads=1,
                             return_stats=return_stats)
    return result["ao"], (time.process_time() - started) / len(points) * 1e6, result.get("stats")


def embree_ao(sampler, points, normals, rays):
    started = time.process_time()
    ao = sampler.ao(points, normals, rays, seed=1)
    return ao, (time.process_time() - started) / len(points) * 1e6


def rmse(a, b) -> float:
    return float(np.sqrt(np.mean((np.asarray(a) - np.asarray(b)) ** 2)))


def loglog(x, xs, ys):
    """y at x on the line through the log-log points (xs, ys), extended past its ends by the
    end segments' slopes (a least-squares fit over all points for the extension)."""
    lx, ly = np.log(xs), np.log(ys)
    order = np.argsort(lx)
    lx, ly = lx[order], ly[order]
    t = math.log(x)
    if lx[0] <= t <= lx[-1]:
        return float(np.exp(np.interp(t, lx, ly)))
    slope, intercept = np.polyfit(lx, ly, 1)
    return float(np.exp(intercept + slope * t))


def exponent(triangles, seconds) -> float:
    return float(np.polyfit(np.log(triangles), np.log(seconds), 1)[0])


def measure_mesh(label, model, levels, args):
    vertices, faces = load_model(model, levels)
    merged, ground, bounds = with_ground(vertices, faces)
    points, normals = bake_points((vertices, faces), ground, bounds, args.points, per_patch=256)
    started = time.perf_counter()
    scene = Scene(*merged)
    build = time.perf_counter() - started
    row = {"mesh": label, "triangles": int(scene.info["faces"]), "build_s": build}
    row["peak_bytes"] = scene_peak_bytes(*merged)
    reference, _, _ = ours(scene, points, normals, REFERENCE_K)
    sampler = EmbreeSampler(*merged)
    sampler.ao(points[:4], normals[:4], 4)  # Embree builds its BVH on the first query: not timed
    # Scattered points: patches of one point, half on the model and half on the ground.
    lone_p, lone_n = bake_points((vertices, faces), ground, bounds, args.scattered, per_patch=1, seed=3)
    # Counters from runs of their own (a point searched alone counts its contour edges with a
    # second, full walk; the timed runs ask for none).
    stats = scene.integrate(points, normals, resolution=32, threads=1, return_stats=True)["stats"]
    row["contours"] = float(stats["contour_edges"].mean())
    lone_stats = scene.integrate(lone_p, lone_n, resolution=SCATTERED_K, threads=1, return_stats=True)["stats"]
    row["lone_fraction"] = float(np.mean(lone_stats["cluster_points"] == 1))
    row["lone_contours"] = float(lone_stats["contour_edges"].mean())
    row["lone_projected"] = float(lone_stats["edges_projected"].mean())
    # Rounds of every measurement, ours and Embree's interleaved so that a spell of load on this
    # shared machine slows both; each cell keeps its fastest round (the results are the same in each).
    for round_index in range(args.repeats):
        for k in OURS_K:
            ao, us, _ = ours(scene, points, normals, k)
            previous = row.get(f"ours{k}")
            row[f"ours{k}"] = (min(us, previous[0]) if previous else us, rmse(ao, reference))
            if k == 32 and round_index == 0:
                subset = slice(0, min(len(points), 256))  # one run of neighbours, as the core groups them
                brute = scene.integrate(points[subset], normals[subset], resolution=k, threads=1,
                                        contour_search="brute_force")["ao"]
                row["bit_identical"] = bool(np.array_equal(brute, ao[subset]))
        for rays in EMBREE_RAYS:
            ao, us = embree_ao(sampler, points, normals, rays)
            previous = row.get(f"embree{rays}")
            row[f"embree{rays}"] = (min(us, previous[0]) if previous else us, rmse(ao, reference))
        lone_ao, us, _ = ours(scene, lone_p, lone_n, SCATTERED_K)
        row["lone_ours"] = min(us, row.get("lone_ours", us))
        _, us = embree_ao(sampler, lone_p, lone_n, SCATTERED_RAYS)
        row["lone_embree"] = min(us, row.get("lone_embree", us))
        if round_index == 0:
            subset = slice(0, min(len(lone_p), SCATTERED_BRUTE))
            brute = scene.integrate(lone_p[subset], lone_n[subset], resolution=SCATTERED_K, threads=1,
                                    contour_search="brute_force")["ao"]
            row["lone_bit_identical"] = bool(np.array_equal(brute, lone_ao[subset]))
    times = np.array([row[f"embree{r}"][0] for r in EMBREE_RAYS])
    errors = np.array([row[f"embree{r}"][1] for r in EMBREE_RAYS])
    our_time, our_error = row["ours32"]
    row["equal_time"] = loglog(our_time, times, errors) / our_error   # Embree's error / ours at our time
    row["equal_error"] = loglog(our_error, errors[::-1], times[::-1]) / our_time  # Embree's time / ours
    # A whole bake's worth of points on every core: the estimate against the measurement.
    bake_p, bake_n = bake_points((vertices, faces), ground, bounds, args.bake_points, per_patch=256, seed=7)
    estimate = scene.estimate(bake_p, bake_n, outputs=("ao",), resolution=32)
    started = time.perf_counter()
    scene.integrate(bake_p, bake_n, outputs=("ao",), resolution=32)
    row["bake"] = (estimate["seconds"], time.perf_counter() - started, estimate["sample_points"])
    scene.close()
    return row


def table(rows) -> list[str]:
    out = ["| mesh | triangles | contour edges / point | ours K = 16 | K = 32 | K = 128 | K = 256 "
           "| Embree 64 rays | 256 rays | 1024 rays | ours / Embree: error at equal time | time at equal error "
           "| = brute force |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        cells = [r["mesh"], f"{r['triangles']:,}", f"{r['contours']:,.0f}"]
        cells += [f"{r[f'ours{k}'][0]:.1f} µs ({r[f'ours{k}'][1]:.1e})" for k in OURS_K]
        cells += [f"{r[f'embree{n}'][0]:.1f} µs ({r[f'embree{n}'][1]:.1e})" for n in EMBREE_RAYS]
        cells += [f"{r['equal_time']:.1f}x smaller", f"{r['equal_error']:.1f}x shorter",
                  "yes" if r["bit_identical"] else "**no**"]
        out.append("| " + " | ".join(cells) + " |")
    return out


def scattered_table(rows) -> list[str]:
    out = [f"| mesh | triangles | searched alone | contour edges / point | kept for the sweep | ours K = {SCATTERED_K} "
           f"| Embree {SCATTERED_RAYS} rays | ours / Embree | = brute force |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['mesh']} | {r['triangles']:,} | {100 * r['lone_fraction']:.0f} % | {r['lone_contours']:,.0f} "
                   f"| {r['lone_projected']:,.0f} | {r['lone_ours']:.1f} µs | {r['lone_embree']:.1f} µs "
                   f"| {r['lone_ours'] / r['lone_embree']:.2f}x | {'yes' if r['lone_bit_identical'] else '**no**'} |")
    return out


def memory_table(rows) -> list[str]:
    out = ["| mesh | triangles | scene build | peak memory of the scene |", "|---|---|---|---|"]
    for r in rows:
        peak = r["peak_bytes"]
        cell = "n/a" if math.isnan(peak) else f"{peak:.0f} bytes / triangle ({peak * r['triangles'] / 2**20:.0f} MiB)"
        out.append(f"| {r['mesh']} | {r['triangles']:,} | {r['build_s']:.2f} s | {cell} |")
    return out


def growth(rows) -> list[str]:
    families = {}
    for r in rows:
        families.setdefault(r["mesh"].split()[0], []).append(r)
    out = ["| meshes | triangles | ours K = 32 | ours K = 256 | Embree 256 rays | ours K = 32, scattered "
           "| Embree 256 rays, scattered |", "|---|---|---|---|---|---|---|"]
    groups = [(name, members) for name, members in families.items() if len(members) > 1]
    if len({r["triangles"] for r in rows}) > 1:  # a fit through one size is no exponent
        groups.append(("all", rows))
    for name, members in groups:
        tri = np.array([m["triangles"] for m in members], float)
        cells = [name, f"{int(tri.min()):,} to {int(tri.max()):,}"]
        for key in ("ours32", "ours256", "embree256"):
            cells.append(f"T^{exponent(tri, np.array([m[key][0] for m in members])):.2f}")
        for key in ("lone_ours", "lone_embree"):
            cells.append(f"T^{exponent(tri, np.array([m[key] for m in members])):.2f}")
        out.append("| " + " | ".join(cells) + " |")
    return out


def estimates(rows) -> list[str]:
    out = ["| mesh | points | estimate | measured | estimate / measured | sample |", "|---|---|---|---|---|---|"]
    for r in rows:
        est, actual, sample = r["bake"]
        out.append(f"| {r['mesh']} | {r['bake_points']:,} | {est:.2f} s | {actual:.2f} s | {est / actual:.2f} | "
                   f"{sample:,} points |")
    return out


HAND_WRITTEN = "Written by hand"


def write_part(path: Path, heading: str | None, body: str) -> None:
    """Rewrite one part of a markdown file: the text before its first '## ' heading (heading None)
    or the section under `heading`, keeping every other part as it was. A section's notes from its
    first paragraph that starts with HAND_WRITTEN on are kept after the new body: they record runs
    and attempts that the generated table does not."""
    text = path.read_text() if path.is_file() else ""
    parts = text.split("\n## ")
    head, sections = parts[0], ["## " + p for p in parts[1:]]
    if heading is None:
        head = body.rstrip("\n")
    else:
        section = body.rstrip("\n")
        index = next((i for i, p in enumerate(sections) if p.split("\n", 1)[0] == heading), None)
        if index is None:
            sections.append(section)
        else:
            notes = sections[index].find("\n" + HAND_WRITTEN)
            if notes >= 0:
                section += "\n\n" + sections[index][notes + 1:].rstrip("\n")
            sections[index] = section
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n\n".join([head.rstrip("\n")] + [p.rstrip("\n") for p in sections]) + "\n")


def measure_within(scene, points, normals, max_distance):
    """(CPU seconds per integral of one thread at DISTANCE_K, best of 2; stats; AO) of AO within
    max_distance (None: unbounded)."""
    best = None
    for _ in range(2):
        started = time.process_time()
        result = scene.integrate(points, normals, outputs=("ao",), resolution=DISTANCE_K, threads=1,
                                 return_stats=True, max_distance=max_distance)
        seconds = (time.process_time() - started) / len(points)
        best = seconds if best is None else min(best, seconds)
    return best, result["stats"], result["ao"]


def cluster_ground_points(count: int):
    """(vertices, triangles, points, normals): instanced_cluster's occluders and `count` of its
    ground's texel shade points (runs of neighbours), as the add-on's engine prepares them."""
    import math

    import bpy  # before blend_scenes, which needs it first

    from addon.blender import bake as engine
    from addon.settings import BakeSettings
    from blend_scenes import cycles_bake, generate

    (path,) = generate.ensure_scenes(["instanced_cluster"])
    cycles_bake.open_blend(path)
    settings = BakeSettings(outputs=("ao",), quality="CUSTOM", resolution=DISTANCE_K, width=256, height=256,
                            ao_distance=math.inf)
    prepared = engine.prepare(bpy.context.scene, settings, ["Ground"])
    # Eight runs of neighbouring texels spread over the image (a bake integrates neighbours
    # together; the rocks and rings stand in some parts of the ground and not in others).
    total, run = len(prepared.positions), max(1, count // 8)
    starts = np.linspace(0, max(0, total - run), 8).astype(int)
    pick = np.unique(np.concatenate([np.arange(s, min(total, s + run)) for s in starts]))
    return prepared.vertices, prepared.triangles, prepared.positions[pick], prepared.normals[pick]


def distance_section(points_per_scene: int) -> str:
    """Measures and returns the markdown section of AO within a distance."""
    header = ("| scene | R | us/integral, 1 core | vs unbounded | contour edges/point "
              "| faces crossing the sphere/point | dual BVH nodes/search | mean AO |")
    rows = []
    cases = []
    vertices, faces = load_model("beast", 0)
    merged, ground, bounds = with_ground(vertices, faces)
    extent = bounds[2]
    points, normals = bake_points((vertices, faces), ground, bounds, points_per_scene, per_patch=256)
    cases.append(("beast + ground", Scene(*merged), points, normals,
                  [(f"{f:g} x size ({f * extent:.3g})", f * extent) for f in BEAST_FRACTIONS]))
    cluster = cluster_ground_points(points_per_scene)
    cases.append(("instanced_cluster / Ground", Scene(cluster[0], cluster[1]), cluster[2], cluster[3],
                  [(f"{r:g} m", r) for r in CLUSTER_METRES]))
    load_before = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(header)
    print("|" + "---|" * 8)
    for name, scene, points, normals, distances in cases:
        unbounded = measure_within(scene, points, normals, None)
        for label, R in [*distances, ("unbounded", None)]:
            seconds, stats, ao = measure_within(scene, points, normals, R) if R is not None else unbounded
            row = (f"| {name} ({scene.info['faces']:,} triangles) | {label} | {seconds * 1e6:.1f} | "
                   f"{unbounded[0] / seconds:.2f}x | {stats['contour_edges'].mean():.0f} | "
                   f"{stats['sphere_faces'].mean():.1f} | {stats['nodes_visited'].mean():.0f} | {ao.mean():.3f} |")
            print(row, flush=True)
            rows.append(row)
    load_after = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    intro = (
        f"Measured by `python3 build.py bench speed --distances` on {platform.processor() or platform.machine()} "
        f"({os.cpu_count() or 1} cores, load average {load_before:.1f} before and "
        f"{load_after:.1f} after: the machine is shared), "
        f"{time.strftime('%Y-%m-%d')}: AO at K = {DISTANCE_K}, one thread (CPU time, "
        f"best of 2), {points_per_scene} shade points per scene (beast: as a 1024 x 1024 bake has them, runs of 256 "
        "neighbours, half on the model, half on the ground; instanced_cluster: eight runs of neighbouring "
        "texels of its ground's 256 x 256 bake). Occluders farther than R along a direction do "
        "not count (Cycles' AO distance): the dual BVH skips nodes wholly outside the ball, contour edges are "
        "clipped to it and the faces crossing its sphere add their arcs. R on the beast is a fraction of its "
        f"largest dimension ({extent:.0f} units); instanced_cluster is in metres.")
    return "\n".join([
        DISTANCE_HEADING, "", intro, "", header, "|" + "---|" * 8, *rows, "",
        "'vs unbounded' is the unbounded time over this one (the speed-up of local AO)."])


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--points", type=int, default=4096, help="shade points per mesh for the speed table")
    parser.add_argument("--repeats", type=int, default=3,
                        help="rounds of the speed table's measurements; each cell keeps its fastest")
    parser.add_argument("--bake-points", type=int, default=32768, help="points of the estimated bake per mesh")
    parser.add_argument("--scattered", type=int, default=512, help="scattered shade points per mesh")
    parser.add_argument("--meshes", nargs="+", help="labels to measure (default: all)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "core_speed.md", help="markdown file to write")
    parser.add_argument("--distances", action="store_true",
                        help="measure AO within a distance instead (beast and instanced_cluster; needs bpy)")
    args = parser.parse_args(argv)
    if not MODELS.is_dir():
        print(f"core_speed: the real meshes are not available ({MODELS} does not exist)", file=sys.stderr)
        return 1
    if args.distances:
        write_part(args.out, DISTANCE_HEADING, distance_section(args.points))
        print(f"written the '{DISTANCE_HEADING[3:]}' section of {args.out}")
        return 0
    chosen = [m for m in MESHES if not args.meshes or m[0] in args.meshes]
    cpu = platform.processor() or platform.machine()
    print(f"core speed on {cpu}, {os.cpu_count()} cores; {args.points} points per mesh, one core each", flush=True)
    rows = []
    for label, model, levels in chosen:
        row = measure_mesh(label, model, levels, args)
        row["bake_points"] = args.bake_points
        rows.append(row)
        print(table([row])[-1], flush=True)
        print(scattered_table([row])[-1], flush=True)
        print(memory_table([row])[-1], flush=True)
        if label == "beast":
            verdict = "meets" if row["ours256"][0] <= TARGET_US else "misses"
            print(f"  -> beast at K = 256: {row['ours256'][0]:.0f} us of one core per AO integral; {verdict} the "
                  f"{TARGET_US:.0f} us target; K = 32 against 256 rays: {row['ours32'][0] / row['embree256'][0]:.2f}x "
                  "the time", flush=True)
    head = ["# Core speed", "",
            f"Measured by `python3 build.py bench` on {cpu} ({os.cpu_count()} cores), {time.strftime('%Y-%m-%d')}. "
            f"AO only, {args.points:,} shade points per mesh as a 1024 x 1024 bake has them (runs of 256 "
            "neighbouring texels, half on the model, half on the ground plane under it), one core each "
            f"(CPU time of one thread, the fastest of {args.repeats} rounds, ours and Embree's interleaved). "
            "Each cell: microseconds per point (AO RMSE against our K = 512 at the same "
            "points). Embree: embreex, stratified cosine rays, BVH built outside the timing. 'Equal time': how "
            "much larger Embree's error is at the time of our K = 32; 'equal error': how much longer Embree "
            "takes to reach our K = 32 error (both from Embree's three measurements, log-log). '= brute force': "
            "our K = 32 AO on one run of 256 points is bit-identical to a scan that tests every edge.", ""]
    head += table(rows)
    scattered_part = ["## Scattered points", "",
                      f"{args.scattered} shade points per mesh with no two within many texels of each other (patches "
                      "of one point, half on the model and half on the ground: a low-poly prop's vertices in a dense "
                      "scene, a small target), the same machine and run as the table above, one core each, the fastest "
                      f"of {args.repeats} rounds. The core searches such points alone, 64 at a time "
                      "(native/src/lone_search.cpp): 'searched alone' is the share of points that were, 'kept for the "
                      "sweep' the contour edges per point its search kept (those that may cross an isoline or the line "
                      f"v = 0). '= brute force': our K = {SCATTERED_K} AO at {SCATTERED_BRUTE} of the points is "
                      "bit-identical to a scan that tests every edge.", ""] + scattered_table(rows)
    memory_part = ["## Memory of the scene", "",
                   "Peak memory of building the scene (Scene(vertices, triangles) in a fresh process: the growth of "
                   f"its resident memory), and the build's time in the benchmark's process. Target: at most "
                   f"{MEMORY_TARGET} bytes per triangle.", ""] + memory_table(rows)
    growth_part = ["## Growth with the triangle count", "",
                   "Exponent a of time per point ~ T^a, least squares over each family of Loop subdivisions and "
                   "over every mesh.", ""] + growth(rows)
    estimate_part = ["## Expected time of a bake", "",
                     f"`Scene.estimate` (what a bake's plan reports) against the measured time of integrating "
                     f"{args.bake_points:,} bake-like points at K = 32 on every core, in the same run.", ""]
    estimate_part += estimates(rows)
    print("\n".join(scattered_part + [""] + memory_part + [""] + growth_part + [""] + estimate_part))
    write_part(args.out, None, "\n".join(head))
    write_part(args.out, "## Scattered points", "\n".join(scattered_part))
    write_part(args.out, "## Memory of the scene", "\n".join(memory_part))
    write_part(args.out, "## Growth with the triangle count", "\n".join(growth_part))
    write_part(args.out, "## Expected time of a bake", "\n".join(estimate_part))
    print(f"written {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
