"""`traffic.make_env(..., backend="fast")`: the single-episode env on the fast backend gives the
same observations, per-agent rewards, terminations and mission status as the highway env."""

import numpy as np
import pytest

from socialdrive.traffic import make_env


@pytest.mark.parametrize("scenario", ["merge", "exit"])
def test_fast_env_steps_like_the_highway_env(scenario):
    rng = np.random.default_rng(0)
    kw = dict(n_avs=2, n_hvs=10, seed=4)
    highway, fast = make_env(scenario, "mixed", **kw), make_env(scenario, "mixed", backend="fast", **kw)
    assert fast.action_space == highway.action_space
    assert fast.observation_space == highway.observation_space
    obs_h, _ = highway.reset(seed=4, options={"episode": 3})
    obs_f, _ = fast.reset(seed=4, options={"episode": 3})
    np.testing.assert_allclose(obs_f, obs_h)
    steps, done = 0, False
    while not done:
        action = tuple(int(a) for a in rng.integers(0, 5, size=2))
        obs_h, r_h, term_h, trunc_h, info_h = highway.step(action)
        obs_f, r_f, term_f, trunc_f, info_f = fast.step(action)
        steps += 1
        np.testing.assert_allclose(obs_f, obs_h, atol=1e-9)
        assert info_f["agents_rewards"] == info_h["agents_rewards"] and r_f == r_h
        assert info_f["agents_terminated"] == info_h["agents_terminated"]
        assert (term_f, trunc_f) == (term_h, trunc_h)
        assert info_f["mission_status"] == info_h["mission_status"]
        done = term_h or trunc_h
    assert steps > 1
    np.testing.assert_allclose(fast.trajectory().x, highway.trajectory().x, atol=1e-9, equal_nan=True)
    with pytest.raises(RuntimeError, match="call reset"):
        fast.step(None)


def test_fast_env_next_reset_runs_the_next_episode_and_rejects_rendering():
    env = make_env("merge", "moderate", n_avs=1, n_hvs=6, backend="fast", seed=2)
    env.reset()
    env.reset()
    assert env.episode == 1
    with pytest.raises(ValueError, match="does not render"):
        make_env("merge", "moderate", backend="fast", render_mode="rgb_array")
