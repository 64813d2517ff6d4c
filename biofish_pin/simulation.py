r"""Closed-loop simulation: fixed-step plant integration under a sampled controller.

Each control step :math:`p` (period ``dt_control``) the controller sees the
state :math:`(q_p, v_p)` and returns :math:`\tau_p`, held constant
(zero-order hold) over ``substeps = dt_control / dt_plant`` plant steps of
:mod:`biofish_pin.integrators` (``"semi_implicit"`` or ``"rk4"``).

:class:`SimulationResult` stores every array with time first (row ``p`` is
control step ``p``).  A run whose state becomes non-finite or exceeds
``divergence_bound`` raises :class:`~biofish_pin.exceptions.SimulationDiverged`
with the partial result attached.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin
from tqdm import tqdm

from ._validation import as_vector, check_positive
from .control.base import Controller
from .control.lemma import lemma1_margin, lemma1_margins_from_inverses
from .control.tde import TDEController
from .exceptions import InvalidParameterError, SimulationDiverged
from .integrators import get_integrator
from .model import PAPER_ORDER, head_pose, is_euler_root
from .plant import Plant
from .reference import Reference, ReferenceSample


@dataclass
class SimulationResult:
    """A closed-loop run; every array has time on axis 0.

    Attributes:
        t: control-step times [s], ``(N,)``.
        q: configurations, ``(N, nq)``.
        v: velocities, ``(N, nv)``.
        a: mean plant acceleration over each control step, ``(v[p+1]-v[p])/dt`` [m/s², rad/s²],
            ``(N, nv)``; the last row is zero (no step follows it).
        tau: applied (saturated) torques, ``(N, nv)`` [N, N·m].
        q_ref, v_ref, a_ref: the reference, ``(N, nq)``, ``(N, nv)``, ``(N, nv)``.
        error: tangent-space error ``q ⊖ q_ref``, ``(N, nv)``.
        error_rate: ``v - v_ref``, ``(N, nv)``.
        lemma1: Lemma-1 margin ``‖M⁻¹M̄ − I‖₂`` per step (NaN when not logged), ``(N,)``.
        info: run settings (integrator, steps, controller name, ...).
    """

    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    a: np.ndarray
    tau: np.ndarray
    q_ref: np.ndarray
    v_ref: np.ndarray
    a_ref: np.ndarray
    error: np.ndarray
    error_rate: np.ndarray
    lemma1: np.ndarray
    info: dict = field(default_factory=dict)
    model: pin.Model | None = None

    def __len__(self) -> int:
        return len(self.t)

    def head_error(self) -> np.ndarray:
        """Head error in the paper's coordinates (x, y, z [m], φ, θ, ψ [rad]), ``(N, 6)``.

        Pose minus reference pose, with angles wrapped to (−π, π]; the same for both roots.
        """
        err = self.head_pose() - self.head_pose_ref()
        err[:, 3:] = (err[:, 3:] + np.pi) % (2 * np.pi) - np.pi
        return err

    def _poses(self, qs: np.ndarray) -> np.ndarray:
        if is_euler_root(self.model):
            return qs[:, PAPER_ORDER]
        return np.array([head_pose(self.model, q) for q in qs])

    def head_pose(self) -> np.ndarray:
        """Head pose in paper order, ``(N, 6)``."""
        return self._poses(self.q)

    def head_pose_ref(self) -> np.ndarray:
        """Reference head pose in paper order, ``(N, 6)``."""
        return self._poses(self.q_ref)

    def arrays(self) -> dict[str, np.ndarray]:
        """All arrays by name."""
        names = (
            "t",
            "q",
            "v",
            "a",
            "tau",
            "q_ref",
            "v_ref",
            "a_ref",
            "error",
            "error_rate",
            "lemma1",
        )
        return {n: getattr(self, n) for n in names}

    def to_npz(self, path: str | Path, **extra: np.ndarray) -> Path:
        """Save every array (plus ``extra``) to a compressed ``.npz``."""
        path = Path(path)
        np.savez_compressed(path, **self.arrays(), **extra)
        return path

    def to_dataframe(self):
        """A :class:`pandas.DataFrame` indexed by time, one column per array component."""
        import pandas as pd

        cols = {}
        for name, arr in self.arrays().items():
            if name == "t":
                continue
            if arr.ndim == 1:
                cols[name] = arr
            else:
                for j in range(arr.shape[1]):
                    cols[f"{name}_{j}"] = arr[:, j]
        return pd.DataFrame(cols, index=pd.Index(self.t, name="t"))


class _Lemma1Log:
    """Collects (M⁻¹, M̄) per step and evaluates the Lemma-1 margins in batches.

    One batched SVD over a block of steps costs a fraction of one NumPy call per step.
    """

    BLOCK = 1024

    def __init__(self, out: np.ndarray, nv: int) -> None:
        self.out = out
        self.minv = np.empty((self.BLOCK, nv, nv))
        self.mbar = np.empty((self.BLOCK, nv, nv))
        self.idx = np.empty(self.BLOCK, dtype=int)
        self.n = 0

    def add(self, p: int, minv: np.ndarray, mbar: np.ndarray) -> None:
        k = self.n
        self.minv[k], self.mbar[k], self.idx[k] = minv, mbar, p
        self.n = k + 1
        if self.n == self.BLOCK:
            self.flush()

    def flush(self) -> None:
        if self.n:
            k = self.n
            self.out[self.idx[:k]] = lemma1_margins_from_inverses(self.minv[:k], self.mbar[:k])
            self.n = 0


class Simulator:
    """Closed-loop simulator of a plant and a controller.

    Args:
        plant: the true plant (:class:`~biofish_pin.plant.Plant`).
        controller: any :class:`~biofish_pin.control.base.Controller`.
        reference: the reference trajectory.
        dt_control: control period [s].
        dt_plant: plant step [s]; must divide ``dt_control`` (default: equal).
        integrator: ``"semi_implicit"`` (default) or ``"rk4"``.
        saturation: symmetric torque limit ``(nv,)`` [N, N·m] (None: no limit).
        divergence_bound: stop when the Euclidean norm of ``q`` or of ``v`` exceeds this.
        log_lemma1: log the Lemma-1 margin each step (default: for TDE controllers).
    """

    def __init__(
        self,
        plant: Plant,
        controller: Controller,
        reference: Reference,
        *,
        dt_control: float,
        dt_plant: float | None = None,
        integrator: str = "semi_implicit",
        saturation=None,
        divergence_bound: float = 1e3,
        log_lemma1: bool | None = None,
    ) -> None:
        self.plant = plant
        self.controller = controller
        self.reference = reference
        self.dt_control = check_positive("dt_control", dt_control)
        dt_plant = self.dt_control if dt_plant is None else check_positive("dt_plant", dt_plant)
        ratio = self.dt_control / dt_plant
        if abs(ratio - round(ratio)) > 1e-9 * ratio or round(ratio) < 1:
            raise InvalidParameterError(
                "dt_plant",
                dt_plant,
                f"a divisor of dt_control={self.dt_control} (ratio {ratio:.6g})",
            )
        self.substeps = int(round(ratio))
        self.dt_plant = self.dt_control / self.substeps
        self.integrator = integrator
        self._step = get_integrator(integrator)
        nv = plant.nv
        self.saturation = (
            None if saturation is None else np.abs(as_vector("saturation", saturation, nv))
        )
        self.divergence_bound = check_positive("divergence_bound", divergence_bound)
        if controller.nv != nv or controller.nq != plant.nq:
            raise InvalidParameterError(
                "controller", f"nq={controller.nq}, nv={controller.nv}", f"nq={plant.nq}, nv={nv}"
            )
        self.log_lemma1 = (
            isinstance(controller, TDEController) if log_lemma1 is None else log_lemma1
        )

    def run(self, q0, v0, duration: float, *, t0: float = 0.0, progress: bool | None = None):
        """Simulate ``duration`` [s] from ``(q0, v0)``; return a :class:`SimulationResult`.

        Args:
            progress: show a tqdm bar (None: only on a terminal and for runs over 10 000 steps).

        Raises:
            SimulationDiverged: with ``.result`` holding the samples computed so far.
        """
        plant, ctrl, model = self.plant, self.controller, self.plant.model
        q = as_vector("q0", q0, model.nq).copy()
        v = as_vector("v0", v0, model.nv).copy()
        duration = check_positive("duration", duration)
        n = int(math.floor(duration / self.dt_control + 1e-9)) + 1
        nq, nv = model.nq, model.nv
        T = np.empty(n)
        Q, V, A, TAU = np.empty((n, nq)), np.empty((n, nv)), np.zeros((n, nv)), np.empty((n, nv))
        QR, VR, AR = np.empty((n, nq)), np.empty((n, nv)), np.empty((n, nv))
        E, DE, L1 = np.empty((n, nv)), np.empty((n, nv)), np.full(n, np.nan)
        ctrl.reset()
        cached_mass = (
            self.integrator == "semi_implicit" and self.substeps == 1 and plant.water is not None
        )
        step, f, dtp, sub = self._step, plant.forward_dynamics, self.dt_plant, self.substeps
        dtc, sat, bound, log1 = (
            self.dt_control,
            self.saturation,
            self.divergence_bound,
            self.log_lemma1,
        )
        bound2 = bound * bound
        if progress is None:
            progress = n > 10_000 and sys.stderr.isatty()
        bar = tqdm(total=n, disable=not progress, unit="step", mininterval=0.5, leave=False)
        info = {
            "integrator": self.integrator,
            "dt_control": dtc,
            "dt_plant": dtp,
            "controller": type(ctrl).__name__,
        }

        lemma_log = _Lemma1Log(L1, nv)

        def result(k: int) -> SimulationResult:
            """The first ``k`` samples; errors and step accelerations are filled in here, vectorised."""
            lemma_log.flush()
            if k > 1:
                A[: k - 1] = np.diff(V[:k], axis=0) / dtc
            if nq == nv:  # vector-space configuration: q ⊖ q_ref is a subtraction
                np.subtract(Q[:k], QR[:k], out=E[:k])
            else:
                for i in range(k):
                    E[i] = pin.difference(model, QR[i], Q[i])
            np.subtract(V[:k], VR[:k], out=DE[:k])
            return SimulationResult(
                T[:k],
                Q[:k],
                V[:k],
                A[:k],
                TAU[:k],
                QR[:k],
                VR[:k],
                AR[:k],
                E[:k],
                DE[:k],
                L1[:k],
                dict(info, steps=k),
                model,
            )

        T[:] = t0 + dtc * np.arange(n)
        QR[:], VR[:], AR[:] = self.reference.sample_many(T)
        try:
            for p in range(n):
                t = T[p]
                ref = ReferenceSample(QR[p], VR[p], AR[p])
                tau = ctrl.step(q, v, ref, t)
                if sat is not None:
                    tau = np.clip(tau, -sat, sat)
                Q[p], V[p], TAU[p] = q, v, tau
                if log1 and not cached_mass and ctrl.last_inertia is not None:
                    L1[p] = lemma1_margin(plant.mass_matrix(q), ctrl.last_inertia)
                if not math.isfinite(tau @ tau):  # one dot product: NaN/inf anywhere poisons it
                    raise SimulationDiverged(t, p, "non-finite tau", result(p + 1))
                if p == n - 1:
                    if log1 and cached_mass and ctrl.last_inertia is not None:
                        L1[p] = lemma1_margin(plant.mass_matrix(q), ctrl.last_inertia)
                    break
                ts = t
                for _ in range(sub):
                    q, v, _ = step(model, f, q, v, tau, ts, dtp)
                    ts += dtp
                if log1 and cached_mass and ctrl.last_inertia is not None:
                    # the single dynamics evaluation of this step was at (q_p, v_p):
                    # plant.data holds the Cholesky factor of the augmented M(q_p)
                    lemma_log.add(p, pin.cholesky.computeMinv(model, plant.data), ctrl.last_inertia)
                # ‖q‖ and ‖v‖ against the bound; NaN fails every comparison
                if not (v @ v <= bound2 and q @ q <= bound2):
                    finite = np.isfinite(q).all() and np.isfinite(v).all()
                    why = (
                        f"‖q‖ or ‖v‖ above divergence_bound={bound:g}"
                        if finite
                        else "non-finite state"
                    )
                    raise SimulationDiverged(t + dtc, p + 1, why, result(p + 1))
                if p % 1000 == 999:
                    bar.update(1000)
        finally:
            bar.close()
        return result(n)
