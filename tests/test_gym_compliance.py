"""The scenarios as gymnasium envs: registered by ``import socialdrive`` alone, and passing
gymnasium's own ``check_env`` on both backends (infos hold plain values only)."""

import copy
import warnings

import pytest
from gymnasium.utils.env_checker import check_env
from helpers import run_python

from socialdrive import traffic

CHECK_AFTER_IMPORT = """
import warnings
warnings.simplefilter("ignore")
import socialdrive  # the only import: it must register the ids
import gymnasium as gym
from gymnasium.utils.env_checker import check_env
ids = sorted(i for i in gym.registry if i.startswith("socialdrive/"))
assert ids == ["socialdrive/exit-v0", "socialdrive/highway-v0", "socialdrive/merge-v0"], ids
for env_id in ids:
    env = gym.make(env_id, config={"n_avs": 2, "n_hvs": 4, "duration": 3})
    check_env(env.unwrapped, skip_render_check=True)
    print("checked", env_id, env.unwrapped.scenario)
    env.close()
env = gym.make("socialdrive:socialdrive/merge-v0")  # gymnasium's module:id form
print("ok")
"""


def test_import_socialdrive_registers_and_check_env_passes(tmp_path):
    stdout = run_python(CHECK_AFTER_IMPORT, tmp_path)
    lines = stdout.strip().splitlines()
    assert lines == [
        "checked socialdrive/exit-v0 exit",
        "checked socialdrive/highway-v0 highway",
        "checked socialdrive/merge-v0 merge",
        "ok",
    ], stdout


@pytest.mark.parametrize("scenario", ["merge", "exit", "highway"])
def test_fast_env_passes_check_env(scenario):
    env = traffic.make_env(scenario, "moderate", n_avs=2, n_hvs=4, backend="fast", duration=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=True)


INFO_KEYS = {"agents_rewards", "agents_terminated", "mission_status", "crashed", "time", "seed", "episode"}


def _is_plain(value) -> bool:
    """A plain value, or a tuple of them: what gymnasium's checker and vector wrappers compare,
    copy and stack without help (no arrays, whose ``==`` is elementwise, no objects)."""
    if isinstance(value, tuple):
        return all(_is_plain(v) for v in value)
    return value is None or isinstance(value, (bool, int, float, str))


@pytest.mark.parametrize("backend", ["highway", "fast"])
def test_info_values_are_plain_and_the_state_is_reachable(backend):
    env = traffic.make_env("merge", "moderate", n_avs=2, n_hvs=4, backend=backend, seed=0, duration=2)
    obs, first = env.reset(seed=0)
    _, reward, terminated, truncated, second = env.step(None)
    for t, info in enumerate((first, second)):
        assert set(info) == INFO_KEYS
        assert all(_is_plain(v) for v in info.values()), info
        assert info == copy.deepcopy(info)  # compares as a whole, to a bool, without raising
        assert info["time"] == float(t) and info["seed"] == 0 and info["episode"] == 0
        assert info["mission_status"] == "running" and info["crashed"] is False
        assert len(info["agents_rewards"]) == 2 and info["agents_terminated"] == (False, False)
    assert first["agents_rewards"] == (0.0, 0.0)
    # the env's reward is the mean of the AVs' rewards in the info
    assert reward == pytest.approx(sum(second["agents_rewards"]) / 2, abs=1e-12) and reward != 0.0
    assert not terminated and not truncated
    state = env.traffic_state()
    assert state.x.shape == (1, 6) and state.time[0] == pytest.approx(1.0)


def test_infos_are_the_same_on_both_backends():
    """The same seed gives the same infos and rewards, step by step, on both backends."""
    seen = {}
    for backend in ("highway", "fast"):
        env = traffic.make_env("merge", "aggressive", n_avs=2, n_hvs=4, backend=backend, seed=0, duration=4)
        infos = [env.reset(seed=3)[1]]
        done = False
        while not done:
            _, reward, terminated, truncated, info = env.step(None)
            infos.append((reward, info))
            done = terminated or truncated
        seen[backend] = infos
        env.close()
    assert len(seen["highway"]) == 5
    assert seen["highway"] == seen["fast"]
