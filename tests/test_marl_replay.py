"""Replay buffers (marl.replay): what sampling returns is what the agent saw, bit for bit."""

import copy

import numpy as np
import pytest
import torch

from socialdrive.marl import ddqn
from socialdrive.marl.config import load_config
from socialdrive.marl.env import BatchedMARLEnv
from socialdrive.marl.replay import FlatReplay, FrameReplay, make_replay

TINY = [
    "n_avs=2",
    "n_hvs=4",
    "duration=2",
    "num_envs=2",
    "grid_w=16",
    "grid_h=4",
    "frames=3",
    "backend=fast",
    "safe_th=0",
]


def _play(cfg, steps, capacity, stream_ids=True, seed=0):
    """Random actions in the real env, stored as the training loop stores them (an "unsafe" pair
    with s' = None first for some agents); returns the buffer and the reference of every add."""
    env = BatchedMARLEnv(cfg)
    rng = np.random.default_rng(seed)
    buf = FrameReplay(capacity, env.obs_shape, np.random.default_rng(1), frame_capacity=capacity // 2 + 8)
    B, A = env.num_envs, env.n_agents
    stream = np.arange(B * A).reshape(B, A)
    if not stream_ids:  # wrong ids: every transition claims stream 0; data must stay exact
        stream = np.zeros((B, A), dtype=np.int64)
    ref = []
    obs = env.reset(seed=seed)
    boundaries = 0
    for _ in range(steps):
        alive = env.alive.copy()
        actions = rng.integers(0, 5, (B, A))
        nxt, reward, done, info = env.step(actions)
        unsafe = alive & (rng.random((B, A)) < 0.2)
        if unsafe.any():
            buf.add(
                obs[unsafe],
                actions[unsafe],
                np.full(unsafe.sum(), -5.0),
                None,
                np.ones(unsafe.sum(), bool),
                np.zeros(unsafe.sum(), bool),
                stream[unsafe],
            )
            for s in obs[unsafe]:
                ref.append((s.copy(), np.concatenate([s[:, 1:], np.zeros_like(s[:, :1])], axis=1), True))
        boot = info["bootstrap_obs"]
        buf.add(
            obs[alive],
            actions[alive],
            reward[alive],
            boot[alive],
            done[alive],
            np.zeros(alive.sum(), bool),
            stream[alive],
        )
        for s, n, d in zip(obs[alive], boot[alive], done[alive]):
            ref.append((s.copy(), n.copy(), bool(d)))
        if info["ended"].any():
            boundaries += 1
            # at an episode boundary the agent's next state is the final one, not the new episode's first
            b = int(np.flatnonzero(info["ended"])[0])
            assert not np.array_equal(boot[b], nxt[b])
        obs = nxt
        # every transition still held is the one stored, in the ring's order
        for j in range(buf.size):
            g = len(ref) - 1 - ((buf.pos - 1 - j) % buf.capacity)
            s, n = buf.get(j)
            np.testing.assert_array_equal(s, ref[g][0])
            np.testing.assert_array_equal(n, ref[g][1])
            assert bool(buf.done[j]) == ref[g][2]
    env.close()
    return buf, ref, boundaries


@pytest.mark.parametrize("stream_ids", [True, False])
def test_frame_replay_returns_exactly_the_states_the_agent_saw(stream_ids):
    cfg = load_config(profile="smoke", overrides=TINY)
    buf, ref, boundaries = _play(cfg, steps=24, capacity=40, stream_ids=stream_ids)
    assert boundaries >= 2 and len(ref) > buf.capacity  # episode ends and a wrapped ring were seen
    # the frames are shared: far fewer stored than the 2 x F a stacked copy would hold
    if stream_ids:
        assert len(buf.frames) < 2 * buf.capacity
    # sampling returns the same arrays (channels-last tensors of the same values), and draws the
    # indices the way the previous buffer did (rare share with rng.choice, then rng.integers)
    buf.rare[:5] = True
    twin = copy.deepcopy(buf.rng)
    o, a, r, n, d = buf.sample(16, 0.25)
    idx = np.concatenate([twin.choice(np.flatnonzero(buf.rare[: buf.size]), 4), twin.integers(0, buf.size, 12)])
    assert o.is_contiguous(memory_format=torch.channels_last_3d)
    for k, i in enumerate(idx):
        s, nx = buf.get(int(i))
        np.testing.assert_array_equal(o[k].numpy(), s)
        np.testing.assert_array_equal(n[k].numpy(), nx)
        assert a[k].item() == buf.action[i] and d[k].item() == float(buf.done[i]) and r[k].item() == buf.reward[i]


def test_frame_replay_refuses_a_next_state_that_is_not_the_shifted_state():
    rng = np.random.default_rng(0)
    buf = FrameReplay(4, (2, 3, 2, 2), rng)
    s = rng.random((1, 2, 3, 2, 2)).astype(np.float32)
    with pytest.raises(ValueError, match="shifted"):
        buf.add(s, [0], [0.0], rng.random((1, 2, 3, 2, 2)).astype(np.float32), [False], [False])
    flat = make_replay(4, (3, 7), stacked=False, rng=rng)
    assert isinstance(flat, FlatReplay)
    x = rng.random((2, 3, 7)).astype(np.float32)
    flat.add(x, [1, 2], [0.5, 0.25], None, [True, True], [False, False])
    np.testing.assert_array_equal(flat.get(1)[0], x[1])
    with pytest.raises(ValueError, match="empty"):
        make_replay(4, (3, 7), stacked=False, rng=rng).sample(2, 0.0)


def test_training_updates_equal_those_with_whole_stacks_stored(tmp_path, monkeypatch):
    """The frame-sharing buffer changes no update: a run with every stack stored whole (the same
    values in the same memory layout) writes the same losses and weights."""
    cfg = load_config(
        profile="smoke",
        overrides=[
            *TINY,
            "duration=3",
            "episodes=4",
            "prefill_episodes=1",
            "batch_size=8",
            "buffer_size=60",
            "checkpoint_episodes=10",
            "checkpoint_seconds=1000",
            "n_iterations=3",
            "target_update=5",
            "eps_decay_episodes=2",
            "safe_th=1.5",
        ],
    )
    ddqn.train(cfg, tmp_path / "frames", progress=False, log=lambda m: None, device="cpu")

    class WholeStacks(FlatReplay):
        def sample(self, batch_size, rare_fraction):
            o, a, r, n, d = super().sample(batch_size, rare_fraction)
            cl = torch.channels_last_3d
            return o.contiguous(memory_format=cl), a, r, n.contiguous(memory_format=cl), d

    monkeypatch.setattr(ddqn, "make_replay", lambda cap, shape, stacked, rng, device: WholeStacks(cap, shape, rng))
    ddqn.train(cfg, tmp_path / "whole", progress=False, log=lambda m: None, device="cpu")
    rows = [(tmp_path / r / "metrics.csv").read_text().splitlines() for r in ("frames", "whole")]
    strip = lambda lines: [",".join(x.split(",")[:-1]) for x in lines]  # noqa: E731  (drop wall_s)
    assert strip(rows[0]) == strip(rows[1]) and len(rows[0]) >= 5
    a = torch.load(tmp_path / "frames" / "model.pt", weights_only=True)["state_dict"]
    b = torch.load(tmp_path / "whole" / "model.pt", weights_only=True)["state_dict"]
    assert all(torch.equal(a[k], b[k]) for k in a)


def test_bench_fills_a_replay_buffer_like_training():
    from socialdrive.bench.marl import _fill_like_training

    rng = np.random.default_rng(0)
    buf = FrameReplay(120, (2, 3, 2, 4), rng)
    _fill_like_training(buf, (2, 3, 2, 4), rng, episode_steps=5, streams=8)
    assert buf.size == buf.capacity
    # one new frame per transition, two for an episode's first: about 1.2 frames per transition
    held = int((buf.frame_serial > 0).sum())
    assert 1.1 * buf.capacity <= held <= 1.25 * buf.capacity
