"""Sessions: closed loops on the compiled core advanced segment by segment, references given
per segment (a Gymnasium step: a CPG segment computed in Python, then its control steps in
C++), and many of them at once over threads (:func:`advance_batch`)."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from ...._validation import as_vector, check_finite
from ....exceptions import BackendError, DimensionError, InvalidParameterError
from ....resources import MAX_CONTROL_STEPS, MAX_LOG_BYTES, human_bytes
from ....result import FINISHED, RunStatus, SimulationResult
from ....sensing.stage import SensedController
from ...config import LoopConfig
from ._ext import require
from .runs import run_dict
from .translate import actuator_spec, compiled_plant, controller_spec, core_log, core_member


class Session:
    """A closed loop of ``sim``'s plant, controller and actuator on the compiled core,
    advanced segment by segment with references given per segment.

    The controller's memory (the TDE ring buffer, the previous step), the actuator's state
    and ``(q, v)`` persist between segments, exactly as in one long run.  Advance many
    sessions at once, over threads, with :func:`advance_batch`.

    Args:
        sim: a :class:`~biofish_pin.sim.simulator.Simulator` (or its ``config``).
        q0, v0: the initial state ``(nq,)`` [m, rad], ``(nv,)`` [m/s, rad/s] (finite).

    Raises:
        BackendError: a part without a compiled form, a controller without a compiled
            translator, measurement noise or a sensing stage (their draws are indexed by the
            step of one run).
        DimensionError, InvalidParameterError: a bad initial state or simulator.
    """

    def __init__(self, sim: Any, q0: ArrayLike, v0: ArrayLike) -> None:
        core = require()
        config = getattr(sim, "config", sim)
        if not isinstance(config, LoopConfig):
            raise InvalidParameterError("sim", type(sim).__name__, "a Simulator or a LoopConfig")
        model = config.plant.model
        q0, v0 = as_vector("q0", q0, model.nq), as_vector("v0", v0, model.nv)  # finite, shaped
        ctrl = config.controller
        if getattr(ctrl, "noise_q", 0.0) or getattr(ctrl, "noise_v", 0.0):
            raise BackendError(
                ctrl, "measurement noise runs in sessions only on the Python backend"
            )
        if isinstance(ctrl, SensedController):  # its sensors' draws are a run's, of known length
            raise BackendError(ctrl, "a sensing stage runs in sessions only on the Python backend")
        self.config = config
        self.plant = compiled_plant(config.plant)
        self.nq, self.nv = self.plant.nq, self.plant.nv
        run = run_dict(config, 1, 0.0)
        run.update(log_every=1, lemma_every=0)
        spec = core_member(controller_spec(ctrl, 1), actuator_spec(config.actuator), run, q0, v0)
        self._core: Any = core.Session(self.plant, spec)
        self._info = config.info("compiled")  # the run settings each segment's result carries

    def _live(self) -> Any:
        if self._core is None:
            raise InvalidParameterError("session", "closed", "a session that is not closed")
        return self._core

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q, v)`` after the last segment (the initial state before the first)."""
        q, v = self._live().state()
        return np.array(q), np.array(v)

    @property
    def closed(self) -> bool:
        """True once :meth:`close` has been called."""
        return self._core is None

    def close(self) -> None:
        """Free the loop's state; any later use raises :class:`InvalidParameterError`."""
        self._core = None


def advance_batch(
    sessions: list[Session],
    q_ref: list[np.ndarray],
    v_ref: list[np.ndarray],
    a_ref: list[np.ndarray],
    t0: list[float],
    *,
    threads: int = 2,
    max_bytes: float = MAX_LOG_BYTES,
) -> SimulationResult:
    """Advance each session by ``len(q_ref[i])`` control steps (every one integrated).

    Segments longer than :data:`~biofish_pin.resources.MAX_CONTROL_STEPS` steps, or whose
    logs and reference copies would exceed ``max_bytes`` [bytes] together, are refused
    before anything is allocated (a reference may be a broadcast view of any length).

    Returns:
        a batch :class:`~biofish_pin.result.SimulationResult`: member ``i`` holds session
        ``i``'s segment (``q``, ``v`` at the start of each step, ``tau`` applied, mean over
        the plant sub-steps, ``tau_cmd``, the given reference and the error), and
        ``status[i]`` says whether it diverged (the session should then be reset).
    """
    require()
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise InvalidParameterError("threads", threads, "an integer >= 1")
    lists: dict[str, Any] = {
        "sessions": sessions,
        "q_ref": q_ref,
        "v_ref": v_ref,
        "a_ref": a_ref,
        "t0": t0,
    }
    for name, value in lists.items():
        if not isinstance(value, (list, tuple)):
            raise InvalidParameterError(name, type(value).__name__, "a list, one per session")
    counts = {name: len(value) for name, value in lists.items()}
    if len(set(counts.values())) != 1 or not sessions:
        raise InvalidParameterError("segments", counts, "one (q_ref, v_ref, a_ref, t0) per session")
    for i, s in enumerate(sessions):
        if not isinstance(s, Session):
            raise InvalidParameterError(f"sessions[{i}]", type(s).__name__, "a compiled Session")
        s._live()
        if any(s is o for o in sessions[:i]):
            raise InvalidParameterError(f"sessions[{i}]", "a session twice", "distinct sessions")
    need = 0.0
    for i, (s, qr) in enumerate(zip(sessions, q_ref, strict=True)):
        n = int(np.shape(qr)[0]) if np.ndim(qr) >= 1 else 0
        if n > MAX_CONTROL_STEPS:
            raise InvalidParameterError(
                f"q_ref[{i}]", f"{n} steps", f"a segment of at most {MAX_CONTROL_STEPS} steps"
            )
        # the log (q, v, a, tau, tau_cmd, error, lemma1) and a contiguous copy of each reference
        need += 8.0 * n * (2 * s.nq + 7 * s.nv + 1)
    if need > max_bytes:
        raise InvalidParameterError(
            "segments",
            f"{human_bytes(need)} of logs and references",
            f"at most max_bytes = {human_bytes(max_bytes)}: advance shorter segments",
        )
    checked = []
    for i, (s, qr, vr, ar, t) in enumerate(zip(sessions, q_ref, v_ref, a_ref, t0, strict=True)):
        qr, vr, ar = (np.ascontiguousarray(x, dtype=float) for x in (qr, vr, ar))
        n = qr.shape[0] if qr.ndim == 2 else 0
        for name, x, width in (("q_ref", qr, s.nq), ("v_ref", vr, s.nv), ("a_ref", ar, s.nv)):
            if x.ndim != 2 or x.shape != (n, width) or n < 1:
                raise DimensionError(f"{name}[{i}]", x.shape, (max(n, 1), width))
            if not np.isfinite(x).all():
                raise InvalidParameterError(f"{name}[{i}]", "non-finite", "finite references")
        checked.append((qr, vr, ar, check_finite(f"t0[{i}]", t)))
    logs = [SegmentLog(s, len(qr)) for s, (qr, _, _, _) in zip(sessions, checked, strict=True)]
    statuses = advance_into(
        sessions,
        [c[0] for c in checked],
        [c[1] for c in checked],
        [c[2] for c in checked],
        [c[3] for c in checked],
        logs,
        threads=threads,
    )
    res = []
    for s, (qr, vr, ar, t), log, (k, status) in zip(sessions, checked, logs, statuses, strict=True):
        res.append(
            SimulationResult(
                t=t + s.config.dt_control * np.arange(k),
                q=log.q[:k],
                v=log.v[:k],
                a=log.a[:k],
                tau=log.tau[:k],
                tau_cmd=log.tau_cmd[:k],
                q_ref=qr[:k],
                v_ref=vr[:k],
                a_ref=ar[:k],
                error=log.error[:k],  # type: ignore[index]
                error_rate=log.v[:k] - vr[:k],
                lemma1=log.lemma1[:k],
                info=dict(s._info),
                model=s.config.plant.model,
                status=status,
            )
        )
    return SimulationResult.stack(res)


class SegmentLog:
    r"""The arrays one session's segments of ``n`` control steps are logged into, bound to
    the core once and reused: each segment overwrites the last (copy what must outlive it).

    Attributes:
        q: ``(n, nq)`` configuration at the start of each step [m, rad].
        v: ``(n, nv)`` velocity at the start of each step [m/s, rad/s].
        a: ``(n, nv)`` mean acceleration over each step [m/s², rad/s²].
        tau: ``(n, nv)`` applied generalized force, mean over the plant sub-steps [N, N·m].
        tau_cmd: ``(n, nv)`` commanded generalized force [N, N·m].
        lemma1: ``(n,)`` Lemma-1 margin (NaN: not logged in a segment).
        error: ``(n, nv)`` tracking error :math:`q \ominus q_r` [m, rad], or None when built
            with ``error=False`` (the core then skips it: one configuration difference less
            per step).
    """

    def __init__(self, session: Session, n: int, *, error: bool = True) -> None:
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise InvalidParameterError("n", n, "an integer >= 1 (control steps per segment)")
        nq, nv = session.nq, session.nv
        self.n = int(n)
        self.q = np.zeros((n, nq))
        self.v = np.zeros((n, nv))
        self.a = np.zeros((n, nv))
        self.tau = np.zeros((n, nv))
        self.tau_cmd = np.zeros((n, nv))
        self.lemma1 = np.full(n, np.nan)
        self.error = np.zeros((n, nv)) if error else None
        arrays = {k: getattr(self, k) for k in ("q", "v", "a", "tau", "tau_cmd", "lemma1")}
        self.core = core_log({**arrays, "error": self.error})  # type: ignore[dict-item]


def advance_into(
    sessions: list[Session],
    q_ref: list[np.ndarray],
    v_ref: list[np.ndarray],
    a_ref: list[np.ndarray],
    t0: list[float],
    logs: list[SegmentLog],
    *,
    threads: int = 2,
) -> list[tuple[int, RunStatus]]:
    """:func:`advance_batch` into preallocated logs, with no result built: the loop of a
    vector environment's step.  The references must be C-contiguous float arrays of
    ``(n, nq)``, ``(n, nv)``, ``(n, nv)`` with ``n`` the log's length (the core checks the
    shapes); :func:`advance_batch` checks everything and is the API for other callers.

    Returns:
        per session, the rows written and its :class:`~biofish_pin.result.RunStatus`.
    """
    out: list[tuple[int, RunStatus]] = [(0, FINISHED)] * len(sessions)
    for i, rows, status in advance_each(sessions, q_ref, v_ref, a_ref, t0, logs, threads=threads):
        out[i] = (rows, status)
    return out


def advance_each(
    sessions: list[Session],
    q_ref: list[np.ndarray],
    v_ref: list[np.ndarray],
    a_ref: list[np.ndarray],
    t0: list[float],
    logs: list[SegmentLog],
    *,
    threads: int = 2,
) -> Iterator[tuple[int, int, RunStatus]]:
    """:func:`advance_into` member by member, in the order the members finish: yields
    ``(index, rows, status)`` as soon as session ``index`` has run its segment, while the
    worker threads run the others, so what the caller does with one member (a vector
    environment's observation and reward) overlaps the others' control steps.  The calling
    thread is one of the ``threads`` workers: when no member is waiting to be handed out, it
    runs the next one itself (the GIL released), so ``threads - 1`` threads are started and
    none with ``threads=1``.  Session
    ``index`` and its log may be read from the moment it is yielded; the others not before
    their turn.  Leaving the loop early (``break``, an exception, an error in one member's
    Python force model, raised at its turn) still runs every member's segment and waits for
    them: each session has then advanced by exactly its segment."""
    core = require()
    threads = _threads(sessions, threads)
    run = core.Advance(
        [s._live() for s in sessions], _segments(core, q_ref, v_ref, a_ref, t0, logs), threads
    )
    try:
        for i, (rows, code, step, time, reason) in run:
            yield int(i), int(rows), _status(code, step, time, reason)
    finally:
        run.join()


def _threads(sessions: list[Session], threads: int) -> int:
    # force models in Python take the GIL at every plant evaluation: one thread
    return 1 if any(s.plant.external for s in sessions) else threads


def _segments(
    core: Any,
    q_ref: list[np.ndarray],
    v_ref: list[np.ndarray],
    a_ref: list[np.ndarray],
    t0: list[float],
    logs: list[SegmentLog],
) -> list[Any]:
    return [
        core.Segment(qr, vr, ar, float(t), log.core)
        for qr, vr, ar, t, log in zip(q_ref, v_ref, a_ref, t0, logs, strict=True)
    ]


def _status(code: int, step: int, time: float, reason: str) -> RunStatus:
    return FINISHED if code == 0 else RunStatus("diverged", time, step, reason or "diverged")
