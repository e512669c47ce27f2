"""Fixtures shared by the test modules."""

from __future__ import annotations

from pathlib import Path

import pytest

from ptac_cosim.config.scenario import load_scenario
from ptac_cosim.fmus.build import build_all
from ptac_cosim.fmus.targets import scenario_targets


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory) -> Path:
    """The FMUs of both paper examples (wing-rock, benchmark), built once per session.

    Modules that test building on demand define their own, empty ``fmu_dir``.
    """
    out = tmp_path_factory.mktemp("example_fmus")
    for name in ("wing-rock", "benchmark"):
        build_all(out, targets=scenario_targets(load_scenario(name)), progress=None)
    return out
