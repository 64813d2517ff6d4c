"""The Gymnasium environments: the checker, seeded determinism, the head stays unactuated."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import biofish_pin as bf
import biofish_pin.envs


@pytest.mark.parametrize("env_id", ["biofish/Swim-v0", "biofish/SwimTorque-v0"])
def test_checker_passes(env_id):
    env = gym.make(env_id, episode_seconds=2.0)
    check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", ["biofish/Swim-v0", "biofish/SwimTorque-v0"])
def test_same_seed_same_episode(env_id):
    env = gym.make(env_id, episode_seconds=1.0)
    env.action_space.seed(5)
    actions = [env.action_space.sample() for _ in range(8)]

    def episode(seed):
        obs, _ = env.reset(seed=seed)
        out = [obs]
        rewards = []
        for a in actions:
            o, r, *_ = env.step(a)
            out.append(o)
            rewards.append(r)
        return np.array(out), np.array(rewards)

    a1, r1 = episode(11)
    a2, r2 = episode(11)
    b1, _ = episode(12)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(r1, r2)
    assert not np.array_equal(a1[0], b1[0])


def test_head_gets_no_torque_and_bad_actions_are_refused():
    env = gym.make("biofish/SwimTorque-v0", episode_seconds=1.0).unwrapped
    env.reset(seed=0)
    env.step(np.array([5.0, -5.0], np.float32))
    assert np.all(env.setup.actuator.state[:6] == 0.0)
    with pytest.raises(bf.InvalidParameterError, match="action"):
        env.step(np.array([np.nan, 0.0]))
    with pytest.raises(bf.InvalidParameterError, match="action"):
        gym.make("biofish/Swim-v0", action="fins")


def test_vectorised_environments_step():
    envs = gym.make_vec(
        "biofish/Swim-v0", num_envs=2, vectorization_mode="sync", episode_seconds=1.0
    )
    obs, _ = envs.reset(seed=[1, 2])
    assert obs.shape == (2, 12)
    obs, rew, *_ = envs.step(envs.action_space.sample())
    assert obs.shape == (2, 12) and rew.shape == (2,)
    envs.close()
