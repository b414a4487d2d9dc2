"""Judging ours against a Cycles bake: per-target bounds, a bias check and deliberate errors.

Every comparison against Cycles (tests/test_regression_cycles.py, test_regression_distance.py,
test_selected_to_active.py, test_udim.py, test_hard_contact.py) reduces ours and the reference to
a :class:`Comparison`: the RMSE over the compared values, the reference's own noise sigma (the
standard error of its mean per value, from its two half-sample bakes), the *excess*
sqrt(RMSE^2 - sigma^2) that the noise does not explain (ours, or a model difference), and the
*bias* mean(ours - reference). Irradiance is judged relative to the reference's mean.

Both ours and the stored references are deterministic, so each target's figures are documented
(docs/regression_figures.json, written by a run with ``--record-regression-figures``; the tables
in docs/testing.md) and a target is held to what it measurably reaches:

- **excess bound**: excess <= documented excess + max(EXCESS_MARGIN x documented, EXCESS_FLOOR x
  resolution), where the resolution (Comparison.resolution) is how finely the reference resolves an
  excess: the standard deviation of RMSE^2 - sigma^2 that its noise alone causes, as an excess;
- **bias check**: |bias - documented bias| <= BIAS_ERRORS standard errors of the reference's mean
  (sigma / sqrt(values); BIAS_FLOOR where Cycles' noise is nearly 0, for float32 storage). Most
  targets' documented bias is itself within a few standard errors of 0; those with a known model
  difference (smooth-shaded meshes: the Suzannes, cad_part, vertex_scene) have theirs documented.

The margins are stated here once; docs/testing.md gives every target's limits and which of the
deliberate errors (:data:`PERTURBATIONS`, applied to the core's output before the bake writes it)
each test rejects.
"""
from __future__ import annotations

import dataclasses
import functools
import json
import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
FIGURES = ROOT / "docs" / "regression_figures.json"

EXCESS_MARGIN = 0.25      # a documented excess may grow by a quarter ...
EXCESS_FLOOR = 3.0        # ... or by three times the reference's resolution, whichever is larger
BIAS_ERRORS = 4.0         # standard errors of the reference's mean
BIAS_FLOOR = 1e-6         # the smallest bias tolerance (float32 images: 6e-8 relative per value)


@dataclasses.dataclass
class Comparison:
    """Ours against one reference (irradiance: per channel value, the three channels pooled)."""

    key: str          # the target's name in docs/regression_figures.json, e.g. "sphere_plane/Ground ao"
    kind: str         # "ao" or "irradiance"
    rmse: float
    noise: float      # the reference's standard error per value
    mean: float       # the reference's mean
    bias: float       # mean(ours - reference)
    count: int        # values compared (texels, vertices or corners)
    seconds: float = 0.0
    note: str = ""    # e.g. NaN texels of Cycles left out

    @property
    def relative(self) -> bool:
        return self.kind == "irradiance"

    @property
    def scale(self) -> float:
        """What the figures are divided by: the reference's mean (irradiance) or 1 (AO)."""
        return self.mean if self.relative else 1.0

    @property
    def excess(self) -> float:
        """The part of the RMSE that the reference's noise does not explain (in the kind's units)."""
        return math.sqrt(max(self.rmse ** 2 - self.noise ** 2, 0.0)) / self.scale

    @property
    def resolution(self) -> float:
        """The smallest excess this reference resolves: sqrt of the standard deviation that its
        noise gives RMSE^2 - sigma^2 over this many values (2 sigma sqrt((sigma^2 + excess^2) / n))."""
        excess = self.excess * self.scale
        spread = 2.0 * self.noise * math.sqrt((self.noise ** 2 + excess ** 2) / max(self.count, 1))
        return math.sqrt(spread) / self.scale

    @property
    def relative_bias(self) -> float:
        return self.bias / self.scale

    @property
    def standard_error(self) -> float:
        """The standard error of the reference's mean over the compared values (kind's units)."""
        return self.noise / math.sqrt(max(self.count, 1)) / self.scale

    def figures(self) -> dict:
        """What docs/regression_figures.json records of this comparison."""
        return {"kind": self.kind, "rmse": self.rmse, "noise": self.noise, "mean": self.mean, "bias": self.bias,
                "count": self.count, "excess": self.excess, "relative_bias": self.relative_bias,
                "resolution": self.resolution, "standard_error": self.standard_error}


def compare(key: str, kind: str, ours, reference, noise: float) -> Comparison:
    """A Comparison of ours (V, >= 1 channels) against reference (V, >= 3 or 1 channels). AO is
    compared on its first channel; irradiance on three. Values that Cycles wrote as NaN (see
    blend_scenes/references.py: a spot with blend 0) are left out and counted in ``note``."""
    ours = np.asarray(ours, np.float64)
    reference = np.asarray(reference, np.float64)
    ours = ours.reshape(len(ours), -1)
    reference = reference.reshape(len(reference), -1)
    channels = slice(0, 1) if kind == "ao" else slice(0, 3)
    ours, reference = ours[:, channels], reference[:, channels]
    finite = np.all(np.isfinite(reference), axis=1)
    note = "" if finite.all() else f"{int((~finite).sum())} NaN values of Cycles left out"
    ours, reference = ours[finite], reference[finite]
    d = ours - reference
    return Comparison(key, kind, rmse=float(np.sqrt(np.mean(d ** 2))), noise=float(noise),
                      mean=float(reference.mean()), bias=float(d.mean()), count=int(len(reference)), note=note)


# --------------------------------------------------------------------------- documented figures

@functools.lru_cache(maxsize=1)
def documented() -> dict:
    """{key: figures} of docs/regression_figures.json (empty when the file is missing)."""
    if not FIGURES.is_file():
        return {}
    return json.loads(FIGURES.read_text())["targets"]


@dataclasses.dataclass(frozen=True)
class Limits:
    """What one target is held to (in its kind's units: AO, or irradiance / the reference's mean)."""

    excess: float          # documented excess
    excess_limit: float
    bias: float            # documented bias
    bias_tolerance: float  # |bias - documented bias| must stay within this


def limits(key: str) -> Limits:
    """The limits of a documented target. Raises KeyError, with what to do, for an undocumented one."""
    figures = documented().get(key)
    if figures is None:
        raise KeyError(f"{key!r} has no documented figures in {FIGURES.relative_to(ROOT)}; measure them with "
                       "'python3 build.py test <its test file> --record-regression-figures' and review the change")
    excess, resolution = figures["excess"], figures["resolution"]
    margin = max(EXCESS_MARGIN * excess, EXCESS_FLOOR * resolution)
    return Limits(excess=excess, excess_limit=excess + margin, bias=figures["relative_bias"],
                  bias_tolerance=max(BIAS_ERRORS * figures["standard_error"], BIAS_FLOOR))


def _fmt(kind: str, value: float) -> str:
    return f"{100 * value:.3f} %" if kind == "irradiance" else f"{value:.5f}"


def excess_failure(c: Comparison) -> str:
    """'' when the excess is within its limit, else why not."""
    lim = limits(c.key)
    if c.excess <= lim.excess_limit:
        return ""
    return (f"{c.key}: excess over the reference's noise {_fmt(c.kind, c.excess)} > {_fmt(c.kind, lim.excess_limit)} "
            f"(documented {_fmt(c.kind, lim.excess)} + margin)")


def bias_failure(c: Comparison) -> str:
    """'' when the bias is within its tolerance of the documented one, else why not."""
    lim = limits(c.key)
    if abs(c.relative_bias - lim.bias) <= lim.bias_tolerance:
        return ""
    return (f"{c.key}: bias {_fmt(c.kind, c.relative_bias)} differs from the documented {_fmt(c.kind, lim.bias)} by "
            f"more than {_fmt(c.kind, lim.bias_tolerance)} ({BIAS_ERRORS:g} standard errors of the reference's mean)")


def line(c: Comparison) -> str:
    """One line of figures for the summary."""
    lim = limits(c.key) if c.key in documented() else None
    what = "irradiance (rel.)" if c.relative else "AO"
    bounds = (f" <= {_fmt(c.kind, lim.excess_limit)}; bias {_fmt(c.kind, c.relative_bias)} (documented "
              f"{_fmt(c.kind, lim.bias)} +- {_fmt(c.kind, lim.bias_tolerance)})") if lim else \
        f"; bias {_fmt(c.kind, c.relative_bias)} (not documented)"
    note = f" ({c.note})" if c.note else ""
    seconds = f", ours {c.seconds:.1f} s" if c.seconds else ""
    return (f"{c.key}{note}: {what} excess {_fmt(c.kind, c.excess)}{bounds}; RMSE {c.rmse:.5f}, reference noise "
            f"{c.noise:.5f}, mean {c.mean:.4f}, {c.count:,} values{seconds}")


# --------------------------------------------------------------------------- deliberate errors

@dataclasses.dataclass(frozen=True)
class Perturbation:
    """A deliberate error in the core's output (the dict ``Scene.integrate`` returns)."""

    name: str
    kinds: tuple[str, ...]                    # the kinds of comparison it changes
    apply_to: Callable[[dict], dict]

    def __call__(self, results: dict) -> dict:
        return self.apply_to(dict(results))


def _ao_offset(results: dict) -> dict:
    if "ao" in results:
        results["ao"] = np.asarray(results["ao"]) + 0.005
    return results


def _radiance_scale(results: dict) -> dict:
    for key in ("irradiance", "vector_irradiance", "sh1"):
        if key in results:
            results[key] = np.asarray(results[key]) * 1.01
    return results


def _less_occlusion(results: dict) -> dict:
    if "ao" in results:
        results["ao"] = 1.0 - 0.9 * (1.0 - np.asarray(results["ao"]))
    return results


PERTURBATIONS = (
    Perturbation("AO +0.005", ("ao",), _ao_offset),
    Perturbation("irradiance x1.01", ("irradiance",), _radiance_scale),
    Perturbation("AO with 10 % less occlusion", ("ao",), _less_occlusion),
)
PERTURBATION_IDS = ["ao_offset", "irradiance_scale", "less_occlusion"]


def rejections(c: Comparison) -> list[str]:
    """Which checks reject this comparison: 'excess', 'bias' (empty: it passes)."""
    return [name for name, failure in (("excess", excess_failure), ("bias", bias_failure)) if failure(c)]


# --------------------------------------------------------------------------- recording

#: Comparisons measured in this session, {key: Comparison}, and the rejections of the deliberate
#: errors, {perturbation: {key: [checks]}}: written by tests/conftest.py with
#: --record-regression-figures.
RECORDED: dict[str, Comparison] = {}
REJECTED: dict[str, dict[str, list[str]]] = {}


def record(c: Comparison) -> None:
    RECORDED[c.key] = c


def record_rejections(perturbation: Perturbation, comparisons) -> dict[str, list[str]]:
    """The checks that reject each perturbed comparison (recorded for docs/testing.md)."""
    found = {c.key: rejections(c) for c in comparisons}
    REJECTED.setdefault(perturbation.name, {}).update(found)
    return found


def write_perturbed(prepared, results: dict, read: Callable[[], object]):
    """The bake's write step run with each deliberate error in the core's ``results`` and then with
    the results themselves: ({perturbation name: read(), ..., None: read()}, the true write's
    BakeReport). The true results are written last, so the scene ends with the real bake.
    Perturbations that change none of the bake's outputs are left out."""
    out = {}
    for perturbation in PERTURBATIONS:
        if any(kind in results for kind in perturbation.kinds):
            prepared.write(perturbation(results))
            out[perturbation.name] = read()
    report = prepared.write(results)
    out[None] = read()
    return out, report


TESTING_DOC = ROOT / "docs" / "testing.md"
TABLES_BEGIN = "<!-- regression figures: written by --record-regression-figures (tests/regression_support.py) -->"
TABLES_END = "<!-- end of the regression figures -->"


def markdown(data: dict) -> list[str]:
    """docs/testing.md's tables of the figures file: every target's limits, and which checks reject
    each deliberate error."""
    names = [p.name for p in PERTURBATIONS]
    out = [f"Measured {max(data['measured_on'].values())} on {data['machine']} by `{data['command']}`. AO in "
           "its own units, irradiance in % of the reference's mean. Excess limit = documented + max("
           f"{EXCESS_MARGIN:g} x documented, {EXCESS_FLOOR:g} x resolution); bias tolerance = max({BIAS_ERRORS:g} "
           f"standard errors, {BIAS_FLOOR:g}). Deliberate errors: E = the excess bound rejects it, B = the bias "
           "check does, - = the error does not change this target.", "",
           "| target | values | reference noise | resolution | excess: documented, limit | bias: documented, "
           "tolerance | " + " | ".join(names) + " |", "|---" * (6 + len(names)) + "|"]
    for key, f in data["targets"].items():
        lim = limits(key)
        fmt = (lambda v: f"{100 * v:.3f} %") if f["kind"] == "irradiance" else (lambda v: f"{v:.5f}")
        noise = f["noise"] / f["mean"] if f["kind"] == "irradiance" and f["mean"] else f["noise"]
        checks = []
        for name in names:
            found = data["rejections"].get(name, {}).get(key)
            checks.append("-" if found is None else ("+".join(c[0].upper() for c in found) or "**passes**"))
        out.append(f"| {key} | {f['count']:,} | {fmt(noise)} | {fmt(f['resolution'])} | {fmt(lim.excess)}, "
                   f"{fmt(lim.excess_limit)} | {fmt(lim.bias)}, {fmt(lim.bias_tolerance)} | "
                   + " | ".join(checks) + " |")
    out += ["", "| deliberate error | targets it changes | rejected by the excess bound | by the bias check | "
            "by neither | passing the excess bound |", "|---|---|---|---|---|---|"]
    for name in names:
        found = data["rejections"].get(name, {})
        escaped = sorted(k for k, checks in found.items() if "excess" not in checks)
        out.append(f"| {name} | {len(found)} | {sum('excess' in c for c in found.values())} | "
                   f"{sum('bias' in c for c in found.values())} | {sum(not c for c in found.values())} | "
                   f"{', '.join(escaped) or '-'} |")
    return out


def write_tables(data: dict, path: Path = TESTING_DOC) -> None:
    """Replace the generated part of docs/testing.md (between its markers) with :func:`markdown`."""
    text = path.read_text()
    if TABLES_BEGIN not in text or TABLES_END not in text:
        raise ValueError(f"{path} lacks the markers {TABLES_BEGIN!r} and {TABLES_END!r}")
    head, rest = text.split(TABLES_BEGIN, 1)
    _, tail = rest.split(TABLES_END, 1)
    path.write_text(head + TABLES_BEGIN + "\n\n" + "\n".join(markdown(data)) + "\n\n" + TABLES_END + tail)


def write_recorded(path: Path = FIGURES, command: str = "") -> Path:
    """Merge this session's comparisons (and the deliberate errors' rejections) into the figures
    file: targets measured now replace their old figures, the others are kept."""
    import datetime
    import os
    import platform

    old = json.loads(path.read_text()) if path.is_file() else {}
    targets = dict(old.get("targets", {}))
    measured = dict(old.get("measured_on", {}))
    today = datetime.date.today().isoformat()
    for key, comparison in sorted(RECORDED.items()):
        targets[key] = comparison.figures()
        measured[key] = today
    rejected = {name: dict(sorted({**old.get("rejections", {}).get(name, {}), **found}.items()))
                for name, found in {**{n: {} for n in old.get("rejections", {})}, **REJECTED}.items()}
    data = {
        "about": "Each regression target's figures against its Cycles reference (tests/regression_support.py "
                 "derives the bounds from them; docs/testing.md tabulates them). Units: AO, or irradiance E/pi "
                 "relative to the reference's mean for excess, relative_bias, resolution and standard_error; "
                 "rmse, noise, mean and bias are absolute.",
        "command": command or old.get("command", ""),
        "machine": f"{platform.machine()}, {os.cpu_count()} CPUs, Python {platform.python_version()}",
        "measured_on": dict(sorted(measured.items())),
        "targets": dict(sorted(targets.items())),
        "rejections": rejected,
    }
    path.write_text(json.dumps(data, indent=1) + "\n")
    documented.cache_clear()
    if path == FIGURES and TESTING_DOC.is_file():
        write_tables(data)
    return path
