"""MuJoCo's rows of docs/benchmark.md: the same vehicle in MuJoCo, timed in pin.aba calls.

    pip install mujoco            # not in the lock: a yardstick, not a dependency
    python benchmarks/mujoco_compare.py [--vehicle paper-scale] [--json]

The vehicle's chain (the scenario's Pinocchio model: each body's mass, centre of mass and
inertia, each joint's placement and axis) becomes an MJCF with a free joint at the root and
hinges after it; each body carries one ellipsoid of its volume in water with MuJoCo's
ellipsoid fluid model (``fluidshape="ellipsoid"``, water's density and viscosity), so the
step pays for a fluid model as ours does.  In one process it times one ``pinocchio.aba``
call on the scenario's model and, per step: ``mj_step`` alone (Euler and RK4, 1 ms), the
same under a PD written in Python on every coordinate (``qfrc_applied``), and
``mujoco.rollout`` of ``--batch`` members on ``--threads`` threads (open loop), per
sample-step.  Best of ``--repeat``.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import pinocchio as pin


def mjcf(setup, integrator: str) -> str:
    """The MJCF of the scenario's vehicle (module docstring)."""
    m = setup.robot.model
    names = [m.names[j] for j in range(1, m.njoints)]
    bodies = []
    for j in range(1, m.njoints):
        inertia = m.inertias[j]
        mass, com = inertia.mass, inertia.lever
        inert = inertia.inertia
        vol = mass / 1000.0  # a neutrally buoyant body's volume [m^3]
        a = (3.0 * vol / (4.0 * np.pi * 0.25**2)) ** (1 / 3)  # semi-axes a, a/2, a/2
        geom = (
            f'<geom type="ellipsoid" size="{a:.4f} {a / 2:.4f} {a / 2:.4f}" pos="{com[0]:.4f} '
            f'{com[1]:.4f} {com[2]:.4f}" fluidshape="ellipsoid" contype="0" conaffinity="0" '
            'mass="0"/>'
        )
        inertial = (
            f'<inertial pos="{com[0]:.6f} {com[1]:.6f} {com[2]:.6f}" mass="{mass:.6f}" '
            f'fullinertia="{inert[0, 0]:.6g} {inert[1, 1]:.6g} {inert[2, 2]:.6g} '
            f'{inert[0, 1]:.6g} {inert[0, 2]:.6g} {inert[1, 2]:.6g}"/>'
        )
        if j == 1:
            joint = '<freejoint name="root"/>'
            pos = "0 0 0"
        else:
            p = m.jointPlacements[j].translation
            joint = f'<joint name="{names[j - 1]}" type="hinge" axis="0 0 1"/>'
            pos = f"{p[0]:.6f} {p[1]:.6f} {p[2]:.6f}"
        bodies.append((pos, joint, inertial, geom))
    xml = ""
    for pos, joint, inertial, geom in reversed(bodies):
        xml = f'<body pos="{pos}">{joint}{inertial}{geom}{xml}</body>'
    motors = "".join(f'<motor joint="{n}"/>' for n in names[1:])
    return (
        f'<mujoco><option timestep="0.001" integrator="{integrator}" density="1000" '
        f'viscosity="0.0009"/><worldbody>{xml}</worldbody><actuator>{motors}</actuator></mujoco>'
    )


def time_model(mujoco, rollout, model, key: str, args, aba: float) -> dict:
    """``mj_step`` alone and under a Python PD, and the batched rollout, in aba calls."""
    data = mujoco.MjData(model)
    kp, kd = 20.0, 5.0

    def alone() -> None:
        mujoco.mj_resetData(model, data)
        data.qvel[0] = 0.5
        for _ in range(args.steps):
            mujoco.mj_step(model, data)

    def with_pd() -> None:
        mujoco.mj_resetData(model, data)
        data.qvel[0] = 0.5
        for _ in range(args.steps):
            data.qfrc_applied[:] = -kd * data.qvel
            data.qfrc_applied[6:] -= kp * data.qpos[7:]
            mujoco.mj_step(model, data)

    out = {
        f"mj_step_{key}_aba_calls": best(alone, args.repeat) / args.steps / aba,
        f"mj_step_{key}_python_pd_aba_calls": best(with_pd, args.repeat) / args.steps / aba,
    }
    datas = [mujoco.MjData(model) for _ in range(args.threads)]
    mujoco.mj_resetData(model, data)
    data.qvel[0] = 0.5
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    one = np.zeros(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, data, one, spec)
    state = np.tile(one, (args.batch, 1))
    state[:, 1 + 7] += 0.01 * np.random.default_rng(0).normal(size=args.batch)
    control = np.zeros((args.batch, args.batch_steps, model.nu))

    def batch() -> None:
        rollout.rollout(model, datas, state, control, nstep=args.batch_steps)

    samples = args.batch * args.batch_steps
    out[f"rollout_{key}_aba_calls_per_sample_step"] = best(batch, 3) / samples / aba
    return out


def best(fn, repeat: int) -> float:
    out = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        out = min(out, time.perf_counter() - t0)
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--vehicle", default="paper-scale")
    parser.add_argument("--steps", type=int, default=3000)
    parser.add_argument("--batch", type=int, default=512)
    parser.add_argument("--batch-steps", type=int, default=501)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args()

    import mujoco
    from mujoco import rollout

    from biofish_pin.bench import aba_call_seconds
    from biofish_pin.tasks.paper.scenario import PaperScenario, build, vehicle_settings

    setup = build(PaperScenario(vehicle=args.vehicle, **vehicle_settings(args.vehicle)))
    aba = aba_call_seconds(setup.robot.model, args.repeat)
    out: dict = {"mujoco": mujoco.__version__, "pin": pin.__version__, "aba_call_us": aba * 1e6}
    for integ in ("Euler", "RK4"):
        model = mujoco.MjModel.from_xml_string(mjcf(setup, integ))
        out.update(time_model(mujoco, rollout, model, integ.lower(), args, aba))
    out.update(batch=args.batch, threads=args.threads, vehicle=args.vehicle)
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for k, v in out.items():
            print(f"{k}: {v:.3g}" if isinstance(v, float) else f"{k}: {v}")


if __name__ == "__main__":
    main()
