"""Package-level names loaded on first use, so that importing a package stays cheap.

A package lists its public names once, as the imports of its ``if TYPE_CHECKING:`` block
(which type checkers read); ``lazy_exports`` reads that block from the package's source and
imports a name's module only when the name is first used (``zts --help`` imports no numerics).
"""

from __future__ import annotations

import ast
import importlib
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = ["lazy_exports", "exported_names"]


def exported_names(init_file: str) -> dict[str, str]:
    """name -> module of the ``from MODULE import NAME`` lines under ``if TYPE_CHECKING:``."""
    tree = ast.parse(Path(init_file).read_text(encoding="utf-8"))
    names: dict[str, str] = {}
    for node in tree.body:
        if not (isinstance(node, ast.If) and isinstance(node.test, ast.Name)):
            continue
        if node.test.id != "TYPE_CHECKING":
            continue
        for stmt in node.body:
            if isinstance(stmt, ast.ImportFrom) and stmt.module and stmt.level == 0:
                for alias in stmt.names:
                    names[alias.asname or alias.name] = stmt.module
    return names


def lazy_exports(
    package: str, init_file: str
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """(``__getattr__``, ``__dir__``) for a package whose public names are its
    TYPE_CHECKING imports (PEP 562): a name's module is imported on first use, then cached."""
    table = exported_names(init_file)

    def __getattr__(name: str) -> Any:  # noqa: N807 - the module hook's name
        module = table.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(module), name)
        setattr(sys.modules[package], name, value)
        return value

    def __dir__() -> list[str]:  # noqa: N807 - the module hook's name
        return sorted(set(vars(sys.modules[package])) | set(table))

    return __getattr__, __dir__
