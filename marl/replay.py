"""Replay buffers of the double DQN (``marl.ddqn``).

``FrameReplay`` (VelocityMap stacks): a transition ``(s, a, r, s', done)`` of stacks of ``F``
frames shares ``F - 1`` frames with its neighbours in time (``s'`` is ``s`` shifted by one frame,
and ``s`` of the next step is this ``s'``). So each frame is stored once, as float32 (the values
the agent saw, bit for bit: VelocityMap pixels ``1 - beta log(alpha |v|)`` are not exact in
uint8 or float16), and a transition keeps the ``F + 1`` indices of its frames:
``frames[idx[:F]]`` is ``s`` and ``frames[idx[1:]]`` is ``s'``. At the default grid
(5 x 16 x 128) and 8,000 transitions that is about 330 MB instead of 3.3 GB of float32 stacks.

A transition ``continues`` its stream (one agent in one episode slot) when its ``s`` equals the
``s'`` last stored for that stream (checked exactly, so a caller cannot get a wrong state by
passing a wrong stream id); then only the newest frame of ``s'`` is new. Otherwise all its
frames are stored (an all-zero frame, the padding before an episode's first frame, is one
shared row). Frames live in a ring that grows when a new frame would overwrite one a stored
transition still uses.

``FlatReplay`` (kinematic features of the MLP baseline): plain float32 arrays.

Both sample like this: ``round(rare_fraction * batch)`` indices uniformly among the rare
transitions (``rng.choice``), the rest uniformly among all (``rng.integers``), in that order, so a
seed gives the same batches as the buffers these replaced.
"""

from __future__ import annotations

import numpy as np
import torch


class _Transitions:
    """The ring of actions, rewards, done and rare flags shared by both buffers."""

    def __init__(self, capacity: int, rng: np.random.Generator, device: torch.device | str = "cpu"):
        if int(capacity) != capacity or capacity < 1:
            raise ValueError(f"capacity={capacity!r} must be an integer >= 1")
        self.capacity, self.rng, self.device = int(capacity), rng, torch.device(device)
        self.action = np.zeros(self.capacity, dtype=np.int64)
        self.reward = np.zeros(self.capacity, dtype=np.float32)
        self.done = np.zeros(self.capacity, dtype=bool)
        self.rare = np.zeros(self.capacity, dtype=bool)
        self.pos = 0
        self.size = 0

    def _advance(self) -> int:
        i = self.pos
        self.pos = (self.pos + 1) % self.capacity
        self.size = min(self.size + 1, self.capacity)
        return i

    def sample_indices(self, batch_size: int, rare_fraction: float) -> np.ndarray:
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        rare = np.flatnonzero(self.rare[: self.size])
        n_rare = min(int(round(rare_fraction * batch_size)), batch_size) if len(rare) else 0
        return np.concatenate(
            [
                self.rng.choice(rare, n_rare) if n_rare else np.zeros(0, dtype=np.int64),
                self.rng.integers(0, self.size, batch_size - n_rare),
            ]
        )

    def _tensors(self, idx, obs, nxt):
        dev = self.device
        t = lambda a: torch.from_numpy(a).to(dev, non_blocking=True)  # noqa: E731
        return (
            obs.to(dev, non_blocking=True),
            t(self.action[idx]),
            t(self.reward[idx]),
            nxt.to(dev, non_blocking=True),
            t(self.done[idx].astype(np.float32)),
        )


class FlatReplay(_Transitions):
    """Observations stored whole as float32 (the MLP baseline's small feature tables)."""

    def __init__(self, capacity: int, obs_shape: tuple[int, ...], rng: np.random.Generator, device="cpu"):
        super().__init__(capacity, rng, device)
        self.obs = np.zeros((self.capacity, *obs_shape), dtype=np.float32)
        self.next_obs = np.zeros((self.capacity, *obs_shape), dtype=np.float32)

    def add(self, obs, action, reward, next_obs, done, rare, stream=None) -> None:
        for k in range(len(action)):
            i = self._advance()
            self.obs[i] = obs[k]
            self.next_obs[i] = 0.0 if next_obs is None else next_obs[k]
            self.action[i], self.reward[i], self.done[i], self.rare[i] = action[k], reward[k], done[k], rare[k]

    def get(self, i: int):
        """(s, s') of stored transition ``i`` as numpy arrays."""
        return self.obs[i], self.next_obs[i]

    def sample(self, batch_size: int, rare_fraction: float):
        idx = self.sample_indices(batch_size, rare_fraction)
        return self._tensors(idx, torch.from_numpy(self.obs[idx]), torch.from_numpy(self.next_obs[idx]))


class FrameReplay(_Transitions):
    """VelocityMap stacks ``(C, F, H, W)`` kept as frames stored once (see the module docstring).

    ``sample`` returns ``s`` and ``s'`` as float32 tensors (batch, C, F, H, W) whose memory is
    laid out channels-last (``torch.channels_last_3d``: the frames are gathered as
    (batch, F, H, W, C) and viewed), the layout in which the Conv3D's oneDNN kernels train fastest.
    """

    ZERO = 0  # frame serial and row 0: all zeros (the padding before an episode's first frame)

    def __init__(
        self,
        capacity: int,
        obs_shape: tuple[int, int, int, int],
        rng: np.random.Generator,
        device="cpu",
        frame_capacity: int | None = None,
    ):
        super().__init__(capacity, rng, device)
        c, f, h, w = obs_shape
        self.obs_shape, self.n_frames = tuple(obs_shape), f
        # One new frame per continuing transition, F + 1 for one that starts a stream: start at
        # 1.25 frames per transition and grow when needed.
        n = max(int(frame_capacity or self.capacity + self.capacity // 4), 2 * (f + 2))
        self.frames = np.zeros((n, h, w, c), dtype=np.float32)  # channels last
        self.frame_serial = np.full(n, -1, dtype=np.int64)  # the serial each row holds
        self.frame_serial[self.ZERO] = 0
        self.next_serial = 1
        # Transitions hold frame serials (s, then the newest frame of s'); serial q > 0 lives in
        # row 1 + (q - 1) % (rows - 1) while it is in use.
        self.idx = np.zeros((self.capacity, f + 1), dtype=np.int64)
        self.oldest = np.zeros(self.capacity, dtype=np.int64)  # oldest serial each uses
        self._oldest_live = 0  # a lower bound of min(oldest)
        self._streams: dict[int, tuple[np.ndarray, np.ndarray]] = {}  # stream -> (its last s', serials)

    # -- frame ring -----------------------------------------------------------------------------
    def rows(self, serials: np.ndarray) -> np.ndarray:
        """Frame rows of frame serials."""
        serials = np.asarray(serials)
        return np.where(serials > 0, 1 + (serials - 1) % (len(self.frames) - 1), self.ZERO)

    def _live_oldest(self) -> int:
        held = self.oldest[: self.size]
        return int(held.min()) if len(held) else self.next_serial

    def _store_frame(self, frame_chw: np.ndarray) -> int:
        """Serial of a new frame (C, H, W); all-zero frames are serial 0."""
        if not frame_chw.any():
            return self.ZERO
        serial = self.next_serial
        row = int(self.rows(serial))
        old = self.frame_serial[row]
        if old > 0 and old >= self._oldest_live:
            self._oldest_live = self._live_oldest()
            if old >= self._oldest_live:  # still in use: grow the ring instead of overwriting
                self._grow()
                return self._store_frame(frame_chw)
        self.frames[row] = frame_chw.transpose(1, 2, 0)
        self.frame_serial[row] = serial
        self.next_serial += 1
        return serial

    def _grow(self) -> None:
        """A quarter more rows; every held frame moves to its serial's row in the larger ring (the
        held serials are consecutive, fewer than the rows, so none collide)."""
        n_new = len(self.frames) + max(len(self.frames) // 4, 16)
        frames = np.zeros((n_new, *self.frames.shape[1:]), dtype=np.float32)
        serial = np.full(n_new, -1, dtype=np.int64)
        serial[self.ZERO] = 0
        held = np.flatnonzero(self.frame_serial > 0)
        new_rows = 1 + (self.frame_serial[held] - 1) % (n_new - 1)
        frames[new_rows] = self.frames[held]
        serial[new_rows] = self.frame_serial[held]
        self.frames, self.frame_serial = frames, serial

    # -- transitions ----------------------------------------------------------------------------
    def add(self, obs, action, reward, next_obs, done, rare, stream=None) -> None:
        """Store transitions k = 0..M-1: ``obs`` (M, C, F, H, W), ``next_obs`` the same or None
        (a terminal pair, e.g. an unsafe proposal: ``s'`` is then ``s`` shifted with a zero
        frame), ``stream`` (M,) ids of the agent-in-slot each comes from (None: no sharing
        between transitions)."""
        f = self.n_frames
        for k in range(len(action)):
            s = obs[k]
            key = None if stream is None else int(stream[k])
            prev = self._streams.get(key) if key is not None else None
            i = self._advance()  # evicts transition i first: its frames may be reused
            self.oldest[i] = np.iinfo(np.int64).max
            # Reuse the stream's frames when s is its last s' and none was overwritten since.
            if (
                prev is not None
                and np.array_equal(self.frame_serial[self.rows(prev[1])], prev[1])
                and np.array_equal(prev[0], s)
            ):
                serials = prev[1]
            else:
                serials = np.array([self._store_frame(s[:, j]) for j in range(f)], dtype=np.int64)
            self.oldest[i] = min([q for q in serials if q > 0], default=self.next_serial)
            self._oldest_live = min(self._oldest_live, int(self.oldest[i]))
            if next_obs is None:
                last = self.ZERO
            else:
                nxt = next_obs[k]
                if f > 1 and not np.array_equal(nxt[:, :-1], s[:, 1:]):
                    raise ValueError("next_obs must be obs shifted by one frame (the newest frame appended)")
                last = self._store_frame(nxt[:, -1])
                if key is not None:
                    self._streams[key] = (nxt.copy(), np.append(serials[1:], last))
            self.idx[i, :f], self.idx[i, f] = serials, last
            self.action[i], self.reward[i], self.done[i], self.rare[i] = action[k], reward[k], done[k], rare[k]

    def forget_streams(self) -> None:
        """The next transitions start new streams (e.g. after the env was reset)."""
        self._streams.clear()

    def _stack(self, serials: np.ndarray) -> torch.Tensor:
        """(batch, F) frame serials -> (batch, C, F, H, W) float32 tensor, channels-last memory."""
        return torch.from_numpy(self.frames[self.rows(serials)]).permute(0, 4, 1, 2, 3)

    def get(self, i: int):
        """(s, s') of stored transition ``i`` as (C, F, H, W) numpy arrays."""
        rows = self.rows(self.idx[i])
        return (self.frames[rows[:-1]].transpose(3, 0, 1, 2), self.frames[rows[1:]].transpose(3, 0, 1, 2))

    def sample(self, batch_size: int, rare_fraction: float):
        idx = self.sample_indices(batch_size, rare_fraction)
        serials = self.idx[idx]
        return self._tensors(idx, self._stack(serials[:, :-1]), self._stack(serials[:, 1:]))

    @property
    def nbytes(self) -> int:
        return self.frames.nbytes + self.idx.nbytes + self.oldest.nbytes + self.frame_serial.nbytes


def make_replay(capacity: int, obs_shape: tuple[int, ...], stacked: bool, rng: np.random.Generator, device="cpu"):
    """``FrameReplay`` for VelocityMap stacks (``stacked``), else ``FlatReplay``."""
    if stacked:
        return FrameReplay(capacity, obs_shape, rng, device)
    return FlatReplay(capacity, obs_shape, rng, device)
