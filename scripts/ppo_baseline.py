"""The PPO baseline of docs/free_swimming.md: Stable-Baselines3's PPO on the compiled vector
environment, its learning curve, and the trained policy against the zero action.

    pip install 'biofish_pin[rl]'     # Stable-Baselines3 and torch (not in the default lock)
    python scripts/ppo_baseline.py --steps 400000 --out docs/figures/ppo_learning_curve.png

Trains ``PPO("MlpPolicy", SB3SwimVecEnv(8))`` (SB3's defaults, torch on one thread, seed 0),
records the mean episode return of SB3's ``ep_info_buffer`` after every rollout, then runs
``--episodes`` evaluation episodes of the deterministic policy and of the zero action (the
CPG's own gait) from the same seeds.  Writes the figure and a JSON of every number beside it
(``<out>.json``): the curve, each policy's return, cross-track RMS [m] and body lengths swum
per episode (mean and standard deviation), the step count, the wall time and the versions.
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np


def evaluate(env, policy, episodes: int, seed: int) -> dict:
    """Mean and standard deviation of the return, the cross-track RMS [m] and the body lengths
    swum over ``episodes`` first episodes of the environment's members (``policy(obs)`` the
    action; seeds ``seed``, ``seed + 1``, ...)."""
    n = env.num_envs
    rows = []
    for start in range(0, episodes, n):
        env.seed(seed + start)
        obs = env.reset()
        ret, sq, steps, progress = (np.zeros(n) for _ in range(4))
        done_once = np.zeros(n, dtype=bool)
        while not done_once.all():
            obs, reward, done, infos = env.step(policy(obs))
            live = ~done_once
            ret[live] += reward[live]
            for i in np.flatnonzero(live & ~done):  # a finished member's info is its reset's
                sq[i] += infos[i]["cross_track_m"] ** 2
                progress[i] += infos[i]["progress_bl"]
                steps[i] += 1
            done_once |= done
        for i in range(min(n, episodes - start)):
            rows.append((ret[i], np.sqrt(sq[i] / steps[i]), progress[i]))
    a = np.array(rows)
    keys = ("return", "cross_track_rms_m", "body_lengths")
    return {
        k: {"mean": float(a[:, j].mean()), "std": float(a[:, j].std())} for j, k in enumerate(keys)
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=400_000, help="PPO time steps")
    parser.add_argument("--envs", type=int, default=8, help="fish stepped together")
    parser.add_argument("--episodes", type=int, default=16, help="evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="docs/figures/ppo_learning_curve.png")
    args = parser.parse_args()

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import stable_baselines3
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.callbacks import BaseCallback

    import biofish_pin as bf
    from biofish_pin.envs.sb3 import SB3SwimVecEnv

    class Curve(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.points: list[tuple[int, float]] = []

        def _on_rollout_end(self) -> None:
            buf = self.model.ep_info_buffer
            if buf:
                self.points.append((self.num_timesteps, float(np.mean([e["r"] for e in buf]))))

        def _on_step(self) -> bool:
            return True

    env = SB3SwimVecEnv(args.envs)
    env.seed(args.seed)
    model = PPO("MlpPolicy", env, seed=args.seed, verbose=0)
    curve = Curve()
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.steps, callback=curve)
    wall = time.perf_counter() - t0

    def trained(obs):
        return model.predict(obs, deterministic=True)[0]

    def zero(obs):
        return np.zeros((len(obs), *env.action_space.shape), dtype=np.float32)

    seed = 10_000 + args.seed  # evaluation seeds apart from the training's
    result = {
        "steps": int(model.num_timesteps),
        "envs": args.envs,
        "wall_s": wall,
        "curve": curve.points,
        "ppo": evaluate(env, trained, args.episodes, seed),
        "zero_action": evaluate(env, zero, args.episodes, seed),
        "versions": {
            "biofish_pin": bf.__version__,
            "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__,
            "python": platform.python_version(),
        },
    }
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    if curve.points:
        x, y = zip(*curve.points, strict=True)
        ax.plot(np.array(x) / 1e3, y, color="C0", label="PPO (mean of the last 100 episodes)")
    z = result["zero_action"]["return"]
    ax.axhline(z["mean"], color="0.4", ls="--", label=f"zero action ({z['mean']:.2f})")
    ax.set_xlabel("time steps [thousands]")
    ax.set_ylabel("episode return")
    ax.set_title(f"PPO on SB3SwimVecEnv({args.envs}), seed {args.seed}")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    out.with_suffix(".json").write_text(json.dumps(result, indent=2) + "\n")
    for name in ("ppo", "zero_action"):
        r = result[name]
        print(
            f"{name}: return {r['return']['mean']:.2f} ± {r['return']['std']:.2f}, cross-track "
            f"RMS {r['cross_track_rms_m']['mean']:.3f} m, {r['body_lengths']['mean']:.1f} body "
            "lengths per episode"
        )
    print(f"{result['steps']} steps in {wall:.0f} s; {out} and {out.with_suffix('.json')}")


if __name__ == "__main__":
    main()
