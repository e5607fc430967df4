"""The scenarios as gymnasium envs: registered by ``import socialdrive`` alone, and passing
gymnasium's own ``check_env`` on both backends (infos hold plain values only)."""
import subprocess
import sys
import warnings

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import traffic

CHECK_AFTER_IMPORT = """
import warnings
warnings.simplefilter("ignore")
import socialdrive  # the only import: it must register the ids
import gymnasium as gym
from gymnasium.utils.env_checker import check_env
for env_id in ("socialdrive/merge-v0", "socialdrive/exit-v0"):
    env = gym.make(env_id, config={"n_avs": 2, "n_hvs": 4, "duration": 3})
    check_env(env.unwrapped, skip_render_check=True)
    env.close()
env = gym.make("socialdrive:socialdrive/merge-v0")  # gymnasium's module:id form
print("ok")
"""


def test_import_socialdrive_registers_and_check_env_passes(tmp_path):
    out = subprocess.run([sys.executable, "-c", CHECK_AFTER_IMPORT], cwd=tmp_path, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.strip().endswith("ok")


@pytest.mark.parametrize("scenario", ["merge", "exit"])
def test_fast_env_passes_check_env(scenario):
    env = traffic.make_env(scenario, "moderate", n_avs=2, n_hvs=4, backend="fast", duration=3)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        check_env(env, skip_render_check=True)


@pytest.mark.parametrize("backend", ["highway", "fast"])
def test_info_values_are_plain_and_the_state_is_reachable(backend):
    env = traffic.make_env("merge", "moderate", n_avs=2, n_hvs=4, backend=backend, seed=0, duration=2)
    obs, info = env.reset(seed=0)
    for info in (info, env.step(None)[-1]):
        for key, value in info.items():
            flat = np.asarray(value, dtype=object).ravel().tolist() if isinstance(value, tuple) else [value]
            assert all(v is None or isinstance(v, (bool, int, float, str, np.generic)) for v in flat), key
            assert info[key] == value or value != value  # comparable without raising
    state = env.traffic_state()
    assert state.x.shape == (1, 6) and state.time[0] == pytest.approx(1.0)
