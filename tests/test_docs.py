"""The documentation site builds offline with warnings as errors (``make docs``): every
cross-reference and internal link resolves, every public name has a docstring."""

from __future__ import annotations

import hashlib
import importlib.util
import re
import subprocess
import sys
from pathlib import Path
from unittest import mock

import nbformat
import pytest

DOCS = Path(__file__).resolve().parents[1] / "docs"

pytest.importorskip("sphinx")
pytest.importorskip("myst_nb")


NOTEBOOKS = sorted((DOCS.parent / "notebooks").glob("*.ipynb"))
TUTORIALS = sorted((DOCS / "tutorials").glob("*.md"))
SKIP_SCHEMES = ("http:", "https:", "mailto:", "data:", "javascript:")


def _broken_links(html_dir: Path) -> list[str]:
    """Every ``href``/``src`` of the built site that points at a missing file or anchor."""
    ref = re.compile(r'(?:href|src)="([^"]+)"')
    ids: dict[Path, str] = {}
    broken = []
    for page in html_dir.rglob("*.html"):
        text = page.read_text(encoding="utf-8")
        for link in ref.findall(text):
            if link.startswith(SKIP_SCHEMES) or link == "#":
                continue
            path, _, frag = link.partition("#")
            path = path.partition("?")[0]  # cache-busting query strings of static files
            target = page if not path else (page.parent / path).resolve()
            if not target.exists():
                broken.append(f"{page.relative_to(html_dir)}: {link}")
                continue
            if frag and target.suffix == ".html":
                if target not in ids:
                    ids[target] = target.read_text(encoding="utf-8")
                if f'id="{frag}"' not in ids[target]:
                    broken.append(f"{page.relative_to(html_dir)}: {link} (no such anchor)")
    return broken


def _external_scripts(html_dir: Path) -> list[str]:
    """Every ``<script src>`` or stylesheet ``<link href>`` of the site that points off it
    (a CDN: the page would need the network)."""
    tag = re.compile(r"""<(?:script[^>]*\ssrc|link[^>]*\shref)=["']((?:https?:)?//[^"']+)""")
    out = []
    for page in html_dir.rglob("*.html"):
        for url in tag.findall(page.read_text(encoding="utf-8")):
            out.append(f"{page.relative_to(html_dir)}: {url}")
    return out


@pytest.mark.slow
def test_the_site_builds_with_warnings_as_errors(tmp_path):
    """One build (every check reads it): warnings are errors; the API has every public name;
    every internal link and anchor resolves; no page loads a script from the network (MathJax
    is shipped); the tutorials and the notebooks were executed
    (the notebooks in quick mode, each plotting cell with its figure)."""
    html = tmp_path / "html"
    out = subprocess.run(
        [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS),
         str(html)],
        capture_output=True,
        text=True,
        timeout=1500,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr[-3000:]
    assert "api/biofish_pin.sim.simulator.html" in (html / "api.html").read_text()
    for name in (
        "biofish_pin.sim.simulator.Simulator",
        "biofish_pin.tasks.swim.stability.growth_rates",
        "biofish_pin.envs.swim_vector.SwimVectorEnv",
        "biofish_pin.study.spec.SweepSpec",
        "biofish_pin.sensing.stage.SensedController",
        "biofish_pin.control.auxiliary.SlidingMode",
    ):
        page = html / "api" / f"{name.rpartition('.')[0]}.html"  # one page per module
        assert f'id="{name}"' in page.read_text(), name  # fmt: skip
    assert (html / "physics.html").is_file()
    assert _broken_links(html) == []
    assert _external_scripts(html) == []  # the site, its maths included, works offline
    assert (html / "_static" / "mathjax" / "tex-chtml.js").is_file()
    # wide tables and code scroll instead of being clipped (the site's own stylesheet)
    assert "overflow-x: auto" in (html / "_static" / "biofish.css").read_text()
    assert "_static/biofish.css" in (html / "benchmark.html").read_text()
    for tutorial in TUTORIALS:
        page = (html / "tutorials" / f"{tutorial.stem}.html").read_text()
        if tutorial.stem != "index":
            assert 'class="cell_output' in page, f"{tutorial.name} shows no output"
    for nb_path in NOTEBOOKS:
        page = (html / "rendered_notebooks" / f"{nb_path.stem}.html").read_text()
        assert "FAST = True" in page, f"{nb_path.name} did not run in quick mode"
        nb = nbformat.read(nb_path, as_version=4)
        plots = sum(
            c.cell_type == "code" and ("plt.subplots" in c.source or "plt.figure" in c.source)
            for c in nb.cells
        )
        assert page.count("<img") >= plots, f"{nb_path.name}: a plotting cell lost its figure"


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


def test_readme_links_resolve():
    """The README's relative links point at files of the repository."""
    root = DOCS.parent
    text = (root / "README.md").read_text()
    for link in re.findall(r"\]\(([^)\s]+)\)", text):
        if link.startswith(SKIP_SCHEMES) or link.startswith("#"):
            continue
        assert (root / link.partition("#")[0]).exists(), link


@pytest.mark.slow
def test_citation_file_is_valid_cff(tmp_path):
    """``cffconvert --validate`` on CITATION.cff.  cffconvert pins jsonschema < 4, which the
    notebook stack cannot take, so it lives in an environment of its own (made once, kept in
    the project's build folder), installed from its own lock (``tests/locks/cffconvert.lock``,
    every file hash-checked: the same set on any day)."""
    root = DOCS.parent
    lock = root / "tests" / "locks" / "cffconvert.lock"
    env = root / "build" / "cffconvert-venv"
    exe = env / "bin" / "cffconvert"
    stamp = env / "lock.sha256"
    digest = hashlib.sha256(lock.read_bytes()).hexdigest()
    if not exe.exists() or not stamp.exists() or stamp.read_text() != digest:
        # the locked uv beside the interpreter (make install): a third of pip's time here
        uv = Path(sys.executable).parent / "uv"
        py = str(env / "bin" / "python")
        if uv.exists():
            subprocess.run(
                [str(uv), "venv", "--quiet", "--clear", "--python", sys.executable, str(env)],
                check=True,
                timeout=300,
            )
            install = [str(uv), "pip", "install", "--quiet", "--python", py]
        else:
            subprocess.run(
                [sys.executable, "-m", "venv", "--clear", str(env)], check=True, timeout=300
            )
            install = [py, "-m", "pip", "install", "--quiet"]
        subprocess.run(
            [*install, "--require-hashes", "--no-deps", "-r", str(lock)], check=True, timeout=900
        )
        stamp.write_text(digest)
    out = subprocess.run(
        [str(exe), "--validate", "-i", str(root / "CITATION.cff")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stdout + out.stderr
    broken = tmp_path / "CITATION.cff"
    broken.write_text((root / "CITATION.cff").read_text().replace("cff-version: 1.2.0", ""))
    bad = subprocess.run([str(exe), "--validate", "-i", str(broken)], capture_output=True)
    assert bad.returncode != 0, "a CFF without cff-version passed the validator"
