"""The result of closed-loop runs: one type for a single run and for a batch.

:class:`SimulationResult` is what every backend returns (the Python reference loop, the
compiled core, a batch, a compiled session's segments).  As python-control's
``TimeResponseData``, the same attribute names serve both shapes: a single run has time on
axis 0 (``q`` is ``(N, nq)``); a batch has a leading member axis (``q`` is ``(B, N, nq)``,
NaN after a member's last sample), ``result[i]`` is member ``i`` as a single run, and
``status`` gives each member's :class:`RunStatus` (finished, or diverged at a time and step,
with the reason).

It lives below the simulator and the backends so that each of them, the metrics and the
Lemma-1/Theorem-1 evaluation import it without importing one another.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from .exceptions import InvalidParameterError
from .model import PAPER_ORDER, base_pose, coordinate_names, is_euler_root

if TYPE_CHECKING:
    import pandas as pd

#: The logged arrays of a result, in their order in files and tables.
ARRAYS = (
    "t",
    "q",
    "v",
    "a",
    "tau",
    "tau_cmd",
    "q_ref",
    "v_ref",
    "a_ref",
    "error",
    "error_rate",
    "lemma1",
)
#: The arrays of ``nq`` columns (the others have ``nv``, or are per sample).
Q_ARRAYS = ("q", "q_ref")
#: The arrays of one value per sample.
SCALAR_ARRAYS = ("t", "lemma1")
#: The states of a run.
STATES = ("finished", "diverged")


@dataclass(frozen=True)
class RunStatus:
    """How a run ended.

    Attributes:
        state: ``"finished"`` or ``"diverged"``.
        time: when the divergence was detected [s] (NaN when finished).
        step: the control step of the divergence (-1 when finished).
        reason: what was detected (empty when finished).
    """

    state: str = "finished"
    time: float = math.nan
    step: int = -1
    reason: str = ""

    def __post_init__(self) -> None:
        if self.state not in STATES:
            raise InvalidParameterError("state", self.state, f"one of {STATES}")

    @property
    def diverged(self) -> bool:
        """True when the run diverged."""
        return self.state == "diverged"

    def __str__(self) -> str:
        if not self.diverged:
            return "finished"
        return f"diverged at t={self.time:.6g} s (control step {self.step}): {self.reason}"


FINISHED = RunStatus()


@dataclass
class SimulationResult:
    """Closed-loop runs: every array has time on axis 0, after the member axis of a batch.

    Attributes:
        t: control-step times [s], ``(N,)`` (a batch: those of its longest member).
        q: configurations, ``(N, nq)``.
        v: velocities, ``(N, nv)``.
        a: mean plant acceleration over each control step, ``(v[p+1]-v[p])/dt`` [m/s², rad/s²],
            ``(N, nv)``; the last row is zero (no step follows it).
        tau: torques actually applied by the actuator, mean over each control period,
            ``(N, nv)`` [N, N·m].
        tau_cmd: the controller's commands, ``(N, nv)`` [N, N·m].
        q_ref, v_ref, a_ref: the reference, ``(N, nq)``, ``(N, nv)``, ``(N, nv)``.
        error: tangent-space error ``q ⊖ q_ref``, ``(N, nv)``.
        error_rate: ``v - v_ref``, ``(N, nv)``.
        lemma1: Lemma-1 margin ``‖M⁻¹M̄ − I‖₂`` per step (NaN when not logged), ``(N,)``.
        info: run settings (integrator, steps, controller name, ...).
        model: the plant's Pinocchio model (base poses).
        status: a :class:`RunStatus`; for a batch, a tuple of one per member.
        lengths: for a batch, the samples of each member ``(B,)`` (None for a single run).
        q_measured, v_measured: what the controller read at each row, through a sensing
            stage (:mod:`biofish_pin.sensing.stage`); None when it read the exact state.
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    tau_cmd: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray
    a_ref: np.ndarray
    error: np.ndarray
    error_rate: np.ndarray
    lemma1: np.ndarray
    info: dict = field(default_factory=dict)
    model: pin.Model | None = None
    status: Any = FINISHED
    lengths: np.ndarray | None = None
    q_measured: np.ndarray | None = None
    v_measured: np.ndarray | None = None

    def as_measured(self) -> SimulationResult:
        """The run as the controller saw it: ``q``, ``v`` and the errors from
        ``q_measured``, ``v_measured`` (the true run itself when it read the exact state)."""
        if self.q_measured is None or self.v_measured is None:
            return self
        q, v = self.q_measured, self.v_measured
        if self.model is not None and self.model.nq != self.model.nv:
            err = np.array(
                [pin.difference(self.model, r, x) for r, x in zip(self.q_ref, q, strict=True)]
            )
        else:
            err = q - self.q_ref
        return replace(self, q=q, v=v, error=err, error_rate=v - self.v_ref)

    # ---------------------------------------------------------------- the batch axis
    @property
    def is_batch(self) -> bool:
        """True for a batch (a leading member axis)."""
        return self.lengths is not None

    @property
    def ntraces(self) -> int:
        """Members of a batch (python-control's name; 0 for a single run)."""
        return 0 if self.lengths is None else len(self.lengths)

    @property
    def diverged(self) -> bool | np.ndarray:
        """Whether the run diverged; for a batch, ``(B,)`` booleans."""
        if self.lengths is None:
            return bool(self.status.diverged)
        return np.array([s.diverged for s in self.status])

    def __len__(self) -> int:
        return len(self.t)

    def __getitem__(self, i: int) -> SimulationResult:
        """Member ``i`` of a batch as a single run (its own samples only)."""
        if self.lengths is None:
            raise InvalidParameterError("index", i, "a batch result (this is a single run)")
        if isinstance(i, bool) or not isinstance(i, (int, np.integer)):
            raise InvalidParameterError("index", i, "an integer member index")
        if not -len(self.lengths) <= i < len(self.lengths):
            raise InvalidParameterError("index", i, f"a member in 0..{len(self.lengths) - 1}")
        k = int(self.lengths[i])
        arrays = {n: getattr(self, n)[i, :k] for n in ARRAYS if n != "t"}
        return SimulationResult(
            t=self.t[:k], **arrays, info=dict(self.info), model=self.model, status=self.status[i]
        )

    def members(self) -> list[SimulationResult]:
        """Every member of a batch as a single run (a single run: itself)."""
        if self.lengths is None:
            return [self]
        return [self[i] for i in range(len(self.lengths))]

    @classmethod
    def stack(cls, results: Sequence[SimulationResult]) -> SimulationResult:
        """A batch from single runs of one model and control period (NaN-padded)."""
        if not results or any(r.is_batch for r in results):
            raise InvalidParameterError("results", results, "a non-empty list of single runs")
        lengths = np.array([len(r.t) for r in results])
        longest = results[int(np.argmax(lengths))]
        for i, r in enumerate(results):  # one time axis: every run samples the longest's times
            if r.t.shape != (lengths[i],) or not np.array_equal(r.t, longest.t[: lengths[i]]):
                raise InvalidParameterError(
                    f"results[{i}].t",
                    f"{len(r.t)} samples from {r.t[0] if len(r.t) else None} s",
                    "the times of the other runs (one start and one logging period)",
                )
        arrays = {}
        for name in ARRAYS[1:]:
            first = getattr(results[0], name)
            out = np.full((len(results), len(longest.t), *first.shape[1:]), np.nan)
            for i, r in enumerate(results):
                out[i, : lengths[i]] = getattr(r, name)
            arrays[name] = out
        return cls(
            t=longest.t.copy(),
            **arrays,
            info=dict(results[0].info, members=len(results)),
            model=results[0].model,
            status=tuple(r.status for r in results),
            lengths=lengths,
        )

    def with_status(self, status: RunStatus) -> SimulationResult:
        """The same samples with another status (a diverged run's partial result)."""
        return replace(self, status=status)

    # ---------------------------------------------------------------- poses
    def base_error(self) -> np.ndarray:
        """Base error in the paper's coordinates (x, y, z [m], φ, θ, ψ [rad]), ``(..., N, 6)``.

        Pose minus reference pose, with angles wrapped to (−π, π]; the same for both roots.
        """
        err = self.base_pose() - self.base_pose_ref()
        err[..., 3:] = (err[..., 3:] + np.pi) % (2 * np.pi) - np.pi
        return err

    def _poses(self, qs: np.ndarray) -> np.ndarray:
        if is_euler_root(self.model):
            return qs[..., PAPER_ORDER]
        flat = qs.reshape(-1, qs.shape[-1])
        poses = np.full((len(flat), 6), np.nan)
        for k, q in enumerate(flat):
            if np.isfinite(q).all():
                poses[k] = base_pose(self.model, q)
        return poses.reshape(*qs.shape[:-1], 6)

    def base_pose(self) -> np.ndarray:
        """Base pose in paper order, ``(..., N, 6)``."""
        return self._poses(self.q)

    def base_pose_ref(self) -> np.ndarray:
        """Reference base pose in paper order, ``(..., N, 6)``."""
        return self._poses(self.q_ref)

    # ---------------------------------------------------------------- export
    def arrays(self) -> dict[str, np.ndarray]:
        """All arrays by name."""
        return {n: getattr(self, n) for n in ARRAYS}

    def status_arrays(self) -> dict[str, np.ndarray]:
        """The status as arrays (``state``, ``divergence_time``, ``divergence_step``,
        ``divergence_reason``), one entry per member (one for a single run)."""
        st = list(self.status) if self.is_batch else [self.status]
        return {
            "state": np.array([s.state for s in st]),
            "divergence_time": np.array([s.time for s in st], dtype=float),
            "divergence_step": np.array([s.step for s in st], dtype=int),
            "divergence_reason": np.array([s.reason for s in st]),
        }

    def coordinates(self) -> dict[str, tuple[str, ...]]:
        """The column names of each array (model order; :func:`~biofish_pin.model.coordinate_names`):
        ``q``-sized arrays by the configuration names, the others by the velocity names."""
        names = coordinate_names(self.model)
        return {n: names.q if n in Q_ARRAYS else names.v for n in ARRAYS if n not in SCALAR_ARRAYS}

    def to_npz(self, path: str | Path, **extra: np.ndarray) -> Path:
        """Save every array, the status (and a batch's ``lengths``), plus ``extra``, to a
        compressed ``.npz``; ``q_names`` and ``v_names`` name the columns of the ``q``-sized
        and the other arrays (model order; ``columns`` maps each array to its names as
        JSON). Returns the file written (``.npz`` is appended when ``path`` lacks it)."""
        path = Path(path)
        names = coordinate_names(self.model)
        data = {
            **self.arrays(),
            **self.status_arrays(),
            "q_names": np.array(names.q),
            "v_names": np.array(names.v),
            "columns": np.array(json.dumps({k: list(v) for k, v in self.coordinates().items()})),
            **extra,
        }
        if self.lengths is not None:
            data["lengths"] = self.lengths
        if path.suffix != ".npz":  # NumPy appends it: return the file that is written
            path = path.with_name(path.name + ".npz")
        np.savez_compressed(path, **data)  # type: ignore[arg-type]
        return path

    def to_dataframe(self) -> pd.DataFrame:
        """A :class:`pandas.DataFrame` indexed by time (a batch: by member and time), one
        column per array component named ``ARRAY_COORDINATE`` in model order (``q_yaw``,
        ``error_tail_1``; :meth:`coordinates`); a batch keeps each member's own samples only."""
        import pandas as pd

        if self.is_batch:
            frames = [m.to_dataframe() for m in self.members()]
            return pd.concat(frames, keys=range(len(frames)), names=["member", "t"])
        cols = {}
        names = self.coordinates()
        for name, arr in self.arrays().items():
            if name == "t":
                continue
            if arr.ndim == 1:
                cols[name] = arr
            else:
                for j, coord in enumerate(names[name]):
                    cols[f"{name}_{coord}"] = arr[:, j]
        return pd.DataFrame(cols, index=pd.Index(self.t, name="t"))
