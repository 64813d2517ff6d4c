"""The notebooks under notebooks/ are stored without outputs; the documentation build
executes each of them in quick mode and renders it with its outputs (``tests/test_docs.py``
checks that every one ran and kept its figures)."""

from __future__ import annotations

from pathlib import Path

import nbformat
import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))

pytestmark = pytest.mark.notebook


def test_notebooks_exist_and_are_stripped():
    """The notebooks are there and stored without outputs."""
    names = {p.stem for p in NOTEBOOKS}
    assert {
        "00_hydrodynamics",
        "01_reproduce_paper",
        "02_lemma1_boundary",
        "03_robustness",
        "04_free_swimming",
        "05_tde_family",
        "06_sensing",
        "07_vehicles",
    } <= names
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), path.name
