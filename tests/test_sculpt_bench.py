"""The sculpt benchmark's measures (tests/benchmarks/sculpt_bake.py): a child's peak memory, its
failure, and the error over covered texels only. The bake itself is too slow for the suite
(`python3 build.py bench sculpt`)."""
from __future__ import annotations

import sys

import numpy as np
import pytest

from tests.benchmarks.sculpt_bake import measured, rmse

ALLOCATED = 256 * 2**20


def test_a_childs_peak_memory_and_time_are_its_own():
    # numpy's ones() writes every page, so the child's resident peak holds all of them.
    code = f"import numpy as np; a = np.ones({ALLOCATED // 8}); print(float(a.sum()))"
    run, output = measured("alloc", [sys.executable, "-c", code])
    assert float(output) == ALLOCATED // 8
    assert ALLOCATED <= run.peak_bytes < ALLOCATED + 200 * 2**20
    assert 0.0 < run.cpu_s and 0.0 < run.wall_s


def test_a_failed_child_stops_the_benchmark_with_its_output():
    with pytest.raises(SystemExit, match="exit 3"):
        measured("failing", [sys.executable, "-c", "import sys; print('no scene'); sys.exit(3)"])


def test_error_counts_covered_texels_only():
    reference = np.zeros((2, 2))
    values = np.array([[0.1, -0.1], [5.0, 5.0]])
    covered = np.array([[True, True], [False, False]])
    assert rmse(values, reference, covered) == pytest.approx(0.1)
