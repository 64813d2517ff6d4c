"""Regenerate requirements.lock: every package the two commands install, at exact versions
with their hashes, for this machine's Python (CPython 3.11, Linux x86_64, manylinux 2.28).

    make lock            # or: python scripts/lock.py [--upgrade-package NAME ...]

The inputs are pyproject.toml alone: the build requirements ([build-system] requires, since
``make install`` builds the compiled core without isolation), ``pip`` itself, and the package
with its ``dev`` extra (which names the viewer, study, gym and docs extras).  The resolver is
uv's ``pip compile``, pinned in the ``dev`` extra and so in the lock it writes; it is run from
the project's environment when there is one, else from PATH.  Without ``--upgrade`` (or
``--upgrade-package``) uv keeps every version already in the lock that still satisfies
pyproject.toml, so an unrelated change moves nothing.

tests/test_lock.py checks the lock against pyproject.toml; docs/testing.md says how to move a
tool to a newer version on purpose.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LOCK = ROOT / "requirements.lock"
PYTHON_VERSION = "3.11"
PYTHON_PLATFORM = "x86_64-manylinux_2_28"
# how a build requirement is named in the lock's "# via" annotations
BUILD_VIA = "pyproject.toml [build-system]"


def build_inputs(pyproject: Path) -> list[str]:
    """The requirements installed before the package itself: [build-system] and pip [-]."""
    data = tomllib.loads(pyproject.read_text())
    return [*data["build-system"]["requires"], "pip"]


def uv_command() -> str:
    """The uv of the project's environment (the locked one), else the first on PATH."""
    local = ROOT / ".venv" / "bin" / "uv"
    if local.is_file():
        return str(local)
    found = shutil.which("uv")
    if found is None:
        sys.exit("scripts/lock.py: uv not found: run `make install` or `pip install uv`")
    return found


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--upgrade", action="store_true", help="move every package to its newest")
    parser.add_argument("--upgrade-package", action="append", default=[], metavar="NAME")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        build_in = Path(tmp) / "build-system.in"
        build_in.write_text("\n".join(build_inputs(ROOT / "pyproject.toml")) + "\n")
        out = Path(tmp) / "requirements.lock"
        if LOCK.is_file():
            shutil.copy(LOCK, out)  # uv keeps the versions of the lock it is given with -o
        command = [
            uv_command(),
            "pip",
            "compile",
            "pyproject.toml",
            str(build_in),
            "--extra",
            "dev",
            "--generate-hashes",
            "--python-version",
            PYTHON_VERSION,
            "--python-platform",
            PYTHON_PLATFORM,
            "--custom-compile-command",
            "make lock",
            "--quiet",
            "-o",
            str(out),
        ]
        if args.upgrade:
            command.append("--upgrade")
        for name in args.upgrade_package:
            command += ["--upgrade-package", name]
        env = {**os.environ, "UV_NO_CONFIG": "1"}
        subprocess.run(command, cwd=ROOT, check=True, env=env)
        text = out.read_text().replace(f"-r {build_in}", BUILD_VIA)
    LOCK.write_text(text)
    count = sum(1 for line in text.splitlines() if "==" in line and not line.startswith(" "))
    print(f"scripts/lock.py: {count} packages locked in {LOCK.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
