"""requirements.lock: what the two commands install, exactly.

``make install`` installs the lock (pip the locked uv, uv the rest, both hash-checked) into a
fresh environment; ``scripts/lock.py`` (``make lock``) writes it from pyproject.toml with uv. These
tests check that the two files agree (and that the check can fail, on edited copies), and
that the environment the tests run in is the lock, no more and no less."""

from __future__ import annotations

import importlib.util
import re
import sys
from importlib.metadata import distributions
from pathlib import Path

import pytest
from packaging.utils import canonicalize_name

ROOT = Path(__file__).resolve().parents[1]
_spec = importlib.util.spec_from_file_location("lock_script", ROOT / "scripts" / "lock.py")
assert _spec is not None and _spec.loader is not None
lock = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(lock)


def _edited(tmp_path: Path, old: str, new: str) -> Path:
    text = (ROOT / "pyproject.toml").read_text()
    assert old in text, old
    path = tmp_path / "pyproject.toml"
    path.write_text(text.replace(old, new, 1))
    return path


def test_the_lock_agrees_with_pyproject():
    assert lock.check() == []


def test_every_locked_package_is_pinned_with_hashes():
    packages = lock.read_lock(lock.LOCK)
    assert len(packages) > 100
    assert all(entry["hashes"] >= 1 for entry in packages.values())
    for name in ("pip", "mypy", "ruff", "pytest", "pin", "scikit-build-core", "nanobind", "uv"):
        assert name in packages, name


def test_a_requirement_missing_from_the_lock_is_named(tmp_path):
    pyproject = _edited(tmp_path, '"tqdm>=4.60,<5",', '"tqdm>=4.60,<5",\n    "tomli-w>=1.0",')
    (problem,) = lock.check(pyproject)
    assert "tomli-w>=1.0 is in pyproject.toml but not in requirements.lock" in problem


def test_a_locked_version_outside_the_range_is_named(tmp_path):
    pyproject = _edited(tmp_path, '"numpy>=1.24,<3",', '"numpy>=3",')
    (problem,) = lock.check(pyproject)
    assert problem.startswith("numpy>=3 is in pyproject.toml but requirements.lock has numpy==")


def test_a_build_requirement_counts_too(tmp_path):
    pyproject = _edited(tmp_path, '"nanobind>=2.4",', '"nanobind>=2.4",\n    "ninja>=1.11",')
    assert any("ninja>=1.11" in p for p in lock.check(pyproject))


def test_a_package_dropped_from_pyproject_is_named(tmp_path):
    pyproject = _edited(tmp_path, '"tqdm>=4.60,<5",', "")
    problems = lock.check(pyproject)
    assert any(p.startswith("tqdm==") and "no longer asks for it" in p for p in problems)


def test_an_orphan_and_an_unhashed_entry_are_named(tmp_path):
    text = lock.LOCK.read_text() + "orphan-package==1.0\n    # via nobody\n"
    path = tmp_path / "requirements.lock"
    path.write_text(text)
    problems = lock.check(lock=path)
    assert "orphan-package==1.0 has no hash in requirements.lock" in problems
    assert "orphan-package==1.0 is locked but nothing needs it" in problems


def test_this_environment_is_the_lock():
    """The tests run in what make install made: every locked package at its locked version,
    and nothing else but the package itself (a package installed by hand fails here)."""
    locked = {name: entry["version"] for name, entry in lock.read_lock(lock.LOCK).items()}
    site = Path(sys.prefix)
    installed = {}
    for dist in distributions():
        location = Path(str(dist.locate_file(""))).resolve()
        if site.resolve() in location.parents or location == site.resolve():
            installed[canonicalize_name(dist.metadata["Name"])] = dist.version
    if sys.prefix == sys.base_prefix:
        pytest.skip("not running in the project's virtual environment")
    own = installed.pop("biofish-pin", None)
    assert own is not None, "biofish_pin is not installed in this environment"
    wrong = {n: (v, installed.get(n)) for n, v in locked.items() if installed.get(n) != v}
    assert not wrong, f"locked (version, installed): {wrong}; run `make clean install`"
    extra = sorted(set(installed) - set(locked))
    assert not extra, f"installed but not locked: {extra}; run `make clean install`"


def test_the_makefile_installs_the_lock_with_hashes():
    """The install rule is the lock's: hash-checked, no resolution of its own."""
    rule = (ROOT / "Makefile").read_text()
    assert re.search(r"uv pip sync .*--require-hashes .*requirements\.lock", rule)
    assert re.search(r"pip install .*--require-hashes --no-deps -r \$\(VENV\)/uv-req", rule)
    assert re.search(r"pip install .*--no-build-isolation --no-deps -e \.", rule)


def test_the_uv_entry_is_what_pip_installs_first():
    """``scripts/lock.py --entry uv``: the locked uv with every hash, a valid requirement."""
    text = lock.entry_text(lock.LOCK, "uv")
    first, *hashes = text.splitlines()
    assert first.startswith("uv==") and first.endswith("\\")
    assert hashes and all("--hash=sha256:" in h for h in hashes)
    assert not hashes[-1].endswith("\\")
