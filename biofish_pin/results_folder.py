"""Results folders written all or nothing, each with a manifest that names its command.

Every command that writes a folder (``biofish reproduce``, ``biofish swim``) checks the folder
before any work (:func:`check_output_dir`) and writes through :func:`staged_folder`: every file
goes into a staging folder beside the target, which replaces the target only once everything
is written, so an interrupted or failed run leaves the previous folder untouched.  The
manifest (:data:`MANIFEST`: command, version, commit, files and their SHA-256) is what lets a
later run replace the folder: a folder of other files, or of another command (a sweep, a
swim run where a reproduction is asked for), is never overwritten.
"""

from __future__ import annotations

import contextlib
import datetime
import hashlib
import json
import math
import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from ._version import __version__
from .exceptions import InvalidParameterError
from .fileio import read_regular_file

#: Name of the manifest written into every results folder.
MANIFEST = "manifest.json"


def git_commit() -> str | None:
    """The commit of the source tree this package runs from (``+dirty`` when modified), or None."""
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "@"], cwd=here, capture_output=True, text=True, timeout=10
        )
        if sha.returncode != 0:
            return None
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here,
            capture_output=True,
            text=True,
            timeout=10,
        )
        return sha.stdout.strip() + ("+dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return None


#: Largest manifest read [bytes] (a manifest lists a folder's files).
MAX_MANIFEST_BYTES = 16 << 20


def sha256(path: Path) -> str:
    """The SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def manifest_command(folder: Path) -> str | None:
    """The command that wrote ``folder`` (None: no readable manifest).  Manifests written
    before the field existed are recognised by their keys (a sweep's ``spec_sha256``, a
    reproduction's ``scenario_version``)."""
    try:
        manifest = json.loads(read_regular_file(folder / MANIFEST, MAX_MANIFEST_BYTES))
    except (OSError, ValueError):
        return None
    if not isinstance(manifest, dict):
        return None
    if "command" in manifest:
        return str(manifest["command"])
    if "spec_sha256" in manifest:
        return "sweep"
    return "reproduce" if "scenario_version" in manifest else "unknown"


def check_output_dir(out: str | Path, command: str = "reproduce") -> Path:
    """Check, before any work, that ``out`` can receive the results folder of ``command``.

    ``out`` may be missing (its parent must then be a writable folder), an empty folder, or
    a results folder that ``command`` wrote earlier (holding :data:`MANIFEST`).

    Raises:
        InvalidParameterError: an empty path; ``out`` is a file, a folder of other files or of
            another command, or not writable.
    """
    if str(out).strip() == "":
        raise InvalidParameterError("out", str(out), "a folder path (it is empty)")
    if "\0" in str(out):
        raise InvalidParameterError("out", str(out), "a folder path (it holds a NUL byte)")
    out = Path(out)
    try:
        parent = out.resolve().parent
    except (RuntimeError, OSError) as err:  # a symlink loop (RuntimeError before 3.13)
        raise InvalidParameterError(
            "out", str(out), f"a folder path that resolves ({err})"
        ) from None
    if out.exists() and not out.is_dir():
        raise InvalidParameterError("out", str(out), "a folder path (it is a file)")
    if out.is_dir() and any(out.iterdir()):
        owner = manifest_command(out)
        if owner is None:
            raise InvalidParameterError(
                "out",
                str(out),
                f"an empty folder or a results folder of biofish (it holds other files and no "
                f"{MANIFEST}; it is never overwritten)",
            )
        if owner != command:
            raise InvalidParameterError(
                "out",
                str(out),
                f"an empty folder or a results folder of biofish {command} (it holds the "
                f"results of biofish {owner}; it is never overwritten)",
            )
    if not parent.is_dir():
        raise InvalidParameterError("out", str(out), f"a path in an existing folder ({parent})")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InvalidParameterError("out", str(out), f"a path in a writable folder ({parent})")
    try:  # what the results will need: a staging folder beside out (/proc, /sys refuse it)
        os.rmdir(tempfile.mkdtemp(prefix=f".{out.name}.check-", dir=parent))
    except OSError as err:
        raise InvalidParameterError(
            "out", str(out), f"a path in a folder that takes new folders ({parent}: {err.strerror})"
        ) from None
    return out


def _swap_in(staging: Path, out: Path) -> None:
    """Replace ``out`` by ``staging`` (two renames on the same file system)."""
    old = None
    if out.exists():
        old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old-", dir=out.resolve().parent))
        old.rmdir()
        os.replace(out, old)
    try:
        os.replace(staging, out)
    except BaseException:
        if old is not None:
            os.replace(old, out)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


#: The command line of the running ``biofish`` command (set by the CLI; None from Python).
_INVOCATION: list[str] | None = None


def set_invocation(argv: list[str] | None) -> None:
    """Record the command line that is running (``biofish`` sets it): manifests keep it."""
    global _INVOCATION
    _INVOCATION = None if argv is None else [str(a) for a in argv]


def lock_file() -> Path | None:
    """The lock file of the source tree this package runs from (None: an installed wheel)."""
    path = Path(__file__).resolve().parents[1] / "requirements.lock"
    return path if path.is_file() else None


def input_record(paths: Any) -> dict[str, dict[str, Any]]:
    """Each input file a run read (a suite, a description, its sidecar, a spec): its SHA-256
    and, for a text file of at most 64 kB, its content, so a manifest is enough to rerun."""
    out: dict[str, dict[str, Any]] = {}
    for p in paths:
        path = Path(p)
        if not path.is_file():
            continue
        rec: dict[str, Any] = {"sha256": sha256(path), "bytes": path.stat().st_size}
        if rec["bytes"] <= 64 << 10:
            with contextlib.suppress(UnicodeDecodeError):
                rec["text"] = path.read_text(encoding="utf-8")
        out[str(path)] = rec
    return out


def provenance() -> dict[str, Any]:
    """What a manifest needs beyond the run's own settings to rerun it: the command line
    (``argv``, from the CLI), Python and platform, the plug-ins in use with their packages'
    versions (:func:`biofish_pin.registry.plugins`) and the lock file's SHA-256."""
    import platform
    import sys

    from .registry import plugins

    lock = lock_file()
    return {
        "argv": _INVOCATION,
        "python": sys.version.split()[0],
        "platform": platform.platform(),
        "plugins": plugins(),
        "lock_sha256": None if lock is None else sha256(lock),
    }


@contextlib.contextmanager
def staged_folder(out: str | Path, command: str, **manifest: Any) -> Iterator[Path]:
    """Write a results folder all or nothing: yields a staging folder to write into; on a
    clean exit the manifest (``command``, version, commit, :func:`provenance`, date, every
    file with its size and SHA-256, and ``manifest``'s fields, e.g. ``inputs``:
    :func:`input_record`) is added and the staging folder replaces ``out``; on
    any exception (a signal turned into one, a full disk) it is removed and ``out`` is left as
    it was."""
    out = check_output_dir(out, command)
    staging = Path(tempfile.mkdtemp(prefix=f".{out.name}.tmp-", dir=out.resolve().parent))
    try:
        yield staging
        files = sorted(p for p in staging.iterdir() if p.is_file())
        record = {
            "command": command,
            "biofish_pin": __version__,
            "commit": git_commit(),
            **provenance(),
            **manifest,
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "files": {p.name: {"bytes": p.stat().st_size, "sha256": sha256(p)} for p in files},
        }
        (staging / MANIFEST).write_text(json.dumps(record, indent=2))
        _swap_in(staging, out)
    except BaseException:
        with contextlib.suppress(OSError):
            shutil.rmtree(staging)
        raise


def json_safe(value: Any) -> Any:
    """``value`` with every non-finite float as None (JSON has no NaN or infinity)."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


def verify(out: str | Path) -> list[str]:
    """Check a results folder against its manifest; return the problems (empty: intact)."""
    out = Path(out)
    try:
        manifest = json.loads(read_regular_file(out / MANIFEST, MAX_MANIFEST_BYTES))
    except (OSError, ValueError) as err:
        return [f"no readable {MANIFEST} ({err})"]
    problems = []
    listed = set(manifest.get("files", {}))
    for name, meta in manifest.get("files", {}).items():
        p = out / name
        if not p.is_file():
            problems.append(f"{name}: missing")
        elif sha256(p) != meta["sha256"]:
            problems.append(f"{name}: checksum differs from the manifest")
    for p in out.iterdir():
        if p.name != MANIFEST and p.name not in listed:
            problems.append(f"{p.name}: not in the manifest (stale or foreign)")
    return problems
