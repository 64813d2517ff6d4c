"""Every name in the README and the documentation pages that looks like API resolves.

The tested code blocks run (tests/test_readme.py, the docs build); this checks the prose too:
each ``bf.Something`` (after ``import biofish_pin as bf``, so an attribute chain of the
package) and each dotted ``biofish_pin.module.Name`` (an importable module, then
attributes) named in README.md and docs/**/*.md. The changelog is history and is left out."""

from __future__ import annotations

import importlib
import re
from pathlib import Path

import pytest

import biofish_pin

ROOT = Path(__file__).resolve().parents[1]
DOCS = (ROOT / "docs").rglob("*.md")
PAGES = [
    ROOT / "README.md",
    *sorted(p for p in DOCS if "_build" not in p.parts and p.name != "changelog.md"),
]
IDENT = r"[A-Za-z_][A-Za-z0-9_]*"
ALIAS = re.compile(rf"(?<![\w.])bf((?:\.{IDENT})+)")
DOTTED = re.compile(rf"(?<![\w./])biofish_pin((?:\.{IDENT})+)")
# a module whose import needs the optional "rl" extra (Stable-Baselines3), absent from .[dev]
OPTIONAL = {"biofish_pin.envs.sb3": "stable_baselines3"}


def _names() -> list[tuple[str, str]]:
    found = set()
    for page in PAGES:
        text = page.read_text()
        rel = str(page.relative_to(ROOT))
        found |= {(rel, "bf" + m.group(1)) for m in ALIAS.finditer(text)}
        found |= {(rel, "biofish_pin" + m.group(1)) for m in DOTTED.finditer(text)}
    return sorted(found)


def resolve(name: str) -> object:
    """The object a documented name refers to; AttributeError or ImportError if none."""
    parts = name.split(".")
    if parts[0] == "bf":  # user code: `import biofish_pin as bf; bf.a.b`
        obj: object = biofish_pin
        for attr in parts[1:]:
            obj = getattr(obj, attr)
        return obj
    for module, needs in OPTIONAL.items():
        if name == module or name.startswith(module + "."):
            pytest.importorskip(needs)
    for k in range(len(parts), 0, -1):  # the longest importable module, then attributes
        module = ".".join(parts[:k])
        try:
            obj = importlib.import_module(module)
        except ModuleNotFoundError as exc:
            if exc.name != module:
                raise
            continue
        for attr in parts[k:]:
            obj = getattr(obj, attr)
        return obj
    raise ImportError(name)


def test_the_pages_name_api():
    """The collection finds the names (the README alone names dozens)."""
    names = {n for _, n in _names()}
    assert len(names) > 40 and "bf.PaperScenario" in names


@pytest.mark.parametrize(("page", "name"), _names())
def test_a_named_api_resolves(page, name):
    """``page`` names ``name``; it exists."""
    try:
        resolve(name)
    except (AttributeError, ImportError) as exc:
        pytest.fail(f"{page} names {name}, which does not resolve: {exc}")


def test_a_missing_name_is_caught():
    """The resolver fails on names that are not there (the README once named bf.Actuator
    while only the module bf.actuator was public; docs/reproduction.md named a verify()
    in the wrong module)."""
    with pytest.raises(AttributeError):
        resolve("bf.NoSuchName")
    with pytest.raises(AttributeError):
        resolve("biofish_pin.tasks.paper.reproduce.verify")
    with pytest.raises(AttributeError):
        resolve("biofish_pin.scaling.NoSuchName")
