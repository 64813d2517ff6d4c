"""The documentation site builds offline with warnings as errors (``make docs``): every
cross-reference and internal link resolves, every public name has a docstring."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path
from unittest import mock

import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"

pytest.importorskip("sphinx")
pytest.importorskip("myst_parser")


def test_the_site_builds_with_warnings_as_errors(tmp_path):
    out = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS),
         str(tmp_path / "html")],
        capture_output=True,
        text=True,
        timeout=600,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    api = (tmp_path / "html" / "api.html").read_text()
    for name in (
        "biofish_pin.simulation.Simulator",
        "biofish_pin.stability.growth_rates",
        "biofish_pin.envs.swim_vector.SwimVectorEnv",
        "biofish_pin.study.spec.SweepSpec",
    ):
        assert f'id="{name}"' in api, name  # fmt: skip
    assert (tmp_path / "html" / "physics.html").is_file()


def test_a_public_name_without_a_docstring_is_a_warning():
    spec = importlib.util.spec_from_file_location("docs_conf", DOCS / "conf.py")
    conf = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(conf)
    with mock.patch("sphinx.util.logging.getLogger") as get:
        conf._require_docstrings(None, "function", "biofish_pin.x.f", None, None, [])
        conf._require_docstrings(None, "function", "biofish_pin.x._private", None, None, [])
        conf._require_docstrings(None, "function", "biofish_pin.x.g", None, None, ["Doc."])
    warned = [c.args for c in get.return_value.warning.call_args_list]
    assert warned == [("public %s %s has no docstring", "function", "biofish_pin.x.f")]


def test_the_readme_is_the_five_minute_tour():
    """The README stays short; the manual is the site (every moved page is in its toctree)."""
    root = DOCS.parent
    assert len((root / "README.md").read_text().splitlines()) <= 300
    index = (DOCS / "index.md").read_text()
    pages = {p.stem for p in DOCS.glob("*.md")} - {"index"}
    assert all(f"\n{name}\n" in index for name in pages), pages
