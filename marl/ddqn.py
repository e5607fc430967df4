"""Safety-prioritized multi-agent double DQN (paper, Algorithm 1 with Algorithms 2-3).

Reads top to bottom (CleanRL style); every hyper-parameter is a field of ``marl.config.TrainConfig``.

- Double DQN: ``Target = r + gamma Q(s', argmax_a' Q(s', a'; w); w_hat)``, squared loss,
  Adam; the target network ``w_hat`` is reset every ``target_update`` gradient steps.
- One network shared by the AVs. ``training="semi_sequential"`` (Algorithm 1): agent ``I_i``
  learns and acts with ``w+`` (epsilon-greedy), the others act greedily with the frozen ``w-``;
  after ``n_iterations`` policy steps ``w- <- w+`` and the next agent learns; the target network
  is reset from ``w-``. ``training="simultaneous"``: every agent acts with ``w+`` and the target
  is reset from ``w+`` (plain parameter sharing, for comparison).
- Safety prioritizer: the proposed action of every agent is checked (TTC over ``n_steps``);
  an unsafe proposal is stored as ``(s, a, r_unsafe, terminal)`` and replaced by a safe action
  chosen with the exploration policy on the safe set (``marl.safety.prioritize``).
- Replay buffer of ``buffer_size`` transitions (``marl.replay``: VelocityMap frames stored once,
  exactly as the agent saw them); each mini-batch draws ``rare_fraction`` of its
  samples from the rare transitions (an AV crashed, or a mission was accomplished) so the skewed
  data is balanced. The first ``prefill_episodes`` episodes act at random and only fill it.
- Epsilon decays linearly from ``eps_start`` to ``eps_end`` over ``eps_decay_episodes``
  episodes after the pre-fill.

Resumable: the run folder (``marl.run``) holds a checkpoint of the weights, optimiser, counters
and RNG states (not the replay buffer, which is refilled) written every ``checkpoint_episodes``
episodes or ``checkpoint_seconds`` seconds; running the same command again continues from it.
"""

from __future__ import annotations

import contextlib
import copy
import time
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from torch import nn

from socialdrive.traffic.atomic import atomic_json

from .config import TrainConfig
from .env import BatchedMARLEnv
from .networks import make_network, multiply_accumulates, resolve_device, twin_q
from .replay import make_replay
from .reward import mission_accomplished
from .run import (
    CHECKPOINT,
    DONE,
    METRICS,
    MetricsCSV,
    check_grid,
    finished_run,
    load_checkpoint,
    load_model,
    load_weights,
    plot_learning_curve,
    prepare,
    release_lock,
    rng_state,
    save_checkpoint,
    set_rng_state,
)
from .safety import prioritize, prioritize_agents

COLUMNS = [
    "episode",
    "env_steps",
    "grad_steps",
    "epsilon",
    "return",
    "crashed",
    "mission_failed",
    "distance_travelled_av",
    "interventions",
    "loss",
    "wall_s",
]


class TrainingDiverged(RuntimeError):
    """The loss stopped being finite; the last good checkpoint is kept."""


# ---------------------------------------------------------------------------------------------
# Run bookkeeping (shared with marl.a2c): the run folder, resume, metrics rows, the update step
# ---------------------------------------------------------------------------------------------
def open_run(
    cfg: TrainConfig, run: str | Path, device: str, log: Callable[[str], None], env: BatchedMARLEnv | None = None
):
    """``(run, device, resume, finished, rng, env)``: the run folder (created or checked against
    ``cfg``, locked), the torch device, whether a checkpoint is there to resume, and the summary of
    a run that already trained its episodes (then there is nothing to do, and ``rng`` and ``env``
    are None) or None; then numpy and torch seeded from ``cfg.run.seed`` and the given env or a
    new ``BatchedMARLEnv`` (in that order, so that the same seed gives the same run)."""
    run = Path(run)
    device = resolve_device(device)
    torch.set_num_threads(cfg.run.threads)
    resume = prepare(run, cfg)
    finished = finished_run(run, cfg, resume, log)
    if finished is not None:
        return run, device, resume, finished, None, None
    rng = np.random.default_rng(cfg.run.seed)
    torch.manual_seed(cfg.run.seed)
    return run, device, resume, None, rng, env or BatchedMARLEnv(cfg)


def save_session(
    run: Path, cfg: TrainConfig, counters: dict, rng: np.random.Generator, optimizer, **nets: nn.Module
) -> None:
    """Checkpoint a session: the state of each of ``nets`` (by name; ``online`` is also saved as the
    run's model), the optimiser, the counters and both RNGs; then redraw the learning curve."""
    state = {
        **{name: net.state_dict() for name, net in nets.items()},
        "optimizer": optimizer.state_dict(),
        "counters": dict(counters),
        "numpy_rng": rng_state(rng),
        "torch_rng": torch.get_rng_state(),
    }
    save_checkpoint(run, state, nets["online"].state_dict(), cfg)
    plot_learning_curve(run)


def restore(
    run: Path, cfg: TrainConfig, counters: dict, rng: np.random.Generator, csv: MetricsCSV, optimizer, **nets: nn.Module
) -> dict:
    """Load the run's checkpoint into ``counters``, the RNGs, the optimiser and each of ``nets``
    (by the name it was saved under, see ``save_session``) and drop the metrics rows after it;
    returns the checkpoint."""
    ck = load_checkpoint(run)
    check_grid(ck["grid_key"], cfg, str(run / CHECKPOINT))
    counters.update({k: (float(v) if k == "wall_s" else int(v)) for k, v in ck["counters"].items()})
    set_rng_state(rng, ck["numpy_rng"])
    torch.set_rng_state(ck["torch_rng"])
    counters["resumes"] += 1
    csv.truncate(counters["episodes"])
    for name, net in nets.items():
        net.load_state_dict(ck[name])
    optimizer.load_state_dict(ck["optimizer"])
    return ck


def progress_bar(progress: bool, cfg: TrainConfig, counters: dict, desc: str):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=cfg.learner.episodes, initial=counters["episodes"], desc=desc, unit="ep", dynamic_ncols=True)


class Checkpointer:
    """Saves with ``save()`` every ``checkpoint_episodes`` episodes or ``checkpoint_seconds``
    seconds, and keeps ``counters["wall_s"]``: training time summed over the sessions of the run."""

    def __init__(self, cfg: TrainConfig, counters: dict, save: Callable[[], None]):
        self.cfg, self.counters, self.save = cfg, counters, save
        self.start = self.last_save = time.monotonic()
        self.wall0 = counters["wall_s"]
        self.next_save_ep = counters["episodes"] + cfg.run.checkpoint_episodes

    def wall_s(self) -> float:
        return round(self.wall0 + time.monotonic() - self.start, 2)

    def tick(self) -> None:
        now = time.monotonic()
        self.counters["wall_s"] = self.wall0 + now - self.start
        if self.counters["episodes"] >= self.next_save_ep or now - self.last_save >= self.cfg.run.checkpoint_seconds:
            self.save()
            self.last_save, self.next_save_ep = now, self.counters["episodes"] + self.cfg.run.checkpoint_episodes

    def finish(self, run: Path, resume: bool) -> dict:
        """The last checkpoint and ``done.json``: the summary of the complete run."""
        self.save()
        summary = {"resumed": resume, "complete": True, **self.counters}
        atomic_json(summary, run / DONE, sort_keys=True, default=float)
        return summary


def episode_row(
    counters: dict,
    metrics: dict | None,
    epsilon: float,
    ep_return: np.ndarray,
    interventions,
    losses: list[float],
    wall_s: float,
) -> dict:
    """Count the episode that just ended in ``counters`` and return its metrics row (``COLUMNS``);
    ``ep_return`` holds each AV's return, ``losses`` the updates since the last rows."""
    m = metrics or {}
    counters["episodes"] += 1
    return {
        "episode": counters["episodes"],
        "env_steps": counters["env_steps"],
        "grad_steps": counters["grad_steps"],
        "epsilon": epsilon,
        "return": float(ep_return.mean()),
        "crashed": int(bool(m.get("crashed", False))),
        "mission_failed": int(bool(m.get("mission_failed", False))),
        "distance_travelled_av": float(m.get("distance_travelled_av", float("nan"))),
        "interventions": int(interventions),
        "loss": float(np.mean(losses)) if losses else float("nan"),
        "wall_s": wall_s,
    }


#: the episode metrics on TensorBoard
SCALARS = ("return", "crashed", "mission_failed", "distance_travelled_av", "interventions", "epsilon")


def record_ended_episodes(
    info: dict,
    counters: dict,
    epsilon: float,
    ep_return: np.ndarray,
    ep_interventions: np.ndarray,
    losses: list[float],
    saver: Checkpointer,
    csv: MetricsCSV,
    writer,
    scalars: tuple[str, ...],
    on_row: Callable[[dict], None],
) -> None:
    """The metrics row (``episode_row``) of each episode that ended this step, its ``scalars`` on
    TensorBoard, its slot's return and interventions zeroed for the next episode, then
    ``on_row(row)``; the rows go to ``csv`` and ``losses`` starts again for the next ones."""
    rows = []
    for b in np.flatnonzero(info["ended"]):
        row = episode_row(
            counters, info["episode_metrics"][b], epsilon, ep_return[b], ep_interventions[b], losses, saver.wall_s()
        )
        rows.append(row)
        for k in scalars:
            writer.add_scalar(f"episode/{k}", row[k], counters["episodes"])
        ep_return[b], ep_interventions[b] = 0.0, 0
        on_row(row)
    if rows:
        csv.append(rows)
        losses.clear()


def gradient_step(
    loss: torch.Tensor,
    net: nn.Module,
    optimizer,
    cfg: TrainConfig,
    counters: dict,
    losses: list[float],
    run: Path,
    step: str = "gradient step",
) -> None:
    """One Adam step on ``loss`` (gradient norm clipped at ``grad_clip``), counted in ``counters``
    and ``losses``; a loss that is not finite stops training (``TrainingDiverged``)."""
    if not torch.isfinite(loss):
        raise TrainingDiverged(
            f"the loss became {loss.item()} at {step} {counters['grad_steps']} "
            f"(episode {counters['episodes']}); training stopped and the last good checkpoint "
            f"in {run / CHECKPOINT} is kept; lower lr or check the reward weights"
        )
    optimizer.zero_grad()
    loss.backward()
    nn.utils.clip_grad_norm_(net.parameters(), cfg.learner.grad_clip)
    optimizer.step()
    losses.append(float(loss.item()))
    counters["grad_steps"] += 1


def close_run(run: Path, bar, writer, env) -> None:
    if bar is not None:
        bar.close()
    writer.close()
    env.close()
    release_lock(run)


@contextlib.contextmanager
def closing_run(run: Path, bar, writer, env):
    """``close_run`` when the block ends, however it ends (the lock is released on errors too)."""
    try:
        yield
    finally:
        close_run(run, bar, writer, env)


# ---------------------------------------------------------------------------------------------
# Pieces of the algorithm
# ---------------------------------------------------------------------------------------------
def epsilon_at(cfg: TrainConfig, episode: int) -> float:
    """Linear decay from eps_start to eps_end over eps_decay_episodes after the pre-fill."""
    if episode < cfg.learner.prefill_episodes:
        return 1.0
    frac = min(1.0, (episode - cfg.learner.prefill_episodes) / cfg.learner.eps_decay_episodes)
    return cfg.learner.eps_start + frac * (cfg.learner.eps_end - cfg.learner.eps_start)


def q_values(net: nn.Module, obs: np.ndarray, chunk: int = 256) -> np.ndarray:
    """Q values (M, 5) of observations (M, ...): one forward pass per ``chunk`` observations (all
    agents of all episode slots at once at the standard sizes), on the network's device, under
    ``torch.inference_mode`` (no autograd bookkeeping)."""
    device = next(net.parameters()).device if any(True for _ in net.parameters()) else torch.device("cpu")
    with torch.inference_mode():
        out = [
            net(torch.from_numpy(np.ascontiguousarray(obs[i : i + chunk], dtype=np.float32)).to(device)).cpu().numpy()
            for i in range(0, len(obs), chunk)
        ]
    return np.concatenate(out) if out else np.zeros((0, 5), dtype=np.float32)


def td_loss(online: nn.Module, target: nn.Module, batch, gamma: float) -> torch.Tensor:
    """Squared double-DQN error (equations loss2, DDQNtarget); terminal s' (done) gives Target = r."""
    obs, action, reward, nxt, done = batch
    q = online(obs).gather(1, action[:, None]).squeeze(1)
    with torch.no_grad():
        q_next, q_next_target = twin_q(online, target, nxt)
        best = q_next.argmax(dim=1, keepdim=True)
        target_q = reward + gamma * (1.0 - done) * q_next_target.gather(1, best).squeeze(1)
    return ((target_q - q) ** 2).mean()


def gradient_step_macs(net: nn.Module, obs_shape: tuple[int, ...], batch_size: int) -> int:
    """Multiply-adds of one double-DQN gradient step (``td_loss`` and its backward pass) on a
    mini-batch of ``batch_size``: the online network on s forward and back (``3 F - F1``, see
    ``marl.networks.multiply_accumulates``) plus the online and target networks on s' (``2 F``),
    so ``batch_size * (5 F - F1)``. It is fixed by the network, the grid and the batch size: no
    implementation of the same update does fewer dense multiply-adds."""
    macs = multiply_accumulates(net, obs_shape)
    return int(batch_size) * (5 * macs["forward"] - macs["first_layer"])


def select_actions(cfg, online, frozen, obs, alive, learner, eps, rng, scores=None, env=None):
    """Algorithm 1's action choice with the prioritizer: (actions, proposed, intervened), (B, A).

    The prioritizer checks the current state of ``env`` (``cfg.safety.coordination``) or, without
    an env, the given safety ``scores`` (B, A, 5); with neither, or ``safe_th = 0``, it is off."""
    B, A = alive.shape
    flat = obs.reshape(B * A, *obs.shape[2:])
    explorer = np.ones((B, A), dtype=bool)
    if eps >= 1.0:  # pre-fill / full exploration: no forward pass needed
        q = np.zeros((B * A, 5), dtype=np.float32)
    elif cfg.learner.training == "semi_sequential":
        # the learner acts with w+, the others with the frozen w-: one batched pass each
        explorer[:] = False
        explorer[:, learner] = True
        others = np.delete(np.arange(A), learner)
        q = np.zeros((B, A, 5), dtype=np.float32)
        if len(others):
            q[:, others] = q_values(frozen, obs[:, others].reshape(B * len(others), *obs.shape[2:])).reshape(
                B, len(others), 5
            )
        q[:, learner] = q_values(online, obs[:, learner])
        q = q.reshape(B * A, 5)
    else:
        q = q_values(online, flat)
    eps_arr = np.where(explorer, eps, 0.0).ravel()
    proposed = q.argmax(axis=1)
    explore = rng.random(B * A) < eps_arr
    proposed = np.where(explore, rng.integers(0, 5, B * A), proposed)
    if (scores is None and env is None) or cfg.safety.safe_th <= 0:
        return proposed.reshape(B, A), proposed.reshape(B, A), np.zeros((B, A), dtype=bool)
    if env is not None:
        actions, intervened, _ = prioritize_agents(
            env.state,
            proposed.reshape(B, A),
            q.reshape(B, A, 5),
            env.safety,
            env.vm,
            env.agents_index,
            eps_arr.reshape(B, A),
            rng,
            cfg.safety.coordination,
        )
    else:
        actions, intervened = prioritize(proposed, q, scores.reshape(B * A, 5), cfg.safety.safe_th, eps_arr, rng)
    return actions.reshape(B, A), proposed.reshape(B, A), intervened.reshape(B, A) & alive


# ---------------------------------------------------------------------------------------------
# Training
# ---------------------------------------------------------------------------------------------
def train(
    cfg: TrainConfig,
    run: str | Path,
    init_from: str | Path | None = None,
    progress: bool = True,
    log: Callable[[str], None] = print,
    env: BatchedMARLEnv | None = None,
    device: str = "auto",
) -> dict:
    """Train (or resume) the run in folder ``run``; returns a summary dict. ``device``: auto | cpu |
    cuda (auto: CUDA when present) for the networks and replay batches; it is not part of the
    run's config, so a run trained on one device resumes on another."""
    # --- seeding, networks, optimiser -------------------------------------------------------
    run, device, resume, finished, rng, env = open_run(cfg, run, device, log, env)
    if finished is not None:
        return finished
    online = make_network(cfg.learner, env.obs_shape, device)
    frozen, target = copy.deepcopy(online), copy.deepcopy(online)
    optimizer = torch.optim.Adam(online.parameters(), lr=cfg.learner.lr)
    counters = {
        "episodes": 0,
        "env_steps": 0,
        "grad_steps": 0,
        "learner": 0,
        "turn_steps": 0,
        "interventions": 0,
        "unsafe_stored": 0,
        "resumes": 0,
        "wall_s": 0.0,
    }
    csv = MetricsCSV(run / METRICS, COLUMNS)

    if resume:
        restore(run, cfg, counters, rng, csv, optimizer, online=online, frozen=frozen, target=target)
        log(
            f"resumed {run} from its checkpoint at episode {counters['episodes']} "
            f"({counters['grad_steps']} gradient steps); episodes after it are run again"
        )
    else:
        csv.truncate(0)
        if init_from:
            state, _ = load_model(init_from)
            src = load_weights(Path(init_from) / "model.pt", keys=("state_dict", "grid_key"))["grid_key"]
            check_grid(src, cfg, str(init_from))
            online.load_state_dict(state)
            frozen.load_state_dict(state)
            target.load_state_dict(state)
            log(f"initialised the network from {init_from} (transfer)")

    from torch.utils.tensorboard import SummaryWriter

    writer = SummaryWriter(str(run / "tb"), purge_step=counters["episodes"] if resume else None)
    buffer = make_replay(cfg.learner.buffer_size, env.obs_shape, stacked=not env.kinematic, rng=rng, device=device)
    learning_starts = 2 * cfg.learner.batch_size

    def checkpoint():
        save_session(run, cfg, counters, rng, optimizer, online=online, frozen=frozen, target=target)

    # A resumed run starts new episodes (the in-flight ones were lost with the process).
    obs = env.reset(seed=cfg.run.seed + 1_000_003 * counters["resumes"])
    B, A = env.num_envs, env.n_agents
    stream = np.arange(B * A).reshape(B, A)  # replay: one frame stream per agent and slot
    ep_return = np.zeros((B, A))
    ep_interventions = np.zeros(B, dtype=np.int64)
    losses: list[float] = []
    saver = Checkpointer(cfg, counters, checkpoint)
    bar = progress_bar(progress, cfg, counters, "train")

    def shown(row):  # after each finished episode's metrics row
        if losses:
            writer.add_scalar("train/loss", row["loss"], counters["episodes"])
        if bar is not None:
            bar.update(1)
            bar.set_postfix(
                eps=f"{eps:.2f}",
                C=row["crashed"],
                R=f"{row['return']:.1f}",
                buf=buffer.size,
                upd=counters["grad_steps"],
            )

    with closing_run(run, bar, writer, env):
        while counters["episodes"] < cfg.learner.episodes:
            eps = epsilon_at(cfg, counters["episodes"])
            alive = env.alive.copy()
            actions, proposed, intervened = select_actions(
                cfg, online, frozen, obs, alive, counters["learner"], eps, rng, env=env
            )
            next_obs, reward, done, info = env.step(actions)

            # --- store transitions (Algorithm 1: the unsafe pair, then the executed one) ------
            keep = alive.copy()
            if cfg.learner.store == "learner" and cfg.learner.training == "semi_sequential" and eps < 1.0:
                keep[:] = False
                keep[:, counters["learner"]] = alive[:, counters["learner"]]
            g = mission_accomplished(info["post_state"], cfg.reward.mission_window).any(axis=1)
            crashed = info["post_state"].crashed[:, :A]
            rare = crashed | g[:, None]
            unsafe = keep & intervened
            # views of single stacks (obs[mask] would copy every kept stack once more)
            flat_obs, flat_next = (
                obs.reshape(B * A, *obs.shape[2:]),
                info["bootstrap_obs"].reshape(B * A, *obs.shape[2:]),
            )
            if unsafe.any():
                buffer.add(
                    [flat_obs[k] for k in np.flatnonzero(unsafe)],
                    proposed[unsafe],
                    np.full(unsafe.sum(), cfg.safety.r_unsafe),
                    None,
                    np.ones(unsafe.sum(), dtype=bool),
                    np.zeros(unsafe.sum(), dtype=bool),
                    stream[unsafe],
                )
                counters["unsafe_stored"] += int(unsafe.sum())
            kept = np.flatnonzero(keep)
            buffer.add(
                [flat_obs[k] for k in kept],
                actions[keep],
                reward[keep],
                [flat_next[k] for k in kept],
                done[keep],
                rare[keep],
                stream[keep],
            )
            counters["interventions"] += int(intervened.sum())
            ep_interventions += intervened.sum(axis=1)
            ep_return += np.where(alive, reward, 0.0)
            obs = next_obs
            counters["env_steps"] += 1
            counters["turn_steps"] += 1

            # --- gradient steps on w+ ---------------------------------------------------------
            if counters["episodes"] >= cfg.learner.prefill_episodes and buffer.size >= learning_starts:
                for _ in range(cfg.learner.updates_per_step):
                    loss = td_loss(
                        online,
                        target,
                        buffer.sample(cfg.learner.batch_size, cfg.learner.rare_fraction),
                        cfg.learner.gamma,
                    )
                    gradient_step(loss, online, optimizer, cfg, counters, losses, run)
                    if counters["grad_steps"] % cfg.learner.target_update == 0:
                        target.load_state_dict(
                            (frozen if cfg.learner.training == "semi_sequential" else online).state_dict()
                        )

            # --- semi-sequential rotation: w- <- w+, next learner ------------------------------
            if cfg.learner.training == "semi_sequential" and counters["turn_steps"] >= cfg.learner.n_iterations:
                frozen.load_state_dict(online.state_dict())
                counters["learner"] = (counters["learner"] + 1) % A
                counters["turn_steps"] = 0
            elif cfg.learner.training == "simultaneous":
                counters["turn_steps"] = 0

            # --- finished episodes: metrics rows ------------------------------------------------
            record_ended_episodes(
                info, counters, round(eps, 4), ep_return, ep_interventions, losses, saver, csv, writer, SCALARS, shown
            )
            saver.tick()
        return saver.finish(run, resume)
