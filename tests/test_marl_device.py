"""--device: selection, and a run's identity and checkpoints independent of the device."""

import json

import pytest
import torch
from helpers import smoke_train_argv

from socialdrive import cli
from socialdrive.marl.config import config_document, load_config
from socialdrive.marl.ddqn import train
from socialdrive.marl.networks import make_q_network, resolve_device

TINY = [
    "n_avs=2",
    "n_hvs=4",
    "duration=3",
    "num_envs=2",
    "episodes=2",
    "prefill_episodes=1",
    "batch_size=8",
    "buffer_size=100",
    "grid_w=16",
    "grid_h=4",
    "frames=3",
    "checkpoint_episodes=1",
    "checkpoint_seconds=1000",
    "backend=fast",
    "n_iterations=3",
    "target_update=5",
    "eps_decay_episodes=2",
]


def test_device_selection(monkeypatch):
    assert resolve_device("cpu") == torch.device("cpu")
    with pytest.raises(ValueError, match="accepted: auto, cpu, cuda"):
        resolve_device("tpu")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert resolve_device("auto") == torch.device("cpu") and resolve_device(None) == torch.device("cpu")
    with pytest.raises(ValueError, match="no CUDA device"):
        resolve_device("cuda")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    assert resolve_device("auto") == torch.device("cuda")


def test_network_is_the_same_on_every_device():
    torch.manual_seed(3)
    a = make_q_network("conv3d", (5, 3, 4, 16))
    torch.manual_seed(3)
    b = make_q_network("conv3d", (5, 3, 4, 16), device="cpu")
    x = torch.rand(4, 5, 3, 4, 16)  # a channels-last batch (the replay's) gives the same values
    torch.testing.assert_close(a(x), b(x.contiguous(memory_format=torch.channels_last_3d)))
    assert all(torch.equal(a.state_dict()[k], b.state_dict()[k]) for k in a.state_dict())


def test_a_run_resumes_on_another_device_with_the_same_identity(tmp_path, monkeypatch, capsys):
    run = tmp_path / "run"
    cfg = load_config(profile="smoke", overrides=TINY)
    train(cfg, run, progress=False, log=lambda m: None, device="cpu")
    saved = json.loads((run / "config.json").read_text())
    assert "device" not in saved and saved == json.loads(json.dumps(config_document(cfg)))
    logs = []
    s = train(
        load_config(profile="smoke", overrides=[*TINY, "episodes=3"]),
        run,
        progress=False,
        log=logs.append,
        device="auto",
    )
    assert s["resumes"] == 1 and any("resumed" in m for m in logs)
    # checkpoints are read onto the CPU whatever device wrote them
    ck = torch.load(run / "checkpoint.pt", weights_only=True, map_location="cpu")
    assert all(t.device.type == "cpu" for t in ck["online"].values())
    # the command line: --device, a device that is not there is one line naming it
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    assert cli.main([*smoke_train_argv(tmp_path / "c", *TINY), "--device", "cuda"]) == 2
    assert "no CUDA device" in capsys.readouterr().err
    assert cli.main(["evaluate", "--checkpoint", str(run), "--episodes", "1", "--device", "cpu", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["episodes"] == 1


def test_twin_forward_equals_the_two_networks():
    from socialdrive.marl.networks import twin_q

    shape = (5, 4, 8, 32)
    torch.manual_seed(0)
    a, b = make_q_network("conv3d", shape, device="cpu"), make_q_network("conv3d", shape, device="cpu")
    x = torch.rand(6, *shape).contiguous(memory_format=torch.channels_last_3d)
    with torch.no_grad():
        qa, qb = twin_q(a, b, x)
        torch.testing.assert_close(qa, a(x), rtol=1e-5, atol=1e-6)
        torch.testing.assert_close(qb, b(x), rtol=1e-5, atol=1e-6)
        assert not torch.allclose(qa, qb)
        m = make_q_network("mlp", (9, 7))
        xm = torch.rand(3, 9, 7)
        assert all(torch.equal(u, v) for u, v in zip(twin_q(m, m, xm), (m(xm), m(xm))))
