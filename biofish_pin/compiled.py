r"""The compiled backend: the closed loop in C++ over Pinocchio's C++ (``cpp/``), with a batch axis.

The Python plug-ins, controllers and simulator stay the readable reference; this module
turns a :class:`~biofish_pin.simulation.Simulator` (plant, controller, actuator,
reference) into numbers for the extension module ``biofish_pin._core`` and its results
back into a :class:`~biofish_pin.simulation.SimulationResult`.

What has a compiled form: the built-in force models (:class:`~biofish_pin.hydro.Buoyancy`,
:class:`~biofish_pin.hydro.AddedMass`, :class:`~biofish_pin.hydro.Damping`,
:class:`~biofish_pin.hydro.FroudeKrylov`, :class:`~biofish_pin.hydro.LighthillThrust`,
:class:`~biofish_pin.hydro.PaperDisturbance`), uniform and sinusoidal currents, both
roots, both integrators, plant sub-steps, the :class:`~biofish_pin.actuator.Actuator`,
and the controllers :class:`~biofish_pin.control.TDEController` (M̄ from a nominal plant
or a constant matrix; noise is drawn here, from the same seeded generator in the same
order as the Python law), :class:`~biofish_pin.control.ComputedTorquePD` and
:class:`~biofish_pin.control.PDController`.  Anything else (a user's own force model,
controller, current, a callable M̄, or a subclass of a built-in) runs on the Python
backend, and asking for ``backend="compiled"`` with it raises
:class:`~biofish_pin.exceptions.BackendError` naming it.

:func:`simulate_batch` runs B closed loops of one true plant that differ in initial
state, controller (nominal model, gains, delay, noise seed), disturbance scale and
current, over a thread pool with the GIL released, one workspace per member.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import pinocchio as pin

from .actuator import Actuator
from .control import ComputedTorquePD, PDController, TDEController
from .exceptions import BackendError, InvalidParameterError, SimulationDiverged
from .hydro import (
    AddedMass,
    Buoyancy,
    Damping,
    FroudeKrylov,
    LighthillThrust,
    PaperDisturbance,
    SinusoidalCurrent,
    UniformCurrent,
)
from .plant import Plant
from .reference import StatefulReference

if TYPE_CHECKING:
    from .simulation import SimulationResult, Simulator

try:  # the extension is built by `pip install` (scikit-build-core, cpp/)
    from . import _core  # type: ignore[attr-defined]
except ImportError as _err:  # pragma: no cover - exercised only without a build
    _core = None
    _IMPORT_ERROR: str | None = str(_err)
else:
    _IMPORT_ERROR = None

#: Backend names accepted by the simulator, the scenario and the CLI.
BACKENDS = ("auto", "compiled", "python")

_JOINT_TYPES = {
    "JointModelComposite": 0,
    "JointModelFreeFlyer": 1,
    "JointModelRX": 2,
    "JointModelRY": 3,
    "JointModelRZ": 4,
}
_INTEGRATORS = {"semi_implicit": 0, "rk4": 1}
_REASONS = {1: "non-finite tau", 3: "non-finite state"}


def available() -> bool:
    """True when the compiled extension is importable."""
    return _core is not None


def check_backend(name: str) -> str:
    """Return ``name`` after checking it is one of :data:`BACKENDS`."""
    if name not in BACKENDS:
        raise InvalidParameterError("backend", name, f"one of {BACKENDS}")
    if name == "compiled" and _core is None:
        raise BackendError("the compiled core", f"the extension is not built ({_IMPORT_ERROR})")
    return name


# ---------------------------------------------------------------- plants


def _frame(model: pin.Model, fid: int) -> dict:
    f = model.frames[fid]
    return {"parent": int(f.parentJoint), "placement": np.array(f.placement.homogeneous)}


def _joints(model: pin.Model) -> list[dict]:
    joints = []
    for i in range(1, model.njoints):
        name = model.joints[i].shortname()
        if name not in _JOINT_TYPES:
            raise BackendError(model.names[i], f"joint type {name}")
        if name == "JointModelComposite" and model.joints[i].nq != 6:
            raise BackendError(model.names[i], "a composite joint other than the Euler root")
        inertia = model.inertias[i]
        joints.append(
            {
                "type": _JOINT_TYPES[name],
                "parent": int(model.parents[i]),
                "placement": np.array(model.jointPlacements[i].homogeneous),
                "mass": float(inertia.mass),
                "lever": np.array(inertia.lever),
                "inertia": np.array(inertia.inertia),
            }
        )
    return joints


def _water(plant: Plant) -> dict | None:
    if plant.water is None:
        return None
    ctx = plant.fluid
    w: dict[str, Any] = dict.fromkeys(
        ("restoring", "added_mass", "damping", "lighthill", "froude_krylov", "disturbance"),
        False,
    )
    n = ctx.n_links
    volumes: np.ndarray | None = None
    MA = np.zeros((n, 6, 6))
    Dl, Dq = np.zeros((n, 6)), np.zeros((n, 6))
    w.update(fin_m=0.0, fin_mL=0.0, disturbance_state=0, k1=0.0, k2=0.0, k3=0.0, omega=0.0)
    w["fin"] = {"parent": 0, "placement": np.eye(4)}
    density = None
    seen: set[type] = set()

    def volumes_of(model: Buoyancy | FroudeKrylov) -> None:
        nonlocal volumes, density
        v = np.array([p.volume for p in model.params.links])
        if volumes is not None and not np.array_equal(v, volumes):
            raise BackendError(model, "buoyancy and Froude–Krylov with different volumes")
        if density is not None and density != model.params.density:
            raise BackendError(model, "force models with different water densities")
        volumes, density = v, model.params.density

    builtins = (Buoyancy, FroudeKrylov, AddedMass, Damping, LighthillThrust, PaperDisturbance)
    for m in plant.water.models():
        if not m.enabled:
            continue
        kind = type(m)
        if kind not in builtins:  # a subclass may change the physics: it runs on Python
            raise BackendError(m, f"{kind.__name__} is not a built-in force model")
        if kind in seen:
            raise BackendError(m, "the same force model twice")
        seen.add(kind)
        if isinstance(m, Buoyancy):
            w["restoring"] = True
            volumes_of(m)
        elif isinstance(m, FroudeKrylov):
            w["froude_krylov"] = True
            volumes_of(m)
        elif isinstance(m, AddedMass):
            w["added_mass"] = True
            MA[:] = m._MA
        elif isinstance(m, Damping):
            w["damping"] = True
            Dl[:], Dq[:] = m._Dl, m._Dq
        elif isinstance(m, LighthillThrust):
            w["lighthill"] = True
            w["fin_m"], w["fin_mL"] = float(m.m), float(m.mL)
            w["fin"] = _frame(ctx.model, ctx.frame_ids[m.fin.frame])
        elif isinstance(m, PaperDisturbance):
            w["disturbance"] = True
            w["disturbance_state"] = 0 if m.state == "position" else 1
            w.update(k1=m.linear, k2=m.coulomb, k3=m.amplitude, omega=m.frequency)
    w["density"] = float(density if density is not None else 1000.0)
    if volumes is None:
        volumes = np.zeros(n)
    w["links"] = [
        {
            "frame": _frame(ctx.model, ctx.center_ids[k]),
            "volume": float(volumes[k]),
            "added_mass": MA[k],
            "linear_damping": Dl[k],
            "quadratic_damping": Dq[k],
        }
        for k in range(n)
    ]
    w.update(_current(ctx.current))
    return w


def _current(current: Any) -> dict:
    if type(current) is UniformCurrent:
        return {
            "current_mean": np.array(current.velocity(0.0)),
            "current_amp": np.zeros(3),
            "current_omega": 0.0,
        }
    if type(current) is SinusoidalCurrent:
        return {
            "current_mean": np.array(current.mean),
            "current_amp": np.array(current.amplitude),
            "current_omega": float(current.omega),
        }
    raise BackendError(current, "only UniformCurrent and SinusoidalCurrent are compiled")


def plant_spec(plant: Plant) -> dict:
    """The numbers that define ``plant`` for the compiled core."""
    model = plant.model
    return {
        "joints": _joints(model),
        "gravity": np.array(model.gravity.linear),
        "water": _water(plant),
    }


_CACHE: weakref.WeakKeyDictionary[Plant, Any] = weakref.WeakKeyDictionary()

#: Test hooks of the core: each number breaks one compiled term on purpose, so the tests can
#: show that a broken fast term fails them (``compiled_plant(plant, broken_term=k)``).
BROKEN_TERMS = {
    1: "added-mass Coriolis sign",
    2: "quadratic damping",
    3: "Lighthill w ω×n term",
    4: "buoyancy",
    5: "Froude–Krylov frame",
    6: "disturbance sign(x)",
    7: "fin virtual mass",
}
#: Test hooks that break the controller side of the core (the plant is unchanged).
BROKEN_CONTROL_TERMS = {
    8: "fluid part of a TDE nominal M̄ taken from the plant's own pass",
}


def compiled_plant(plant: Plant, *, broken_term: int = 0) -> Any:
    """The compiled twin of ``plant`` (built once per plant and cached).

    Args:
        broken_term: a key of :data:`BROKEN_TERMS` or :data:`BROKEN_CONTROL_TERMS`
            (tests only; 0: the real plant).
    """
    if broken_term:
        if _core is None:
            raise BackendError("the compiled core", f"the extension is not built ({_IMPORT_ERROR})")
        known = [*BROKEN_TERMS, *BROKEN_CONTROL_TERMS]
        if broken_term not in known:
            raise InvalidParameterError("broken_term", broken_term, f"one of {known}")
        spec = plant_spec(plant)
        if spec["water"] is not None:
            spec["water"]["broken_term"] = int(broken_term)
        return _core.Plant(spec)
    if _core is None:
        raise BackendError("the compiled core", f"the extension is not built ({_IMPORT_ERROR})")
    if not isinstance(plant, Plant):
        raise InvalidParameterError("plant", type(plant).__name__, "a biofish_pin.Plant")
    cp = _CACHE.get(plant)
    if cp is None:
        cp = _core.Plant(plant_spec(plant))
        _CACHE[plant] = cp
    return cp


# ---------------------------------------------------------------- controllers, actuators


def _noise(ctrl: TDEController, n: int) -> tuple[np.ndarray | None, np.ndarray | None]:
    """The measurement noise the Python law would draw, in its order (q first, then v)."""
    if ctrl.noise_q == 0.0 and ctrl.noise_v == 0.0:
        return None, None
    rng = np.random.default_rng(ctrl.seed)
    nq_ = np.zeros((n, ctrl.nv)) if ctrl.noise_q > 0.0 else None
    nv_ = np.zeros((n, ctrl.nv)) if ctrl.noise_v > 0.0 else None
    for p in range(n):
        if nq_ is not None:
            nq_[p] = rng.normal(0.0, ctrl.noise_q, ctrl.nv)
        if nv_ is not None:
            nv_[p] = rng.normal(0.0, ctrl.noise_v, ctrl.nv)
    return nq_, nv_


def controller_spec(ctrl: Any, n_steps: int) -> dict:
    """The numbers that define a built-in controller for the compiled core."""
    base = {"delay_steps": 1, "estimator": 0, "alpha": 1.0, "inertia_mode": 0, "dt": 1.0}
    if type(ctrl) is TDEController:
        src = ctrl.inertia_source
        spec = dict(base, kind=0, kp=ctrl.kp, kd=ctrl.kd, dt=ctrl.dt, delay_steps=ctrl.L)
        spec["estimator"] = 0 if ctrl.estimator == "velocity" else 1
        spec["alpha"] = float(ctrl.alpha)
        if isinstance(src, Plant):
            spec["nominal"] = compiled_plant(src)
        elif isinstance(src, np.ndarray):
            spec["inertia_mode"], spec["inertia"] = 1, np.array(src, dtype=float)
        else:
            raise BackendError(src, "a callable inertia runs only on the Python backend")
        spec["noise_q"], spec["noise_v"] = _noise(ctrl, n_steps)
        if ctrl.actuated is not None:
            spec["actuated"] = [int(i) for i in ctrl.actuated]
        return spec
    if type(ctrl) is ComputedTorquePD:
        spec = dict(base, kind=1, kp=ctrl.kp, kd=ctrl.kv, nominal=compiled_plant(ctrl.nominal))
        if ctrl.inertia is not None:
            spec["inertia_mode"], spec["inertia"] = 1, np.array(ctrl.inertia, dtype=float)
        return spec
    if type(ctrl) is PDController:
        return dict(base, kind=2, kp=ctrl.kp, kd=ctrl.kd)
    raise BackendError(ctrl, f"{type(ctrl).__name__} is not a built-in controller")


def actuator_spec(act: Actuator) -> dict:
    """The numbers that define an actuator for the compiled core."""
    if type(act) is not Actuator:
        raise BackendError(act, "a subclass of Actuator")
    return {
        "limits": np.array(act.limits, dtype=float),
        "rate_limit": np.array(act.rate_limit, dtype=float),
        "time_constant": float(act.time_constant or 0.0),
        "passive": act.passive.astype(float),
    }


def check_supported(sim: Simulator) -> None:
    """Raise :class:`BackendError` naming the first part of ``sim`` without a compiled form."""
    if _core is None:
        raise BackendError("the compiled core", f"the extension is not built ({_IMPORT_ERROR})")
    plant_spec(sim.plant)
    controller_spec(sim.controller, 1)
    actuator_spec(sim.actuator)
    if isinstance(sim.reference, StatefulReference):
        raise BackendError(
            sim.reference,
            "a state-dependent (closed-loop) reference runs only on the Python backend",
        )


def unsupported(sim: Simulator) -> str | None:
    """Why ``sim`` cannot run compiled (None when it can)."""
    try:
        check_supported(sim)
    except BackendError as err:
        return str(err)
    return None


# ---------------------------------------------------------------- running


@dataclass
class _Layout:
    n: int
    rows: int
    times: np.ndarray
    refs: tuple[np.ndarray, np.ndarray, np.ndarray]
    out: dict[str, np.ndarray] = field(default_factory=dict)


def _references(sim: Simulator, n: int, t0: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The reference at every control step (the core reads it; no Python call per step)."""
    qr, vr, ar = sim.reference.sample_many(t0 + sim.dt_control * np.arange(n))
    return (
        np.ascontiguousarray(qr, dtype=float),
        np.ascontiguousarray(vr, dtype=float),
        np.ascontiguousarray(ar, dtype=float),
    )


def _layout(
    sim: Simulator, duration: float, t0: float, nq: int, nv: int, refs: tuple | None = None
) -> _Layout:
    n = int(math.floor(duration / sim.dt_control + 1e-9)) + 1
    rows = (n - 1) // sim.log_every + 1
    if refs is None:
        refs = _references(sim, n, t0)
    out = {
        "q": np.zeros((rows, nq)),
        "v": np.zeros((rows, nv)),
        "a": np.zeros((rows, nv)),
        "tau": np.zeros((rows, nv)),
        "tau_cmd": np.zeros((rows, nv)),
        "lemma1": np.full(rows, np.nan),
    }
    return _Layout(n, rows, t0 + sim.dt_control * sim.log_every * np.arange(rows), refs, out)


def _run_dict(sim: Simulator, lay: _Layout, t0: float) -> dict:
    return {
        "integrator": _INTEGRATORS[sim.integrator],
        "substeps": sim.substeps,
        "dt_control": sim.dt_control,
        "n_steps": lay.n,
        "log_every": sim.log_every,
        "lemma_every": (
            sim.lemma1_every
            if sim.log_lemma1 and not isinstance(sim.controller, PDController)
            else 0
        ),
        "divergence_bound": sim.divergence_bound,
        "t0": t0,
        "q_ref": lay.refs[0],
        "v_ref": lay.refs[1],
        "a_ref": lay.refs[2],
    }


def _result(sim: Simulator, lay: _Layout, k: int) -> SimulationResult:
    from .simulation import SimulationResult

    model = sim.plant.model
    every = sim.log_every
    o = lay.out
    QR, VR, AR = (r[::every][:k] for r in lay.refs)
    Q, V = o["q"][:k], o["v"][:k]
    if model.nq == model.nv:
        E = Q - QR
    else:
        E = np.array([pin.difference(model, QR[i], Q[i]) for i in range(k)]).reshape(k, model.nv)
    info = {
        "integrator": sim.integrator,
        "dt_control": sim.dt_control,
        "dt_plant": sim.dt_plant,
        "plant_substeps": sim.substeps,
        "log_every": every,
        "actuator": sim.actuator.describe(),
        "controller": type(sim.controller).__name__,
        "backend": "compiled",
        "steps": k,
    }
    A = o["a"][:k].copy()
    if every == 1 and k:  # as the Python simulator: no step follows the last logged sample
        A[k - 1] = 0.0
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
        info,
        model,
    )


def _member(sim: Simulator, lay: _Layout, q0: np.ndarray, v0: np.ndarray, t0: float) -> dict:
    return {
        "controller": controller_spec(sim.controller, lay.n),
        "actuator": actuator_spec(sim.actuator),
        "run": _run_dict(sim, lay, t0),
        "q0": q0,
        "v0": v0,
        "water": None,
        "out": lay.out,
    }


def _finish(sim: Simulator, lay: _Layout, status: tuple) -> SimulationResult:
    rows, code, step, time, _ = status
    result = _result(sim, lay, rows)
    if code != 0:
        bound = sim.divergence_bound
        reason = _REASONS.get(code, f"‖q‖ or ‖v‖ above divergence_bound={bound:g}")
        raise SimulationDiverged(time, step, reason, result)
    return result


def run(
    sim: Simulator,
    q0: np.ndarray,
    v0: np.ndarray,
    duration: float,
    t0: float,
    *,
    core_plant: Any = None,
) -> SimulationResult:
    """Run ``sim`` on the compiled core (inputs already checked by the simulator).

    Args:
        core_plant: a compiled plant to run instead of ``sim.plant``'s twin (tests: a
            :func:`compiled_plant` with a ``broken_term``).
    """
    cp = compiled_plant(sim.plant) if core_plant is None else core_plant
    lay = _layout(sim, duration, t0, cp.nq, cp.nv)
    status = _core.simulate_batch(cp, [_member(sim, lay, q0, v0, t0)], 1)[0]
    return _finish(sim, lay, status)


@dataclass
class BatchMember:
    """One closed loop of a batch: what differs from the batch's shared simulator.

    Attributes:
        q0, v0: initial state.
        controller: the member's controller (default: the simulator's).
        current: uniform current of the true plant [m/s] (default: the plant's).
        disturbance_scale: factor on the paper disturbance's coefficients (default 1).
    """

    q0: np.ndarray
    v0: np.ndarray
    controller: Any = None
    current: Any = None
    disturbance_scale: float = 1.0


@dataclass
class BatchResult:
    """Results of :func:`simulate_batch`, batch axis first.

    Attributes:
        results: one :class:`~biofish_pin.simulation.SimulationResult` per member (the
            samples up to divergence for a diverged member).
        status: ``"finished"`` or ``"diverged"`` per member.
        divergence_time: time of divergence [s] (NaN when finished).
        reason: what was detected (empty when finished).
    """

    results: list
    status: list[str]
    divergence_time: np.ndarray
    reason: list[str]

    def stacked(self, name: str) -> np.ndarray:
        """One array ``(B, N, ...)`` of a logged quantity (NaN-padded for diverged members)."""
        n = max(len(r.t) for r in self.results)
        first = getattr(self.results[0], name)
        out = np.full((len(self.results), n, *first.shape[1:]), np.nan)
        for i, r in enumerate(self.results):
            arr = getattr(r, name)
            out[i, : len(arr)] = arr
        return out


def simulate_batch(
    sim: Simulator,
    members: list[BatchMember],
    duration: float,
    *,
    t0: float = 0.0,
    threads: int = 2,
    reduce: Callable[[SimulationResult], Any] | None = None,
    chunk: int = 64,
) -> BatchResult:
    """Run B closed loops of ``sim``'s plant and reference over ``threads`` worker threads.

    Each member may change the initial state, the controller (its nominal model, gains,
    delay, noise seed), the current and the disturbance scale.  One diverging member
    never stops the others: its status says so, with its partial result.

    Args:
        reduce: keep ``reduce(result)`` instead of each member's full result (e.g.
            ``biofish_pin.metrics.summarize``); members then run ``chunk`` at a time and
            each chunk's logs are dropped once reduced, so a batch of any size needs the
            memory of one chunk.  ``sim.log_every`` decimates the logs as well.

    Raises:
        BackendError: a part of the run has no compiled form.
        InvalidParameterError: bad members or thread count (checked before running).
    """
    if reduce is not None:
        if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
            raise InvalidParameterError("chunk", chunk, "an integer >= 1")
        kept: list = []
        status: list[str] = []
        reasons: list[str] = []
        chunks: list[np.ndarray] = []
        for i in range(0, len(members), chunk):
            part = simulate_batch(sim, members[i : i + chunk], duration, t0=t0, threads=threads)
            kept += [reduce(r) for r in part.results]  # the chunk's logs are dropped here
            status += part.status
            reasons += part.reason
            chunks.append(part.divergence_time)
        return BatchResult(kept, status, np.concatenate(chunks), reasons)
    from ._validation import as_vector, check_finite, check_positive

    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise InvalidParameterError("threads", threads, "an integer >= 1")
    if not members:
        raise InvalidParameterError("members", members, "at least one BatchMember")
    duration = check_positive("duration", duration)
    t0 = check_finite("t0", t0)
    cp = compiled_plant(sim.plant)
    model = sim.plant.model
    specs, layouts = [], []
    n = int(math.floor(duration / sim.dt_control + 1e-9)) + 1
    refs = _references(sim, n, t0)  # shared by every member
    for i, m in enumerate(members):
        if not isinstance(m, BatchMember):
            raise InvalidParameterError(f"members[{i}]", type(m).__name__, "a BatchMember")
        lay = _layout(sim, duration, t0, cp.nq, cp.nv, refs)
        ctrl = sim.controller if m.controller is None else m.controller
        if ctrl.nq != model.nq or ctrl.nv != model.nv:
            raise InvalidParameterError(f"members[{i}].controller", ctrl, "the plant's sizes")
        spec = _member(
            sim, lay, as_vector("q0", m.q0, model.nq), as_vector("v0", m.v0, model.nv), t0
        )
        spec["controller"] = controller_spec(ctrl, lay.n)
        if m.current is not None or m.disturbance_scale != 1.0:
            cur = (
                _current(sim.plant.fluid.current)
                if m.current is None
                else {
                    "current_mean": as_vector("current", m.current, 3),
                    "current_amp": np.zeros(3),
                    "current_omega": 0.0,
                }
            )
            spec["water"] = dict(
                cur, disturbance_scale=check_finite("disturbance_scale", m.disturbance_scale)
            )
        specs.append(spec)
        layouts.append(lay)
    statuses = _core.simulate_batch(cp, specs, threads)
    results, status, times, reasons = [], [], np.full(len(members), np.nan), []
    for i, (lay, st) in enumerate(zip(layouts, statuses, strict=True)):
        try:
            results.append(_finish(sim, lay, st))
            status.append("finished")
            reasons.append("")
        except SimulationDiverged as err:
            results.append(err.result)
            status.append("diverged")
            times[i] = err.time
            reasons.append(err.reason)
    return BatchResult(results, status, times, reasons)


# ---------------------------------------------------------------- sessions (segment by segment)


class Session:
    """A closed loop of ``sim``'s plant, controller and actuator on the compiled core,
    advanced segment by segment with references given per segment (e.g. a Gymnasium step:
    a CPG segment computed in Python, then its control steps in C++).

    The controller's memory (the TDE ring buffer, the previous step), the actuator's state
    and ``(q, v)`` persist between segments, exactly as in one long run.  Advance many
    sessions at once, over threads, with :func:`advance_batch`.

    Raises:
        BackendError: a part without a compiled form, or measurement noise (its draws are
            indexed by the step of one run).
    """

    def __init__(self, sim: Simulator, q0: np.ndarray, v0: np.ndarray) -> None:
        if _core is None:
            raise BackendError("the compiled core", f"the extension is not built ({_IMPORT_ERROR})")
        ctrl = sim.controller
        if getattr(ctrl, "noise_q", 0.0) or getattr(ctrl, "noise_v", 0.0):
            raise BackendError(
                ctrl, "measurement noise runs in sessions only on the Python backend"
            )
        self.sim = sim
        self.plant = compiled_plant(sim.plant)
        self.nq, self.nv = self.plant.nq, self.plant.nv
        spec = {
            "controller": controller_spec(ctrl, 1),
            "actuator": actuator_spec(sim.actuator),
            "run": {
                "integrator": _INTEGRATORS[sim.integrator],
                "substeps": sim.substeps,
                "dt_control": sim.dt_control,
                "n_steps": 1,
                "log_every": 1,
                "lemma_every": 0,
                "divergence_bound": sim.divergence_bound,
                "t0": 0.0,
            },
            "q0": np.asarray(q0, dtype=float),
            "v0": np.asarray(v0, dtype=float),
            "water": None,
        }
        self._core = _core.Session(self.plant, spec)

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
    statuses = _core.advance_batch([s._core for s in sessions], segments, threads)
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
