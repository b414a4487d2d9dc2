"""The glossy output's error against Cycles at every SH order (figures; `python3 build.py bench glossy`).

The order rule of addon/glossy.py (the fewest bands whose GGX kernel is within KERNEL_TOLERANCE)
is set from these figures on the calibration model (Suzanne) and checked on the held-out one
(Spot, tests/test_glossy_cycles.py): for each model and roughness of
blend_scenes/glossy_references.py, the relative RMSE of ours against the stored Cycles Glossy bake
(its noise taken out) at orders 2 .. 16, the kernel's own error at each, and the order the rule
picks. Needs the stored references (python -m blend_scenes.glossy_references) and, for Spot,
../shared/models.
"""
from __future__ import annotations

import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))

from addon import glossy  # noqa: E402
from blend_scenes import glossy_references as scenes  # noqa: E402
from tests import glossy_support as support  # noqa: E402

ORDERS = tuple(range(2, glossy.MAX_BANDS + 1))


def main() -> int:
    print(f"# glossy against Cycles' Glossy bake (direct, no colour), {scenes.SIZE}^2 texels, K = "
          f"{support.RESOLUTION}, {support.SAMPLES_PER_AXIS}^2 points per texel; kernel tolerance "
          f"{100 * glossy.KERNEL_TOLERANCE:.0f} %; {time.strftime('%Y-%m-%d')}")
    print("| model | roughness | rule's order | " + " | ".join(str(n) for n in ORDERS) + " |")
    print("| --- | --- | --- | " + " | ".join("---" for _ in ORDERS) + " |")
    for model in scenes.MODELS:
        for roughness in scenes.ROUGHNESS:
            reference, noise = support.stored(model, roughness)
            ours = support.OurGlossy(model, roughness)
            errors = [support.relative_error(*ours.image(n), reference, noise) for n in ORDERS]
            role = "calibration" if model == scenes.CALIBRATION else "held out"
            print(f"| {model} ({role}) | {roughness} | {ours.rule_bands} | "
                  + " | ".join(f"{100 * e:.2f} %" for e in errors) + " |")
            print(f"| (kernel error) | {roughness} | | "
                  + " | ".join(f"{100 * glossy.kernel_error(roughness, n):.1f} %" for n in ORDERS) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
