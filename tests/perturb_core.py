"""A pytest plugin that puts one deliberate error into the core's output for a whole run, to see
which tests catch it (issue 30; the table in docs/testing.md comes from such runs):

    .venv/bin/python -m pytest -p tests.perturb_core --perturb-core=ao_offset \
        tests/test_regression_cycles.py tests/test_regression_distance.py ...

``--perturb-core`` names one of tests/regression_support.py's PERTURBATION_IDS (ao_offset: AO +
0.005; irradiance_scale: irradiance, vector irradiance and SH x 1.01; less_occlusion: AO with 10 %
less occlusion). Every ``addon.core.Scene.integrate`` call in this process returns its results with
that error; bakes in subprocesses (the command-line tests) are not affected. Without the option
the plugin does nothing. The suite's own deliberate-error tests apply the same perturbations to
the core's output of each bake and need no plugin.
"""
from __future__ import annotations

import functools


def pytest_addoption(parser):
    from tests.regression_support import PERTURBATION_IDS

    parser.addoption("--perturb-core", choices=PERTURBATION_IDS, default=None,
                     help="apply this deliberate error to every result of addon.core.Scene.integrate")


def pytest_configure(config):
    chosen = config.getoption("--perturb-core")
    if chosen is None:
        return
    from addon import core
    from tests.regression_support import PERTURBATION_IDS, PERTURBATIONS

    perturbation = PERTURBATIONS[PERTURBATION_IDS.index(chosen)]
    original = core.Scene.integrate

    @functools.wraps(original)
    def integrate(self, *args, **kwargs):
        return perturbation(original(self, *args, **kwargs))

    core.Scene.integrate = integrate
    config.add_cleanup(lambda: setattr(core.Scene, "integrate", original))


def pytest_report_header(config):
    chosen = config.getoption("--perturb-core")
    return f"core output perturbed: {chosen}" if chosen else None
