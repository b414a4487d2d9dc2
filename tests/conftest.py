"""Shared fixtures. The core tests need only numpy and the built native library.

In CI (the environment variable CI is "true", as .ci/run and most CI services set it) the parts
of the suite that skip where a machine lacks something -- the real-Blender tests (marker
``real_blender``), the real-mesh tests (fixture ``models_dir``: ../shared/models) and the Open Job
Description tests (marker ``openjd``) -- may not skip: such a skip is reported as a failure with
its reason, so CI cannot be green with part of the suite missing. Elsewhere they skip as before,
and ``-ra`` prints the reason.
"""
import os
from pathlib import Path

import pytest

# The real-Blender suite's session fixtures and its summary line (tests/real_blender_support.py).
from tests.real_blender_support import pytest_terminal_summary as real_blender_summary
from tests.real_blender_support import rb_package, rb_scenes, rb_user  # noqa: F401

ROOT = Path(__file__).resolve().parent.parent
# The real meshes beside the checkout; $SILHOUETTE_BAKE_MODELS points elsewhere (tests/test_ci_refusals.py
# points it at a folder that does not exist).
MODELS = Path(os.environ.get("SILHOUETTE_BAKE_MODELS") or ROOT.parent / "shared" / "models")


#: The parts of the suite that CI must run: (what it is, how to tell a test of it).
REQUIRED_IN_CI = (
    ("the real-Blender tests", lambda item: item.get_closest_marker("real_blender") is not None),
    ("the real-mesh tests (../shared/models)", lambda item: "models_dir" in getattr(item, "fixturenames", ())),
    ("the Open Job Description tests (openjd-cli)", lambda item: item.get_closest_marker("openjd") is not None),
)


def in_ci() -> bool:
    """Whether this run is CI's: CI=true (or 1, yes)."""
    return os.environ.get("CI", "").strip().lower() in ("true", "1", "yes")


def required_part(item) -> str | None:
    """What part of REQUIRED_IN_CI a test belongs to (None: none)."""
    return next((what for what, belongs in REQUIRED_IN_CI if belongs(item)), None)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    outcome = yield
    report = outcome.get_result()
    if not (report.skipped and in_ci()) or hasattr(report, "wasxfail"):
        return
    part = required_part(item)
    if part is None:
        return
    reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
    reason = reason.removeprefix("Skipped: ")
    report.outcome = "failed"
    report.longrepr = f"CI=true: {part} must run in CI, but this one was skipped: {reason}"


@pytest.fixture
def models_dir():
    """The real test meshes beside the project (../shared/models); skips when absent."""
    if not MODELS.is_dir():
        pytest.skip(f"real meshes not available: {MODELS} does not exist")
    return MODELS


# Figures that tests report (e.g. tests/test_regression_cycles.py), printed after the run.
_FIGURES: list[str] = []


@pytest.fixture
def report_figure():
    """report_figure(line): print ``line`` in the "figures" section of the test summary."""
    return _FIGURES.append


def pytest_addoption(parser):
    parser.addoption("--record-regression-figures", action="store_true", default=False,
                     help="write the figures of every comparison against Cycles measured in this run into "
                          "docs/regression_figures.json (tests/regression_support.py)")


def pytest_sessionfinish(session):
    if session.config.getoption("--record-regression-figures"):
        from tests import regression_support

        if regression_support.RECORDED:
            args = " ".join(str(a) for a in session.config.invocation_params.args)
            path = regression_support.write_recorded(command=f"python3 build.py test {args}")
            session.config.pluginmanager.get_plugin("terminalreporter").write_line(
                f"regression figures of {len(regression_support.RECORDED)} targets written to {path}")


def pytest_terminal_summary(terminalreporter):
    # One hook per conftest: the real-Blender suite's summary line is printed from here too (a
    # second definition under the same name hid it).
    real_blender_summary(terminalreporter)
    if _FIGURES:
        terminalreporter.section("figures")
        for line in _FIGURES:
            terminalreporter.write_line(line)
