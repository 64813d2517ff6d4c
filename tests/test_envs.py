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


def test_vector_env_on_the_compiled_core_equals_the_single_env():
    from biofish_pin import compiled

    if not compiled.available():
        pytest.skip("compiled core not built")
    single = gym.make("biofish/Swim-v0", episode_seconds=1.0).unwrapped
    vec = gym.make_vec(
        "biofish/SwimVector-v0",
        num_envs=2,
        vectorization_mode="vector_entry_point",
        episode_seconds=1.0,
    )
    rng = np.random.default_rng(3)
    actions = [np.stack([single.action_space.sample() for _ in range(2)]) for _ in range(6)]
    for a in actions:
        a[:, 0] = rng.uniform(1.2, 2.5, 2)
    obs_v, _ = vec.reset(seed=[7, 8])
    traj_v = [obs_v]
    for a in actions:
        traj_v.append(vec.step(a)[0])
    for i, seed in enumerate((7, 8)):
        obs, _ = single.reset(seed=seed)
        traj = [obs]
        for a in actions:
            traj.append(single.step(a[i])[0])
        np.testing.assert_allclose(
            np.array([t[i] for t in traj_v]), np.array(traj), rtol=1e-6, atol=1e-6
        )
    vec.close()
