"""Shared test fixtures.

FMUs are compiled once per test session into a temporary folder (each build runs the C
compiler, about a third of a second).
"""

from __future__ import annotations

import pytest


@pytest.fixture(scope="session")
def fmu_dir(tmp_path_factory):
    """Session folder holding the FMUs the fixtures below build."""
    return tmp_path_factory.mktemp("fmus")


@pytest.fixture(scope="session")
def shaper_fmus(fmu_dir):
    """{2: BuiltFmu, 3: BuiltFmu}: the shaper with the paper's SI shaper, quintic T = 1 s,
    t_acc = 0.2 s, h = 1 ms (the builder's defaults)."""
    from zts_fmu.fmu_build import build_shaper_fmu

    return {v: build_shaper_fmu(fmi_version=v, out_dir=fmu_dir) for v in (2, 3)}


@pytest.fixture(scope="session")
def passthrough_fmus(fmu_dir):
    """{2: BuiltFmu, 3: BuiltFmu}: the trivial pass-through with the shaper's ports."""
    from zts_fmu.fmu_build import build_passthrough_fmu

    return {v: build_passthrough_fmu(fmi_version=v, out_dir=fmu_dir) for v in (2, 3)}
