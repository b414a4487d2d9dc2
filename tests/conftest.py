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
