"""Stable-Baselines3 on the compiled vector environment (``pip install biofish_pin[rl]``).

:class:`SB3SwimVecEnv` presents a :class:`~biofish_pin.envs.swim_vector.SwimVectorEnv` as
an SB3 ``VecEnv``, so ``PPO("MlpPolicy", SB3SwimVecEnv(8))`` trains on N fish stepped
together in C++.  SB3 resets a finished member within the step that ended it, so the vector
environment runs in Gymnasium's ``SAME_STEP`` autoreset mode.  The terminal observation then
goes to ``infos[i]["terminal_observation"]``, a time-limit end sets
``infos[i]["TimeLimit.truncated"]``, and a finished episode's ``infos[i]["episode"]`` holds
SB3's ``{"r": return, "l": length, "t": seconds since the environment started}`` (what SB3's
``Monitor``/``VecMonitor`` write), so ``PPO``'s ``ep_info_buffer`` and ``ep_rew_mean`` fill
without a ``VecMonitor`` (with one, it adds its own, as it would anyway).

Torch's default thread count halves the environment's speed on a small machine (4,096 PPO
steps: 17.8 s with two threads on 2 cores, 5.2 s with one): ``torch_threads=1`` (the default)
sets ``torch.set_num_threads`` when the environment is made; None leaves torch alone.

Importing this module needs ``stable_baselines3`` (and so ``torch``), which the default
install leaves out.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env import VecEnv

from ..exceptions import InvalidParameterError, ResetNeeded
from .swim_vector import SwimVectorEnv

#: Keys of the vector environment's ``info`` copied into each member's SB3 info dict.
INFO_KEYS = ("cross_track_m", "tail_work_j", "progress_bl", "diverged")


#: Attributes of an environment that ``set_attr`` refuses: the loop's timing and state.
FIXED_ATTRIBUTES = ("dt", "n_inner", "max_steps", "t", "k", "q", "v", "setup", "scenario")


class SB3SwimVecEnv(VecEnv):
    """``num_envs`` swimming fish as one SB3 ``VecEnv`` (module docstring).

    Args:
        num_envs: number of fish.
        threads: worker threads of the compiled batch.
        torch_threads: torch's thread count to set (module docstring; None: leave it).
        kwargs: passed to each :class:`~biofish_pin.envs.swim_env.SwimEnv`.
    """

    def __init__(
        self, num_envs: int = 8, threads: int = 2, torch_threads: int | None = 1, **kwargs: Any
    ) -> None:
        if torch_threads is not None:
            if isinstance(torch_threads, bool) or not isinstance(torch_threads, int):
                raise InvalidParameterError("torch_threads", torch_threads, "None or an int >= 1")
            if torch_threads < 1:
                raise InvalidParameterError("torch_threads", torch_threads, "None or an int >= 1")
            import torch

            torch.set_num_threads(torch_threads)
        self.venv = SwimVectorEnv(
            num_envs, threads=threads, autoreset_mode=AutoresetMode.SAME_STEP, **kwargs
        )
        self._t_start = time.perf_counter()
        self._actions: np.ndarray | None = None
        super().__init__(
            num_envs, self.venv.single_observation_space, self.venv.single_action_space
        )

    def reset(self) -> np.ndarray:
        """Reset every fish (the seeds given to ``seed()``); the observations."""
        seeds = self._seeds if any(s is not None for s in self._seeds) else None
        obs, info = self.venv.reset(seed=seeds)
        self.reset_infos = self._split(info)
        self._reset_seeds()
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Hold the actions for the next :meth:`step_wait`."""
        self._actions = np.asarray(actions)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[dict]]:
        """Step every fish; a finished one is reset at once (SB3's rule)."""
        if self._actions is None:
            raise ResetNeeded(
                "step_wait() before step_async(actions): SB3's order is async then wait"
            )
        obs, rew, term, trunc, info = self.venv.step(self._actions)
        self._actions = None
        infos = self._split(info)
        done = term | trunc
        for i in np.flatnonzero(done):
            infos[i]["terminal_observation"] = info["final_obs"][i]
            infos[i]["TimeLimit.truncated"] = bool(trunc[i] and not term[i])
            for key in ("episode_return", "episode_length"):
                infos[i][key] = info["final_info"][key][i]
            infos[i]["episode"] = {  # SB3's Monitor record: ep_info_buffer reads it
                "r": float(infos[i]["episode_return"]),
                "l": int(infos[i]["episode_length"]),
                "t": round(time.perf_counter() - self._t_start, 6),
            }
        return obs, rew.astype(np.float32), done, infos

    def _split(self, info: dict) -> list[dict]:
        out: list[dict] = [{} for _ in range(self.num_envs)]
        for key in INFO_KEYS:
            if key in info:
                for i in np.flatnonzero(info[f"_{key}"]):
                    out[i][key] = info[key][i].item()
        return out

    def close(self) -> None:
        """Close the vector environment and its compiled loops."""
        self.venv.close()

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        """An attribute of each fish's environment."""
        return [getattr(self.venv.envs[i], attr_name) for i in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        """Set an attribute on each fish's environment (not the loop's timing, which is fixed
        when the environment is made: :data:`FIXED_ATTRIBUTES`)."""
        if attr_name in FIXED_ATTRIBUTES or attr_name.startswith("_"):
            raise InvalidParameterError(
                "attr_name", attr_name, f"an attribute that may change (not {FIXED_ATTRIBUTES})"
            )
        for i in self._get_indices(indices):
            setattr(self.venv.envs[i], attr_name, value)

    def env_method(
        self, method_name: str, *method_args: Any, indices: Any = None, **method_kwargs: Any
    ) -> list[Any]:
        """Call a method of each fish's environment."""
        return [
            getattr(self.venv.envs[i], method_name)(*method_args, **method_kwargs)
            for i in self._get_indices(indices)
        ]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: Any = None) -> list[bool]:
        """False: the members are not Gymnasium-wrapped."""
        return [False for _ in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        """One rgb_array frame per fish (None without a render mode)."""
        frames = self.venv.render()
        return list(frames) if frames is not None else [None] * self.num_envs
