"""Sessions: closed loops on the compiled core advanced segment by segment, references given
per segment (a Gymnasium step: a CPG segment computed in Python, then its control steps in
C++), and many of them at once over threads (:func:`advance_batch`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..exceptions import BackendError, InvalidParameterError
from ..loop import LoopConfig
from ._ext import require
from .runs import run_dict
from .translate import actuator_spec, compiled_plant, controller_spec


class Session:
    """A closed loop of ``sim``'s plant, controller and actuator on the compiled core,
    advanced segment by segment with references given per segment.

    The controller's memory (the TDE ring buffer, the previous step), the actuator's state
    and ``(q, v)`` persist between segments, exactly as in one long run.  Advance many
    sessions at once, over threads, with :func:`advance_batch`.

    Args:
        sim: a :class:`~biofish_pin.simulation.Simulator` (or its ``config``).

    Raises:
        BackendError: a part without a compiled form, or measurement noise (its draws are
            indexed by the step of one run).
    """

    def __init__(self, sim: Any, q0: np.ndarray, v0: np.ndarray) -> None:
        core = require()
        config: LoopConfig = sim if isinstance(sim, LoopConfig) else sim.config
        ctrl = config.controller
        if getattr(ctrl, "noise_q", 0.0) or getattr(ctrl, "noise_v", 0.0):
            raise BackendError(
                ctrl, "measurement noise runs in sessions only on the Python backend"
            )
        self.config = config
        self.plant = compiled_plant(config.plant)
        self.nq, self.nv = self.plant.nq, self.plant.nv
        run = run_dict(config, 1, 0.0)
        run.update(log_every=1, lemma_every=0)
        spec = {
            "controller": controller_spec(ctrl, 1),
            "actuator": actuator_spec(config.actuator),
            "run": run,
            "q0": np.asarray(q0, dtype=float),
            "v0": np.asarray(v0, dtype=float),
            "water": None,
        }
        self._core = core.Session(self.plant, spec)

    @property
    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """``(q, v)`` after the last segment (the initial state before the first)."""
        q, v = self._core.state()
        return np.array(q), np.array(v)


def advance_batch(
    sessions: list[Session],
    q_ref: list[np.ndarray],
    v_ref: list[np.ndarray],
    a_ref: list[np.ndarray],
    t0: list[float],
    *,
    threads: int = 2,
) -> list[dict]:
    """Advance each session by ``len(q_ref[i])`` control steps (every one integrated).

    Returns, per session: ``q``, ``v`` (the state at the start of each step), ``tau`` (applied,
    mean over the plant sub-steps), ``tau_cmd``, and ``status`` (``"finished"`` or the reason of
    a divergence, after which the session should be reset).
    """
    core = require()
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise InvalidParameterError("threads", threads, "an integer >= 1")
    segments, outs = [], []
    for s, qr, vr, ar, t in zip(sessions, q_ref, v_ref, a_ref, t0, strict=True):
        n = len(qr)
        out = {
            "q": np.zeros((n, s.nq)),
            "v": np.zeros((n, s.nv)),
            "a": np.zeros((n, s.nv)),
            "tau": np.zeros((n, s.nv)),
            "tau_cmd": np.zeros((n, s.nv)),
            "lemma1": np.full(n, np.nan),
        }
        segments.append(
            {
                "q_ref": np.ascontiguousarray(qr, dtype=float),
                "v_ref": np.ascontiguousarray(vr, dtype=float),
                "a_ref": np.ascontiguousarray(ar, dtype=float),
                "t0": float(t),
                "out": out,
            }
        )
        outs.append(out)
    statuses = core.advance_batch([s._core for s in sessions], segments, threads)
    res = []
    for out, (rows, code, _step, _time, reason) in zip(outs, statuses, strict=True):
        res.append(
            {
                "q": out["q"][:rows],
                "v": out["v"][:rows],
                "tau": out["tau"][:rows],
                "tau_cmd": out["tau_cmd"][:rows],
                "status": "finished" if code == 0 else (reason or "diverged"),
            }
        )
    return res
