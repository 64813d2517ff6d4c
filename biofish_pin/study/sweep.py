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
import signal
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .._validation import check_positive
from .._version import __version__
from ..exceptions import InvalidParameterError, StudyError
from ..fileio import open_lock_file, read_regular_file, write_atomic
from ..results_folder import git_commit, input_record, manifest_command, provenance
from ..sim.backends import compiled
from .runner import check_laws, frame, run_chunk, units
from .spec import SweepSpec

log = logging.getLogger(__name__)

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
    """The file of chunk ``index`` in the sweep folder ``out``."""
    return out / CHUNK_DIR / f"chunk-{index:06d}.parquet"


#: Key of the spec digest in the Parquet schema metadata of every chunk file.
DIGEST_KEY = b"biofish.spec_sha256"
#: Key of the column units (JSON, column → unit) in the Parquet schema metadata.
UNITS_KEY = b"biofish.units"
#: The lock file of a sweep folder (holds the pid of the process running the sweep).
LOCK_FILE = ".lock"
#: Largest manifest read [bytes].
MAX_MANIFEST_BYTES = 16 << 20


def chunk_ok(path: Path, runs: list[int], digest: str) -> str | None:
    """Why the chunk file at ``path`` cannot be kept (None when it can): it must be a
    readable Parquet file of this spec (``digest``) holding exactly the run ids ``runs``."""
    import pyarrow.parquet as pq

    try:
        meta = pq.read_schema(path).metadata or {}
        ids = pq.read_table(path, columns=["run"]).column("run").to_pylist()
    except Exception as err:  # truncated, empty, not Parquet, no run column
        return f"unreadable ({type(err).__name__})"
    if meta.get(DIGEST_KEY, b"").decode() != digest:
        return "written by another spec"
    if sorted(ids) != sorted(runs) or len(set(ids)) != len(ids):
        return "holds other runs than its own"
    return None


def done_chunks(out: Path, n: int, spec: SweepSpec | None = None) -> list[int]:
    """Indices of the chunks whose file is on disk; with ``spec``, only the valid ones
    (:func:`chunk_ok`): an invalid file is removed, so the chunk is computed again."""
    done = [i for i in range(n) if chunk_path(out, i).exists()]
    if spec is None:
        return done
    chunks = spec.chunks()
    kept = []
    for i in done:
        why = chunk_ok(chunk_path(out, i), [r["run"] for r in chunks[i]], spec.digest)
        if why is None:
            kept.append(i)
        else:
            log.warning("chunk %d %s: computing it again", i, why)
            chunk_path(out, i).unlink(missing_ok=True)
    return kept


def _fsync_dir(folder: Path) -> None:
    fd = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _write_atomic(frame: Any, path: Path, digest: str | None = None) -> None:
    """Write ``frame`` to ``path`` all or nothing: a temporary file, fsync'ed, renamed, the
    folder fsync'ed; ``digest`` goes into the schema metadata.  On failure (a full disk, a
    read-only folder) the temporary file is removed and a :class:`StudyError` raised."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    try:
        table = pa.Table.from_pandas(frame, preserve_index=False)
        meta = dict(table.schema.metadata or {})
        meta[UNITS_KEY] = json.dumps(units(frame.columns), ensure_ascii=False).encode()
        if digest is not None:
            meta[DIGEST_KEY] = digest.encode()
        table = table.replace_schema_metadata(meta)
        write_atomic(path, lambda f: pq.write_table(table, f))
        _fsync_dir(path.parent)
    except OSError as err:
        raise StudyError(f"could not write {path} ({err.strerror or err})") from err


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
        **provenance(),
        "spec": spec.canonical(),  # the checked spec and every file it names, with its hash
        "inputs": input_record(Path(p) for p in spec.files()),
    }


def _check_folder(spec: SweepSpec, out: Path, resume: bool) -> None:
    """Refuse a folder that is not a new folder or (with ``resume``) a sweep of ``spec``."""
    manifest = out / "manifest.json"
    if out.exists() and not out.is_dir():
        raise InvalidParameterError("out", str(out), "a folder (this is a file)")
    if manifest.exists():
        try:
            old = json.loads(read_regular_file(manifest, MAX_MANIFEST_BYTES))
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
        if not isinstance(old, dict) or old.get("spec_sha256") != spec.digest:
            digest = str(old.get("spec_sha256") if isinstance(old, dict) else None)
            raise StudyError(
                f"{out} holds a sweep of another spec (sha256 {digest[:12]}…,"
                f" this one {spec.digest[:12]}…): choose another --out folder"
            )
        if not resume:
            raise InvalidParameterError(
                "out", str(out), "a new folder, or --resume to finish the sweep already in it"
            )
    elif out.exists() and any(p.name != LOCK_FILE for p in out.iterdir()):
        raise InvalidParameterError("out", str(out), "a new or empty folder (it holds other files)")
    chunks = out / CHUNK_DIR
    if chunks.exists() and not chunks.is_dir():
        raise StudyError(f"{chunks} is not a folder: the sweep keeps its chunk files there")


class FolderLock:
    """An exclusive lock on a sweep folder (``DIR/.lock`` holding the owner's pid), so two
    sweeps never write one folder; released on every exit path, by the kernel too when the
    process dies (``flock``)."""

    def __init__(self, out: Path) -> None:
        self.path = out / LOCK_FILE
        self.fd: int | None = None

    def __enter__(self) -> FolderLock:
        import fcntl

        try:
            fd = open_lock_file(self.path)
        except OSError as err:
            raise StudyError(
                f"cannot lock {self.path.parent}: {self.path} is {err.strerror} (a sweep folder "
                "must be writable and its lock a regular file of its own)"
            ) from err
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.pread(fd, 32, 0).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise StudyError(
                f"{self.path.parent} is in use by another biofish sweep (pid {owner}, lock "
                f"{self.path}): wait for it to finish, or stop it and --resume"
            ) from None
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode(), 0)
        self.fd = fd
        return self

    def __exit__(self, *exc: object) -> None:
        if self.fd is not None:
            os.close(self.fd)  # releases the flock
            self.fd = None


def _create(out: Path) -> None:
    try:
        (out / CHUNK_DIR).mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise InvalidParameterError(
            "out", str(out), f"a folder this process can create and write ({err.strerror})"
        ) from err


def prepare(spec: SweepSpec, out: str | Path, resume: bool, lock: FolderLock | None = None) -> Path:
    """Create or check the sweep folder; returns it.  With ``lock`` (a :class:`FolderLock`
    of ``out``), the lock is taken before anything is written and the folder checked again
    under it.

    Raises:
        InvalidParameterError: ``out`` holds something else, or a sweep without ``resume``.
        StudyError: resuming a folder of another spec, or a folder in use by another sweep.
    """
    if isinstance(out, str) and not out.strip():
        raise InvalidParameterError("out", out, "a folder path (it is empty)")
    out = Path(out)
    _check_folder(spec, out, resume)
    _create(out)
    if lock is not None:
        lock.__enter__()
        if (out / "manifest.json").exists():  # another sweep got there first
            _check_folder(spec, out, resume)
    chunks = spec.chunks()
    m = _manifest(spec, sum(len(c) for c in chunks), len(chunks))
    try:
        if spec.text and not (out / "spec.toml").exists():
            write_atomic(out / "spec.toml", spec.text.encode())
        write_atomic(out / "manifest.json", (json.dumps(m, indent=2) + "\n").encode())
    except OSError as err:
        raise StudyError(f"could not write the manifest of {out} ({err.strerror})") from err
    return out


#: Seconds a sweep waits with no Dask worker before it stops (:class:`StudyError`).
WORKER_TIMEOUT = 60.0


class _Cluster:
    """A Dask client on a given scheduler, or on a LocalCluster it owns (closed on exit)."""

    def __init__(
        self, scheduler: str | None, workers: int | None, connect_timeout: float = 10.0
    ) -> None:
        self.scheduler, self.workers = scheduler, workers
        self.connect_timeout = connect_timeout
        self.cluster: Any = None
        self.client: Any = None

    def __enter__(self) -> Any:
        from dask.distributed import Client, LocalCluster

        # SIGINT is ignored while the cluster starts: the worker processes inherit that
        # (Python keeps an ignored SIGINT ignored), so Ctrl-C, which reaches the whole
        # process group, never interrupts a worker (the client stops them on its way out)
        # nor a half-built cluster; a Ctrl-C in those 1-2 s is dropped.
        masked = threading.current_thread() is threading.main_thread()
        old = signal.signal(signal.SIGINT, signal.SIG_IGN) if masked else None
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
                    silence_logs=logging.CRITICAL,  # failures reach the user as StudyError
                )
                self.client = Client(self.cluster)
            else:
                self.client = _connect(self.scheduler, self.connect_timeout)
            if masked:
                signal.signal(signal.SIGINT, old)
                masked = False
        except BaseException as err:
            if masked:
                signal.signal(signal.SIGINT, old)
            self.__exit__(None, None, None)
            if isinstance(err, Exception) and not isinstance(err, StudyError):
                raise StudyError(
                    f"the Dask cluster did not start ({type(err).__name__}: {err}; a worker "
                    "process died while starting?): nothing was computed, run it again"
                ) from err
            raise
        return self.client

    def __exit__(self, *exc: object) -> None:
        # quiet: an interrupted or failed sweep reports itself in one line, not with the
        # tracebacks of Dask's own shutdown (closing a cluster still starting included)
        quiet = logging.getLogger("distributed")
        level = quiet.level
        quiet.setLevel(logging.CRITICAL)
        try:
            for part in (self.client, self.cluster):
                if part is not None:
                    try:
                        part.close()
                    except Exception as err:  # the shutdown of a broken cluster
                        log.debug("closing %r: %s", part, err)
        finally:
            self.client = self.cluster = None
            quiet.setLevel(level)


def _connect(address: str, timeout: float) -> Any:
    """A client on the scheduler at ``address``; a typed error when there is none within
    ``timeout`` [s]."""
    from dask.distributed import Client

    try:
        return Client(address, timeout=f"{timeout}s")
    except (OSError, TimeoutError, ValueError) as err:
        raise StudyError(
            f"no Dask scheduler reachable at {address!r} ({type(err).__name__}: {err}); "
            "start one (dask scheduler) or leave --scheduler out for a local cluster"
        ) from err


def _check_workers(workers: int | None, force: bool = False) -> int | None:
    if workers is None:
        return None
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidParameterError("workers", workers, "an integer >= 1")
    cores = os.cpu_count() or 1
    if workers > cores:
        if not force:
            raise InvalidParameterError(
                "workers",
                workers,
                f"at most the {cores} cores of this machine (more workers share the cores and "
                "each holds its own models: slower and more memory); force_workers=True "
                "(--force-workers) to insist",
            )
        log.warning("%d workers on %d cores: they share the cores", workers, cores)
    return workers


#: Schemes of a Dask scheduler address.
SCHEDULER_SCHEMES = ("tcp", "tls", "inproc", "ucx", "ws", "wss")


def _check_scheduler(address: str | None) -> str | None:
    if address is None:
        return None
    expected = "a Dask scheduler address such as tcp://127.0.0.1:8786"
    if not isinstance(address, str) or "://" not in address:
        raise InvalidParameterError("scheduler", address, expected)
    scheme, _, rest = address.partition("://")
    if scheme not in SCHEDULER_SCHEMES:
        raise InvalidParameterError(
            "scheduler", address, f"{expected} (protocol one of {SCHEDULER_SCHEMES})"
        )
    if scheme in ("tcp", "tls", "ws", "wss"):
        host, sep, port = rest.rpartition(":")
        if not sep or not host or not port.isdigit() or not 0 < int(port) < 65536:
            raise InvalidParameterError(
                "scheduler", address, f"{expected} (HOST:PORT with a port in 1..65535)"
            )
    return address


def run_sweep(
    spec: SweepSpec,
    out: str | Path,
    *,
    scheduler: str | None = None,
    workers: int | None = None,
    force_workers: bool = False,
    resume: bool = False,
    progress: bool = True,
    on_chunk: Callable[[int, int], None] | None = None,
    on_start: Callable[[int, int], None] | None = None,
    report: bool = True,
    worker_timeout: float = WORKER_TIMEOUT,
    connect_timeout: float = 10.0,
) -> SweepOutcome:
    """Run every chunk of ``spec`` not yet in ``out`` and gather ``out/runs.parquet``.

    Args:
        scheduler: address of a running Dask scheduler (``tcp://HOST:PORT``); None starts
            a LocalCluster on loopback for the duration of the sweep.
        workers: worker processes of that LocalCluster (default: one per core; at most the
            core count unless ``force_workers``).
        resume: finish the sweep already in ``out`` (same spec only).  Each chunk file is
            checked (readable, this spec's, its own runs); a bad one is computed again.
        progress: a progress bar over the runs.
        on_chunk: called as ``on_chunk(done, total)`` after each chunk is written.
        on_start: called as ``on_start(todo, total)`` once the chunks on disk are checked.
        report: write the figures and tables (:func:`biofish_pin.study.report.write_report`).
        worker_timeout: stop when the cluster has had no worker for this long [s] (all
            workers died); the finished chunks stay and ``resume`` continues.
        connect_timeout: how long to try to reach ``scheduler`` [s].

    Raises:
        InvalidParameterError: bad arguments, a law of the spec that cannot be built
            (:func:`~biofish_pin.study.runner.check_laws`, before the folder is touched), or
            a non-empty ``out`` without ``resume``.
        StudyError: another spec's folder, a folder in use by another sweep, no worker left,
            or a task that failed (its finished chunks stay).
    """
    from tqdm.auto import tqdm

    if not isinstance(spec, SweepSpec):
        raise InvalidParameterError("spec", type(spec).__name__, "a SweepSpec")
    scheduler, workers = _check_scheduler(scheduler), _check_workers(workers, force_workers)
    worker_timeout = check_positive("worker_timeout", worker_timeout)
    connect_timeout = check_positive("connect_timeout", connect_timeout)
    check_laws(spec.settings, spec.runs())  # every law builds: refused before anything runs
    lock = FolderLock(Path(out))  # taken by prepare() once the folder exists
    try:
        out = prepare(spec, out, resume, lock)
        chunks = spec.chunks()
        done = set(done_chunks(out, len(chunks), spec))
        todo = [i for i in range(len(chunks)) if i not in done]
        if on_start is not None:
            on_start(len(todo), len(chunks))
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
                with _Cluster(scheduler, workers, connect_timeout) as client:
                    _compute(
                        client, spec, out, chunks, todo, len(done), bar, on_chunk, worker_timeout
                    )
        finally:
            bar.close()
        wall = time.perf_counter() - t0
        table = gather(out, len(chunks))
        if report:
            from .report import write_report

            write_report(out, table)
    finally:
        lock.__exit__()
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


def _compute(
    client: Any,
    spec: SweepSpec,
    out: Path,
    chunks: list,
    todo: list[int],
    finished: int,
    bar: Any,
    on_chunk: Callable[[int, int], None] | None,
    worker_timeout: float,
) -> None:
    """Submit the chunks ``todo`` and write each as it lands; stop when no worker is left."""
    from dask.distributed import wait

    futures = {
        client.submit(run_chunk, spec.settings, chunks[i], key=f"biofish-{spec.digest[:10]}-{i}"): i
        for i in todo
    }
    pending = set(futures)
    alone_since: float | None = None
    try:
        while pending:
            try:
                landed, pending = wait(pending, timeout=1.0, return_when="FIRST_COMPLETED")
            except TimeoutError:
                landed = set()
            for fut in landed:
                i = futures[fut]
                try:
                    rows = fut.result()
                except Exception as err:
                    raise StudyError(
                        f"chunk {i} failed ({type(err).__name__}: {err}); the {finished} "
                        f"finished chunk(s) are kept in {out / CHUNK_DIR}: fix and --resume"
                    ) from err
                _write_atomic(frame(rows), chunk_path(out, i), spec.digest)
                finished += 1
                bar.update(len(chunks[i]))
                if on_chunk is not None:
                    on_chunk(finished, len(chunks))
            if landed:
                alone_since = None
                continue
            if client.scheduler_info().get("workers"):
                alone_since = None
            elif alone_since is None:
                alone_since = time.monotonic()
            elif time.monotonic() - alone_since > worker_timeout:
                raise StudyError(
                    f"no Dask worker left for {worker_timeout:g} s (they died or were "
                    f"stopped); the {finished} finished chunk(s) are kept in "
                    f"{out / CHUNK_DIR}: --resume continues"
                )
    finally:
        for f in pending:
            f.cancel()


def gather(out: str | Path, n_chunks: int | None = None) -> Any:
    """Every chunk file into ``out/runs.parquet`` (sorted by run); returns the table.

    Raises:
        StudyError: chunks are missing or unreadable (run the sweep with ``resume``), or the
            run ids are not ``0..N-1`` exactly once.
    """
    import pandas as pd

    out = Path(out)
    try:
        manifest = json.loads(read_regular_file(out / "manifest.json", MAX_MANIFEST_BYTES))
    except (OSError, ValueError) as err:
        raise StudyError(f"{out}: no readable sweep manifest ({err})") from err
    if n_chunks is None:
        n_chunks = int(manifest["chunks"])
    missing = [i for i in range(n_chunks) if not chunk_path(out, i).exists()]
    if missing:
        raise StudyError(f"{len(missing)} of {n_chunks} chunks missing in {out}: --resume")
    parts = []
    for i in range(n_chunks):
        try:
            parts.append(pd.read_parquet(chunk_path(out, i)))
        except Exception as err:  # a chunk damaged after it was checked
            raise StudyError(
                f"{chunk_path(out, i)} is unreadable ({type(err).__name__}): --resume "
                "computes it again"
            ) from err
    table = pd.concat(parts, ignore_index=True)
    table = table.sort_values("run", kind="stable").reset_index(drop=True)
    n_runs = int(manifest.get("runs", len(table)))
    if table["run"].tolist() != list(range(n_runs)):
        raise StudyError(
            f"the chunks of {out} do not hold runs 0..{n_runs - 1} exactly once "
            f"({len(table)} rows, {table['run'].nunique()} distinct ids): --resume recomputes "
            "the bad chunks"
        )
    _write_atomic(table, out / "runs.parquet", manifest.get("spec_sha256"))
    return table
