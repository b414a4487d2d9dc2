"""Two builds of the core side by side (figures, not a test; `python3 build.py bench compare OLD`):
an older checkout's core (OLD: a project tree whose native library is built, e.g. `git worktree add
/tmp/old main && python3 /tmp/old/build.py build`) against this tree's, in one run.

For each mesh (on its ground plane, as tests/benchmarks/core_speed.py builds them), old and new
core in alternating processes, `--repeats` rounds, each figure the fastest round:
- a vertex bake: every vertex of the model at its (area-weighted) normal, AO at K = 32, one core,
  microseconds per point;
- scattered points (no two within many texels of each other, half on the model, half on the
  ground), AO at K = 32, one core;
- Embree's 256 rays on the same points (with the new tree's sampler, in its processes);
- whether every result is bit-identical between the two cores (AO at both point sets, and AO,
  irradiance, vector irradiance, SH and bent normals on a subset), and the new core's AO equal
  to the brute-force contour scan on a subset;
- the peak memory of building the scene, bytes per triangle (core_speed.scene_peak_bytes).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
if sys.argv[1:2] != ["--worker"]:
    sys.path.insert(0, str(ROOT))  # a worker takes its tree's modules from PYTHONPATH
MESH_LEVELS = {"teapot": ("teapot", 0), "beast": ("beast", 0), "teapot L2": ("teapot", 2), "spot L2": ("spot", 2),
               "beast L1": ("beast", 1), "teapot L3": ("teapot", 3), "beast L2": ("beast", 2)}
RESOLUTION = 32
RAYS = 256
SCATTERED = 500
ALL_OUTPUTS = ("ao", "irradiance", "vector_irradiance", "sh1", "bent_normal")
SUBSET = 2048       # vertices at which every output is compared
BRUTE_VERTICES = 256
BRUTE_SCATTERED = 48
TIMED = ("vertex_us", "scattered_us", "embree_vertex_us", "embree_scattered_us")


def library_of(root: Path) -> Path:
    return root / "build" / "native" / "libsilhouette_core.so"


def vertex_normals(vertices, faces):
    """Area-weighted vertex normals; zero for vertices of no face with area."""
    normals = np.zeros_like(vertices)
    corners = vertices[faces]
    face_normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    for corner in range(3):
        np.add.at(normals, faces[:, corner], face_normals)
    lengths = np.linalg.norm(normals, axis=1, keepdims=True)
    return np.divide(normals, lengths, out=np.zeros_like(normals), where=lengths > 0)


def mesh_and_points(label):
    """((vertices, triangles) with the ground, vertex points, vertex normals, scattered points, normals)."""
    from tests.benchmarks.core_speed import load_model
    from tests.benchmarks.meshes import bake_points, with_ground

    vertices, faces = load_model(*MESH_LEVELS[label])
    merged, ground, bounds = with_ground(vertices, faces)
    points = np.asarray(vertices, np.float64)
    normals = vertex_normals(points, np.asarray(faces))
    used = np.linalg.norm(normals, axis=1) > 0.5
    scattered_p, scattered_n = bake_points((vertices, faces), ground, bounds, SCATTERED, per_patch=1, seed=3)
    return merged, points[used], normals[used], scattered_p, scattered_n


def worker(inputs: Path, out: Path, with_embree: bool) -> None:
    """Runs in a process whose sys.path and SILHOUETTE_CORE_LIBRARY name one tree's core; the
    mesh and the points come from `inputs` (the same for both trees)."""
    from addon.core import Scene

    data = np.load(inputs)
    merged = (data["vertices"], data["triangles"])
    vertex_p, vertex_n = data["vertex_p"], data["vertex_n"]
    scattered_p, scattered_n = data["scattered_p"], data["scattered_n"]
    result = {}
    with Scene(*merged) as scene:
        result["triangles"] = scene.info["faces"]
        result["vertices"] = len(vertex_p)
        for name, points, normals in (("vertex", vertex_p, vertex_n), ("scattered", scattered_p, scattered_n)):
            started = time.process_time()
            ao = scene.integrate(points, normals, outputs=("ao",), resolution=RESOLUTION, threads=1)["ao"]
            result[f"{name}_us"] = (time.process_time() - started) / len(points) * 1e6
            result[f"{name}_ao"] = ao
        for name, points, normals in (("vertex", vertex_p[:SUBSET], vertex_n[:SUBSET]),
                                      ("scattered", scattered_p, scattered_n)):
            every = scene.integrate(points, normals, outputs=ALL_OUTPUTS, resolution=RESOLUTION, threads=2)
            for output in ALL_OUTPUTS:
                result[f"{name}_all_{output}"] = every[output]
        result["brute_vertex"] = scene.integrate(vertex_p[:BRUTE_VERTICES], vertex_n[:BRUTE_VERTICES],
                                                 resolution=RESOLUTION, threads=2, contour_search="brute_force")["ao"]
        result["brute_scattered"] = scene.integrate(scattered_p[:BRUTE_SCATTERED], scattered_n[:BRUTE_SCATTERED],
                                                    resolution=RESOLUTION, threads=2,
                                                    contour_search="brute_force")["ao"]
    if with_embree:
        from tests.benchmarks.embree_sampler import EmbreeSampler

        sampler = EmbreeSampler(*merged)
        sampler.ao(vertex_p[:4], vertex_n[:4], 4)  # Embree builds its BVH on the first query: not timed
        for name, points, normals in (("vertex", vertex_p, vertex_n), ("scattered", scattered_p, scattered_n)):
            started = time.process_time()
            sampler.ao(points, normals, RAYS, seed=1)
            result[f"embree_{name}_us"] = (time.process_time() - started) / len(points) * 1e6
    np.savez(out, **result)


def run_worker(root: Path, inputs: Path, out: Path, with_embree: bool) -> dict:
    """One worker process with `root`'s binding and core (this file's code, that tree's modules)."""
    env = dict(os.environ, SILHOUETTE_CORE_LIBRARY=str(library_of(root)), PYTHONPATH=str(root))
    subprocess.run([sys.executable, __file__, "--worker", str(inputs), str(out), "embree" if with_embree else "-"],
                   check=True, env=env, cwd=str(root))
    return dict(np.load(out))


def peak_bytes(root: Path, merged) -> float:
    """Peak memory of Scene(*merged) with `root`'s core, bytes per triangle (a fresh process)."""
    from tests.benchmarks import core_speed

    previous = os.environ.get("SILHOUETTE_CORE_LIBRARY")
    os.environ["SILHOUETTE_CORE_LIBRARY"] = str(library_of(root))
    try:
        return core_speed.scene_peak_bytes(*merged, root=root)
    finally:
        if previous is None:
            del os.environ["SILHOUETTE_CORE_LIBRARY"]
        else:
            os.environ["SILHOUETTE_CORE_LIBRARY"] = previous


def compare(label: str, old_root: Path, repeats: int, folder: Path) -> list[str]:
    merged, vertex_p, vertex_n, scattered_p, scattered_n = mesh_and_points(label)
    inputs = folder / "inputs.npz"
    np.savez(inputs, vertices=np.asarray(merged[0], np.float64), triangles=np.asarray(merged[1], np.int64),
             vertex_p=vertex_p, vertex_n=vertex_n, scattered_p=scattered_p, scattered_n=scattered_n)
    best, first = {}, {}
    for round_index in range(repeats):
        for tag, root in (("old", old_root), ("new", ROOT)):
            figures = run_worker(root, inputs, folder / f"{tag}{round_index}.npz", with_embree=tag == "new")
            first.setdefault(tag, figures)
            for key in TIMED:
                if key in figures:
                    best[tag, key] = min(float(figures[key]), best.get((tag, key), np.inf))
    old, new = first["old"], first["new"]
    compared = [key for key in new if key.endswith("_ao") or "_all_" in key]
    differing = {key: float(np.max(np.abs(old[key] - new[key]))) for key in compared
                 if not np.array_equal(old[key], new[key])}
    brute_vertex = np.array_equal(new["brute_vertex"], new["vertex_ao"][:BRUTE_VERTICES])
    brute_scattered = np.array_equal(new["brute_scattered"], new["scattered_ao"][:BRUTE_SCATTERED])
    lines = [f"== {label}: {int(new['triangles']):,} triangles with the ground, {int(new['vertices']):,} vertices, "
             f"{SCATTERED} scattered points; K = {RESOLUTION}, one core, fastest of {repeats} rounds"]
    for name, title in (("vertex", "vertex bake"), ("scattered", "scattered")):
        embree = best["new", f"embree_{name}_us"]
        was, now = best["old", f"{name}_us"], best["new", f"{name}_us"]
        lines.append(f"  {title}: old {was:.1f} us, new {now:.1f} us, Embree {RAYS} rays {embree:.1f} us; "
                     f"ours / Embree old {was / embree:.2f}x, new {now / embree:.2f}x")
    lines.append(f"  old == new: {'bit-identical' if not differing else differing} ({len(compared)} arrays); "
                 f"new == brute force: vertices {brute_vertex}, scattered {brute_scattered}")
    lines.append(f"  scene peak memory: old {peak_bytes(old_root, merged):.0f}, new {peak_bytes(ROOT, merged):.0f} "
                 "bytes per triangle")
    return lines


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["--worker"]:
        worker(argv[1], Path(argv[2]), argv[3] == "embree")
        return 0
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("old", type=Path, help="the older project tree (its build/native holds its core)")
    parser.add_argument("--meshes", nargs="+", default=["teapot L2", "beast L1"], choices=sorted(MESH_LEVELS))
    parser.add_argument("--repeats", type=int, default=2, help="rounds; each figure keeps its fastest")
    args = parser.parse_args(argv)
    old_root = args.old.resolve()
    for root in (old_root, ROOT):
        if not library_of(root).is_file():
            print(f"core_compare: {library_of(root)} is not built (python3 {root / 'build.py'} build)",
                  file=sys.stderr)
            return 1
    with tempfile.TemporaryDirectory() as folder:
        for label in args.meshes:
            print("\n".join(compare(label, old_root, args.repeats, Path(folder))), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
