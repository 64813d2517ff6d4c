"""Closed-loop speed benchmark (``biofish bench``): steps per second and pin.aba calls per step.

Every figure is a wall time on the paper scenario (TDE on the 80 % nominal, every force
model on), also given as a ratio to one :func:`pinocchio.aba` call on the same model timed
in the same process, which does not depend on the machine:

* ``aba_calls_per_step``: one semi-implicit Euler plant step per 1 ms control step, the
  Lemma-1 margin logged at every step; ``..._no_lemma1`` without it; ``..._rk4`` with one
  RKMK4 step per control step;
* ``aba_calls_per_control_step_default``: the scenario's plant as shipped (four sub-steps);
* ``batch_*``: :func:`biofish_pin.sim.backends.compiled.simulate_batch` over ``batch_size`` members on
  ``threads`` threads, per sample-step;
* ``python_aba_calls_per_step``: the Python reference backend, same definition as
  ``aba_calls_per_step``;
* ``python_controller_aba_calls_per_step``: a PD written in Python as a user would
  (:class:`UserPD`, no compiled form) over the compiled plant, one plant step per control
  step, Lemma 1 off (MuJoCo's ``mj_step`` under a Python PD is the yardstick);
* ``sensed_aba_calls_per_control_step``: the default plant's control step with TDE behind
  the tactical suite and its default estimator (the EKF), the sensing stage in the core;
  ``sensed_python_stage_aba_calls_per_control_step`` the same with the stage in Python
  (``python_stage=True``, its readable reference) over the compiled plant;
* ``swim``: the free-swimming loop and the Gymnasium environments.
"""

from __future__ import annotations

import math
import time
import timeit
from typing import Any

import numpy as np
import pinocchio as pin

from .control.base import Controller
from .references.trajectories import ReferenceSample
from .sensing.stage import SensedController
from .sim.backends import compiled
from .tasks.paper.scenario import PaperScenario, build, vehicle_settings


def _best_run(sim: Any, setup: Any, duration: float, repeat: int) -> float:
    """Best wall time of ``repeat`` runs of ``sim`` from the setup's initial state [s]."""
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        sim.run(setup.q0, setup.v0, duration, progress=False)
        best = min(best, time.perf_counter() - t0)
    return best


def _time_loop(
    scenario: PaperScenario,
    duration: float,
    repeat: int,
    log_lemma1: bool,
    backend: str,
    python_stage: bool = False,
) -> float:
    """Best wall time of ``repeat`` runs of TDE (behind the scenario's sensors; with
    ``python_stage`` their stage in Python) [s]."""
    setup = build(scenario)
    law = setup.controller("tde")
    if python_stage and isinstance(law, SensedController):
        law.python_stage = True
    sim = setup.simulator(law, backend=backend, log_lemma1=log_lemma1)
    return _best_run(sim, setup, duration, repeat)


def _time_batch(
    scenario: PaperScenario, duration: float, size: int, threads: int, repeat: int = 3
) -> float:
    """Best wall time of ``repeat`` batches, member set-up and results included [s]."""
    setup = build(scenario)
    sim = setup.simulator("tde", backend="compiled")
    rng = np.random.default_rng(0)
    members = []
    for _ in range(size):
        q0 = setup.q0.copy()
        q0[:6] += 0.02 * rng.normal(size=6)
        members.append(compiled.BatchMember(q0, setup.v0))
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        compiled.simulate_batch(sim, members, duration, threads=threads)
        best = min(best, time.perf_counter() - t0)
    return best


class UserPD(Controller):
    """A PD law written as a user would write one (not the built-in :class:`PDController`):
    no compiled form, so it runs in Python over the compiled plant."""

    def __init__(self, model: pin.Model, kp: np.ndarray, kd: np.ndarray) -> None:
        super().__init__(model)
        self.kp, self.kd = kp, kd

    def step(self, q: np.ndarray, v: np.ndarray, ref: ReferenceSample, t: float) -> np.ndarray:
        e, de = self.errors(q, v, ref)
        return -self.kp * e - self.kd * de


def _time_python_controller(scenario: PaperScenario, duration: float, repeat: int) -> float:
    """Best wall time of ``repeat`` runs of :class:`UserPD` on the default backend [s]."""
    setup = build(scenario)
    sim = setup.simulator(UserPD(setup.robot.model, *setup.gains("pd")), log_lemma1=False)
    return _best_run(sim, setup, duration, repeat)


def aba_call_seconds(model: pin.Model, repeat: int = 5, number: int = 20000) -> float:
    """Best time of one :func:`pinocchio.aba` call on ``model`` [s]."""
    data = model.createData()
    q, v = pin.neutral(model), np.full(model.nv, 0.1)
    tau = np.ones(model.nv)
    return (
        min(timeit.repeat(lambda: pin.aba(model, data, q, v, tau), number=number, repeat=repeat))
        / number
    )


def run_benchmark(
    duration: float = 3.0,
    repeat: int = 5,
    log_lemma1: bool = True,
    batch_size: int = 512,
    batch_duration: float = 0.5,
    threads: int = 2,
    vehicle: str = "paper-scale",
) -> dict:
    """Time the closed loop on both backends and the batch axis; see the module docstring.

    ``vehicle`` (a registered name or a description's path) carries the paper's task; one
    without a tail gait runs it with the tail locked, one with thrusters under the free-flyer
    root, through its allocation and thruster dynamics. The swimming figures are the fish's.
    """
    default = PaperScenario(
        vehicle=vehicle, duration=max(duration, 1.0), **vehicle_settings(vehicle)
    )
    single = default.replace(plant_substeps=1)
    rk4 = single.replace(integrator="rk4")
    n = int(round(duration / default.dt_control)) + 1
    aba = aba_call_seconds(build(single).robot.model, repeat)
    backend = "compiled" if compiled.available() else "python"

    def per_step(scenario: PaperScenario, lemma: bool, which: str, reps: int = repeat) -> float:
        return _time_loop(scenario, duration, reps, lemma, which) / n

    out: dict = {"backend": backend, "vehicle": vehicle, "aba_call_us": aba * 1e6, "steps": n}
    t1 = per_step(single, log_lemma1, backend)
    out["steps_per_second"] = 1.0 / t1
    out["us_per_step"] = t1 * 1e6
    out["aba_calls_per_step"] = t1 / aba
    out["aba_calls_per_step_no_lemma1"] = per_step(single, False, backend) / aba
    out["aba_calls_per_step_rk4"] = per_step(rk4, log_lemma1, backend) / aba
    out["aba_calls_per_control_step_default"] = per_step(default, log_lemma1, backend) / aba
    out["default_plant_substeps"] = default.plant_substeps
    sensed = default.replace(sensors="tactical", estimator=None)  # its default: the EKF
    out["sensed_estimator"] = sensed.estimator
    out["sensed_aba_calls_per_control_step"] = per_step(sensed, log_lemma1, backend) / aba
    out["sensed_python_stage_aba_calls_per_control_step"] = (
        _time_loop(sensed, duration, 1, log_lemma1, backend, python_stage=True) / n / aba
    )
    out["python_aba_calls_per_step"] = per_step(single, log_lemma1, "python", 1) / aba
    out["python_controller_aba_calls_per_step"] = (
        _time_python_controller(single, duration, repeat) / n / aba
    )
    if compiled.available():
        samples = batch_size * (int(round(batch_duration / default.dt_control)) + 1)
        tb = _time_batch(single, batch_duration, batch_size, threads)
        tb4 = _time_batch(rk4, batch_duration, batch_size, threads)
        out.update(
            batch_size=batch_size,
            threads=threads,
            batch_sample_steps_per_second=samples / tb,
            batch_aba_calls_per_sample_step=tb / samples / aba,
            batch_aba_calls_per_sample_step_rk4=tb4 / samples / aba,
        )
    out["swim"] = swim_benchmark(aba)
    out["lemma1_logged"] = log_lemma1
    out["pin_version"] = pin.__version__
    return out


def _env_rate(env: Any, n_envs: int, steps: int, repeats: int = 5, warmup: int = 10) -> float:
    """Environment steps per second: the best of ``repeats`` windows of ``steps`` seeded
    random actions after ``warmup`` steps (the best window is the machine at its quietest:
    a shared 2-vCPU machine varies by up to 1.7x from run to run).  An episode that ends is
    reset outside the timed steps; closes ``env``."""
    env.reset(seed=0)
    env.action_space.seed(0)

    def step(a: Any) -> float:
        t0 = time.perf_counter()
        out = env.step(a)
        dt = time.perf_counter() - t0
        if n_envs == 1 and (out[2] or out[3]):  # a vector environment resets its own
            env.reset()
        return dt

    for _ in range(warmup):
        step(env.action_space.sample())
    best = math.inf
    for _ in range(repeats):
        actions = [env.action_space.sample() for _ in range(steps)]
        best = min(best, sum(step(a) for a in actions))
    env.close()
    return n_envs * steps / best


def swim_benchmark(aba: float, duration: float = 5.0, env_steps: int = 50) -> dict:
    """The free-swimming loop (guidance every 20 ms over compiled segments, joint-space TDE),
    the default lemniscate swim (one lap, 1,850 s simulated), and the Gymnasium
    environments: ``Swim-v0`` alone, two in worker processes, and ``SwimVector-v0`` x8 on
    the compiled batch (each the best of five windows of ``env_steps`` steps)."""
    import gymnasium as gym

    from . import envs  # noqa: F401  (registers the environments)
    from .guidance.registry import default_duration
    from .tasks.swim import SwimScenario, build_swim

    setup = build_swim(SwimScenario(duration=duration))
    sim = setup.simulator(log_every=10)
    t0 = time.perf_counter()
    sim.run(setup.q0, setup.v0, duration, progress=False)
    wall = time.perf_counter() - t0
    steps = int(round(duration / setup.scenario.dt_control)) + 1
    lem = build_swim(SwimScenario(path="lemniscate", duration=default_duration("lemniscate")))
    t0 = time.perf_counter()
    lem.simulator(log_every=10).run(lem.q0, lem.v0, lem.scenario.duration, progress=False)
    lemniscate_wall = time.perf_counter() - t0
    env = gym.make("biofish/Swim-v0")
    inner = getattr(env.unwrapped, "n_inner", 1)
    env_rate = _env_rate(env, 1, env_steps)
    vec = gym.make_vec("biofish/Swim-v0", num_envs=2, vectorization_mode="async")
    vec_rate = _env_rate(vec, 2, env_steps)
    fast = None
    if compiled.available():  # the same environments stepped together on the compiled batch
        cv = gym.make_vec(
            "biofish/SwimVector-v0", num_envs=8, vectorization_mode="vector_entry_point"
        )
        fast = _env_rate(cv, 8, env_steps)
    return {
        "backend": "compiled" if sim.uses_compiled() else "python",
        "guidance_period_s": setup.scenario.guidance_period,
        "lemniscate_default_duration_s": lem.scenario.duration,
        "lemniscate_default_wall_s": lemniscate_wall,
        "plant_substeps": setup.scenario.plant_substeps,
        "control_steps_per_second": steps / wall,
        "aba_calls_per_control_step": wall / steps / aba,
        "env_steps_per_second": env_rate,
        "env_control_steps_per_env_step": inner,
        "vector_env_steps_per_second_2_async": vec_rate,
        "vector_env_steps_per_second_8_compiled": fast,
    }
