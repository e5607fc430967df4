"""``kill -9`` in the middle of training, then the same command: it resumes from the last
checkpoint and the run ends with every episode counted once.

The fast member of the kill -9 tests, in the default run: a tiny run on the fast backend (the
slow ones, on the smoke profile's grid and on ablation grids, stay marked slow in
tests/test_marl_train.py and tests/test_ablate.py)."""

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import torch
from helpers import SOCIALDRIVE, TINY_TRAIN, checkout_env, smoke_train_argv, start_quiet, wait_until

EPISODES = 8
# One episode at a time and a checkpoint every 3 episodes: after the first checkpoint (episode 3)
# the next is two whole episodes away, so a kill right after episode 4 lands between checkpoints.
TINY = [*TINY_TRAIN, "num_envs=1", f"episodes={EPISODES}", "checkpoint_episodes=3", "backend=fast"]


def _rows(run: Path) -> list[int]:
    path = run / "metrics.csv"
    if not path.is_file():
        return []
    return [int(line.split(",")[0]) for line in path.read_text().splitlines()[1:] if line.split(",")[0].isdigit()]


def test_kill_9_mid_training_then_the_same_command_resumes(tmp_path):
    run = tmp_path / "killed"
    cmd = [*SOCIALDRIVE, *smoke_train_argv(run, *TINY)]
    env = checkout_env(OMP_NUM_THREADS="1")
    proc = start_quiet(cmd, cwd=tmp_path, env=env)
    try:
        deadline = time.monotonic() + 240
        wait_until(lambda: (run / "checkpoint.pt").is_file() or proc.poll() is not None, deadline, 0.02)
        # let it finish an episode past the checkpoint, so that the kill loses work to redo
        ckpt_rows = len(_rows(run))
        wait_until(lambda: len(_rows(run)) > ckpt_rows or proc.poll() is not None, deadline, 0.02)
        assert proc.poll() is None, "training ended before it could be killed (make the run longer)"
        os.killpg(proc.pid, signal.SIGKILL)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert not (run / "done.json").exists()
    saved = int(torch.load(run / "checkpoint.pt", weights_only=True)["counters"]["episodes"])
    before = _rows(run)
    # killed between checkpoints: the checkpoint of episode 3, and episode 4 (at least) after it
    assert saved == 3 and before[:4] == [1, 2, 3, 4] and len(before) < 6, (saved, before)

    out = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=400)
    assert out.returncode == 0, out.stderr[-3000:]
    assert f"resumed {run} from its checkpoint at episode {saved}" in out.stderr
    # the episodes after the checkpoint were dropped and run again: each episode one row, in order
    assert _rows(run) == list(range(1, EPISODES + 1))
    done = json.loads((run / "done.json").read_text())
    assert done["complete"] and done["resumed"] and done["resumes"] == 1 and done["episodes"] == EPISODES
    torch.load(run / "model.pt", weights_only=True)
