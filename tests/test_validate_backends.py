"""The fast backend against the highway backend (highway-env): exact checks on small scenes,
loose statistics on a few seeds, and the ``socialdrive validate-backends`` command."""

import json

import numpy as np
import pytest
from helpers import run_cli

from socialdrive.reports import validate as backend_validation
from socialdrive.traffic import make_simulator
from socialdrive.traffic.av_policies import run_episodes


def _pair(scenario, behavior, n_avs, n_hvs, seed=0, **config):
    kw = dict(num_envs=1, n_avs=n_avs, n_hvs=n_hvs, seed=seed, **config)
    return (
        make_simulator(scenario, behavior, backend="highway", **kw),
        make_simulator(scenario, behavior, backend="fast", **kw),
    )


def _compare_steps(h, f, actions, tol=1e-6):
    sh, sf = h.reset(), f.reset()
    for a in actions:
        for name in ("x", "y", "speed", "heading"):
            np.testing.assert_allclose(getattr(sf, name), getattr(sh, name), atol=tol, rtol=0, err_msg=name)
        np.testing.assert_array_equal(sf.lane, sh.lane)
        np.testing.assert_array_equal(sf.target_lane, sh.target_lane)
        np.testing.assert_array_equal(sf.crashed, sh.crashed)
        (sh, ih), (sf, if_) = h.step(a), f.step(a)
        if ih.episode_metrics[0] is not None or if_.episode_metrics[0] is not None:
            mh, mf = ih.episode_metrics[0], if_.episode_metrics[0]
            assert mh is not None and mf is not None, "one backend ended the episode, the other not"
            for key in ("crashed", "mission_success", "lane_changes"):
                assert mh[key] == mf[key], key
            for key in ("mean_speed_hv", "distance_travelled_all"):
                assert mf[key] == pytest.approx(mh[key], abs=1e-6), key
            return


def test_single_hv_on_an_empty_road_accelerates_identically():
    h, f = _pair("exit", "moderate", n_avs=0, n_hvs=1, lanes=1, duration=8)
    _compare_steps(h, f, [None] * 8)


def test_car_following_a_leader():
    """One lane: every vehicle follows the one ahead (IDM gaps, approach rates, braking)."""
    h, f = _pair("exit", "aggressive", n_avs=0, n_hvs=4, seed=3, lanes=1, duration=12)
    _compare_steps(h, f, [None] * 12)


def test_av_lane_change_step_by_step():
    """An AV changes lane and speed by meta-actions: lateral controller, speed controller."""
    from socialdrive.traffic.state import FASTER, IDLE, LANE_LEFT, LANE_RIGHT, SLOWER

    h, f = _pair("exit", "moderate", n_avs=1, n_hvs=3, seed=1, lanes=3, duration=10)
    plan = [LANE_RIGHT, IDLE, FASTER, LANE_LEFT, IDLE, SLOWER, LANE_LEFT, IDLE, IDLE, IDLE]
    _compare_steps(h, f, [np.array([[a]]) for a in plan])


def test_av_target_speeds_agree_step_by_step():
    """A wider FASTER / SLOWER grid (down to a stop) means the same on both backends."""
    from socialdrive.traffic.state import FASTER, IDLE, SLOWER

    h, f = _pair(
        "merge", "conservative", n_avs=2, n_hvs=6, seed=4, duration=10, av_target_speeds=(0, 5, 10, 15, 20, 25, 30)
    )
    plan = [SLOWER, SLOWER, IDLE, SLOWER, SLOWER, SLOWER, FASTER, IDLE, SLOWER, IDLE]
    _compare_steps(h, f, [np.array([[a, (a + 1) % 5]]) for a in plan])


@pytest.mark.parametrize("scenario,behavior", [("merge", "aggressive"), ("exit", "mixed")])
def test_full_traffic_with_random_actions_agrees_step_by_step(scenario, behavior):
    h, f = _pair(scenario, behavior, n_avs=4, n_hvs=18, seed=11, duration=8)
    rng = np.random.default_rng(0)
    _compare_steps(h, f, [rng.integers(0, 5, size=(1, 4)) for _ in range(8)])


def test_statistics_agree_on_a_few_seeds():
    result = backend_validation.validate(
        ["merge"], ["moderate"], episodes=3, seed=0, n_avs=4, sle=False, progress=False
    )
    assert len(result["blocks"]) == 2
    for block in result["blocks"]:
        for metric, (kind, tol, floor) in backend_validation.TOLERANCES.items():
            h, f = block["highway"][metric], block["fast"][metric]
            # Loose: a few seeds only (the command itself uses >= 50).
            assert abs(f - h) <= (2 * tol * max(abs(h), floor) if kind == "rel" else 0.34), (block["traffic"], metric)


def test_within_uses_relative_and_absolute_tolerances():
    assert backend_validation.within("mean_speed_hv", 20.0, 20.9)[0]
    assert not backend_validation.within("mean_speed_hv", 20.0, 21.1)[0]
    assert backend_validation.within("crash_rate", 0.10, 0.12)[0]
    assert not backend_validation.within("crash_rate", 0.10, 0.14)[0]
    # Near-zero references: the floor (0.1 per vehicle-minute) keeps the test meaningful.
    assert backend_validation.within("lane_changes_per_vehicle_minute", 0.0, 0.02)[0]
    assert not backend_validation.within("lane_changes_per_vehicle_minute", 0.0, 0.05)[0]


def test_rank_classes():
    got = backend_validation.rank_classes(
        {"aggressive": (2.0, 0.1), "moderate": (1.0, 0.1), "conservative": (0.5, 0.2)}
    )
    assert got == {"aggressive": "aggressive", "moderate": "moderate", "conservative": "conservative"}


def _validate_json(capsys, *flags) -> tuple[int, dict]:
    status, out, _ = run_cli(capsys, "validate-backends", "--episodes", "2", "--no-sle", "--json", *flags)
    return status, json.loads(out)


def test_command_json_and_exit_status(capsys):
    status, out = _validate_json(capsys, "--scenario", "exit", "--behaviors", "conservative", "--n-avs", "0")
    assert out["episodes"] == 2 and len(out["blocks"]) == 1
    # The backends agree on these episodes: every figure within its tolerance, the command says so
    # (exit 0), and the figures are in fact equal (the same episodes, stepped identically).
    assert out["agrees"] is True and status == 0, out["blocks"]
    block = out["blocks"][0]
    assert set(block["highway"]) == set(backend_validation.TOLERANCES)
    assert all(block["agrees"].values()) and block["highway"] == block["fast"], block


def test_command_on_the_paper_layout(capsys):
    """``--layout paper``: the authors' road and start, the same figures on both backends."""
    status, out = _validate_json(capsys, "--scenario", "merge", "--behaviors", "aggressive", "--layout", "paper")
    assert out["layout"] == "paper" and len(out["blocks"]) == 2 and status == 0
    for block in out["blocks"]:
        assert block["highway"] == block["fast"]


@pytest.mark.parametrize(
    "flags,needle",
    {
        "--episodes 0": "--episodes",
        "--scenario roundabout": "scenario",
        "--behaviors reckless": "behavior",
        "--layout sparse": "layout",
    }.items(),
)
def test_command_bad_input(capsys, flags, needle):
    status, _, err = run_cli(capsys, "validate-backends", *flags.split())
    assert status == 2
    assert needle in err and "Traceback" not in err


@pytest.mark.parametrize("backend", ["highway", "fast"])
def test_both_backends_reject_an_uneven_speed_grid(backend):
    with pytest.raises(ValueError, match="evenly spaced"):
        make_simulator("merge", "moderate", n_avs=1, n_hvs=2, backend=backend, av_target_speeds=(0, 5, 20))


def test_urgent_merge_agrees_step_by_step_and_forces_merges():
    """The urgent-merge option means the same on both backends, and near the lane end the mission
    vehicle merges where it would otherwise wait (earlier decisions among aggressive HVs; since
    the lane-end deadlock fix a waiting merger also gets in, later)."""
    for seed in (4, 10):  # seeds in which the urgent rule changes the mission vehicle's path
        rng = np.random.default_rng(1)
        h, f = _pair("merge", "aggressive", n_avs=2, n_hvs=12, seed=seed, duration=20, urgent_merge_distance=60)
        _compare_steps(h, f, [rng.integers(0, 5, size=(1, 2)) for _ in range(20)])
    done = {}
    for d in (0.0, 60.0):
        sim = make_simulator(
            "merge", "aggressive", num_envs=40, n_avs=0, n_hvs=18, backend="fast", seed=3, urgent_merge_distance=d
        )
        done[d] = np.mean([m["mission_decision_time"] for m in run_episodes(sim, 40)])  # slot b: episode b
    assert done[60.0] < done[0.0]
    with pytest.raises(ValueError, match="urgent_merge_distance"):
        make_simulator("merge", "moderate", n_avs=1, n_hvs=2, backend="highway", urgent_merge_distance=-1)
