"""The readable reference backend: the closed loop of a :class:`~biofish_pin.sim.config.LoopConfig`
in Python, every part through its Python class (plant, force models, controller, actuator,
integrator, guidance).

Each control step :math:`p` (period ``dt_control``) the controller sees :math:`(q_p, v_p)`
and returns :math:`\\tau_p`, held (zero-order hold) over ``substeps`` plant steps of
:mod:`biofish_pin.integrators`; the actuator shapes it and the controller is told the torque
actually applied (mean over the period).  Guidance (a
:class:`~biofish_pin.references.trajectories.StatefulReference`) is called every ``guidance_every`` control
steps for the reference up to its next call; any other reference is precomputed.  The
compiled core (:mod:`biofish_pin.sim.backends.compiled`) runs the same loop and is tested against this one.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
import pinocchio as pin
from tqdm import tqdm

from ...control.base import Controller
from ...control.lemma import lemma1_margin, lemma1_margins_from_inverses
from ...exceptions import SimulationDiverged
from ...integrators import get_integrator
from ...plant import Plant
from ...references.trajectories import ReferenceSample, StatefulReference
from ...result import RunStatus, SimulationResult
from ..config import LoopConfig
from ..law_io import law_output_problem, read_only


def unsupported(config: LoopConfig) -> str | None:
    """The Python backend runs every configuration."""
    return None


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


def _queue_margin(lemma_log: _Lemma1Log, row: int, plant: Plant, ctrl: Controller) -> None:
    """Queue the Lemma-1 margin of this step: after the first plant evaluation at
    ``(q_p, v_p)``, ``plant.data`` holds the Cholesky factor of the augmented M(q_p)."""
    if ctrl.last_inertia is not None:
        lemma_log.add(row, pin.cholesky.computeMinv(plant.model, plant.data), ctrl.last_inertia)


def run(
    config: LoopConfig,
    q: np.ndarray,
    v: np.ndarray,
    duration: float,
    t0: float,
    progress: bool | None = None,
) -> SimulationResult:
    """Run ``config`` from ``(q, v)`` (checked by the simulator) for ``duration`` [s]."""
    c = config
    plant, ctrl, model = c.plant, c.controller, c.plant.model
    n = c.steps(duration)
    every = c.log_every
    rows = c.rows(n)
    nq, nv = model.nq, model.nv
    T = t0 + c.dt_control * every * np.arange(rows)
    Q, V, A = np.empty((rows, nq)), np.empty((rows, nv)), np.zeros((rows, nv))
    TAU, TAUC = np.empty((rows, nv)), np.empty((rows, nv))
    QR, VR, AR = np.empty((rows, nq)), np.empty((rows, nv)), np.empty((rows, nv))
    E, DE, L1 = np.empty((rows, nv)), np.empty((rows, nv)), np.full(rows, np.nan)
    ctrl.reset()
    act = c.actuator
    act.reset()
    cached_mass = c.integrator == "semi_implicit" and plant.water is not None
    step, f, dtp, sub = get_integrator(c.integrator), plant.dynamics, c.dt_plant, c.substeps
    dtc, bound = c.dt_control, c.divergence_bound
    l1_every = c.lemma1_every
    log1 = l1_every > 0
    ideal, dynamic = act.ideal, act.dynamic
    flow = bool(getattr(act, "reads_flow", False))  # fins, propellers: they read the state
    observe: Any = getattr(act, "observe", None)
    bound2 = bound * bound
    if progress is None:
        progress = n > 10_000 and sys.stderr.isatty()
    bar = tqdm(total=n, disable=not progress, unit="step", mininterval=0.5, leave=False)
    info = c.info("python")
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
        partial = result(rows_done).with_status(RunStatus("diverged", t, p, why))
        return SimulationDiverged(t, p, why, partial)

    # guidance gives the reference segment by segment; any other reference is precomputed
    guide = c.reference if isinstance(c.reference, StatefulReference) else None
    g_every = c.guidance_every
    seg: tuple[np.ndarray, np.ndarray, np.ndarray] = (QR, VR, AR)
    seg_start = 0
    if guide is not None:
        guide.reset()
    else:
        QR[:], VR[:], AR[:] = c.reference.sample_many(T)
    tau_sum = np.empty(nv)
    row = 0
    try:
        for p in range(n):
            t = t0 + p * dtc
            logged = p % every == 0
            if guide is not None:
                if p % g_every == 0:
                    seg = guide.segment(t, q, v, min(g_every, n - p), dtc)
                    seg_start = p
                k = p - seg_start
                ref = ReferenceSample(seg[0][k], seg[1][k], seg[2][k])
                if logged:
                    QR[row], VR[row], AR[row] = ref.q, ref.v, ref.a
            elif logged:
                ref = ReferenceSample(QR[row], VR[row], AR[row])
            else:
                ref = c.reference.sample(t)
            tau_cmd = ctrl.step(
                read_only(q),
                read_only(v),
                ReferenceSample(read_only(ref.q), read_only(ref.v), read_only(ref.a)),
                t,
            )
            why = law_output_problem(tau_cmd, nv)
            if why is not None:
                raise diverged(t, p, why, row)
            tau_cmd = tau_cmd.astype(float, copy=False)
            if logged:
                Q[row], V[row], TAUC[row] = q, v, tau_cmd
            l1 = log1 and p % l1_every == 0
            if p == n - 1:
                if flow:
                    observe(plant, q, v, t)
                tau = act.step(tau_cmd, dtp) if not ideal else tau_cmd
                if logged:
                    TAU[row] = tau
                    if l1 and ctrl.last_inertia is not None:
                        L1[row] = lemma1_margin(plant.augmented_mass_matrix(q), ctrl.last_inertia)
                    row += 1
                break
            if logged and l1 and not cached_mass and ctrl.last_inertia is not None:
                L1[row] = lemma1_margin(plant.augmented_mass_matrix(q), ctrl.last_inertia)
            ts = t
            if ideal or not dynamic:
                tau = tau_cmd if ideal else act.step(tau_cmd, dtp)
                for j in range(sub):
                    q, v, _ = step(model, f, q, v, tau, ts, dtp)
                    if j == 0 and logged and l1 and cached_mass:
                        _queue_margin(lemma_log, row, plant, ctrl)
                    ts = t + (j + 1) * dtp
                tau_mean = tau
            else:
                tau_sum[:] = 0.0
                for j in range(sub):
                    if flow:
                        observe(plant, q, v, ts)
                    tau = act.step(tau_cmd, dtp)
                    tau_sum += tau
                    q, v, _ = step(model, f, q, v, tau, ts, dtp)
                    if j == 0 and logged and l1 and cached_mass:
                        _queue_margin(lemma_log, row, plant, ctrl)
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
                    f"‖q‖ or ‖v‖ above divergence_bound={bound:g}" if finite else "non-finite state"
                )
                raise diverged(t + dtc, p + 1, why, row)
            if p % 1000 == 999:
                bar.update(1000)
    except (np.linalg.LinAlgError, FloatingPointError, ZeroDivisionError) as err:
        raise diverged(t, p, f"numerical failure in the plant: {err}", row) from err
    finally:
        bar.close()
    return result(row)
