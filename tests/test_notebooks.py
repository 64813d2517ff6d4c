"""Every notebook under notebooks/ runs top to bottom (quick mode) without error."""

from __future__ import annotations

import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))

pytestmark = pytest.mark.notebook


def test_notebooks_exist_and_are_stripped():
    """The three notebooks are there and stored without outputs."""
    names = {p.stem for p in NOTEBOOKS}
    assert {"00_hydrodynamics", "01_reproduce_paper", "02_lemma1_boundary"} <= names
    for path in NOTEBOOKS:
        nb = nbformat.read(path, as_version=4)
        assert all(not c.get("outputs") for c in nb.cells if c.cell_type == "code"), path.name


@pytest.mark.slow
@pytest.mark.parametrize("path", NOTEBOOKS, ids=[p.stem for p in NOTEBOOKS])
def test_notebook_runs(path, monkeypatch, tmp_path):
    """Execute the notebook with BIOFISH_NB_FAST=1 (shorter runs, same code paths)."""
    monkeypatch.setenv("BIOFISH_NB_FAST", "1")
    monkeypatch.setenv("MPLBACKEND", "Agg")
    nb = nbformat.read(path, as_version=4)
    client = NotebookClient(
        nb, timeout=900, kernel_name="python3", resources={"metadata": {"path": str(tmp_path)}}
    )
    client.execute()
    errors = [o for c in nb.cells for o in c.get("outputs", []) if o.get("output_type") == "error"]
    assert not errors
    assert os.environ["BIOFISH_NB_FAST"] == "1"
