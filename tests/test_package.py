"""The package looks after itself: one version, licence, typing marker, changelog, ignores."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

import cosim
import hil_mock
import modelica_like_models
import zts_fmu
from cosim.cli import main

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("zts_fmu", "cosim", "modelica_like_models", "hil_mock")


def test_one_version_everywhere(capsys):
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert "version" not in project["project"] and "version" in project["project"]["dynamic"]
    attr = project["tool"]["setuptools"]["dynamic"]["version"]["attr"]
    assert attr == "zts_fmu._version.__version__"
    for pkg in (cosim, hil_mock, modelica_like_models):
        assert pkg.__version__ is zts_fmu.__version__
    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0
    assert capsys.readouterr().out == f"zts {zts_fmu.__version__}\n"
    changelog = (ROOT / "CHANGELOG.md").read_text()
    assert f"## [Unreleased] ({zts_fmu.__version__})" in changelog


def test_licence_typing_marker_and_ignores():
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())
    assert project["project"]["license"] == {"text": "Apache-2.0"}
    text = (ROOT / "LICENSE").read_text()
    assert "Apache License" in text and "Version 2.0, January 2004" in text
    assert "END OF TERMS AND CONDITIONS" in text
    data = project["tool"]["setuptools"]["package-data"]
    for pkg in PACKAGES:
        assert (ROOT / pkg / "py.typed").is_file(), pkg
        assert "py.typed" in data[pkg], pkg
    ignored = (ROOT / ".gitignore").read_text().split()
    assert {"runs/", "sweeps/"} <= set(ignored)


def test_mypy_excuses_no_module_and_names_real_ones():
    # every module of the four packages is type-checked and must pass: no override may
    # turn errors off, and the modules kept fully hinted (disallow_untyped_defs) exist
    mypy = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mypy"]
    assert sorted(mypy["packages"]) == sorted(PACKAGES)
    for override in mypy.get("overrides", []):
        assert not override.get("ignore_errors", False), override["module"]
        if override.get("disallow_untyped_defs"):
            for name in override["module"]:
                base = name.removesuffix(".*").replace(".", "/")
                assert (ROOT / f"{base}.py").is_file() or (ROOT / base).is_dir(), name
