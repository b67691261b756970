"""Sphinx configuration: Markdown pages (myst-parser), the API reference from the docstrings (autodoc,
napoleon for their Google-style sections, autosummary for the tables), the furo theme.

    python -m sphinx -W --keep-going -b html docs docs/_build/html
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # the kinik of this checkout, installed or not

import kinik  # noqa: E402

project = "kinik"
author = "the kinik developers"
copyright = "the kinik developers, BSD-3-Clause"
release = version = kinik.__version__

extensions = [
    "myst_parser",
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
]
source_suffix = {".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "Thumbs.db", ".DS_Store"]
myst_enable_extensions = ["dollarmath", "deflist"]
myst_heading_anchors = 3

html_theme = "furo"
html_title = f"kinik {release}"
html_static_path: list[str] = []

# autodoc: the docstrings as written (Google style: Args, Returns, Raises, Attributes)
autodoc_member_order = "bysource"
autodoc_typehints = "signature"
autodoc_default_options = {"members": True}
autodoc_mock_imports = ["meshcat"]  # the viewer extra need not be installed to build the reference
autosummary_generate = False  # the reference is written out in api.md: no generated files
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True
napoleon_custom_sections = [("The answer", "params_style"), ("The errors at q", "params_style"),
                            ("The effort", "params_style"), ("The details", "params_style")]
# `name` in a docstring is a link where `name` is documented here, else code
default_role = "py:obj"

# kinik's docstrings are plain text with the maths written out (|F|, J^T J, x_k ...), not reStructuredText:
# characters that reST would read as markup are escaped outside ``code`` and `references`.
_CODE = re.compile(r"(``.+?``|`[^`]+`)")
_MARKUP = re.compile(r"(?<!\\)([|*]|(?<=\w)_(?=[\s{(\[,.;:)]|$))")


def _escape(line: str) -> str:
    parts = _CODE.split(line)
    for i in range(2, len(parts), 2):  # `Model`s: reST wants a break after the closing backtick
        if parts[i][:1].isalnum():
            parts[i] = "\\ " + parts[i]
    return "".join(p if i % 2 else _MARKUP.sub(r"\\\1", p) for i, p in enumerate(parts))


def _plain_text_docstring(app, what, name, obj, options, lines):
    in_literal, literal_indent = False, 0
    for i, line in enumerate(lines):
        stripped = line.strip()
        if in_literal:  # an indented block after "::" or a ">>>"/code example is kept as it is
            if stripped and not line.startswith(" " * literal_indent):
                in_literal = False
            else:
                continue
        if stripped.endswith("::") or stripped.startswith(">>>"):
            in_literal, literal_indent = True, len(line) - len(line.lstrip()) + 1
            lines[i] = _escape(line) if stripped.endswith("::") else line
            continue
        lines[i] = _escape(line)


def setup(app):
    app.connect("autodoc-process-docstring", _plain_text_docstring, priority=100)  # before napoleon (500)
