"""Scripted AV policies: baselines and sanity checks for the scenarios (``--av-policy``).

A policy maps the batched ``TrafficState`` to one meta-action per AV (``traffic.state.ACTIONS``),
or to ``None`` for the IDM autopilot:

- ``idle``: IDLE every step (each AV keeps its starting target speed);
- ``faster`` / ``slower``: FASTER / SLOWER every step (up / down the target-speed grid);
- ``idm``: the scripted IDM autopilot (moderate preset, no lane changes);
- ``guide``: a hand-written version of the chapter's guide AV. The rearmost AV in the platoon
  lane slows (SLOWER every step) and so holds the HVs behind it back while the mission vehicle is
  not "in" (merge: still on the ramp / merge lane; exit: not yet on the exit lane), then keeps a
  1.5-3 s time gap to its leader (SLOWER / IDLE / FASTER); the other AVs keep their speed (IDLE). In the ``paper`` merge the merger starts
  beside the HV platoon and, with aggressive HVs, finds no gap unless the platoon is held back.

``run_episodes(sim, episodes, policy)`` plays episodes 0..N-1 of the simulator's seed with a
policy and returns their ``traffic.metrics.episode_metrics`` in episode order.

>>> from socialdrive.traffic import make_simulator
>>> sim = make_simulator("merge", "aggressive", num_envs=2, n_avs=4, n_hvs=12, backend="fast", seed=0,
...                      layout="paper", duration=3)
>>> [m["crashed"] for m in run_episodes(sim, 2, "guide")]
[False, False]
"""

from __future__ import annotations

from typing import Any, Callable

import numpy as np

from .checks import check_choice
from .defaults import DEFAULT_BACKEND, RUN_SEED
from .state import FASTER, IDLE, SLOWER, TrafficState

AV_POLICIES = ("idle", "faster", "slower", "idm", "guide")


def mission_in(state: TrafficState) -> np.ndarray:
    """(B,) whether the mission vehicle is "in": merge: on a main lane; exit: on the exit lane
    (or the mission already resolved, or the mission vehicle crashed / left). Without a mission
    vehicle (the ``highway`` scenario) there is nobody to wait for: always in."""
    lay = state.layout
    if not state.is_mission.any():
        return np.ones(state.num_envs, dtype=bool)
    m = int(np.flatnonzero(state.is_mission)[0])
    lane = state.lane[:, m]
    on_goal = lay.kind.on_goal(lane, lay.aux_lane)
    return on_goal | state.mission_done | state.crashed[:, m] | ~state.present[:, m]


def guide_actions(state: TrafficState) -> np.ndarray:
    """(B, n_avs) actions of the ``guide`` policy (see the module docstring)."""
    n = state.n_avs
    actions = np.full((state.num_envs, n), IDLE, dtype=np.int64)
    if not n:
        return actions
    lay = state.layout
    av_x = np.where(
        state.present[:, :n] & ~state.crashed[:, :n] & (state.lane[:, :n] == lay.platoon_lane), state.x[:, :n], np.inf
    )
    has = np.isfinite(av_x).any(axis=1)
    guide = np.argmin(av_x, axis=1)
    rows = np.flatnonzero(has)
    g = guide[rows]
    # After the merge the guide keeps a 1.5-3 s time gap to its leader (the merger is then just
    # ahead of it, slower than the AVs' top speed: FASTER alone would run into it).
    headway = _time_gap(state, rows, g)
    follow = np.where(headway < GUIDE_HEADWAY[0], SLOWER, np.where(headway > GUIDE_HEADWAY[1], FASTER, IDLE))
    actions[rows, g] = np.where(mission_in(state)[rows], follow, SLOWER)
    return actions


#: [s] The time gap the guide keeps to its leader once the mission vehicle is in.
GUIDE_HEADWAY = (1.5, 3.0)


def _time_gap(state: TrafficState, rows: np.ndarray, vehicles: np.ndarray) -> np.ndarray:
    """Bumper-to-bumper time gap [s] of vehicle ``vehicles[k]`` of slot ``rows[k]`` to the nearest
    present vehicle ahead in its lane (inf without one)."""
    x, lane = state.x[rows], state.lane[rows]
    xi = x[np.arange(len(rows)), vehicles][:, None]
    li = lane[np.arange(len(rows)), vehicles][:, None]
    ahead = state.present[rows] & (lane == li) & (x > xi)
    gap = np.where(ahead, x - xi - state.length, np.inf).min(axis=1)
    return gap / np.maximum(state.speed[rows, vehicles], 1.0)


def policy_actions(policy: str, state: TrafficState) -> np.ndarray | None:
    """The meta-actions (B, n_avs) of a scripted ``policy`` for ``state``; None for ``idm``."""
    check_choice("av_policy", policy, AV_POLICIES)
    if policy == "idm":
        return None
    if policy == "guide":
        return guide_actions(state)
    action = {"idle": IDLE, "faster": FASTER, "slower": SLOWER}[policy]
    return np.full((state.num_envs, state.n_avs), action, dtype=np.int64)


def run_episodes(
    sim, episodes: int, policy: str = "idm", on_episode: Callable[[int, dict, Any], None] | None = None, progress=None
) -> list[dict]:
    """Episodes 0..episodes-1 of ``sim``'s seed (``sim.reset()`` is called) with the AVs driven by
    ``policy``; their metrics in episode order. ``on_episode(k, metrics, trajectory)`` is called as
    each finishes (trajectory None unless the simulator records); ``progress`` a tqdm bar."""
    check_choice("av_policy", policy, AV_POLICIES)
    if int(episodes) != episodes or episodes < 1:
        raise ValueError(f"episodes={episodes!r} must be an integer >= 1")
    state = sim.reset()
    metrics: dict[int, dict] = {}
    while len(metrics) < episodes:
        running = [int(e) for e in state.episode]
        actions = policy_actions(policy, state) if sim.n_avs else None
        state, info = sim.step(actions)
        for b, m in enumerate(info.episode_metrics):
            k = running[b]
            if m is None or k >= episodes or k in metrics:
                continue
            metrics[k] = m
            if on_episode is not None:
                on_episode(k, m, info.trajectories[b] if info.trajectories else None)
            if progress is not None:
                progress.update(1)
    return [metrics[k] for k in range(episodes)]


def run_and_close(
    sim, episodes: int, policy: str = "idm", on_episode: Callable[[int, dict, Any], None] | None = None, progress=None
) -> list[dict]:
    """``run_episodes``, then ``sim`` closed (also when an episode raises): a simulator made for
    one run of episodes, whose highway-env slots would otherwise stay open."""
    try:
        return run_episodes(sim, episodes, policy, on_episode=on_episode, progress=progress)
    finally:
        getattr(sim, "close", lambda: None)()


def evaluate_policy(
    policy: str,
    scenario: str,
    behavior,
    episodes: int = 100,
    seed: int = RUN_SEED,
    backend: str = DEFAULT_BACKEND,
    num_envs: int = 64,
    n_avs: int = 4,
    n_hvs: int = 18,
    presets=None,
    episodes_out=None,
    **options,
) -> dict[str, Any]:
    """``traffic.metrics.summarize`` of episodes 0..episodes-1 of ``seed`` with scripted AVs
    (``socialdrive evaluate --av-policy``), plus the share of episodes with a crash involving an
    AV (``av_involved_crash_rate``, the authors' C). ``options``: scenario options (``layout`` ...);
    ``episodes_out``: a ``.parquet`` / ``.csv`` file, one row per episode."""
    from .backends import simulator_for_episodes
    from .metrics import check_episodes_out, episode_table, summarize, write_episode_table

    check_choice("av_policy", policy, AV_POLICIES)
    if episodes_out is not None:
        check_episodes_out(episodes_out)
    sim = simulator_for_episodes(
        scenario, behavior, episodes, num_envs, backend, n_avs=n_avs, n_hvs=n_hvs, seed=seed, presets=presets, **options
    )
    metrics = run_and_close(sim, episodes, policy)
    if episodes_out is not None:
        write_episode_table(episode_table(metrics, seed), episodes_out)
    summary = summarize(metrics)
    av_crash = [any("AV" in k for k in m["collided_kinds"]) for m in metrics]
    summary.update(
        {
            "av_involved_crash_rate": float(np.mean(av_crash)),
            "av_policy": policy,
            "scenario": scenario,
            "behavior": behavior if isinstance(behavior, str) else "custom",
            "seed": seed,
            "backend": backend,
            "n_avs": n_avs,
            "n_hvs": n_hvs,
            **{k: v for k, v in options.items() if isinstance(v, (str, int, float))},
        }
    )
    return summary
