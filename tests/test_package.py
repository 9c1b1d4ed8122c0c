"""The package looks after itself: one version, licence, typing marker, changelog, ignores."""

from __future__ import annotations

import ast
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
    assert project["project"]["license"] == "Apache-2.0"  # an SPDX expression (PEP 639)
    assert project["project"]["license-files"] == ["LICENSE"]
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


def _unhinted(tree: ast.AST, prefix: str) -> list[str]:
    """Public functions and methods (no leading underscore on them or their class) missing
    a parameter or return annotation; self/cls and __init__'s return need none."""
    out = []
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.ClassDef) and not node.name.startswith("_"):
            out += _unhinted(node, f"{prefix}{node.name}.")
        elif isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            dunder = node.name.startswith("__") and node.name.endswith("__")
            if node.name.startswith("_") and not dunder:
                continue
            a = node.args
            params = a.posonlyargs + a.args + a.kwonlyargs
            if prefix and params and params[0].arg in ("self", "cls"):
                params = params[1:]
            missing = [p.arg for p in params if p.annotation is None]
            missing += [f"*{v.arg}" for v in (a.vararg, a.kwarg) if v and v.annotation is None]
            if node.returns is None and node.name != "__init__":
                missing.append("return")
            if missing:
                out.append(f"{prefix}{node.name}: {', '.join(missing)}")
    return out


def test_public_api_is_fully_hinted():
    # py.typed promises hints on the public API (what the API reference documents)
    bare = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            if any(p.startswith("_") and p not in ("__init__", "__main__") for p in parts):
                continue
            module = ".".join(parts)
            bare += [f"{module}.{f}" for f in _unhinted(ast.parse(path.read_text()), "")]
    assert not bare, "\n".join(bare)


def test_package_level_names_are_the_type_checking_imports_and_load_lazily():
    # Each package lists its public names once, as the imports under TYPE_CHECKING; __all__
    # names the same set, every name resolves to that module's object, and importing a
    # package imports none of them (zts --help stays fast).
    import importlib
    import subprocess
    import sys

    from zts_fmu._exports import exported_names

    for pkg in PACKAGES:
        mod = importlib.import_module(pkg)
        table = exported_names(mod.__file__)
        if not table:  # a package without package-level names keeps just its version
            assert mod.__all__ == ["__version__"], pkg
            continue
        assert sorted(mod.__all__) == sorted(["__version__", *table]), pkg
        for name, module in table.items():
            assert getattr(mod, name) is getattr(importlib.import_module(module), name), name
        probe = (
            f"import sys, {pkg}; print(sorted(m for m in sys.modules "
            "if m.split('.')[0] in {PACKAGES!r} and '.' in m))"
        ).replace("{PACKAGES!r}", repr(PACKAGES))
        out = subprocess.run(
            [sys.executable, "-c", probe], capture_output=True, text=True, check=True
        ).stdout
        assert out.strip() == "['zts_fmu._exports', 'zts_fmu._version']", (pkg, out)


def _docstring_lines(tree: ast.AST) -> list[tuple[int, int]]:
    kinds = (ast.FunctionDef, ast.AsyncFunctionDef, ast.ClassDef, ast.Module)
    return [
        (n.body[0].lineno, n.body[0].end_lineno or n.body[0].lineno)
        for n in ast.walk(tree)
        if isinstance(n, kinds) and n.body and isinstance(n.body[0], ast.Expr)
        and isinstance(n.body[0].value, ast.Constant) and isinstance(n.body[0].value.value, str)
    ]  # fmt: skip


def test_no_function_class_or_module_grows_past_its_size():
    # the house sizes: a function at most 120 lines of code (blank lines, comments and
    # docstrings not counted), a class at most 400 lines, a module at most 800
    over = []
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            src = path.read_text()
            lines = src.splitlines()
            tree = ast.parse(src)
            docs = _docstring_lines(tree)
            name = path.relative_to(ROOT)
            if len(lines) > 800:
                over.append(f"module {name}: {len(lines)} lines")
            for n in ast.walk(tree):
                if isinstance(n, ast.FunctionDef | ast.AsyncFunctionDef):
                    code = sum(
                        1 for i in range(n.lineno, (n.end_lineno or n.lineno) + 1)
                        if (t := lines[i - 1].strip()) and not t.startswith("#")
                        and not any(a <= i <= b for a, b in docs)
                    )  # fmt: skip
                    if code > 120:
                        over.append(f"function {name}:{n.lineno} {n.name}: {code} lines of code")
                elif isinstance(n, ast.ClassDef):
                    size = (n.end_lineno or n.lineno) - n.lineno + 1
                    if size > 400:
                        over.append(f"class {name}:{n.lineno} {n.name}: {size} lines")
    assert not over, "\n".join(over)
