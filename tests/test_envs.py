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
    from biofish_pin.sim.backends import compiled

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
        a[:, 0] = rng.uniform(-0.5, 0.6, 2)  # normalized: 1.2-2.5 Hz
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


def test_compiled_env_step_equals_its_python_loop():
    """The fast path of Swim-v0 (the step's control steps on the compiled core, logged into
    reused arrays) against the environment's own Python loop of the same steps."""
    from biofish_pin.sim.backends import compiled

    if not compiled.available():
        pytest.skip("compiled core not built")
    fast = gym.make("biofish/Swim-v0", episode_seconds=1.0).unwrapped
    slow = gym.make("biofish/Swim-v0", episode_seconds=1.0).unwrapped
    slow._open_session = lambda: None  # the readable reference: Python control steps
    fast.reset(seed=4)
    slow.reset(seed=4)
    assert fast.session is not None and slow.session is None
    rng = np.random.default_rng(0)
    for _ in range(4):
        a = rng.uniform(-0.6, 0.6, 3).astype(np.float32)
        of, rf, *_, inf = fast.step(a)
        os_, rs, *_, ins = slow.step(a)
        np.testing.assert_allclose(of, os_, rtol=1e-6, atol=1e-7)
        assert rf == pytest.approx(rs, rel=1e-6, abs=1e-9)
        assert inf["tail_work_j"] == pytest.approx(ins["tail_work_j"], rel=1e-6, abs=1e-12)


# ---------------------------------------------------------------- the vector API


def _vec(**kw):
    from biofish_pin.sim.backends import compiled

    if not compiled.available():
        pytest.skip("compiled core not built")
    return biofish_pin.envs.SwimVectorEnv(num_envs=3, episode_seconds=0.3, **kw)


@pytest.mark.parametrize("mode", ["NextStep", "SameStep", "Disabled"])
def test_vector_env_follows_each_autoreset_mode_under_gymnasiums_wrappers(mode):
    from gymnasium.vector import AutoresetMode
    from gymnasium.wrappers.vector import RecordEpisodeStatistics

    vec = _vec(autoreset_mode=mode)
    assert vec.metadata["autoreset_mode"] == AutoresetMode(mode)
    env = RecordEpisodeStatistics(vec)
    env.reset(seed=4)
    zero = np.zeros((3, 3), np.float32)
    ends = 0
    for k in range(7):
        if mode == "Disabled" and k in (3, 6):
            env.reset(options={"reset_mask": np.ones(3, bool)})
        obs, rew, term, trunc, info = env.step(zero)
        done = term | trunc
        if done.any():
            ends += 1
            # RecordEpisodeStatistics' episode return is the sum our info reports (SameStep:
            # in final_info, the step info of the ended episode; info is the reset's)
            ours = info["final_info"] if mode == "SameStep" else info
            np.testing.assert_allclose(info["episode"]["r"][done], ours["episode_return"][done])
            assert (info["episode"]["l"][done] == 3).all()
            if mode == "SameStep":
                assert info["_final_obs"][done].all()
                assert not np.array_equal(info["final_obs"][0], obs[0])  # obs is the reset one
        elif mode == "NextStep" and k in (3, 6):
            assert (rew == 0.0).all()  # the reset step after an end: no reward
        assert info["_cross_track_m"].all() or done.any() or k in (3, 6)
    assert ends == 2
    env.close()


def test_reset_mask_resets_only_those_members():
    vec = _vec(autoreset_mode="Disabled")
    vec.reset(seed=[1, 2, 3])
    zero = np.zeros((3, 3), np.float32)
    after, *_ = vec.step(zero)
    obs, info = vec.reset(seed=[9, 9, 9], options={"reset_mask": np.array([False, True, False])})
    np.testing.assert_array_equal(obs[[0, 2]], after[[0, 2]])  # untouched
    assert info["_cross_track_m"].tolist() == [False, True, False]
    with pytest.raises(bf.InvalidParameterError, match="reset_mask"):
        vec.reset(options={"reset_mask": [True, False, True]})
    with pytest.raises(bf.InvalidParameterError, match="reset_mask"):
        vec.reset(options={"reset_mask": np.zeros(3, bool)})
    vec.close()


def test_normalized_actions_map_onto_the_physical_box():
    env = gym.make("biofish/Swim-v0", episode_seconds=1.0).unwrapped
    env.reset(seed=0)
    box = env.physical_action_space
    assert env.action_space.low.tolist() == [-1, -1, -1] and env.action_space.high.tolist() == [
        1,
        1,
        1,
    ]
    np.testing.assert_allclose(env.command(-np.ones(3)), box.low, rtol=1e-6)
    np.testing.assert_allclose(env.command(np.ones(3)), box.high, rtol=1e-6)
    mid = env.command(np.zeros(3))
    np.testing.assert_allclose(mid, 0.5 * (box.low + box.high), rtol=1e-6)
    assert mid[1] > 0 and mid[2] == 0  # zero: swimming straight at mid amplitude
    phys = gym.make("biofish/Swim-v0", normalize_actions=False).unwrapped
    assert phys.action_space == phys.physical_action_space
    assert np.isfinite(env.observation_space.high[6]) and env.observation_space.high[
        6
    ] == np.float32(np.pi)


def test_render_gives_a_top_view():
    env = gym.make("biofish/Swim-v0", episode_seconds=1.0, render_mode="rgb_array")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    frame = env.render()
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8
    assert frame.std() > 5  # not a blank image
    with pytest.raises(bf.InvalidParameterError, match="headless"):
        biofish_pin.envs.SwimEnv(render_mode="human")  # (gym.make wraps rgb_array for it)
    vec = _vec(render_mode="rgb_array")
    vec.reset(seed=0)
    frames = vec.render()
    assert len(frames) == 3 and frames[0].shape == (400, 400, 3)
    vec.close()


def test_async_workers_find_the_environment_by_its_module_qualified_id():
    """A spawned worker never imported biofish_pin: the ``module:id`` form imports it."""
    import subprocess
    import sys

    code = (
        "import gymnasium as gym\n"
        "v = gym.make_vec('biofish_pin.envs:biofish/Swim-v0', num_envs=2,"
        " vectorization_mode='async', vector_kwargs={'context': 'spawn'}, episode_seconds=0.5)\n"
        "obs, _ = v.reset(seed=0)\n"
        "obs, *_ = v.step(v.action_space.sample())\n"
        "v.close()\n"
        "print(obs.shape)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip() == "(2, 12)"


def test_stable_baselines3_trains_on_the_vector_env(tmp_path, monkeypatch):
    """With the ``rl`` extra: SB3's checker on the single env, a few thousand PPO steps."""
    pytest.importorskip("stable_baselines3")
    import tempfile
    import warnings

    # SB3's silent logger makes an SB3-<date> folder in the temporary directory: keep it here
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_checker import check_env as sb3_check
    from stable_baselines3.common.vec_env import VecMonitor

    from biofish_pin.envs.sb3 import SB3SwimVecEnv

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # SB3's warnings (e.g. an unnormalized box) fail it
        sb3_check(biofish_pin.envs.SwimEnv(episode_seconds=1.0), warn=True)
    env = VecMonitor(SB3SwimVecEnv(4, episode_seconds=1.0))
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=2048)
    assert len(model.ep_info_buffer) >= 8  # episodes ended and were reset by SB3's rules
    env.close()


def test_an_environment_says_it_cannot_be_pickled():
    import pickle

    with pytest.raises(TypeError, match=r"cannot be pickled.*biofish_pin\.envs:biofish/Swim-v0"):
        pickle.dumps(biofish_pin.envs.SwimEnv())


def test_the_vector_timeline_benchmark_orders_its_stamps():
    """``benchmarks/vector_env_timeline.py`` runs: per step, the batch starts after the
    gait commands, each member is handed out after the batch starts and done with before
    the next is handed out, and the last before the step returns."""
    import re
    import subprocess
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[1] / "benchmarks" / "vector_env_timeline.py"
    out = subprocess.run(
        [sys.executable, str(script), "--envs", "3", "--steps", "6", "--show", "6"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 0, out.stderr[-2000:]
    steps = [ln for ln in out.stdout.splitlines() if ln.strip().startswith("batch at")]
    assert steps, out.stdout
    for line in steps:
        nums = [int(x) for x in re.findall(r"\d+", line)]
        start, stamps, step = nums[0], nums[1:-1], nums[-1]
        assert len(stamps) == 2 * 3, line
        assert 0 < start <= stamps[0], line
        assert stamps == sorted(stamps) and stamps[-1] <= step, line
    assert "median over" in out.stdout


def test_ppo_fills_its_episode_buffer_without_vecmonitor(tmp_path, monkeypatch):
    """SB3SwimVecEnv writes SB3's ``info["episode"]`` itself: PPO's ep_info_buffer fills with
    the episodes' returns and lengths, no VecMonitor needed (with the ``rl`` extra)."""
    pytest.importorskip("stable_baselines3")
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    from stable_baselines3 import PPO

    from biofish_pin.envs.sb3 import SB3SwimVecEnv

    env = SB3SwimVecEnv(4, episode_seconds=1.0)
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=64, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=1024)
    assert len(model.ep_info_buffer) >= 4
    first = model.ep_info_buffer[0]
    assert set(first) >= {"r", "l", "t"} and first["l"] > 0
    env.close()
