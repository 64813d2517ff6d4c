"""``biofish/SwimVector-v0``: N swimming environments stepped together on the compiled core.

Each environment is a :class:`~biofish_pin.envs.swim_env.SwimEnv` (same observation, action,
reward, start and seeding); only its control steps run elsewhere.  For every environment the
step's CPG segment (the tail references of its ``action_period``) is computed in Python, then
all N segments run in C++ (:func:`biofish_pin.compiled.advance_batch`) over a thread pool with
the GIL released: the joint-space TDE, the passive head, the actuator and the plant keep their
state from one step to the next exactly as in one long run.  The gait-command action only
(``biofish/SwimTorque-v0`` has no controller to compile); environments that end are reset on
the next step (Gymnasium's next-step autoreset).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import compiled
from ..exceptions import BackendError, InvalidParameterError
from .swim_env import SwimEnv


class SwimVectorEnv(VectorEnv):
    """``num_envs`` :class:`SwimEnv` (gait actions) on the compiled batch.

    Args:
        num_envs: number of environments.
        threads: worker threads of the compiled batch.
        kwargs: passed to each :class:`SwimEnv` (``path``, ``vehicle``, ``episode_seconds``, …).
    """

    metadata = {"autoreset_mode": AutoresetMode.NEXT_STEP}  # noqa: RUF012

    def __init__(self, num_envs: int = 2, threads: int = 2, **kwargs: Any) -> None:
        if isinstance(num_envs, bool) or not isinstance(num_envs, int) or num_envs < 1:
            raise InvalidParameterError("num_envs", num_envs, "an integer >= 1")
        if kwargs.get("action", "gait") != "gait":
            raise InvalidParameterError("action", kwargs["action"], "'gait' (torque: use make_vec)")
        if not compiled.available():
            raise BackendError("the compiled core", "not built: use gymnasium.make_vec instead")
        self.envs = [SwimEnv(**kwargs) for _ in range(num_envs)]
        self.num_envs = num_envs
        self.threads = threads
        self.single_observation_space = self.envs[0].observation_space
        self.single_action_space = self.envs[0].action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self._done = np.zeros(num_envs, dtype=bool)
        if not compiled.has_compiled_controller(self.envs[0].controller):
            raise BackendError(self.envs[0].controller, "the joint law has no compiled form")

    def reset(self, *, seed: Any = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        seeds = (
            seed
            if isinstance(seed, (list, tuple))
            else [None if seed is None else seed + i for i in range(self.num_envs)]
        )
        obs = []
        for i, env in enumerate(self.envs):
            o, _ = env.reset(seed=seeds[i])
            obs.append(o)
        self._done[:] = False
        return np.stack(obs), {}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        actions = np.asarray(actions)
        n = self.num_envs
        obs = np.zeros((n, 12), np.float32)
        rew, term, trunc = np.zeros(n), np.zeros(n, bool), np.zeros(n, bool)
        live = []
        for i, env in enumerate(self.envs):
            if self._done[i]:  # next-step autoreset
                obs[i], _ = env.reset()
                continue
            env.command(actions[i])
            live.append(i)
        segs: dict[str, list] = {"q": [], "v": [], "a": [], "t": [], "s0": []}
        for i in live:
            env = self.envs[i]
            qr, vr, ar = env.segment()
            for key, x in zip("qvat", (qr, vr, ar, env.t), strict=True):
                segs[key].append(x)
            segs["s0"].append(env.s_path)
        if live:
            outs = compiled.advance_batch(
                [self.envs[i].session for i in live],  # type: ignore[misc]
                segs["q"],
                segs["v"],
                segs["a"],
                segs["t"],
                threads=self.threads,
            )
            for i, out, s0 in zip(live, outs.members(), segs["s0"], strict=True):
                obs[i], rew[i], term[i], trunc[i], _ = self.envs[i].advanced(out, s0)
        self._done = term | trunc
        return obs, rew, term, trunc, {}
