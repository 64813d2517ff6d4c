"""The examples of the README and of the documentation pages run as written: every ```python
block after a ``<!-- tested -->`` marker is executed, in order (the README, then the docs
pages by name), in one namespace, so no example goes stale."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

import biofish_pin as bf

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
PAGES = [README, *sorted((ROOT / "docs").glob("*.md"))]
_BLOCK = re.compile(r"<!-- tested -->\s*```python\n(.*?)```", re.S)


def _blocks() -> list[str]:
    return [b for page in PAGES for b in _BLOCK.findall(page.read_text(encoding="utf-8"))]


def test_the_readme_has_tested_examples():
    assert len(_blocks()) >= 3


@pytest.fixture
def clean_registries():
    before = {
        reg: reg.names()
        for reg in (bf.controllers.registry, bf.force_models.registry, bf.nominals.registry)
    }
    yield
    for reg, names in before.items():
        for name in set(reg.names()) - set(names):
            reg.unregister(name)


def test_the_readme_examples_run(clean_registries):
    namespace: dict = {}
    for code in _blocks():
        exec(compile(code, "<README and docs>", "exec"), namespace)
    # what the extension examples promise
    assert "ctc_const" in bf.controllers.names()
    assert "fouling_drag" in bf.force_models.names()
    res = namespace["result"]
    assert res.info["backend"] == "compiled+python-controller"
    assert len(res.t) > 1
