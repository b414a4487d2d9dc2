"""Quality presets and the bake plan (pure Python, no ``bpy``).

``quality_presets.json`` (beside this file) holds, per preset, the core's resolution K and what
it costs, measured on a standard scene: the per-preset figures by the accuracy benchmark
(``python3 build.py bench accuracy --write-presets``, on blend_scenes/suzanne_sunset.blend under
its own HDRI; see docs/accuracy.md), the scene-wide ones by ``tools/calibrate_presets.py`` (which
can also write everything, on its own synthetic sky).  Its format (``"format": 1``):

    {
      "format": 1,
      "default": "HIGH",                       # the preset a new scene starts with
      "measured": {...},                       # how and where: scene, triangles, shade points,
                                               #   threads, reference K, machine, date, script;
                                               #   optional "inherited": {"keys": [...], "from",
                                               #   "date"}: top-level figures kept from an earlier
                                               #   run of another script
      "scene_build_seconds_per_triangle": s,   # Scene(vertices, triangles) cost
      "triangle_scaling": {"exponent": a, ...}, # time per point ~ (T / measured.triangles) ^ a
      "panorama_render_seconds": s,            # rendering a procedural world once
      "presets": {
        "DRAFT": {
          "label": "Draft", "resolution": 16,
          "seconds_per_point_thread": s,       # AO / uniform-world path: wall time x threads / points
          "seconds_per_point_thread_environment": s,   # textured-world path (irradiance)
          "ao_rmse": e,                        # discretisation: RMSE of AO against the reference K
          "irradiance_relative_rmse": e,       # discretisation: RMSE of irradiance under an HDR sky / its mean
          "cycles_ao_rmse_median": e, "cycles_ao_rmse_max": e,   # from converged Cycles: noise-corrected
          "cycles_irradiance_relative_rmse_median": e,           #   RMSE against the regression scenes'
          "cycles_irradiance_relative_rmse_max": e,              #   references (measured.cycles says how),
          "cycles_cases": {"ao_rmse": {case: e}, ...}            #   the median, the largest, each case
        }, ...
      }
    }

Presets are listed in the order of the file.  A plan (:class:`Plan`) says what a bake will
compute before it computes it; the bpy layer fills it in (``blender/bake.py``).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

from . import outputs as registry

PRESETS_FILE = Path(__file__).resolve().parent / "quality_presets.json"
DEFAULT_PRESET = "HIGH"
#: Adaptive anti-aliasing: the probed and refined texels' points expected before a bake, as a share
#: of its one-point pass (what the plan's time and memory count before the bake knows them; on the
#: held-out scenes of docs/antialiasing.md they were 3 to 43 % at 256^2).
ADAPTIVE_EXTRA_SHARE = 0.3


@lru_cache(maxsize=1)
def load_presets() -> dict:
    """The parsed presets file (cached); raises FileNotFoundError with what to do if missing."""
    if not PRESETS_FILE.is_file():
        raise FileNotFoundError(f"{PRESETS_FILE} is missing; regenerate it with "
                                "'.venv/bin/python tools/calibrate_presets.py'")
    data = json.loads(PRESETS_FILE.read_text())
    if data.get("format") != 1 or not data.get("presets"):
        raise ValueError(f"{PRESETS_FILE}: unsupported format {data.get('format')!r} or no presets")
    return data


def preset_names() -> tuple[str, ...]:
    return tuple(load_presets()["presets"])


def preset(name: str) -> dict:
    presets = load_presets()["presets"]
    if name not in presets:
        raise ValueError(f"unknown quality preset {name!r}; choose from {tuple(presets)} or CUSTOM")
    return presets[name]


def default_preset() -> str:
    return load_presets().get("default", DEFAULT_PRESET)


def _interpolate(resolution: int, key: str) -> float:
    """A preset figure at any K: log-log interpolation between the measured presets (clamped
    slope outside them)."""
    points = sorted((p["resolution"], p[key]) for p in load_presets()["presets"].values())
    ks = [math.log(k) for k, _ in points]
    vs = [math.log(max(v, 1e-300)) for _, v in points]
    x = math.log(resolution)
    if len(points) == 1:
        return points[0][1]
    i = 0 if x <= ks[0] else len(ks) - 2 if x >= ks[-1] else max(j for j in range(len(ks) - 1) if ks[j] <= x)
    slope = (vs[i + 1] - vs[i]) / (ks[i + 1] - ks[i])
    return math.exp(vs[i] + slope * (x - ks[i]))


def figure(resolution: int, key: str) -> float:
    """A preset figure for resolution K (exact at a preset's K, interpolated between)."""
    for p in load_presets()["presets"].values():
        if p["resolution"] == resolution:
            return p[key]
    return _interpolate(resolution, key)


def cpu_threads() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


#: A lamp's cost per shade point and thread (seconds): with an extent, a fixed part and a part per
#: line of its region (K / 2 lines); with none, one shadow ray. The fit of ``python3 build.py bench
#: lamps`` (tests/benchmarks/lamp_speed.py; docs/lamp_speed.md) over seven kinds of lamp on a teapot,
#: on this project's 2-core machine while other work ran (load average 4), each lamp alone (its share
#: of the contour search included). Spots with a blend and spreads cost up to twice as much (their
#: attenuation). A bake of many points is timed on a sample of its own points instead.
LAMP_SECONDS = {"fixed": 8.9e-6, "per_line": 8.6e-8, "delta": 1.2e-6}


def light_lines(resolution: int) -> int:
    """Lines per lamp region piece at K (the core's default: K / 2 in [16, 256])."""
    return min(256, max(16, resolution // 2))


def estimate_seconds(points: int, triangles: int, resolution: int, textured: bool, threads: int | None,
                     passes: int = 1, region_lamps: int = 0, delta_lamps: int = 0, world: bool = True) -> float:
    """Expected core time for ``points`` shade points against ``triangles`` occluders, over
    ``passes`` passes (two when AO within a distance goes with a radiance output; the bounded
    pass is counted at the unbounded cost, an upper bound), lit by lamps with (``region_lamps``)
    and without an extent; ``world`` False when the radiance pass skips the world's integral (a
    black world and lamps)."""
    threads = threads or cpu_threads()
    data = load_presets()
    key = "seconds_per_point_thread_environment" if textured else "seconds_per_point_thread"
    build = data.get("scene_build_seconds_per_triangle", 0.0) * triangles
    world_passes = passes if world else passes - 1
    per_point = world_passes * figure(resolution, key) * scene_factor(triangles)
    per_point += region_lamps * (LAMP_SECONDS["fixed"] + LAMP_SECONDS["per_line"] * light_lines(resolution))
    per_point += delta_lamps * LAMP_SECONDS["delta"]
    return build + points * per_point / threads


def scene_factor(triangles: int) -> float:
    """How much more (or less) a point costs against this many occluder triangles than in the
    calibration scene: (triangles / calibration triangles) ^ exponent (1 without the figures)."""
    data = load_presets()
    exponent = data.get("triangle_scaling", {}).get("exponent")
    reference = data.get("measured", {}).get("triangles")
    if exponent is None or not reference or triangles <= 0:
        return 1.0
    return (triangles / reference) ** exponent


def expected_error(outputs, resolution: int, textured: bool, lamps: bool = False) -> str:
    """What the error of these outputs is expected to be at K, in words: the discretisation error
    (against the reference K) and the measured distance from converged Cycles on the regression
    scenes (where the presets file has it), each labelled."""
    reference = load_presets().get("measured", {}).get("reference_resolution", 1024)
    keys = []
    # The presets were measured on AO and on irradiance: a visibility output shares AO's error, and
    # irradiance under a uniform world is its colour times a visibility integral.
    visibility = any(not registry.REGISTRY[o].radiance for o in outputs)
    if visibility or ("irradiance" in outputs and not textured):
        keys.append(("AO RMSE", "ao_rmse"))
    if textured:
        keys.append(("irradiance", "irradiance_relative_rmse"))
    if not keys:
        keys.append(("AO-equivalent RMSE", "ao_rmse"))

    def shown(key: str, value: float) -> str:
        return f"{100 * value:.2g} %" if key == "irradiance_relative_rmse" else f"{value:.1e}"
    text = f"discretisation (against K = {reference}): " + ", ".join(
        f"{label} ~{shown(key, figure(resolution, key))}" for label, key in keys)
    measured = [(label, key, cycles_figures(resolution, key)) for label, key in keys]
    measured = [(label, key, found) for label, key, found in measured if found is not None]
    if measured:
        text += "; against converged Cycles on the test scenes: " + ", ".join(
            f"{label} {shown(key, median)} median, {shown(key, worst)} worst"
            for label, key, (median, worst) in measured)
    if lamps and registry.radiance(outputs):
        text += f"; lamps on {light_lines(resolution)} lines each, exact where unshadowed"
    return text + " (no noise)"


def cycles_figures(resolution: int, key: str) -> tuple[float, float] | None:
    """(median, worst) of the measured distance from converged Cycles at K for ``key`` ("ao_rmse"
    or "irradiance_relative_rmse") over the regression scenes; None where the file has none."""
    if not all(f"cycles_{key}_median" in p for p in load_presets()["presets"].values()):
        return None
    return figure(resolution, f"cycles_{key}_median"), figure(resolution, f"cycles_{key}_max")


def calibration_note() -> str:
    m = load_presets().get("measured", {})
    return (f"figures measured on {m.get('scene', 'the calibration scene')} "
            f"({m.get('triangles', '?')} triangles, {m.get('threads', '?')} thread); "
            "time grows with the number of silhouette edges the points see")


# --------------------------------------------------------------------------- the plan

@dataclass
class TargetPlan:
    """One object to bake into."""

    name: str
    shade_points: int
    exact: bool                 # False: estimated from UV area (images)
    destination: str            # e.g. "3 new images 1024x1024 via UV map 'UVMap'"


@dataclass
class Plan:
    """What a bake will do, derived from the settings and the scene before computing."""

    outputs: tuple[str, ...]
    quality: str
    resolution: int
    world_kind: str             # NOT_NEEDED, UNIFORM, ENVIRONMENT_TEXTURE, PANORAMA
    world_description: str
    occluder_objects: int
    occluder_instances: int
    occluder_triangles: int
    skipped_objects: list[str] = field(default_factory=list)
    targets: list[TargetPlan] = field(default_factory=list)
    threads: int = 1
    seconds: float = 0.0        # expected core time from the calibration figures and the triangle count
    timed_seconds: float | None = None  # expected core time from timing a sample of the bake's own points
    timed_points: int = 0       # how many points that sample had
    error: str = ""
    not_computed: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)   # what stops the bake
    warnings: list[str] = field(default_factory=list)   # what the user should know
    ao_distance: float = math.inf     # how far occluders count for AO and bent normal (inf: unbounded)
    ao_distance_source: str = ""      # where that distance comes from, in words ("" : no such output)
    antialiasing: str = ""            # how texels are sampled (images); after an adaptive bake, how many were refined
    image_layout: list[str] = field(default_factory=list)   # an atlas or shared UV map: its size, each object's part
    light_summary: str = ""                             # "" when lamps play no part (no radiance output)
    lights: list[str] = field(default_factory=list)     # one line per lamp or emissive material
    materials: list[str] = field(default_factory=list)  # what the materials change: normals, transparency
    bounce_lines: list[str] = field(default_factory=list)  # bounced light: the pass, or why none (bounce_cache)
    bounces: int = 0                  # diffuse bounces the bake computes (0: no bounce pass)
    sh_lines: list[str] = field(default_factory=list)   # the SH orders integrated, and why (sh_plan_lines)
    #: Triangles left out because they cannot be used (mesh_checks.GeometryDefect, one per object
    #: and role); known once the geometry is read (the bake's plan, not the cheap one).
    geometry_defects: list = field(default_factory=list)

    def core_passes(self, settings) -> int:
        """Passes of the core over the shade points: two when AO or bent normal within a distance
        goes with a radiance output (those stay unbounded)."""
        return 2 if self.ao_distance < math.inf and settings.bounded_outputs and settings.radiance else 1

    @property
    def shade_points(self) -> int:
        return sum(t.shade_points for t in self.targets)

    @property
    def textured(self) -> bool:
        return self.world_kind in ("ENVIRONMENT_TEXTURE", "PANORAMA")

    def lines(self) -> list[str]:
        """The plan in words, one line each, for the panel and the report."""
        labels = ", ".join(registry.REGISTRY[o].label for o in self.outputs)
        approx = "" if all(t.exact for t in self.targets) else "~"
        out = [f"Outputs: {labels}",
               f"Quality: {self.quality.title()} (K = {self.resolution})",
               f"World: {self.world_description}"]
        if self.ao_distance_source:
            distance = "unbounded" if self.ao_distance == math.inf else f"{self.ao_distance:g} m"
            out.append(f"AO distance: {distance} ({self.ao_distance_source})")
        if self.light_summary:
            out.append(f"Lamps: {self.light_summary}")
            out.extend(f"  {line}" for line in self.lights)
        out.extend(f"Bounced light: {line}" for line in self.bounce_lines)
        out.extend(f"SH: {line}" for line in self.sh_lines)
        out.append(f"Occluders: {self.occluder_objects} objects, {self.occluder_instances} instances, "
                   f"{self.occluder_triangles:,} triangles")
        out.extend(f"Materials: {line}" for line in self.materials)
        if self.skipped_objects:
            shown = ", ".join(self.skipped_objects[:4]) + (" ..." if len(self.skipped_objects) > 4 else "")
            out.append(f"Not occluding ({len(self.skipped_objects)}): {shown}")
        out.extend(f"Left out: {defect.line()}" for defect in self.geometry_defects)
        for t in self.targets:
            out.append(f"Target {t.name}: {'' if t.exact else '~'}{t.shade_points:,} shade points, {t.destination}")
        out.extend(self.image_layout)
        if self.antialiasing:
            out.append(self.antialiasing)
        threads = f"{self.threads} thread" + ("" if self.threads == 1 else "s")
        if self.timed_seconds is None:
            basis = "roughly, from the triangle count; timed on its own points when the bake starts"
            seconds = self.seconds
        else:
            basis = f"timed on {self.timed_points:,} of them"
            seconds = self.timed_seconds
        out.append(f"Expected: {_duration(seconds)} on {threads} for {approx}{self.shade_points:,} points "
                   f"({basis}); {self.error}")
        out.extend(f"Skipped: {n}" for n in self.not_computed)
        out.extend(f"Note: {w}" for w in self.warnings)
        out.extend(f"Problem: {p}" for p in self.problems)
        return out


def sh_plan_lines(settings) -> list[str]:
    """What SH order the bake integrates for its transfer and SH outputs, and why (the glossy
    output's orders per material come from its materials: ``blender/glossy_materials.py``)."""
    chosen = [o for o in ("transfer", "transfer_cosine", "sh") if o in settings.outputs]
    if not chosen:
        return []
    n = settings.sh_bands
    integrated = n + 1 if "transfer_cosine" in chosen else n
    line = (f"order {n} (bands 0-{n - 1}, {n * n} coefficients) for {', '.join(chosen)}, as set; the core "
            f"integrates bands 0-{integrated - 1}")
    if "transfer_cosine" in chosen:
        line += " (the cosine times band l reaches band l + 1)"
    if n == 2 and integrated == 2 and chosen == ["sh"]:
        line += ": the moments alone, as sh1 (no extra cost)"
    if "sh" in chosen and settings.sh_layout != "SLOAN":
        line += f"; sh in {settings.sh_layout.title()}'s layout and axes (addon/sh_layouts.py)"
    exact = [o for o in chosen if o != "sh" or n > 2]
    if not exact:
        return [line]
    if getattr(settings, "strip_rule", "EXACT") == "CENTRE":
        return [line, f"{', '.join(exact)} on each strip's centre isoline in u, as set (Strip Rule Centre: "
                      "about AO's time, error O(1/K^2), about 1e-4 at K = 128 where a contour cuts a strip; "
                      "Exact is exact in u at about 13x the time)"]
    return [line, f"{', '.join(exact)} exact in u as well under a uniform world (the exact strip rule, all "
                  "bands: about 13x AO's time on a detailed mesh, Strip Rule Centre is about AO's; the band-1 "
                  "outputs keep the default rule)"]


def _duration(seconds: float) -> str:
    if seconds < 1:
        return f"{seconds:.2f} s"
    if seconds < 120:
        return f"{seconds:.1f} s"
    return f"{seconds / 60:.1f} min"
