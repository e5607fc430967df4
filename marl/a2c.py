"""A2C baseline on the Conv3D VelocityMap features (the paper's "Conv3D+A2C" comparison row).

Reads top to bottom; hyper-parameters are ``TrainConfig`` fields (``lr``, ``gamma``,
``a2c_rollout``, ``a2c_entropy``, ``a2c_value``, ``grad_clip``, the reward and safety keys).

- One actor-critic shared by the AVs, acting on-policy in ``num_envs`` episodes at once.
- Every ``a2c_rollout`` policy steps: n-step returns ``G_t = r_t + gamma G_{t+1}`` bootstrapped
  with ``V(s_T)`` (0 after a terminal), advantage ``A = G - V(s)``, loss
  ``-log pi(a|s) A + a2c_value (G - V)^2 - a2c_entropy H(pi(.|s))``, Adam.
- Safety prioritizer during training: a sampled action that is unsafe is replaced by a sample of
  the policy restricted to the safe actions (the exploration policy on the safe set); none safe:
  the highest score. The executed action is the one trained on (on-policy).
- The run folder, checkpoints and resume are those of ``marl.run`` (as in ``marl.ddqn``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Callable

import numpy as np
import torch

from .config import TrainConfig

# TrainingDiverged: raised here too (by gradient_step), so callers may catch marl.a2c.TrainingDiverged.
from .ddqn import (
    COLUMNS,
    Checkpointer,
    TrainingDiverged,  # noqa: F401
    closing_run,
    gradient_step,  # noqa: F401
    open_run,
    progress_bar,
    record_ended_episodes,
    restore,
    save_session,
)
from .env import BatchedMARLEnv
from .networks import make_network
from .run import METRICS, MetricsCSV, check_grid, load_weights
from .safety import safe_mask

#: the episode metrics on TensorBoard (its interventions are in metrics.csv)
SCALARS = ("return", "crashed", "mission_failed", "distance_travelled_av")
#: the epsilon column of metrics.csv: A2C explores by sampling its policy, not epsilon-greedily
EPSILON = float("nan")


def masked_sample(logits: torch.Tensor, mask: np.ndarray | None, rng: np.random.Generator):
    """Sample from softmax(logits) restricted to ``mask`` (rows with no safe action: unrestricted)."""
    probs = torch.softmax(logits, dim=-1).cpu().numpy().astype(np.float64)
    if mask is not None:
        ok = mask.any(axis=1, keepdims=True)
        probs = np.where(ok & ~mask, 0.0, probs)
    probs /= probs.sum(axis=1, keepdims=True)
    u = rng.random((len(probs), 1))
    return np.minimum((probs.cumsum(axis=1) < u).sum(axis=1), probs.shape[1] - 1)


def train(
    cfg: TrainConfig,
    run: str | Path,
    init_from: str | Path | None = None,
    progress: bool = True,
    log: Callable[[str], None] = print,
    env: BatchedMARLEnv | None = None,
    device: str = "auto",
) -> dict:
    """Train (or resume) the A2C run in ``run``; ``device`` as in ``marl.ddqn.train``."""
    run, device, resume, finished, rng, env = open_run(cfg, run, device, log, env)
    if finished is not None:
        return finished
    net = make_network(cfg.learner, env.obs_shape, device)
    optimizer = torch.optim.Adam(net.parameters(), lr=cfg.learner.lr)
    counters = {"episodes": 0, "env_steps": 0, "grad_steps": 0, "interventions": 0, "resumes": 0, "wall_s": 0.0}
    csv = MetricsCSV(run / METRICS, COLUMNS)
    if resume:
        restore(run, cfg, counters, rng, csv, optimizer, online=net)
        log(f"resumed {run} from its checkpoint at episode {counters['episodes']}; episodes after it are run again")
    else:
        csv.truncate(0)
        if init_from:
            blob = load_weights(Path(init_from) / "model.pt", keys=("state_dict", "grid_key"))
            check_grid(blob["grid_key"], cfg, str(init_from))
            net.load_state_dict(blob["state_dict"])
            log(f"initialised the network from {init_from} (transfer)")

    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(run / "tb"), purge_step=counters["episodes"] if resume else None)

    def checkpoint():
        save_session(run, cfg, counters, rng, optimizer, online=net)

    obs = env.reset(seed=cfg.run.seed + 1_000_003 * counters["resumes"])
    B, A = env.num_envs, env.n_agents
    ep_return = np.zeros((B, A))
    ep_interventions = np.zeros(B, dtype=np.int64)
    saver = Checkpointer(cfg, counters, checkpoint)
    losses: list[float] = []
    bar = progress_bar(progress, cfg, counters, "train a2c")

    def shown(row):
        if bar is not None:
            bar.update(1)

    with closing_run(run, bar, writer, env):
        while counters["episodes"] < cfg.learner.episodes:
            # --- one rollout of a2c_rollout steps ------------------------------------------
            roll_obs, roll_act, roll_rew, roll_done, roll_alive = [], [], [], [], []
            for _ in range(cfg.learner.a2c.rollout):
                alive = env.alive.copy()
                flat = torch.from_numpy(obs.reshape(B * A, *obs.shape[2:])).to(device)
                with torch.inference_mode():
                    logits, _ = net(flat)
                mask = (
                    safe_mask(env.safety_scores().reshape(B * A, 5), cfg.safety.safe_th)
                    if cfg.safety.safe_th > 0
                    else None
                )
                free = masked_sample(logits, None, rng)
                actions = free
                if mask is not None:
                    unsafe = ~mask[np.arange(B * A), free]
                    if unsafe.any():
                        restricted = masked_sample(logits, mask, rng)
                        scores_best = env.safety_scores().reshape(B * A, 5).argmax(axis=1)
                        restricted = np.where(mask.any(axis=1), restricted, scores_best)
                        actions = np.where(unsafe, restricted, free)
                        hit = unsafe.reshape(B, A) & alive
                        counters["interventions"] += int(hit.sum())
                        ep_interventions += hit.sum(axis=1)
                next_obs, reward, done, info = env.step(actions.reshape(B, A))
                roll_obs.append(obs)
                roll_act.append(actions.reshape(B, A))
                roll_rew.append(reward)
                roll_done.append(done | info["ended"][:, None])  # no bootstrapping across episodes
                roll_alive.append(alive)
                ep_return += np.where(alive, reward, 0.0)
                counters["env_steps"] += 1
                record_ended_episodes(
                    info, counters, EPSILON, ep_return, ep_interventions, losses, saver, csv, writer, SCALARS, shown
                )
                obs = next_obs

            # --- n-step returns and the update ---------------------------------------------
            with torch.no_grad():
                _, v_last = net(torch.from_numpy(obs.reshape(B * A, *obs.shape[2:])).to(device))
            G = v_last.cpu().numpy().reshape(B, A)
            returns = []
            for r, d in zip(reversed(roll_rew), reversed(roll_done)):
                G = r + cfg.learner.gamma * G * (1.0 - d)
                returns.append(G)
            returns.reverse()
            keep = np.stack(roll_alive).reshape(-1)
            o = torch.from_numpy(np.stack(roll_obs).reshape(-1, *obs.shape[2:])[keep]).to(device)
            a = torch.from_numpy(np.stack(roll_act).reshape(-1)[keep]).to(device)
            g = torch.from_numpy(np.stack(returns).reshape(-1)[keep].astype(np.float32)).to(device)
            if len(a):
                logits, value = net(o)
                logp = torch.log_softmax(logits, dim=-1)
                adv = (g - value).detach()
                policy_loss = -(logp.gather(1, a[:, None]).squeeze(1) * adv).mean()
                value_loss = ((g - value) ** 2).mean()
                entropy = -(logp.exp() * logp).sum(dim=1).mean()
                loss = policy_loss + cfg.learner.a2c.value * value_loss - cfg.learner.a2c.entropy * entropy
                gradient_step(loss, net, optimizer, cfg, counters, losses, run, step="update")
            saver.tick()
        return saver.finish(run, resume)
