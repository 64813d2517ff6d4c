r"""Closed-loop simulation: fixed-step plant integration under a sampled controller.

Each control step :math:`p` (period ``dt_control``) the controller sees the
state :math:`(q_p, v_p)` and returns :math:`\tau_p`, held constant
(zero-order hold) over ``substeps = dt_control / dt_plant`` plant steps of
:mod:`biofish_pin.integrators` (``"semi_implicit"`` or ``"rk4"``).

:class:`SimulationResult` stores every array with time first (row ``p`` is
control step ``p``).  A run whose state becomes non-finite or exceeds
``divergence_bound`` raises :class:`~biofish_pin.exceptions.SimulationDiverged`
with the partial result attached.

The torque that reaches the plant is owned by an
:class:`~biofish_pin.actuator.Actuator` (saturation, rate limit, bandwidth); the
controller is told the torque actually applied (mean over the control period).
Long runs can log every ``log_every``-th control step; the log's size is
estimated before the run and a run whose log would not fit is refused.

``backend="auto"`` (the default) hands the checked run to the compiled core
(:mod:`biofish_pin.compiled`) when every part of it has a compiled form; the loop
below is the readable reference it is tested against (``backend="python"``).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin
from numpy.typing import ArrayLike
from tqdm import tqdm

from ._validation import as_vector, check_finite, check_positive
from .actuator import Actuator
from .control.base import Controller
from .control.lemma import lemma1_margin, lemma1_margins_from_inverses
from .control.tde import TDEController
from .exceptions import InvalidParameterError, SimulationDiverged
from .integrators import get_integrator
from .model import PAPER_ORDER, head_pose, is_euler_root
from .plant import Plant
from .reference import Reference, ReferenceSample, StatefulReference

if TYPE_CHECKING:
    import pandas as pd
from .resources import MAX_LOG_BYTES, human_bytes


@dataclass
class SimulationResult:
    """A closed-loop run; every array has time on axis 0.

    Attributes:
        t: control-step times [s], ``(N,)``.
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
            "tau_cmd",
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
        np.savez_compressed(path, **{**self.arrays(), **extra})  # type: ignore[arg-type]
        return path

    def to_dataframe(self) -> pd.DataFrame:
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
        actuator: the :class:`~biofish_pin.actuator.Actuator` between command and plant
            (default: ideal, every command passes unchanged).
        saturation: shortcut for ``Actuator(nv, limits=saturation)`` [N, N·m] (not with
            ``actuator``).
        divergence_bound: stop when the Euclidean norm of ``q`` or of ``v`` exceeds this.
        log_lemma1: log the Lemma-1 margin (default: for TDE controllers).
        lemma1_every: log it at every ``lemma1_every``-th control step (default 1: every
            step; other steps hold NaN). Each margin costs an 8×8 inverse and eigen-solve.
        log_every: keep every ``log_every``-th control step in the result (default 1).
        max_log_bytes: refuse runs whose log would exceed this size [bytes].
        backend: ``"auto"`` (default: the compiled core when every part of the run has a
            compiled form, else Python), ``"compiled"`` (a typed error naming the part
            that has none) or ``"python"`` (the readable reference).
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
        actuator: Actuator | None = None,
        saturation: ArrayLike | None = None,
        divergence_bound: float = 1e3,
        log_lemma1: bool | None = None,
        log_every: int = 1,
        max_log_bytes: float = MAX_LOG_BYTES,
        backend: str = "auto",
        lemma1_every: int = 1,
    ) -> None:
        if not isinstance(plant, Plant):
            raise InvalidParameterError("plant", type(plant).__name__, "a biofish_pin.Plant")
        if not isinstance(controller, Controller):
            raise InvalidParameterError(
                "controller", type(controller).__name__, "a biofish_pin.control.Controller"
            )
        if not isinstance(reference, Reference):
            raise InvalidParameterError(
                "reference", type(reference).__name__, "a biofish_pin.Reference"
            )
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
        if actuator is not None and saturation is not None:
            raise InvalidParameterError(
                "saturation", saturation, "None when an actuator is given (it owns the limits)"
            )
        if actuator is None:
            limits = None if saturation is None else np.abs(as_vector("saturation", saturation, nv))
            actuator = Actuator(nv, limits=limits)
        if not isinstance(actuator, Actuator) or actuator.nv != nv:
            raise InvalidParameterError("actuator", actuator, f"an Actuator with nv={nv}")
        self.actuator = actuator
        self.divergence_bound = check_positive("divergence_bound", divergence_bound)
        if controller.nv != nv or controller.nq != plant.nq:
            raise InvalidParameterError(
                "controller", f"nq={controller.nq}, nv={controller.nv}", f"nq={plant.nq}, nv={nv}"
            )
        ctrl_dt = getattr(controller, "dt", None)
        if ctrl_dt is not None and abs(ctrl_dt - self.dt_control) > 1e-9 * self.dt_control:
            raise InvalidParameterError(
                "controller.dt",
                ctrl_dt,
                f"the simulator's control period dt_control={self.dt_control:g} s "
                "(the controller's delay and difference quotients are built on it)",
            )
        if isinstance(log_every, bool) or not isinstance(log_every, (int, np.integer)):
            raise InvalidParameterError("log_every", log_every, "an integer >= 1")
        if log_every < 1:
            raise InvalidParameterError("log_every", log_every, "an integer >= 1")
        self.log_every = int(log_every)
        if (
            isinstance(lemma1_every, bool)
            or not isinstance(lemma1_every, (int, np.integer))
            or lemma1_every < 1
        ):
            raise InvalidParameterError("lemma1_every", lemma1_every, "an integer >= 1")
        self.lemma1_every = int(lemma1_every)
        self.max_log_bytes = check_positive("max_log_bytes", max_log_bytes)
        self.log_lemma1 = (
            isinstance(controller, TDEController) if log_lemma1 is None else bool(log_lemma1)
        )
        from . import compiled

        self.backend = compiled.check_backend(backend)
        if self.backend == "compiled":
            compiled.check_supported(self)

    def uses_compiled(self) -> bool:
        """True when :meth:`run` will run on the compiled core."""
        from . import compiled

        if self.backend == "python":
            return False
        return compiled.unsupported(self) is None

    @property
    def saturation(self) -> np.ndarray | None:
        """The actuator's torque limits ``(nv,)`` [N, N·m], or None when unlimited."""
        return self.actuator.limits if self.actuator.saturates else None

    def log_bytes(self, duration: float) -> int:
        """Size of the result of a ``duration`` [s] run [bytes] (the arrays it allocates)."""
        n = int(math.floor(duration / self.dt_control + 1e-9)) + 1
        rows = (n - 1) // self.log_every + 1
        nq, nv = self.plant.nq, self.plant.nv
        return 8 * rows * (2 * nq + 8 * nv + 2)

    def check_log(self, duration: float) -> int:
        """The log size of a ``duration`` [s] run [bytes]; refuses one that would not fit.

        Raises:
            InvalidParameterError: the log exceeds ``max_log_bytes``; the message names the
                size and the ``log_every`` (``--log-every``) that would fit.
        """
        size = self.log_bytes(duration)
        if size > self.max_log_bytes:
            need = int(math.ceil(size * self.log_every / self.max_log_bytes))
            raise InvalidParameterError(
                "duration",
                duration,
                f"a run whose log fits in {human_bytes(self.max_log_bytes)}; this one needs "
                f"{human_bytes(size)} at log_every={self.log_every} "
                f"(use log_every / --log-every {need} or more, or raise max_log_bytes)",
            )
        return size

    def run(
        self,
        q0: ArrayLike,
        v0: ArrayLike,
        duration: float,
        *,
        t0: float = 0.0,
        progress: bool | None = None,
    ) -> SimulationResult:
        """Simulate ``duration`` [s] from ``(q0, v0)``; return a :class:`SimulationResult`.

        Args:
            t0: start time [s] (finite).
            progress: show a tqdm bar (None: only on a terminal and for runs over 10 000 steps).

        Raises:
            InvalidParameterError: a bad state, a run shorter than one control period,
                or a log larger than ``max_log_bytes`` (use ``log_every``).
            SimulationDiverged: with ``.result`` holding the samples computed so far.
        """
        plant, ctrl, model = self.plant, self.controller, self.plant.model
        q = as_vector("q0", q0, model.nq).copy()
        v = as_vector("v0", v0, model.nv).copy()
        duration = check_positive("duration", duration)
        t0 = check_finite("t0", t0)
        if duration < self.dt_control * (1.0 - 1e-9):
            raise InvalidParameterError(
                "duration", duration, f"at least one control period ({self.dt_control:g} s)"
            )
        self.check_log(duration)
        if self.uses_compiled():
            from . import compiled

            return compiled.run(self, q, v, duration, t0)
        n = int(math.floor(duration / self.dt_control + 1e-9)) + 1
        every = self.log_every
        rows = (n - 1) // every + 1
        nq, nv = model.nq, model.nv
        T = t0 + self.dt_control * every * np.arange(rows)
        Q, V, A = np.empty((rows, nq)), np.empty((rows, nv)), np.zeros((rows, nv))
        TAU, TAUC = np.empty((rows, nv)), np.empty((rows, nv))
        QR, VR, AR = np.empty((rows, nq)), np.empty((rows, nv)), np.empty((rows, nv))
        E, DE, L1 = np.empty((rows, nv)), np.empty((rows, nv)), np.full(rows, np.nan)
        ctrl.reset()
        act = self.actuator
        act.reset()
        cached_mass = self.integrator == "semi_implicit" and plant.water is not None
        step, f, dtp, sub = self._step, plant.dynamics, self.dt_plant, self.substeps
        dtc, bound, log1 = self.dt_control, self.divergence_bound, self.log_lemma1
        l1_every = self.lemma1_every
        ideal, dynamic = act.ideal, act.dynamic
        bound2 = bound * bound
        if progress is None:
            progress = n > 10_000 and sys.stderr.isatty()
        bar = tqdm(total=n, disable=not progress, unit="step", mininterval=0.5, leave=False)
        info = {
            "integrator": self.integrator,
            "dt_control": dtc,
            "dt_plant": dtp,
            "plant_substeps": sub,
            "log_every": every,
            "actuator": act.describe(),
            "controller": type(ctrl).__name__,
            "backend": "python",
        }
        lemma_log = _Lemma1Log(L1, nv)

        def result(k: int) -> SimulationResult:
            """The first ``k`` rows; errors are filled in here, vectorised."""
            lemma_log.flush()
            if every == 1 and k > 1:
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
                TAUC[:k],
                QR[:k],
                VR[:k],
                AR[:k],
                E[:k],
                DE[:k],
                L1[:k],
                dict(info, steps=k),
                model,
            )

        def diverged(t: float, p: int, why: str, rows_done: int) -> SimulationDiverged:
            return SimulationDiverged(t, p, why, result(rows_done))

        # a state-dependent reference is updated step by step; any other is precomputed
        live = self.reference if isinstance(self.reference, StatefulReference) else None
        if live is not None:
            live.reset()
        else:
            QR[:], VR[:], AR[:] = self.reference.sample_many(T)
        tau_sum = np.empty(nv)
        row = 0
        try:
            for p in range(n):
                t = t0 + p * dtc
                logged = p % every == 0
                if live is not None:
                    ref = live.update(t, q, v)
                    if logged:
                        QR[row], VR[row], AR[row] = ref.q, ref.v, ref.a
                elif logged:
                    ref = ReferenceSample(QR[row], VR[row], AR[row])
                else:
                    ref = self.reference.sample(t)
                tau_cmd = ctrl.step(q, v, ref, t)
                if tau_cmd.shape != (nv,) or not math.isfinite(tau_cmd @ tau_cmd):
                    why = (
                        f"controller returned shape {tau_cmd.shape}, expected ({nv},)"
                        if tau_cmd.shape != (nv,)
                        else "non-finite tau"
                    )
                    raise diverged(t, p, why, row)
                if logged:
                    Q[row], V[row], TAUC[row] = q, v, tau_cmd
                l1 = log1 and p % l1_every == 0
                if p == n - 1:
                    tau = act.step(tau_cmd, dtp) if not ideal else tau_cmd
                    if logged:
                        TAU[row] = tau
                        if l1 and ctrl.last_inertia is not None:
                            L1[row] = lemma1_margin(plant.mass_matrix(q), ctrl.last_inertia)
                        row += 1
                    break
                if logged and l1 and not cached_mass and ctrl.last_inertia is not None:
                    L1[row] = lemma1_margin(plant.mass_matrix(q), ctrl.last_inertia)
                ts = t
                if ideal or not dynamic:
                    tau = tau_cmd if ideal else act.step(tau_cmd, dtp)
                    for j in range(sub):
                        q, v, _ = step(model, f, q, v, tau, ts, dtp)
                        if j == 0 and logged and l1 and cached_mass:
                            self._log_margin(lemma_log, row, ctrl)
                        ts = t + (j + 1) * dtp
                    tau_mean = tau
                else:
                    tau_sum[:] = 0.0
                    for j in range(sub):
                        tau = act.step(tau_cmd, dtp)
                        tau_sum += tau
                        q, v, _ = step(model, f, q, v, tau, ts, dtp)
                        if j == 0 and logged and l1 and cached_mass:
                            self._log_margin(lemma_log, row, ctrl)
                        ts = t + (j + 1) * dtp
                    tau_mean = tau_sum / sub
                if not ideal:
                    ctrl.applied(tau_mean)
                if logged:
                    TAU[row] = tau_mean
                    if every > 1:  # mean acceleration over the step after the logged sample
                        A[row] = (v - V[row]) / dtc
                    row += 1
                # ‖q‖ and ‖v‖ against the bound; NaN fails every comparison
                if not (v @ v <= bound2 and q @ q <= bound2):
                    finite = np.isfinite(q).all() and np.isfinite(v).all()
                    why = (
                        f"‖q‖ or ‖v‖ above divergence_bound={bound:g}"
                        if finite
                        else "non-finite state"
                    )
                    raise diverged(t + dtc, p + 1, why, row)
                if p % 1000 == 999:
                    bar.update(1000)
        except (np.linalg.LinAlgError, FloatingPointError, ZeroDivisionError) as err:
            raise diverged(t, p, f"numerical failure in the plant: {err}", row) from err
        finally:
            bar.close()
        return result(row)

    def _log_margin(self, lemma_log: _Lemma1Log, row: int, ctrl: Controller) -> None:
        """Queue the Lemma-1 margin of this step: after the first plant evaluation at
        ``(q_p, v_p)``, ``plant.data`` holds the Cholesky factor of the augmented M(q_p)."""
        if ctrl.last_inertia is not None:
            lemma_log.add(
                row, pin.cholesky.computeMinv(self.plant.model, self.plant.data), ctrl.last_inertia
            )
