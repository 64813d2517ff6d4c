"""Sphinx configuration of the biofish_pin documentation site (``make docs``).

The site is built offline from the repository: the API reference comes from the docstrings
(autodoc + napoleon, Google style), the pages are Markdown (MyST), and the tutorials
(``docs/tutorials/``, MyST notebooks) and the notebooks (``notebooks/``, copied into
``docs/rendered_notebooks/`` when the build starts) are executed by myst-nb at every build,
the notebooks in their quick mode (``BIOFISH_NB_FAST=1``): a page whose code fails fails the
build. Their kernels run on the ``ipc`` transport (``biofish_pin.jupyter_ipc``), so two builds
at once cannot race for a port.  Warnings are errors (``-W``), and a public name without a docstring is a warning
(``_require_docstrings``).
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from biofish_pin import __version__  # noqa: E402
from biofish_pin.jupyter_ipc import PROVISIONER_ENV, PROVISIONER_NAME  # noqa: E402

project = "biofish_pin"
author = "the biofish_pin developers"
copyright = "2026, the biofish_pin developers"
release = version = __version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.napoleon",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",  # MathJax 3 copied into _static: no CDN, maths offline
    "myst_nb",
]
exclude_patterns = ["_build", "figures/README*", "**.ipynb_checkpoints"]

# executed pages: every tutorial and notebook, at every build, in a temporary folder
NOTEBOOKS = ROOT / "notebooks"
RENDERED = Path(__file__).resolve().parent / "rendered_notebooks"
os.environ["BIOFISH_NB_FAST"] = "1"  # the notebooks' quick mode (the kernels inherit it)
os.environ.pop("MPLBACKEND", None)  # the kernels keep their inline backend
# every kernel on Unix-domain sockets: a build cannot lose a port to another build's kernel
os.environ[PROVISIONER_ENV] = PROVISIONER_NAME
nb_execution_mode = "force"
nb_execution_in_temp = True
nb_execution_timeout = 900
nb_execution_raise_on_error = True
nb_merge_streams = True
myst_enable_extensions = ["dollarmath", "amsmath"]
myst_heading_anchors = 3

autodoc_mock_imports = ["stable_baselines3"]  # the optional "rl" extra
autodoc_default_options = {"members": True, "undoc-members": True, "show-inheritance": True}
autodoc_member_order = "bysource"
autodoc_typehints = "description"
napoleon_google_docstring = True
napoleon_numpy_docstring = False
napoleon_use_ivar = True  # "Attributes:" as fields, not second targets beside the members

html_theme = "alabaster"
html_title = f"biofish_pin {release}"
html_theme_options = {"page_width": "1200px", "body_max_width": "none"}
html_static_path = ["_static"]
html_css_files = ["biofish.css"]  # wide tables and code scroll instead of being clipped


def _require_docstrings(app, what, name, obj, options, lines):
    """A public class, function or method without a docstring fails the build (-W)."""
    from sphinx.util import logging

    short = name.rsplit(".", 1)[-1]
    if what in ("class", "function", "method") and not short.startswith("_") and not lines:
        logging.getLogger(__name__).warning("public %s %s has no docstring", what, name)


def _skip_foreign(app, what, name, obj, skip, options):
    """Document a name only in the module that defines it (not typing names it imports)."""
    module = getattr(obj, "__module__", None)
    if what == "module" and isinstance(module, str) and not module.startswith("biofish_pin"):
        return True
    return None


def _copy_notebooks(app):
    """The notebooks of ``notebooks/`` into the site (their outputs are made by the build).

    Each copy is replaced atomically and only when it differs, and only notebooks that are no
    longer in ``notebooks/`` are removed: a second build running at the same time never sees
    a notebook missing or half written."""
    RENDERED.mkdir(exist_ok=True)
    sources = {nb.name: nb for nb in NOTEBOOKS.glob("*.ipynb")}
    for old in RENDERED.glob("*.ipynb"):
        if old.name not in sources:
            old.unlink(missing_ok=True)
    for name, nb in sorted(sources.items()):
        target = RENDERED / name
        data = nb.read_bytes()
        if target.is_file() and target.read_bytes() == data:
            continue
        tmp = RENDERED / f".{name}.{os.getpid()}.tmp"
        tmp.write_bytes(data)
        os.replace(tmp, target)


def setup(app):
    app.connect("builder-inited", _copy_notebooks)
    app.connect("autodoc-process-docstring", _require_docstrings)
    app.connect("autodoc-skip-member", _skip_foreign)
