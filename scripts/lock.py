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
import re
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


def roots(pyproject: Path) -> list[str]:
    """Every requirement the lock must satisfy: the build inputs, the package's dependencies
    and its ``dev`` extra, with the package's own extras (``biofish_pin[viewer,...]``) expanded."""
    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    data = tomllib.loads(pyproject.read_text())
    project = data["project"]
    own = canonicalize_name(project["name"])
    extras = project.get("optional-dependencies", {})
    found = [*build_inputs(pyproject), *project["dependencies"]]
    todo, seen = ["dev"], set()
    while todo:
        extra = todo.pop()
        if extra in seen:
            continue
        seen.add(extra)
        for line in extras[extra]:
            req = Requirement(line)
            if canonicalize_name(req.name) == own:
                todo += sorted(req.extras)
            else:
                found.append(line)
    return found


_ENTRY = re.compile(r"^([A-Za-z0-9][A-Za-z0-9._-]*)==(\S+)")


def read_lock(lock: Path) -> dict[str, dict]:
    """The lock's packages: canonical name → {"version", "hashes", "via"} (via: the names of
    the packages that need it, or the pyproject.toml tables that name it)."""
    from packaging.utils import canonicalize_name

    packages: dict[str, dict] = {}
    current: dict | None = None
    in_via = False
    for line in lock.read_text().splitlines():
        match = _ENTRY.match(line)
        if match:
            current = {"version": match.group(2), "hashes": 0, "via": set()}
            packages[canonicalize_name(match.group(1))] = current
            in_via = False
        elif current is not None and "--hash=" in line:
            current["hashes"] += 1
        elif current is not None and line.strip().startswith("# via"):
            rest = line.strip()[len("# via") :].strip()
            in_via = not rest
            if rest:
                current["via"].add(rest)
        elif current is not None and in_via and line.startswith("    #   "):
            current["via"].add(line.strip()[1:].strip())
    return packages


def entry_text(lock: Path, name: str) -> str:
    """The lines of one package's entry in the lock (``name==version`` and its hashes): what
    ``make install`` gives pip to install uv, hash-checked, before uv installs the rest."""
    lines = lock.read_text().splitlines()
    want = name.lower().replace("_", "-")
    for i, line in enumerate(lines):
        match = _ENTRY.match(line)
        if match and match.group(1).lower().replace("_", "-") == want:
            block = [line]
            while block[-1].endswith("\\"):
                block.append(lines[i + len(block)])
            return "\n".join(block)
    sys.exit(f"scripts/lock.py: {name} is not in {lock.name}")


def check(pyproject: Path = ROOT / "pyproject.toml", lock: Path = LOCK) -> list[str]:
    """What is wrong between pyproject.toml and the lock, one sentence each ([] if nothing):
    a requirement the lock lacks or whose locked version it excludes, a package locked for a
    requirement pyproject.toml no longer has, a package nothing needs, an entry without hashes."""
    from packaging.requirements import Requirement
    from packaging.utils import canonicalize_name

    env = {
        "python_version": PYTHON_VERSION,
        "sys_platform": "linux",
        "platform_system": "Linux",
        "platform_machine": "x86_64",
        "implementation_name": "cpython",
        "os_name": "posix",
    }
    packages = read_lock(lock)
    problems = []
    wanted = set()
    for line in roots(pyproject):
        req = Requirement(line)
        if req.marker is not None and not req.marker.evaluate({**env, "extra": ""}):
            continue
        name = canonicalize_name(req.name)
        wanted.add(name)
        if name not in packages:
            problems.append(f"{req} is in pyproject.toml but not in {lock.name}")
        elif not req.specifier.contains(packages[name]["version"], prereleases=True):
            problems.append(
                f"{req} is in pyproject.toml but {lock.name} has {name}=={packages[name]['version']}"
            )
    for name, entry in sorted(packages.items()):
        if entry["hashes"] == 0:
            problems.append(f"{name}=={entry['version']} has no hash in {lock.name}")
        by_project = {v for v in entry["via"] if "pyproject.toml" in v}
        needed_by = {canonicalize_name(v) for v in entry["via"] - by_project} & packages.keys()
        if by_project and name not in wanted:
            problems.append(
                f"{name}=={entry['version']} is locked for pyproject.toml, which no longer asks for it"
            )
        elif not by_project and not needed_by and name not in wanted:
            problems.append(f"{name}=={entry['version']} is locked but nothing needs it")
    return problems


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
    parser.add_argument("--check", action="store_true", help="only check the lock, change nothing")
    parser.add_argument(
        "--entry", metavar="NAME", help="print NAME's locked requirement with its hashes"
    )
    args = parser.parse_args(argv)
    if args.entry:
        print(entry_text(LOCK, args.entry))
        return 0
    if args.check:
        problems = check()
        for problem in problems:
            print(f"scripts/lock.py: {problem}", file=sys.stderr)
        return 1 if problems else 0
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
    for problem in check():  # a resolution that misses a requirement is not written silently
        sys.exit(f"scripts/lock.py: {problem}")
    count = sum(1 for line in text.splitlines() if "==" in line and not line.startswith(" "))
    print(f"scripts/lock.py: {count} packages locked in {LOCK.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
