"""Sphinx configuration of the zts documentation site.

The site is the README, docs/*.md (MyST), a tutorial, the command-line reference generated
from the parsers (sphinx-argparse on cosim.cli.build_parser), the scenario reference
generated from the one table of known keys (cosim.experiment.scenario.scenario_reference,
written to docs/_generated/ at each build) and the API reference from the numpydoc
docstrings (docs/api). CI builds it with warnings as errors:
``python -m sphinx -W -b html docs build/docs``.
"""

from __future__ import annotations

import os
import re
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))

from zts_fmu import __version__  # noqa: E402

project = "zts"
author = "the zts authors"
copyright = "the zts authors, Apache-2.0"  # noqa: A001 - Sphinx's name
release = __version__
version = __version__

extensions = [
    "myst_parser",  # README.md and docs/*.md
    "sphinxarg.ext",  # the command-line reference from the argparse parsers
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.napoleon",  # numpydoc sections (Parameters, Returns, Raises, Examples)
    "sphinx.ext.viewcode",
]
templates_path = ["api/_templates"]
exclude_patterns = ["_build", "api/_templates", "_generated"]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
myst_heading_anchors = 3
myst_enable_extensions = ["colon_fence"]
autosummary_generate = True
autosummary_imported_members = False
autodoc_default_options = {"members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
autodoc_mock_imports: list[str] = []
napoleon_google_docstring = False
napoleon_numpy_docstring = True
napoleon_use_rtype = False
napoleon_preprocess_types = False
napoleon_custom_sections = ["Ports"]  # a block's ports, as the project's docstrings list them
html_theme = "alabaster"
html_title = f"zts {release}"
nitpicky = False

default_role = "code"  # `name` in a docstring is code, as the project writes it
# a name re-exported in two modules links to one of them; the README's links to files of the
# repository (examples/, LICENSE) are links on GitHub, not pages of the site
# (sphinx-argparse's domain answers no "any" lookups and says so for each of those links);
# the generated scenario tables start at H2, under the page's H1
suppress_warnings = ["ref.python", "myst.xref_missing", "myst.domains", "myst.header"]
autodoc_default_options["ignore-module-all"] = True  # each object once, where it is defined

_SUBSTITUTION = re.compile(r"(?<!\\)\|(?=\S)([^|\n]*?\S)\|")
_SECTION = re.compile(r"^\s*-{3,}\s*$")


def _plain_text_to_rst(_app, _what, _name, _obj, _options, lines: list[str]) -> None:
    """Read the project's plain-text docstrings as RST, before napoleon parses sections.

    |x| is an absolute value, not an RST substitution; "..." an ellipsis (not a sentence
    end for autosummary's one-line summaries); an indented continuation line
    outside a numpydoc section starts a block of its own (RST needs the blank lines).
    """
    out: list[str] = []
    in_section = False
    prev_indent = None
    prev_blank = True
    for i, line in enumerate(lines):
        line = _SUBSTITUTION.sub(r"\\|\1\\|", line)
        # "..." in a usage line would end autosummary's first sentence inside a literal
        line = line.replace("... ", "\u2026 ")
        if i + 1 < len(lines) and _SECTION.match(lines[i + 1]) and line.strip():
            in_section = True
        stripped = line.strip()
        indent = len(line) - len(line.lstrip())
        if not in_section and stripped and not prev_blank and prev_indent is not None:
            ends_literal = out and out[-1].rstrip().endswith("::")
            if indent != prev_indent and not ends_literal:
                out.append("")
        out.append(line)
        if stripped:
            prev_indent = indent
            prev_blank = False
        else:
            prev_blank = True
    lines[:] = out


def _write_generated(_app) -> None:
    """docs/_generated/scenario-keys.md from the table of known keys, at every build."""
    from cosim.experiment.scenario import scenario_reference

    folder = os.path.join(HERE, "_generated")
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, "scenario-keys.md")
    text = scenario_reference()
    old = None
    if os.path.exists(path):
        with open(path, encoding="utf-8") as f:
            old = f.read()
    if old != text:  # unchanged files keep their time: no rebuild of what includes them
        with open(path, "w", encoding="utf-8") as f:
            f.write(text)


class _RepositoryLinks:
    """Drops sphinx-argparse's warning for the README's links to repository files
    (CHANGELOG.md, LICENSE, examples/...): its domain tries every unresolved link as a
    command name; on GitHub those links work, in the site they are plain text."""

    def filter(self, record) -> bool:
        return not str(record.getMessage()).startswith("Error, no command xref target from readme:")


def setup(app) -> None:
    import logging

    logging.getLogger("sphinx.sphinxarg.ext").addFilter(_RepositoryLinks())
    for handler in logging.getLogger("sphinx").handlers:
        handler.addFilter(_RepositoryLinks())
    app.connect("builder-inited", _write_generated)
    app.connect("autodoc-process-docstring", _plain_text_to_rst, priority=100)
