"""Closed-loop speed benchmark (``biofish bench``): steps per second and pin.aba calls per step.

Two step definitions are timed on the paper scenario (TDE on the 80 % nominal,
every force model on, Lemma-1 margin logged unless asked not to):

* ``aba_calls_per_step``: one semi-implicit Euler plant step per 1 ms control
  step (``plant_substeps=1``, scenario 1.0's plant), the definition the
  compiled-core targets use;
* ``aba_calls_per_control_step_default``: the scenario's default plant as
  shipped (four plant sub-steps per control step), so the cost of the default is
  visible too.

Both are also given as a ratio to one :func:`pinocchio.aba` call on the same
model, timed in the same process, which does not depend on the machine.
"""

from __future__ import annotations

import time
import timeit

import numpy as np
import pinocchio as pin

from .scenario import PaperScenario, build


def _time_loop(scenario: PaperScenario, duration: float, repeat: int, log_lemma1: bool) -> float:
    """Best wall time of ``repeat`` runs [s]."""
    setup = build(scenario)
    sim = setup.simulator("tde")
    sim.log_lemma1 = log_lemma1
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        sim.run(setup.q0, setup.v0, duration, progress=False)
        best = min(best, time.perf_counter() - t0)
    return best


def aba_call_seconds(model: pin.Model, repeat: int = 5, number: int = 20000) -> float:
    """Best time of one :func:`pinocchio.aba` call on ``model`` [s]."""
    data = model.createData()
    q, v = pin.neutral(model), np.full(model.nv, 0.1)
    tau = np.ones(model.nv)
    return (
        min(timeit.repeat(lambda: pin.aba(model, data, q, v, tau), number=number, repeat=repeat))
        / number
    )


def run_benchmark(duration: float = 3.0, repeat: int = 5, log_lemma1: bool = True) -> dict:
    """Time the paper scenario's TDE closed loop with every hydrodynamic plug-in on.

    Returns:
        ``steps_per_second`` and ``us_per_step`` (one plant step per control step, best
        of ``repeat``), ``aba_call_us``, ``aba_calls_per_step``,
        ``aba_calls_per_control_step_default`` (the shipped default plant with its
        sub-steps), ``default_plant_substeps``, ``integrator``, ``steps``,
        ``lemma1_logged``, ``backend`` and ``pin_version``.
    """
    default = PaperScenario(duration=duration)
    single = default.replace(plant_substeps=1)
    n = int(round(duration / default.dt_control)) + 1
    t_single = _time_loop(single, duration, repeat, log_lemma1)
    t_default = _time_loop(default, duration, max(1, repeat // 2), log_lemma1)
    aba = aba_call_seconds(build(single).robot.model, repeat)
    us_step = t_single / n * 1e6
    return {
        "backend": "python",
        "steps_per_second": n / t_single,
        "us_per_step": us_step,
        "aba_call_us": aba * 1e6,
        "aba_calls_per_step": us_step / (aba * 1e6),
        "aba_calls_per_control_step_default": t_default / n / aba,
        "default_plant_substeps": default.plant_substeps,
        "integrator": default.integrator,
        "steps": n,
        "lemma1_logged": log_lemma1,
        "pin_version": pin.__version__,
    }
