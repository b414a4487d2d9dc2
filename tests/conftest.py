"""Shared fixtures. The core tests need only numpy and the built native library."""
from pathlib import Path

import pytest

# The real-Blender suite's session fixtures and its summary line (tests/real_blender_support.py).
from tests.real_blender_support import pytest_terminal_summary as real_blender_summary
from tests.real_blender_support import rb_package, rb_scenes, rb_user  # noqa: F401

ROOT = Path(__file__).resolve().parent.parent
MODELS = ROOT.parent / "shared" / "models"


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
