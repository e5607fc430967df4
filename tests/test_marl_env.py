import math

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

from socialdrive import marl
from socialdrive.marl.config import load_config
from socialdrive.marl.env import BatchedMARLEnv, agent_phis

TINY = dict(n_avs=2, n_hvs=4, duration=5.0, backend="highway", grid_w=32, grid_h=8, frames=3)


def test_passes_the_pettingzoo_parallel_api_test():
    env = marl.parallel_env("merge", "aggressive", **TINY)
    parallel_api_test(env, num_cycles=20)


def test_agents_observations_and_infos():
    env = marl.parallel_env("exit", "moderate", **TINY)
    obs, infos = env.reset(seed=3)
    assert env.possible_agents == ["av_0", "av_1"] and set(obs) == {"av_0", "av_1"}
    assert obs["av_0"].shape == (5, 3, 8, 32) and obs["av_0"].dtype == np.float32
    assert env.observation_space("av_0").contains(obs["av_0"])
    assert infos["av_0"]["safety_scores"].shape == (5,)
    steps = 0
    while env.agents:
        obs, rew, term, trunc, infos = env.step({a: 1 for a in env.agents})
        steps += 1
        assert all(isinstance(r, float) for r in rew.values())
    assert steps <= 5
    assert any("episode_metrics" in i for i in infos.values())


def test_default_observation_is_the_cpu_grid():
    """The default stack is (channels, frames, H, W) = (5, 10, 16, 128), and the env's
    observations are that stack for each slot and agent: (num_envs, n_avs, 5, 10, 16, 128)."""
    from socialdrive.marl.env import observation_shape

    cfg = load_config(overrides=["n_avs=2", "n_hvs=4", "num_envs=2", "backend=fast", "duration=2"])
    assert observation_shape(cfg) == (5, 10, 16, 128)
    env = BatchedMARLEnv(cfg)
    obs = env.reset(seed=0)
    assert obs.shape == (2, 2, 5, 10, 16, 128) and obs.dtype == np.float32
    # at reset the stack holds one frame, the newest (the last along the frame axis): the earlier
    # frames are blank, and in the newest the ego (channel 0) and the road layout (channel 4) are drawn
    assert not obs[:, :, :, :-1].any()
    assert obs[:, :, 0, -1].any(axis=(-2, -1)).all() and obs[:, :, 4, -1].any(axis=(-2, -1)).all()
    assert 0.0 <= obs.min() and obs.max() <= 1.0
    nxt, *_ = env.step(np.ones((2, 2), dtype=int))
    assert nxt.shape == obs.shape
    env.close()


def test_batched_env_bootstrap_observation_is_the_shifted_stack():
    cfg = load_config(overrides=[f"{k}={v}" for k, v in TINY.items()] + ["num_envs=2"])
    env = BatchedMARLEnv(cfg)
    obs = env.reset(seed=0)
    nxt, reward, done, info = env.step(np.ones((2, 2), dtype=int))
    assert reward.shape == (2, 2) and done.shape == (2, 2)
    running = ~info["ended"]
    np.testing.assert_array_equal(info["bootstrap_obs"][running][:, :, :, :-1], obs[running][:, :, :, 1:])
    env.close()


def test_modes_set_the_svo_angles():
    phi = math.pi / 4
    assert agent_phis(load_config(overrides=["mode=AV_S"])).tolist() == [phi] * 4
    assert agent_phis(load_config(overrides=["mode=AV_E"])).tolist() == [0.0] * 4
    assert agent_phis(load_config(overrides=["mode=SAA"])).tolist() == [phi, 0.0, 0.0, 0.0]


def test_unknown_config_key_is_named():
    with pytest.raises(ValueError, match="unknown config key 'gird_w'"):
        marl.parallel_env("merge", "aggressive", gird_w=64)


def test_same_seed_same_episode():
    from pettingzoo.test import parallel_seed_test

    parallel_seed_test(lambda: marl.parallel_env("exit", "mixed", **TINY))


def test_rgb_array_rendering_uses_the_highway_backend():
    env = marl.parallel_env("merge", "moderate", render_mode="rgb_array", **{**TINY, "backend": "auto"})
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3
    env.close()
