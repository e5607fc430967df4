"""Every scripted AV policy runs on every scenario, the highway one (no mission vehicle) included."""

import pytest

from socialdrive.traffic import make_simulator
from socialdrive.traffic.av_policies import AV_POLICIES, run_episodes
from socialdrive.traffic.scenarios import SCENARIOS


@pytest.mark.parametrize("scenario", SCENARIOS)
@pytest.mark.parametrize("policy", AV_POLICIES)
def test_each_policy_runs_on_each_scenario(scenario, policy):
    sim = make_simulator(scenario, "moderate", num_envs=2, backend="fast", seed=1)
    metrics = run_episodes(sim, 2, policy)
    assert len(metrics) == 2 and all(m["distance_travelled_av"] > 0 for m in metrics)
