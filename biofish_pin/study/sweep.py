"""Run a sweep on Dask: chunks of runs as tasks, each finished chunk written as it lands.

Layout of a sweep folder::

    DIR/spec.toml            the spec as given
    DIR/manifest.json        spec hash, package version, commit, backend, counts
    DIR/chunks/chunk-NNNNNN.parquet   one file per finished task (written atomically)
    DIR/runs.parquet         every run, one row each (written when all chunks are in)

Nothing is lost: a killed worker's tasks are rerun by Dask; after a killed client,
``resume=True`` runs only the chunks that have no file yet; a folder of another spec is
refused.  Without a scheduler address the sweep starts its own
:class:`~dask.distributed.LocalCluster` of worker processes on loopback (one per core, one
thread each) and closes it on every exit path.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import compiled
from .._version import __version__
from ..exceptions import InvalidParameterError, StudyError
from ..results_folder import git_commit, manifest_command
from .runner import run_chunk
from .spec import SweepSpec

#: Loopback: a LocalCluster never listens on the network.
LOOPBACK = "127.0.0.1"
CHUNK_DIR = "chunks"


@dataclass
class SweepOutcome:
    """What :func:`run_sweep` did.

    Attributes:
        out: the sweep folder.
        runs: number of runs in the spec.
        chunks: number of chunks in the spec.
        skipped: chunks already on disk (resume) and not rerun.
        computed: chunks computed now.
        wall_s: wall time of the computation [s] (cluster start-up included).
        table: the runs as a :class:`pandas.DataFrame`.
    """

    out: Path
    runs: int
    chunks: int
    skipped: int
    computed: int
    wall_s: float
    table: Any

    @property
    def sample_steps_per_second(self) -> float:
        """Control steps simulated per second of wall time, over the computed chunks."""
        return self.computed_steps / self.wall_s if self.wall_s > 0 else float("nan")

    computed_steps: int = 0


def chunk_path(out: Path, index: int) -> Path:
    return out / CHUNK_DIR / f"chunk-{index:06d}.parquet"


def done_chunks(out: Path, n: int) -> list[int]:
    """Indices of the chunks whose file is on disk."""
    return [i for i in range(n) if chunk_path(out, i).exists()]


def _write_atomic(frame: Any, path: Path) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    frame.to_parquet(tmp, index=False)
    os.replace(tmp, path)


def _manifest(spec: SweepSpec, n_runs: int, n_chunks: int) -> dict:
    backend = spec.settings["backend"]
    if backend == "auto":
        backend = "compiled" if compiled.available() else "python"
    return {
        "command": "sweep",
        "kind": "biofish sweep",
        "spec_sha256": spec.digest,
        "version": __version__,
        "commit": git_commit(),
        "backend": backend,
        "runs": n_runs,
        "chunks": n_chunks,
        "chunk_size": spec.settings["chunk_size"],
    }


def prepare(spec: SweepSpec, out: str | Path, resume: bool) -> Path:
    """Create or check the sweep folder; returns it.

    Raises:
        InvalidParameterError: ``out`` holds something else, or a sweep without ``resume``.
        StudyError: resuming a folder of another spec.
    """
    out = Path(out)
    manifest = out / "manifest.json"
    if out.exists() and not out.is_dir():
        raise InvalidParameterError("out", str(out), "a folder (this is a file)")
    if manifest.exists():
        try:
            old = json.loads(manifest.read_text())
        except (OSError, ValueError) as err:
            raise StudyError(f"{manifest}: unreadable manifest ({err})") from err
        owner = manifest_command(out)
        if owner != "sweep":
            raise InvalidParameterError(
                "out",
                str(out),
                f"a new folder or a sweep folder (it holds the results of biofish {owner}; "
                "it is never overwritten)",
            )
        if old.get("spec_sha256") != spec.digest:
            raise StudyError(
                f"{out} holds a sweep of another spec (sha256 {str(old.get('spec_sha256'))[:12]}…,"
                f" this one {spec.digest[:12]}…): choose another --out folder"
            )
        if not resume:
            raise InvalidParameterError(
                "out", str(out), "a new folder, or --resume to finish the sweep already in it"
            )
    elif out.exists() and any(out.iterdir()):
        raise InvalidParameterError("out", str(out), "a new or empty folder (it holds other files)")
    (out / CHUNK_DIR).mkdir(parents=True, exist_ok=True)
    if spec.text:
        (out / "spec.toml").write_text(spec.text)
    chunks = spec.chunks()
    m = _manifest(spec, sum(len(c) for c in chunks), len(chunks))
    tmp = out / ".manifest.json.tmp"
    tmp.write_text(json.dumps(m, indent=2) + "\n")
    os.replace(tmp, manifest)
    return out


class _Cluster:
    """A Dask client on a given scheduler, or on a LocalCluster it owns (closed on exit)."""

    def __init__(self, scheduler: str | None, workers: int | None) -> None:
        self.scheduler, self.workers = scheduler, workers
        self.cluster: Any = None
        self.client: Any = None

    def __enter__(self) -> Any:
        from dask.distributed import Client, LocalCluster

        try:
            if self.scheduler is None:
                n = self.workers or os.cpu_count() or 1
                self.cluster = LocalCluster(
                    n_workers=n,
                    threads_per_worker=1,
                    processes=True,
                    host=LOOPBACK,
                    # the scheduler's HTTP server (health, metrics) on a free loopback port:
                    # Dask's default ":8787" would listen on every interface
                    dashboard_address=f"{LOOPBACK}:0",
                    scheduler_kwargs={"dashboard": False},
                    silence_logs=logging.ERROR,
                )
                self.client = Client(self.cluster)
            else:
                self.client = Client(self.scheduler, timeout="20s")
        except BaseException:
            self.__exit__(None, None, None)
            raise
        return self.client

    def __exit__(self, *exc: object) -> None:
        if self.client is not None:
            self.client.close()
        if self.cluster is not None:
            self.cluster.close()


def _check_workers(workers: int | None) -> int | None:
    if workers is None:
        return None
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidParameterError("workers", workers, "an integer >= 1")
    return workers


def _check_scheduler(address: str | None) -> str | None:
    if address is None:
        return None
    if not isinstance(address, str) or "://" not in address:
        raise InvalidParameterError(
            "scheduler", address, "a Dask scheduler address such as tcp://127.0.0.1:8786"
        )
    return address


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    resume: bool = False,
    progress: bool = True,
    on_chunk: Callable[[int, int], None] | None = None,
    report: bool = True,
) -> SweepOutcome:
    """Run every chunk of ``spec`` not yet in ``out`` and gather ``out/runs.parquet``.

    Args:
        scheduler: address of a running Dask scheduler (``tcp://HOST:PORT``); None starts
            a LocalCluster on loopback for the duration of the sweep.
        workers: worker processes of that LocalCluster (default: one per core).
        resume: finish the sweep already in ``out`` (same spec only).
        progress: a progress bar over the runs.
        on_chunk: called as ``on_chunk(done, total)`` after each chunk is written.
        report: write the figures and tables (:func:`biofish_pin.study.report.write_report`).

    Raises:
        InvalidParameterError: bad arguments or a non-empty ``out`` without ``resume``.
        StudyError: another spec's folder, or a task that failed (its finished chunks stay).
    """
    import pandas as pd
    from tqdm.auto import tqdm

    if not isinstance(spec, SweepSpec):
        raise InvalidParameterError("spec", type(spec).__name__, "a SweepSpec")
    scheduler, workers = _check_scheduler(scheduler), _check_workers(workers)
    out = prepare(spec, out, resume)
    chunks = spec.chunks()
    done = set(done_chunks(out, len(chunks)))
    todo = [i for i in range(len(chunks)) if i not in done]
    n_runs = sum(len(c) for c in chunks)
    steps_per_run = round(spec.settings["duration"] / 1e-3) + 1
    t0 = time.perf_counter()
    bar = tqdm(
        total=n_runs,
        initial=sum(len(chunks[i]) for i in done),
        unit="run",
        disable=not progress,
        desc="sweep",
    )
    try:
        if todo:
            with _Cluster(scheduler, workers) as client:
                from dask.distributed import as_completed

                settings = spec.settings
                futures = {
                    client.submit(
                        run_chunk, settings, chunks[i], key=f"biofish-{spec.digest[:10]}-{i}"
                    ): i
                    for i in todo
                }
                finished = len(done)
                for fut in as_completed(futures):
                    i = futures[fut]
                    try:
                        rows = fut.result()
                    except Exception as err:
                        for f in futures:
                            f.cancel()
                        raise StudyError(
                            f"chunk {i} failed ({type(err).__name__}: {err}); the {finished} "
                            f"finished chunk(s) are kept in {out / CHUNK_DIR}: fix and --resume"
                        ) from err
                    _write_atomic(pd.DataFrame(rows), chunk_path(out, i))
                    finished += 1
                    bar.update(len(chunks[i]))
                    if on_chunk is not None:
                        on_chunk(finished, len(chunks))
    finally:
        bar.close()
    wall = time.perf_counter() - t0
    table = gather(out, len(chunks))
    if report:
        from .report import write_report

        write_report(out, table)
    return SweepOutcome(
        out,
        n_runs,
        len(chunks),
        len(done),
        len(todo),
        wall,
        table,
        computed_steps=steps_per_run * sum(len(chunks[i]) for i in todo),
    )


def gather(out: str | Path, n_chunks: int | None = None) -> Any:
    """Every chunk file into ``out/runs.parquet`` (sorted by run); returns the table.

    Raises:
        StudyError: chunks are missing (run the sweep with ``resume``).
    """
    import pandas as pd

    out = Path(out)
    if n_chunks is None:
        n_chunks = int(json.loads((out / "manifest.json").read_text())["chunks"])
    missing = [i for i in range(n_chunks) if not chunk_path(out, i).exists()]
    if missing:
        raise StudyError(f"{len(missing)} of {n_chunks} chunks missing in {out}: --resume")
    table = pd.concat(
        [pd.read_parquet(chunk_path(out, i)) for i in range(n_chunks)], ignore_index=True
    )
    table = table.sort_values("run", kind="stable").reset_index(drop=True)
    _write_atomic(table, out / "runs.parquet")
    return table
