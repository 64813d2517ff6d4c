"""Batches: B closed loops of one true plant over a thread pool, with the GIL released."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...._validation import as_vector, check_finite, check_positive, real_array
from ....control.base import Controller
from ....exceptions import InvalidParameterError
from ....resources import MAX_LOG_BYTES
from ....result import RunStatus, SimulationResult
from ...config import LoopConfig
from . import runs
from ._ext import require
from .runs import (
    ReferenceStream,
    advance_segmented,
    layout,
    log_arrays,
    references,
    run_dict,
    run_status,
)
from .translate import (
    actuator_spec,
    compiled_plant,
    controller_spec,
    core_log,
    core_member,
    current_spec,
)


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

    def __post_init__(self) -> None:
        if self.controller is not None and not isinstance(self.controller, Controller):
            raise InvalidParameterError(
                "controller", self.controller, "None or a Controller instance (not a name)"
            )
        self.q0 = real_array("q0", self.q0)
        self.v0 = real_array("v0", self.v0)
        self.disturbance_scale = check_positive(
            "disturbance_scale", self.disturbance_scale, allow_zero=True
        )


@dataclass
class ReducedBatch:
    """What :func:`simulate_batch` keeps with ``reduce=f``: ``f(member)`` and each member's
    status, in member order.

    Attributes:
        values: ``reduce`` of each member's result.
        status: each member's :class:`~biofish_pin.result.RunStatus`.
    """

    values: list
    status: tuple[RunStatus, ...]


def _config(sim: Any) -> LoopConfig:
    return sim if isinstance(sim, LoopConfig) else sim.config


def simulate_batch(
    sim: Any,
    members: list[BatchMember],
    duration: float,
    *,
    t0: float = 0.0,
    threads: int = 2,
    reduce: Callable[[SimulationResult], Any] | None = None,
    chunk: int = 64,
    max_bytes: float = MAX_LOG_BYTES,
) -> SimulationResult | ReducedBatch:
    """Run B closed loops of ``sim``'s plant and reference over ``threads`` worker threads.

    Each member may change the initial state, the controller (its nominal model, gains,
    delay, noise seed), the current and the disturbance scale.  One diverging member
    never stops the others: its status says so, with its partial result.

    Returns:
        a batch :class:`~biofish_pin.result.SimulationResult` (member axis first,
        ``result[i]`` member ``i``, ``result.status[i]`` how it ended), or with ``reduce``
        a :class:`ReducedBatch`.

    Args:
        sim: a :class:`~biofish_pin.sim.simulator.Simulator` (or its ``config``).
        reduce: keep ``reduce(result)`` instead of each member's full result (e.g.
            ``biofish_pin.metrics.summarize``); members then run ``chunk`` at a time and
            each chunk's logs are dropped once reduced, so a batch of any size needs the
            memory of one chunk.  ``sim.log_every`` decimates the logs as well.
        max_bytes: refuse a batch whose logs (all members at once; one chunk with
            ``reduce``) exceed this size [bytes].

    Raises:
        BackendError: a part of the run has no compiled form (every member's controller
            needs a compiled translator here).
        InvalidParameterError: bad members or thread count (checked before running).
    """
    config = _config(sim)
    if not isinstance(members, (list, tuple)):
        raise InvalidParameterError("members", type(members).__name__, "a list of BatchMember")
    if not members:
        raise InvalidParameterError("members", members, "at least one BatchMember")
    max_bytes = check_positive("max_bytes", max_bytes)
    if reduce is not None:
        if isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1:
            raise InvalidParameterError("chunk", chunk, "an integer >= 1")
        if not callable(reduce):
            raise InvalidParameterError("reduce", type(reduce).__name__, "a callable")
        config.check_run(duration, max_bytes, min(chunk, len(members)), ", or a smaller chunk")
        kept: list = []
        status: list[RunStatus] = []
        for i in range(0, len(members), chunk):
            part = simulate_batch(
                config,
                members[i : i + chunk],
                duration,
                t0=t0,
                threads=threads,
                max_bytes=max_bytes,
            )
            assert isinstance(part, SimulationResult)
            kept += [reduce(r) for r in part.members()]  # the chunk's logs are dropped here
            status += part.status
        return ReducedBatch(kept, tuple(status))
    core = require()
    if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
        raise InvalidParameterError("threads", threads, "an integer >= 1")
    duration = check_positive("duration", duration)
    config.check_run(
        duration,
        max_bytes,
        len(members),
        ", reduce= to keep one chunk at a time, fewer members, or raise max_bytes",
    )
    t0 = check_finite("t0", t0)
    cp = compiled_plant(config.plant)
    if cp.external:  # force models in Python: their fluid context is one, so one thread
        threads = 1
    model = config.plant.model
    specs, layouts = [], []
    n = config.steps(duration)
    stream = None
    refs: tuple[np.ndarray, ...] | None
    logged: tuple[np.ndarray, ...]
    if n > runs.REFERENCE_BLOCK:  # a long run streams the reference shared by every member
        stream = ReferenceStream(config, n, t0, cp.nq, cp.nv)
        refs, logged = None, stream.logged
    else:
        refs = references(config, n, t0)
        logged = tuple(r[:: config.log_every] for r in refs)
    rows = config.rows(n)
    # the whole batch's log at once: each member's layout holds its rows, and the batch's
    # result is these arrays (no per-member results stacked and copied)
    big = log_arrays(config, rows, cp.nq, cp.nv, (len(members),))
    shared = None  # the core's numbers of the simulator's own controller, translated once
    act, run = actuator_spec(config.actuator), run_dict(config, n, t0)  # every member's
    for i, m in enumerate(members):
        if not isinstance(m, BatchMember):
            raise InvalidParameterError(f"members[{i}]", type(m).__name__, "a BatchMember")
        lay = layout(config, duration, t0, cp.nq, cp.nv, {k: a[i] for k, a in big.items()})
        lay.refs = logged
        ctrl = config.controller if m.controller is None else m.controller
        if ctrl.nq != model.nq or ctrl.nv != model.nv:
            raise InvalidParameterError(f"members[{i}].controller", ctrl, "the plant's sizes")
        water = None
        if m.current is not None or m.disturbance_scale != 1.0:
            water = (
                current_spec(config.plant.fluid.current)
                if m.current is None
                else {
                    "current_mean": as_vector("current", m.current, 3),
                    "current_amp": np.zeros(3),
                    "current_omega": 0.0,
                }
            )
            water["disturbance_scale"] = check_finite("disturbance_scale", m.disturbance_scale)
        q0, v0 = as_vector("q0", m.q0, model.nq), as_vector("v0", m.v0, model.nv)
        if m.controller is None:
            if shared is None:
                shared = controller_spec(ctrl, n)
            numbers = shared
        else:
            numbers = controller_spec(ctrl, n)
        spec = core_member(numbers, act, run, q0, v0, water)
        if refs is not None:
            spec.q_ref, spec.v_ref, spec.a_ref = refs
            spec.log = core_log(lay.out)
        specs.append(spec)
        layouts.append(lay)
    if stream is None:
        statuses = core.simulate_batch(cp, specs, threads)
    else:
        statuses = advance_segmented(cp, specs, layouts, stream, t0, config.dt_control, threads)
    return _batch_result(config, big, layouts[0].times, logged, statuses)


def _batch_result(
    config: LoopConfig,
    big: dict[str, np.ndarray],
    times: np.ndarray,
    logged: tuple[np.ndarray, ...],
    statuses: list[tuple],
) -> SimulationResult:
    """The batch's :class:`SimulationResult` over its log arrays: each member's rows past
    its end NaN (a diverged member), the reference of every member the logged one; the
    same as :meth:`SimulationResult.stack` of the members' single results."""
    lengths = np.array([st[0] for st in statuses])
    B = len(statuses)
    q_ref, v_ref, a_ref = (np.broadcast_to(r, (B, *r.shape)).copy() for r in logged)
    for i, k in enumerate(lengths):  # as stack: a member's rows, its reference too, end with it
        for arr in (*big.values(), q_ref, v_ref, a_ref):
            arr[i, k:] = np.nan
        if config.log_every == 1 and k:  # as the Python loop: no step follows the last sample
            big["a"][i, k - 1] = 0.0
    measured = {}
    if "q_measured" in big:
        measured = {"q_measured": big["q_measured"], "v_measured": big["v_measured"]}
    return SimulationResult(
        t=times.copy(),
        q=big["q"],
        v=big["v"],
        a=big["a"],
        tau=big["tau"],
        tau_cmd=big["tau_cmd"],
        q_ref=q_ref,
        v_ref=v_ref,
        a_ref=a_ref,
        error=big["error"],
        error_rate=big["v"] - v_ref,
        lemma1=big["lemma1"],
        info=dict(config.info("compiled"), steps=int(lengths[0]), members=B),
        model=config.plant.model,
        status=tuple(run_status(config, st) for st in statuses),
        lengths=lengths,
        **measured,
    )
