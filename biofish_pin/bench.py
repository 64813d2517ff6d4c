"""Closed-loop speed benchmark (``biofish bench``): steps per second and pin.aba calls per step."""

from __future__ import annotations

import time
import timeit

import numpy as np
import pinocchio as pin

from .scenario import PaperScenario, build


def run_benchmark(duration: float = 3.0, repeat: int = 5, log_lemma1: bool = True) -> dict:
    """Time the paper scenario's TDE closed loop with every hydrodynamic plug-in on.

    The loop is the default scenario's: paper-scale fish, Euler root, tail beating,
    the true plant with buoyancy, added mass, damping, Lighthill thrust and the
    paper's disturbance, integrated with the scenario's integrator (semi-implicit
    Euler, plant step = control period = 1 ms), TDE on the 80 % nominal model,
    Lemma-1 margin logged every step (unless ``log_lemma1=False``).

    Returns:
        ``steps_per_second`` (best of ``repeat``), ``aba_call_us`` (one
        :func:`pinocchio.aba` on the same model, best of ``repeat``),
        ``aba_calls_per_step``, ``integrator``, ``us_per_step``, ``steps``,
        ``lemma1_logged``, ``pin_version``.
    """
    scenario = PaperScenario(duration=duration)
    setup = build(scenario)
    sim = setup.simulator("tde")
    sim.log_lemma1 = log_lemma1
    n = int(round(duration / scenario.dt_control)) + 1
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        sim.run(setup.q0, setup.v0, duration, progress=False)
        best = min(best, time.perf_counter() - t0)
    model = setup.robot.model
    data = model.createData()
    q, v = setup.q0, np.full(model.nv, 0.1)
    tau = np.ones(model.nv)
    number = 20000
    aba = (
        min(timeit.repeat(lambda: pin.aba(model, data, q, v, tau), number=number, repeat=repeat))
        / number
    )
    us_step = best / n * 1e6
    return {
        "steps_per_second": n / best,
        "us_per_step": us_step,
        "aba_call_us": aba * 1e6,
        "aba_calls_per_step": us_step / (aba * 1e6),
        "integrator": scenario.integrator,
        "steps": n,
        "lemma1_logged": log_lemma1,
        "pin_version": pin.__version__,
    }
