"""Shared by the reproduction scripts: import path and a uniform report."""
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))


def report(rows, tolerance):
    """rows: (label, expected, got). Prints them and exits 1 if any is off by more than tolerance."""
    bad = 0
    for label, expected, got in rows:
        off = abs(got - expected) > tolerance
        bad += off
        print(f"{'FAIL' if off else 'ok  '} {label}: expected {expected:.9f}, got {got:.9f} "
              f"(difference {got - expected:.3g})")
    print(f"{bad} of {len(rows)} wrong (tolerance {tolerance:g})")
    sys.exit(1 if bad else 0)
