"""Single runs of a :class:`~biofish_pin.sim.config.LoopConfig` on the compiled core.

Three ways, chosen by what has a compiled form:

* the whole loop in C++ (a controller with a compiled translator, a precomputed reference);
* guidance (a :class:`~biofish_pin.references.trajectories.StatefulReference`) called in Python every
  ``guidance_every`` control steps, the loop between two calls in C++ (a compiled session
  advanced segment by segment, its controller memory and state kept);
* the controller in Python (no compiled translator: a researcher's own law) over the
  compiled plant: ``_core.Stepper`` keeps the actuator, the plant sub-steps, the log and the
  divergence guard in C++, and the law is called once per control period.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ....control.base import Controller
from ....exceptions import BackendError, SimulationDiverged
from ....references.trajectories import ReferenceSample, StatefulReference
from ....result import RunStatus, SimulationResult
from ....sensing.stage import SensedController
from ...config import REFERENCE_BLOCK_STEPS, LoopConfig
from ...law_io import law_output_problem, read_only
from ._ext import require
from .translate import (
    INTEGRATORS,
    actuator_spec,
    compiled_plant,
    controller_spec,
    core_log,
    core_member,
    has_compiled_controller,
    plant_spec,
)

_REASONS = {1: "non-finite tau", 3: "non-finite state"}


def check_supported(config: LoopConfig) -> None:
    """Raise :class:`BackendError` naming the first part of ``config`` without a compiled
    form.  A controller is never such a part: without a compiled form of its own (a user's
    law, a subclass, a callable M̄) it runs in Python over the compiled plant."""
    require()
    plant_spec(config.plant)
    actuator_spec(config.actuator)


def unsupported(config: LoopConfig) -> str | None:
    """Why ``config`` cannot run on the compiled core (None when it can)."""
    try:
        check_supported(config)
    except BackendError as err:
        return str(err)
    return None


@dataclass
class Layout:
    """The preallocated log of a run: ``rows`` rows of ``n`` control steps."""

    n: int
    rows: int
    times: np.ndarray
    out: dict[str, np.ndarray] = field(default_factory=dict)
    refs: tuple[np.ndarray, ...] | None = None  # the reference at the logged rows


def log_arrays(
    config: LoopConfig, rows: int, nq: int, nv: int, lead: tuple[int, ...] = ()
) -> dict[str, np.ndarray]:
    """The log arrays the core writes into: ``lead + (rows, width)`` each (``lead``: a
    batch's member axis), the Lemma-1 margin NaN where it is not logged."""
    widths = {"q": nq, "v": nv, "a": nv, "tau": nv, "tau_cmd": nv, "error": nv}
    if isinstance(config.controller, SensedController):  # what the law read (a compiled stage)
        widths.update(q_measured=nq, v_measured=nv)
    out = {name: np.zeros((*lead, rows, w)) for name, w in widths.items()}
    out["lemma1"] = np.full((*lead, rows), np.nan)
    return out


def layout(
    config: LoopConfig,
    duration: float,
    t0: float,
    nq: int,
    nv: int,
    out: dict[str, np.ndarray] | None = None,
) -> Layout:
    """Empty log arrays of a ``duration`` [s] run (the core writes into them; ``out``:
    arrays of the right shapes to use instead, a batch member's rows of the batch's)."""
    n = config.steps(duration)
    rows = config.rows(n)
    times = t0 + config.dt_control * config.log_every * np.arange(rows)
    return Layout(n, rows, times, log_arrays(config, rows, nq, nv) if out is None else out)


def references(config: LoopConfig, n: int, t0: float) -> tuple[np.ndarray, ...]:
    """The precomputed reference at every control step (the core reads it)."""
    qr, vr, ar = config.reference.sample_many(t0 + config.dt_control * np.arange(n))
    return tuple(np.ascontiguousarray(x, dtype=float) for x in (qr, vr, ar))


def run_dict(config: LoopConfig, n: int, t0: float) -> dict:
    """The core's ``RunSpec`` of a run of ``n`` control steps from ``t0`` [s]."""
    return {
        "integrator": INTEGRATORS[config.integrator],
        "substeps": config.substeps,
        "dt_control": config.dt_control,
        "n_steps": n,
        "log_every": config.log_every,
        "lemma_every": config.lemma1_every,
        "divergence_bound": config.divergence_bound,
        "t0": t0,
    }


def result(
    config: LoopConfig, lay: Layout, k: int, backend: str, computed_error: bool = True
) -> SimulationResult:
    """The first ``k`` logged rows as a :class:`SimulationResult` (``computed_error``: the
    core wrote the tracking error; else it is computed here from the logged reference)."""
    model = config.plant.model
    o = lay.out
    assert lay.refs is not None  # set by every run before it ends
    QR, VR, AR = (r[:k] for r in lay.refs)
    Q, V = o["q"][:k], o["v"][:k]
    if computed_error:  # written by the core with each logged row
        E = o["error"][:k]
    elif model.nq == model.nv:
        E = Q - QR
    else:
        E = np.array([pin.difference(model, QR[i], Q[i]) for i in range(k)]).reshape(k, model.nv)
    A = o["a"][:k].copy()
    if config.log_every == 1 and k:  # as the Python loop: no step follows the last sample
        A[k - 1] = 0.0
    measured = {}
    if "q_measured" in o:  # written by the core's sensing stage
        measured = {"q_measured": o["q_measured"][:k], "v_measured": o["v_measured"][:k]}
    return SimulationResult(
        lay.times[:k],
        Q,
        V,
        A,
        o["tau"][:k],
        o["tau_cmd"][:k],
        QR,
        VR,
        AR,
        E,
        V - VR,
        o["lemma1"][:k],
        dict(config.info(backend), steps=k),
        model,
        **measured,
    )


def run_status(config: LoopConfig, status: tuple) -> RunStatus:
    """The :class:`RunStatus` of the core's status ``(rows, code, step, time, reason)``."""
    _, code, step, time, _ = status
    if code == 0:
        return RunStatus()
    bound = config.divergence_bound
    reason = _REASONS.get(code, f"‖q‖ or ‖v‖ above divergence_bound={bound:g}")
    return RunStatus("diverged", time, step, reason)


def finish(
    config: LoopConfig, lay: Layout, status: tuple, backend: str, computed_error: bool = True
) -> SimulationResult:
    """The result of a run from the core's status; :class:`SimulationDiverged` if it diverged."""
    res = result(config, lay, status[0], backend, computed_error)
    st = run_status(config, status)
    if st.diverged:
        raise SimulationDiverged(st.time, st.step, st.reason, res.with_status(st))
    return res


def member(
    config: LoopConfig,
    n: int,
    q0: np.ndarray,
    v0: np.ndarray,
    t0: float,
    *,
    controller: Any = None,
    water: dict | None = None,
    compiled_law: bool = True,
) -> Any:
    """The core's ``Member`` of one run of ``n`` control steps: with the config's controller
    (or ``controller``) compiled, or none (``compiled_law=False``: a law that runs in Python)."""
    law = controller if controller is not None else config.controller
    return core_member(
        controller_spec(law, n) if compiled_law else None,
        actuator_spec(config.actuator),
        run_dict(config, n, t0),
        q0,
        v0,
        water,
    )


def run(
    config: LoopConfig,
    q0: np.ndarray,
    v0: np.ndarray,
    duration: float,
    t0: float,
    progress: bool | None = None,
    *,
    core_plant: Any = None,
) -> SimulationResult:
    """Run ``config`` on the compiled core (inputs already checked by the simulator).

    Args:
        core_plant: a compiled plant to run instead of the config's twin (tests: a
            :func:`~biofish_pin.sim.backends.compiled.compiled_plant` with a ``broken_term``).
    """
    core = require()
    cp = compiled_plant(config.plant) if core_plant is None else core_plant
    lay = layout(config, duration, t0, cp.nq, cp.nv)
    if not has_compiled_controller(config.controller):
        return _run_python_law(config, cp, lay, q0, v0, t0)
    if config.guided or lay.n > REFERENCE_BLOCK:
        return _run_segmented(config, cp, lay, q0, v0, t0)
    refs = references(config, lay.n, t0)
    lay.refs = tuple(r[:: config.log_every] for r in refs)
    spec = member(config, lay.n, q0, v0, t0)
    spec.q_ref, spec.v_ref, spec.a_ref = refs
    spec.log = core_log(lay.out)
    status = core.simulate_batch(cp, [spec], 1)[0]
    return finish(config, lay, status, "compiled")


#: Control steps of reference precomputed at once: a longer run streams its reference in
#: blocks of this many steps, so its memory is the log's (plus 3·nv·8 bytes per step of
#: one block: 12.6 MB at nv = 8), however long it runs.
REFERENCE_BLOCK = REFERENCE_BLOCK_STEPS


class ReferenceStream:
    """The reference of a run in segments: a guidance's :meth:`segment` (every
    ``guidance_every`` steps, it reads the state) or blocks of a precomputed reference
    (every :data:`REFERENCE_BLOCK` steps).  It also fills the reference at the logged rows."""

    def __init__(self, config: LoopConfig, n: int, t0: float, nq: int, nv: int) -> None:
        self.config, self.n, self.t0 = config, n, t0
        rows = config.rows(n)
        self.logged = (np.zeros((rows, nq)), np.zeros((rows, nv)), np.zeros((rows, nv)))
        if config.guided:
            guide = config.reference
            assert isinstance(guide, StatefulReference)
            guide.reset()
            self.block = config.guidance_every
        else:
            self.block = REFERENCE_BLOCK

    def segment(self, p0: int, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, ...]:
        """The reference of steps ``p0 .. p0 + k - 1`` (``k`` up to :attr:`block`)."""
        c, k = self.config, min(self.block, self.n - p0)
        t = self.t0 + p0 * c.dt_control
        if c.guided:
            assert isinstance(c.reference, StatefulReference)
            raw = c.reference.segment(t, q, v, k, c.dt_control)
        else:
            raw = c.reference.sample_many(t + c.dt_control * np.arange(k))
        seg = tuple(np.ascontiguousarray(x, dtype=float) for x in raw)
        _keep_logged(self.logged, seg, p0, c.log_every)
        return seg


def _keep_logged(
    logged: tuple[np.ndarray, ...], seg: tuple[np.ndarray, ...], p0: int, every: int
) -> None:
    """Copy the reference rows of the logged steps of a segment starting at step ``p0``."""
    k = len(seg[0])
    first = -(-p0 // every) * every  # the first logged step >= p0
    idx = np.arange(first, p0 + k, every)
    for dst, src in zip(logged, seg, strict=True):
        dst[idx // every] = src[idx - p0]


def advance_segmented(
    cp: Any,
    members: list,
    layouts: list[Layout],
    stream: ReferenceStream,
    t0: float,
    dt: float,
    threads: int = 1,
) -> list[tuple]:
    """Run ``members`` (core members with their logs) segment by segment of ``stream``
    (one segment shared by all: no guidance), or one member under guidance; returns each
    member's status ``(rows, code, step, time, reason)``."""
    core = require()
    sessions = [core.Session(cp, m) for m in members]
    rows = [0] * len(members)
    status: list[tuple] = [(0, 0, 0, 0.0, "")] * len(members)
    live = list(range(len(members)))
    n = stream.n
    for p0 in range(0, n, stream.block):
        if not live:
            break
        if stream.config.guided and p0 == 0:  # the guidance reads the state
            q, v = np.array(members[0].q0), np.array(members[0].v0)
        elif stream.config.guided:
            q, v = (np.array(x) for x in sessions[0].state())
        else:
            q = v = np.zeros(0)
        seg = stream.segment(p0, q, v)
        k = len(seg[0])
        t = t0 + p0 * dt
        segments = [
            core.Segment(
                *seg,
                t,
                core_log({name: arr[rows[i] :] for name, arr in layouts[i].out.items()}),
                p0=p0,
                last=p0 + k == n,
            )
            for i in live
        ]
        out = core.advance_batch([sessions[i] for i in live], segments, threads)
        for i, (r, code, step, time, reason) in zip(live, out, strict=True):
            rows[i] += r
            status[i] = (rows[i], code, step, time, reason)
        live = [i for i in live if status[i][1] == 0]
    return status


def _run_segmented(
    config: LoopConfig, cp: Any, lay: Layout, q0: np.ndarray, v0: np.ndarray, t0: float
) -> SimulationResult:
    """The whole loop in C++ segment by segment: guidance in Python between segments, or a
    long run's reference streamed in blocks."""
    stream = ReferenceStream(config, lay.n, t0, cp.nq, cp.nv)
    lay.refs = stream.logged
    status = advance_segmented(
        cp, [member(config, lay.n, q0, v0, t0)], [lay], stream, t0, config.dt_control
    )[0]
    return finish(config, lay, status, "compiled")


#: Rows of one state block of a Python law's loop (a fresh block every this many steps).
STATE_BLOCK = 4096


def _run_python_law(
    config: LoopConfig, cp: Any, lay: Layout, q0: np.ndarray, v0: np.ndarray, t0: float
) -> SimulationResult:
    """The controller in Python, once per control period; the rest of the loop in C++.

    After each step the core writes ``(q, v)`` and the applied torque into the next row of a
    state block, and the law reads its state as that row: every step's arrays are its own (a
    law may keep them, as TDE keeps the last step's), at the price of a NumPy row view.
    """
    core = require()
    ctrl, dtc, n = config.controller, config.dt_control, lay.n
    nq, nv = cp.nq, cp.nv
    for key in ("q_measured", "v_measured"):  # a stage in Python logs what its law read
        lay.out.pop(key, None)
    spec = member(config, n, q0, v0, t0, compiled_law=False)
    spec.log = core_log(lay.out)
    stepper = core.Stepper(cp, spec)
    ctrl.reset()
    config.actuator.reset()
    stream = ReferenceStream(config, n, t0, nq, nv)
    lay.refs = stream.logged
    lemma = config.lemma1_every > 0
    # the base class's applied() does nothing: skip the call for laws that keep no torque
    tell = not stepper.ideal and type(ctrl).applied is not Controller.applied
    step, law = stepper.step, ctrl.step
    q, v = np.array(q0, dtype=float), np.array(v0, dtype=float)
    seg: tuple[np.ndarray, ...] = ()
    p_seg = k = 0
    block = stream.block
    Qb = Vb = Tb = np.empty((0, nq))
    for p in range(n):
        t = t0 + p * dtc
        if p % block == 0:  # the law reads the block through read-only views (rows inherit it)
            seg = tuple(read_only(x) for x in stream.segment(p, q, v))
            p_seg = p
        j = p - p_seg
        ref = ReferenceSample(seg[0][j], seg[1][j], seg[2][j])
        try:
            tau = law(read_only(q), read_only(v), ref, t)
        except (np.linalg.LinAlgError, FloatingPointError, ZeroDivisionError) as err:
            why = f"numerical failure in the controller: {err}"
            res = result(config, lay, stepper.status()[0], "compiled", False)
            raise SimulationDiverged(
                t, p, why, res.with_status(RunStatus("diverged", t, p, why))
            ) from err
        problem = law_output_problem(tau, nv, finite=False)  # the core reports a non-finite tau
        if problem is not None:
            stepper.step(np.full(nv, np.nan))  # stops the run at this step
            res = result(config, lay, stepper.status()[0], "compiled", False)
            status = RunStatus("diverged", t, p, problem)
            raise SimulationDiverged(t, p, problem, res.with_status(status))
        tau = tau.astype(float, copy=False)
        if k == len(Qb):  # a fresh state block
            rows = min(STATE_BLOCK, n - p)
            Qb, Vb, Tb = np.empty((rows, nq)), np.empty((rows, nv)), np.empty((rows, nv))
            stepper.bind_state(Qb, Vb, Tb)
            k = 0
        mbar = ctrl.last_inertia if lemma else None
        code = step(tau) if mbar is None else step(tau, np.ascontiguousarray(mbar))
        if code != 0:
            break
        q, v = Qb[k], Vb[k]
        if tell:
            ctrl.applied(Tb[k])
        k += 1
    return finish(config, lay, stepper.status(), "compiled+python-controller", False)
