"""Where a ``SwimVector-v0`` step goes: ``python benchmarks/vector_env_timeline.py``.

Steps the vector environment and stamps, for each step, the moment its batch starts (the end
of the gait commands and CPG segments) and the moment each member is handed out by
:func:`biofish_pin.sim.backends.compiled.advance_each` and then done with by the environment's Python, in
µs from the start of ``step``.  The environment runs unchanged: ``advance_each`` is wrapped,
not copied.  Prints a few steps' timelines and the medians over all of them.

Options: ``--envs N`` (8), ``--steps K`` (300), ``--threads T`` (2), ``--show S`` (4).
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import biofish_pin.envs  # noqa: F401  (registers the environments)
from biofish_pin.sim.backends import compiled


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--envs", type=int, default=8)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--show", type=int, default=4)
    args = ap.parse_args()

    real = compiled.advance_each
    step_t0 = [0.0]
    # per step: batch start, then (handed out, done) per member; None for a step with no batch
    # (every member resetting)
    rows: list[list[float] | None] = []

    def timed(*a, **k):
        now = time.perf_counter
        row = rows[-1] = [now() - step_t0[0]]
        for item in real(*a, **k):
            row.append(now() - step_t0[0])
            yield item
            row.append(now() - step_t0[0])

    compiled.advance_each = timed  # the environment looks it up at each step
    try:
        env = gym.make_vec(
            "biofish/SwimVector-v0",
            num_envs=args.envs,
            vectorization_mode="vector_entry_point",
            threads=args.threads,
        )
        env.reset(seed=0)
        env.action_space.seed(0)
        total = []
        for _ in range(10 + args.steps):
            a = env.action_space.sample()
            rows.append(None)
            step_t0[0] = time.perf_counter()
            env.step(a)
            total.append(time.perf_counter() - step_t0[0])
        env.close()
    finally:
        compiled.advance_each = real
    us = 1e6
    # after the warm-up, the steps that ran a batch of every member
    kept = [
        (r, t) for r, t in zip(rows[10:], total[10:], strict=True) if r and len(r) > 2 * args.envs
    ]
    rows, total = [r for r, _ in kept], [t for _, t in kept]
    print(f"{args.envs} environments, {args.threads} threads: [µs from the start of step]")
    for row, t in kept[: args.show]:
        out = ", ".join(
            f"{h * us:.0f}-{d * us:.0f}" for h, d in zip(row[1::2], row[2::2], strict=True)
        )
        print(f"  batch at {row[0] * us:.0f}; members (handed out-done) {out}; step {t * us:.0f}")
    R = np.array([r[:2] + r[-1:] for r in rows]) * us
    T = np.array(total) * us
    print(
        f"median over {len(T)} steps: batch starts at {np.median(R[:, 0]):.0f}, first member "
        f"out at {np.median(R[:, 1]):.0f}, last done at {np.median(R[:, 2]):.0f}, step "
        f"{np.median(T):.0f} (best {T.min():.0f}: {args.envs / T.min() * us:.0f} env steps/s)"
    )


if __name__ == "__main__":
    main()
