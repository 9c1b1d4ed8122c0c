"""Shared test fixtures (plain helpers and constants are in support.py).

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
    from zts_fmu.fmu import build_shaper_fmu

    return {v: build_shaper_fmu(fmi_version=v, out_dir=fmu_dir) for v in (2, 3)}


@pytest.fixture(scope="session")
def fmus(fmu_dir):
    """name -> .fmu path of the co-simulation test FMUs (tests/cosim_fmus.py), built once."""
    from cosim_fmus import build_test_fmus

    return build_test_fmus(fmu_dir / "cosim")


@pytest.fixture(scope="session")
def kin():
    """Kinematics of the reference robot's TCP frame."""
    from modelica_like_models.robot import build_model
    from zts_fmu.motion.kinematics import Kinematics

    return Kinematics(build_model(), "tcp")


@pytest.fixture(scope="session")
def passthrough_fmus(fmu_dir):
    """{2: BuiltFmu, 3: BuiltFmu}: the trivial pass-through with the shaper's ports."""
    from zts_fmu.fmu import build_passthrough_fmu

    return {v: build_passthrough_fmu(fmi_version=v, out_dir=fmu_dir) for v in (2, 3)}


NO_COMPILER = ("no C compiler found", "(looked for $CC, cc, gcc, clang)")  # a long repr may cut one


def _compiler_missing() -> str | None:
    """The reason if this machine has no C compiler (zts_fmu.toolchain's own search), else None."""
    from zts_fmu.toolchain import CCompilerError, find_c_compiler

    try:
        find_c_compiler()
    except CCompilerError as exc:
        return " ".join(str(exc).split())
    return None


_searched = {"no_compiler": False}  # did the running test look for the missing compiler?


def pytest_configure(config):
    if _compiler_missing() is None:
        return
    import zts_fmu.toolchain

    search = zts_fmu.toolchain.find_c_compiler

    def find_c_compiler() -> str:
        _searched["no_compiler"] = True
        return search()

    # every compiled library (toolchain.cached_library) and the FMU builder look it up here
    zts_fmu.toolchain.find_c_compiler = find_c_compiler


def pytest_runtest_setup(item):
    _searched["no_compiler"] = False


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A test that needs the C compiler on a machine without one is skipped, with the reason.

    The FMU and C-core tests compile the project's C sources; zts_fmu.toolchain raises
    CCompilerError("no C compiler found ...") where there is none, and a command line
    prints it as its one error line. On such a machine (and only there) a failure of a
    test that looked for the compiler, or that says none was found, is the machine's
    lack, not a fault of the code under test.
    """
    outcome = yield
    report = outcome.get_result()
    if call.excinfo is None or not report.failed:
        return
    text = str(report.longrepr) + "".join(content for _name, content in report.sections)
    if not any(part in text for part in NO_COMPILER) and not _searched["no_compiler"]:
        return
    reason = _compiler_missing()
    if reason is not None:
        report.outcome = "skipped"
        report.longrepr = (str(item.path), item.location[1] or 0, f"Skipped: {reason}")
