"""Shared fixtures. The core tests need only numpy and the built native library."""
from pathlib import Path

import pytest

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


def pytest_terminal_summary(terminalreporter):
    if _FIGURES:
        terminalreporter.section("figures")
        for line in _FIGURES:
            terminalreporter.write_line(line)
