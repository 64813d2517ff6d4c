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
from ..exceptions import BackendError, InvalidParameterError, ResetNeeded
from ..resources import human_bytes
from .swim_env import SwimEnv, check_seed

#: Memory of one environment (its models, setup and compiled loop), measured [bytes].
ENV_BYTES = 5_000_000
#: Most environments of one vector environment (2.5 GB of models).
MAX_ENVS = 512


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
        if num_envs > MAX_ENVS:
            raise InvalidParameterError(
                "num_envs",
                num_envs,
                f"at most {MAX_ENVS} (each environment holds its own models, about "
                f"{human_bytes(ENV_BYTES)}: {num_envs} need {human_bytes(num_envs * ENV_BYTES)})",
            )
        if isinstance(threads, bool) or not isinstance(threads, int) or threads < 1:
            raise InvalidParameterError("threads", threads, "an integer >= 1")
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
        self._reset_once = self._closed = False
        if not compiled.has_compiled_controller(self.envs[0].controller):
            raise BackendError(self.envs[0].controller, "the joint law has no compiled form")

    def reset(self, *, seed: Any = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        n = self.num_envs
        if isinstance(seed, (list, tuple)):
            if len(seed) != n:
                raise InvalidParameterError("seed", seed, f"one seed per environment ({n})")
            seeds = [check_seed(f"seed[{i}]", s) for i, s in enumerate(seed)]
        else:
            first = check_seed("seed", seed)
            seeds = [None if first is None else first + i for i in range(n)]
        obs = []
        for i, env in enumerate(self.envs):
            o, _ = env.reset(seed=seeds[i])
            obs.append(o)
        self._done[:] = False
        self._reset_once, self._closed = True, False
        return np.stack(obs), {}

    def close_extras(self, **kwargs: Any) -> None:
        """Close every environment (their compiled loops); :meth:`step` then raises."""
        for env in self.envs:
            env.close()
        self._closed = True

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict]:
        n = self.num_envs
        if self._closed or not self._reset_once:
            raise ResetNeeded(
                "step() on a vector environment that needs reset() "
                f"({'it is closed' if self._closed else 'it was never reset'})"
            )
        single = self.single_action_space.shape
        assert single is not None  # a Box
        shape = (n, *single)
        raw = None if isinstance(actions, (str, bytes, dict)) else np.asarray(actions)
        if raw is None or raw.dtype.kind not in "iuf" or raw.shape != shape:
            got = "" if raw is None else f" (shape {raw.shape}, dtype {raw.dtype})"
            raise InvalidParameterError(
                "actions", repr(actions)[:60] + got, f"a real array of shape {shape}"
            )
        actions = raw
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
