import json
import math
import signal
import subprocess
import time

import numpy as np
import pytest
import torch
from helpers import (
    SOCIALDRIVE,
    TINY_TRAIN,
    assert_files,
    checkout_env,
    run_cli,
    smoke_train_argv,
    start_quiet,
    wait_until,
)

from socialdrive import cli
from socialdrive.marl import ddqn
from socialdrive.marl.config import TrainConfig, load_config
from socialdrive.marl.ddqn import epsilon_at, select_actions, train
from socialdrive.marl.networks import N_ACTIONS
from socialdrive.marl.replay import make_replay

TINY = [
    *TINY_TRAIN,
    "num_envs=2",
    "episodes=4",
    "checkpoint_episodes=2",
    "backend=highway",
    "n_iterations=3",
    "target_update=5",
    "eps_decay_episodes=2",
]


def tiny(*extra):
    return load_config(profile="smoke", overrides=[*TINY, *extra])


# --- configuration ------------------------------------------------------------------------------
def test_profiles_load_and_paper_is_table_5():
    for name in ("smoke", "standard", "paper"):
        assert isinstance(load_config(profile=name), TrainConfig)
    p = load_config(profile="paper")
    lr = p.learner
    assert (lr.episodes, lr.buffer_size, lr.batch_size, lr.lr, lr.target_update, lr.gamma) == (
        10000,
        8000,
        32,
        5e-4,
        300,
        0.95,
    )
    assert (lr.eps_start, lr.eps_end, lr.prefill_episodes) == (1.0, 0.05, 50)
    assert (p.scenario_options.n_hvs, p.scenario_options.n_avs, p.observation.resolution) == (18, 4, (512, 64))


def test_unknown_keys_are_named():
    # (an unknown key in a config file: tests/test_marl_config.py::test_a_bad_config_file_is_named)
    with pytest.raises(ValueError, match="unknown config key 'sefe_th'"):
        load_config(profile="smoke", overrides=["sefe_th=1"])
    with pytest.raises(ValueError, match="'episodes'"):
        load_config(overrides=["episodes=many"])
    assert load_config(overrides=["phi=pi/4"]).reward.phi == pytest.approx(math.pi / 4)


def test_av_target_speeds_key_parses_and_keeps_old_run_keys():
    cfg = load_config(overrides=["av_target_speeds=0,5,10,15,20,25,30"])
    assert cfg.scenario_options.av_target_speeds == (0.0, 5.0, 10.0, 15.0, 20.0, 25.0, 30.0)
    assert cfg.safety.target_speeds == cfg.scenario_options.av_target_speeds  # the prioritizer plans on the same grid
    assert load_config(overrides={"av_target_speeds": [0, 15, 30]}).scenario_options.av_target_speeds == (
        0.0,
        15.0,
        30.0,
    )
    with pytest.raises(ValueError, match="av_target_speeds"):
        load_config(overrides=["av_target_speeds=0,5,20"])
    with pytest.raises(ValueError, match="av_target_speeds"):
        load_config(overrides=["av_target_speeds=fast"])
    # a field added later is left out of the run identity while it holds the value old runs used,
    # and a run's config.json written before it existed reads back with that value
    assert "av_target_speeds" not in TrainConfig().key_dict()
    assert "av_target_speeds" in cfg.key_dict()
    from socialdrive.marl.config import LATER_FIELDS, from_dict

    old = {k: v for k, v in TrainConfig().to_dict().items() if k not in LATER_FIELDS}
    assert all(from_dict(old).to_dict()[k] == v for k, v in LATER_FIELDS.items())
    with pytest.raises(ValueError, match="social_speed_offset"):
        load_config(overrides=["social_speed_offset=2"])
    # a simulator on another speed grid than the config's (which the prioritizer plans on) is refused
    from socialdrive.marl.env import BatchedMARLEnv
    from socialdrive.traffic import make_simulator

    sim = make_simulator("merge", "moderate", n_avs=2, n_hvs=4, backend="fast", av_target_speeds=(0, 15, 30))
    with pytest.raises(ValueError, match="av_target_speeds"):
        BatchedMARLEnv(tiny("backend=fast"), simulator=sim)


# --- pieces of the learner -------------------------------------------------------------------------
def test_replay_buffer_rebuilds_next_stack_and_balances_rare_transitions():
    rng = np.random.default_rng(0)
    buf = make_replay(100, (5, 3, 2, 4), stacked=True, rng=rng)
    obs = rng.random((50, 5, 3, 2, 4)).astype(np.float32)
    nxt = np.concatenate([obs[:, :, 1:], rng.random((50, 5, 1, 2, 4)).astype(np.float32)], axis=2)
    rare = np.zeros(50, bool)
    rare[:2] = True
    buf.add(obs, np.arange(50) % 5, np.zeros(50), nxt, np.zeros(50, bool), rare)
    o, a, r, n, d = buf.sample(40, rare_fraction=0.5)
    assert o.shape == (40, 5, 3, 2, 4)
    np.testing.assert_allclose(n[:, :, :-1].numpy(), o[:, :, 1:].numpy())
    # the stored next stack round-trips exactly (float32 frames)
    b2 = make_replay(1, (5, 3, 2, 4), stacked=True, rng=rng)
    b2.add(obs[:1], [0], [0.0], nxt[:1], [False], [False])
    np.testing.assert_array_equal(b2.sample(1, 0.0)[3].numpy()[0], nxt[0])
    # balancing: half of each batch from the 2 rare transitions (4 % of the buffer)
    draws = [buf.sample(40, 0.5)[1].numpy() for _ in range(5)]
    assert all(((d == 0) | (d == 1)).sum() >= 20 for d in draws)


def test_epsilon_decays_linearly_after_the_prefill():
    cfg = load_config(overrides=["prefill_episodes=10", "eps_decay_episodes=100", "eps_end=0.05"])
    assert epsilon_at(cfg, 5) == 1.0 and epsilon_at(cfg, 10) == 1.0
    assert epsilon_at(cfg, 60) == pytest.approx(1.0 - 0.5 * 0.95)
    assert epsilon_at(cfg, 110) == pytest.approx(0.05) and epsilon_at(cfg, 5000) == pytest.approx(0.05)


class _Const(torch.nn.Module):
    def __init__(self, best):
        super().__init__()
        self.best = best

    def forward(self, x):
        q = torch.zeros(x.shape[0], N_ACTIONS)
        q[:, self.best] = 1.0
        return q


def test_semi_sequential_learner_uses_w_plus_the_others_frozen_w_minus():
    cfg = load_config(overrides=["training=semi_sequential", "safe_th=0"])
    obs = np.zeros((3, 4, 1), dtype=np.float32)
    alive = np.ones((3, 4), bool)
    rng = np.random.default_rng(0)
    a, _, _ = select_actions(cfg, _Const(3), _Const(4), obs, alive, learner=2, eps=0.0, rng=rng, scores=None)
    assert (a[:, 2] == 3).all() and (np.delete(a, 2, axis=1) == 4).all()
    cfg2 = load_config(overrides=["training=simultaneous", "safe_th=0"])
    a, _, _ = select_actions(cfg2, _Const(3), _Const(4), obs, alive, learner=2, eps=0.0, rng=rng, scores=None)
    assert (a == 3).all()


def test_unsafe_proposals_are_replaced_and_reported():
    cfg = load_config(overrides=["training=simultaneous", "safe_th=1.5"])
    obs = np.zeros((1, 2, 1), dtype=np.float32)
    scores = np.array([[[3, 3, 3, 0.5, 3], [3, 3, 3, 3, 3]]], dtype=float)  # FASTER unsafe for av_0
    a, proposed, hit = select_actions(
        cfg, _Const(3), _Const(3), obs, np.ones((1, 2), bool), 0, 0.0, np.random.default_rng(0), scores
    )
    assert proposed.tolist() == [[3, 3]] and hit.tolist() == [[True, False]] and a[0, 0] != 3 and a[0, 1] == 3


# --- training runs ---------------------------------------------------------------------------------
def test_train_writes_the_run_folder_and_resumes(tmp_path):
    run = tmp_path / "run"
    logs = []
    s = train(tiny(), run, progress=False, log=logs.append)
    assert s["episodes"] >= 4 and s["grad_steps"] > 0
    assert_files(run, "config.json", "checkpoint.pt", "model.pt", "metrics.csv", "learning_curve.png", "done.json")
    assert any((run / "tb").iterdir())
    blob = torch.load(run / "model.pt", weights_only=True)
    assert blob["grid_key"]["grid_w"] == 32
    ck = torch.load(run / "checkpoint.pt", weights_only=True)
    assert {"online", "frozen", "target", "optimizer", "counters", "numpy_rng", "torch_rng"} <= set(ck)
    # the same command with more episodes resumes from the checkpoint and says so
    s2 = train(tiny("episodes=6"), run, progress=False, log=logs.append)
    assert any("resumed" in m for m in logs) and s2["episodes"] >= 6 and s2["resumes"] == 1
    rows = (run / "metrics.csv").read_text().strip().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == list(range(1, len(rows) + 1))
    # a different setting on the same folder is refused, naming the key
    with pytest.raises(ValueError, match="safe_th"):
        train(tiny("episodes=6", "safe_th=0"), run, progress=False, log=logs.append)


def test_training_with_sequential_safety_coordination_and_new_scenario_options(tmp_path):
    cfg = tiny(
        "episodes=2",
        "backend=fast",
        "safety_coordination=sequential",
        "urgent_merge_distance=60",
        "av_target_speeds=0,10,20,30",
    )
    s = train(cfg, tmp_path / "seq", progress=False, log=lambda m: None)
    assert s["episodes"] >= 2
    saved = json.loads((tmp_path / "seq" / "config.json").read_text())
    assert saved["safety_coordination"] == "sequential" and saved["av_target_speeds"] == [0.0, 10.0, 20.0, 30.0]
    with pytest.raises(ValueError, match="sequential"):
        tiny("algorithm=a2c", "safety_coordination=sequential")


def test_nan_loss_stops_with_a_clear_message_and_keeps_the_checkpoint(tmp_path, monkeypatch):
    run = tmp_path / "run"
    train(tiny("episodes=2"), run, progress=False, log=lambda m: None)
    before = (run / "checkpoint.pt").read_bytes()
    monkeypatch.setattr(ddqn, "td_loss", lambda *a, **k: torch.tensor(float("nan"), requires_grad=True))
    with pytest.raises(ddqn.TrainingDiverged, match="loss became nan.*last good checkpoint"):
        train(tiny("episodes=6"), run, progress=False, log=lambda m: None)
    assert (run / "checkpoint.pt").read_bytes() == before
    torch.load(run / "checkpoint.pt", weights_only=True)


def test_checkpoint_of_another_grid_or_architecture_is_refused(tmp_path):
    src = tmp_path / "src"
    train(tiny("episodes=2"), src, progress=False, log=lambda m: None)
    with pytest.raises(ValueError, match="another architecture/grid.*grid_w=32"):
        train(tiny("grid_w=64"), tmp_path / "dst", init_from=src, progress=False, log=lambda m: None)
    with pytest.raises(ValueError, match="architecture='conv3d'"):
        train(tiny("architecture=conv2d"), tmp_path / "dst2", init_from=src, progress=False, log=lambda m: None)
    # the same grid transfers: the new run starts from the source weights
    logs = []
    train(tiny("episodes=1", "prefill_episodes=5"), tmp_path / "dst3", init_from=src, progress=False, log=logs.append)
    assert any("initialised the network from" in m for m in logs)
    a = torch.load(src / "model.pt", weights_only=True)["state_dict"]
    b = torch.load(tmp_path / "dst3" / "model.pt", weights_only=True)["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)  # pre-fill only: no update yet


def test_cli_train_evaluate_json(tmp_path, capsys):
    run = tmp_path / "cli"
    assert cli.main(smoke_train_argv(run, *TINY, "episodes=2")) == 0
    capsys.readouterr()
    evaluate = ("evaluate", "--checkpoint", run, "--episodes", "2")
    code, stdout, _ = run_cli(capsys, *evaluate, "--backend", "highway", "--json", "--safe-th", "1.0")
    assert code == 0
    out = json.loads(stdout)
    for k in ("episodes", "crash_rate", "mission_failure_rate", "distance_travelled_av", "distance_travelled_all"):
        assert k in out and f"{k}_ci" in out or k == "episodes"
    assert out["episodes"] == 2 and out["safe_th"] == 1.0
    assert cli.main(["train", "--profile", "smoke", "--set", "bogus=1", "--out", str(tmp_path / "b")]) == 2
    assert "unknown config key 'bogus'" in capsys.readouterr().err
    # HVs of another presets file: every HV drives one driver (here the paper's conservative one)
    from socialdrive.traffic import presets as tp

    table = tp.paper()
    one = tmp_path / "one.json"
    tp.save({name: table["conservative"] for name in table}, one)
    code, stdout, _ = run_cli(capsys, *evaluate, "--backend", "fast", "--json", "--presets", one)
    assert code == 0 and json.loads(stdout)["presets"] == str(one)
    code, _, err = run_cli(capsys, *evaluate, "--presets", tmp_path / "no.json")
    assert code == 2 and "no.json" in err


def test_cli_render_and_show_observation(tmp_path, capsys):
    run = tmp_path / "r"
    train(tiny("episodes=1"), run, progress=False, log=lambda m: None)
    gif = tmp_path / "ep.gif"
    assert cli.main(["render", "--checkpoint", str(run), "--out", str(gif), "--fps", "1"]) == 0
    import imageio.v2 as imageio

    assert len(imageio.mimread(gif)) >= 2
    png = tmp_path / "obs.png"
    assert (
        cli.main(
            [
                "show-observation",
                "--out",
                str(png),
                "--steps",
                "2",
                "--set",
                "n_avs=2",
                "--set",
                "n_hvs=4",
                "--set",
                "grid_w=64",
                "--set",
                "grid_h=8",
            ]
        )
        == 0
    )
    assert png.read_bytes()[:4] == b"\x89PNG"
    capsys.readouterr()
    assert cli.main(["show-observation", "--out", str(png), "--set", "grid_w=1"]) == 2
    assert "resolution" in capsys.readouterr().err


def test_a2c_baseline_trains(tmp_path):
    from socialdrive.marl import a2c

    s = a2c.train(
        tiny("algorithm=a2c", "episodes=2", "a2c_rollout=2"), tmp_path / "a2c", progress=False, log=lambda m: None
    )
    assert s["grad_steps"] > 0 and (tmp_path / "a2c" / "model.pt").is_file()


@pytest.mark.slow
def test_kill_minus_nine_then_the_same_command_resumes(tmp_path):
    run = tmp_path / "killed"
    cmd = [*SOCIALDRIVE, *smoke_train_argv(run, "backend=highway", "checkpoint_seconds=2", "episodes=40")]
    env = checkout_env()
    p = start_quiet(cmd, env=env)
    wait_until(lambda: (run / "checkpoint.pt").is_file(), time.monotonic() + 120, 0.5)
    time.sleep(3)
    p.send_signal(signal.SIGKILL)
    p.wait()
    saved = torch.load(run / "checkpoint.pt", weights_only=True)["counters"]["episodes"]
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr
    assert f"resumed {run} from its checkpoint at episode {int(saved)}" in out.stderr
    rows = (run / "metrics.csv").read_text().strip().splitlines()[1:]
    assert [int(r.split(",")[0]) for r in rows] == list(range(1, len(rows) + 1)) and len(rows) >= 40
