"""The sculpt benchmark's measures (tests/benchmarks/sculpt_bake.py): a child's peak memory, its
failure, the error over covered texels only, and that rewriting its docs section keeps the notes
written by hand. The bake itself is too slow for the suite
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


def test_a_rewritten_section_keeps_its_hand_written_notes(tmp_path):
    from tests.benchmarks.core_speed import write_part
    page = tmp_path / "page.md"
    page.write_text("intro\n\n## Sculpt\n\nold table\n\nWritten by hand, a day: a note.\n\nmore of it\n\n"
                    "## Next\n\nkept\n")
    write_part(page, "## Sculpt", "## Sculpt\n\nnew table\n")
    assert page.read_text() == ("intro\n\n## Sculpt\n\nnew table\n\nWritten by hand, a day: a note.\n\nmore of it\n\n"
                                "## Next\n\nkept\n")
    write_part(page, "## Next", "## Next\n\nreplaced\n")
    assert page.read_text().endswith("## Next\n\nreplaced\n")
