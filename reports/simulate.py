"""Episodes of a scenario with scripted AVs: the loop behind ``socialdrive simulate`` and the
backend comparison (``reports.validate``), and the summary ``simulate --json`` prints.

The AVs follow a scripted policy of ``traffic.av_policies`` (``idm``: the IDM autopilot); the
summary holds C %, MF % (the authors' rule), the completed-mission rate and DT with 95 %
confidence intervals (``traffic.metrics.summarize``).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Any

from socialdrive.traffic import presets as presets_mod
from socialdrive.traffic.av_policies import AV_POLICIES, run_and_close
from socialdrive.traffic.backends import BACKENDS, simulator_for_episodes
from socialdrive.traffic.checks import check_choice, check_int
from socialdrive.traffic.defaults import DEFAULT_BACKEND, DEFAULT_LAYOUT, EVAL_SEED, RUN_SEED
from socialdrive.traffic.metrics import check_episodes_out, episode_table, summarize, write_episode_table
from socialdrive.traffic.options import ScenarioOptions
from socialdrive.traffic.scenarios import LAYOUTS, SCENARIOS, default_hv_count

#: the summary's three rates of the paper, C, MF and the completed-mission rate, each with its 95 % CI
RATE_KEYS = (
    "crash_rate",
    "crash_rate_ci",
    "mission_failure_rate",
    "mission_failure_rate_ci",
    "mission_completed_rate",
    "mission_completed_rate_ci",
)

#: the first keys of ``simulate --json``, in this order; the rest of the summary follows
JSON_KEYS = (
    "episodes",
    *RATE_KEYS,
    "distance_travelled_av",
    "distance_travelled_av_ci",
    "distance_travelled_all",
    "distance_travelled_all_ci",
)


def layout_counts(layout: str, n_hvs: int | str | None, traffic: str | None = None) -> int | str:
    """``n_hvs`` or the default number of HVs (``traffic.scenarios.default_hv_count``: dense 18,
    paper the authors' 12, mixed traffic 8-14)."""
    check_choice("layout", layout, LAYOUTS)
    return default_hv_count(layout, traffic) if n_hvs is None else n_hvs


def episode_simulator(
    scenario: str,
    behavior: str,
    episodes: int,
    seed: int = RUN_SEED,
    backend: str = DEFAULT_BACKEND,
    n_avs: int = 4,
    n_hvs: int | None = None,
    num_envs: int | None = None,
    record: bool = False,
    **options,
):
    """The simulator for episodes 0..episodes-1 of ``seed`` (episode k uses ``episode_rng(seed, k)``),
    ``num_envs`` of them at once on the fast backend (``traffic.backends.simulator_for_episodes``),
    with the layout's HV count unless ``n_hvs`` is given. ``options`` are scenario options
    (``presets``, ``layout``, ``mission``, ``speed_floor`` ...); a bad one is a ``ValueError`` here."""
    n_hvs = layout_counts(options.get("layout", "dense"), n_hvs, options.get("traffic"))
    return simulator_for_episodes(
        scenario, behavior, episodes, num_envs, backend, n_avs=n_avs, n_hvs=n_hvs, seed=seed, record=record, **options
    )


def run_episodes(sim, episodes: int, av_policy: str = "idm", on_episode=None, progress=None) -> tuple[list[dict], list]:
    """Episodes 0..episodes-1 of ``sim`` (``episode_simulator``) with the AVs driven by ``av_policy``,
    then ``sim`` closed: (metrics, trajectories) in episode order, trajectories None unless the
    simulator records. ``on_episode(k, metrics, trajectory)`` is called as each finishes,
    ``progress`` is a tqdm bar."""
    trajectories: dict[int, Any] = {}

    def keep(k, metrics, trajectory):
        trajectories[k] = trajectory
        if on_episode is not None:
            on_episode(k, metrics, trajectory)

    metrics = run_and_close(sim, episodes, av_policy, on_episode=keep, progress=progress)
    return metrics, [trajectories.get(k) for k in range(len(metrics))]


def simulated_metrics(
    scenario: str,
    behavior: str,
    episodes: int,
    seed: int,
    backend: str,
    n_avs: int,
    n_hvs: int | str | None,
    av_policy: str = "idm",
    record: bool = False,
    on_episode=None,
    progress=None,
    **options,
) -> list[dict]:
    """The per-episode metrics of ``simulate``'s episodes (``run_episodes``), up to 256 of them in
    one batch of the fast backend (memory; the outcomes do not depend on it)."""
    sim = episode_simulator(
        scenario, behavior, episodes, seed, backend, n_avs, n_hvs, num_envs=256, record=record, **options
    )
    metrics, _ = run_episodes(sim, episodes, av_policy, on_episode=on_episode, progress=progress)
    return metrics


def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def simulate(
    scenario: str,
    behavior: str,
    episodes: int = 20,
    seed: int = RUN_SEED,
    n_avs: int = 4,
    n_hvs: int | str | None = None,
    layout: str = DEFAULT_LAYOUT,
    av_policy: str = "idm",
    backend: str = DEFAULT_BACKEND,
    presets: str | None = None,
    mission: str = "HV",
    record: str | None = None,
    render: str | None = None,
    episodes_out: str | None = None,
    progress: bool | None = None,
    **scenario_options,
) -> dict[str, Any]:
    """Validate the settings, run the episodes and return the summary of ``simulate --json``
    (``JSON_KEYS`` first, non-finite numbers as None, then the settings). ``presets``: a presets
    JSON file (default: the paper's Table 3; its per-field ``spread``, if any, is the drivers'
    heterogeneity); ``record``: a folder for one Parquet ``Trajectory`` per episode; ``render``: a
    GIF of episode 0 (highway-env); ``episodes_out``: a ``.parquet`` / ``.csv`` file, one row per
    episode (``traffic.metrics.episode_table``); ``progress``: a bar on stderr (default: from 10
    episodes on). ``scenario_options``: ``traffic``,
    ``speed_floor``, ``driver_spread``, ``gap_scale``, ``exit_rule`` (``ScenarioOptions``)."""
    check_choice("scenario", scenario, SCENARIOS)
    check_choice("av_policy", av_policy, AV_POLICIES)
    n_hvs = layout_counts(layout, n_hvs, scenario_options.get("traffic"))
    check_choice("backend", backend, BACKENDS)
    check_choice("mission", mission, ("HV", "AV"))
    check_int("--episodes", episodes, low=1)
    check_int("--seed", seed, low=0)
    if n_avs < 0:
        raise ValueError(f"--n-avs={n_avs} must be >= 0")
    if render and not render.lower().endswith(".gif"):
        raise ValueError(f"--render={render!r} must name a .gif file")
    if record and Path(record).exists() and not Path(record).is_dir():
        raise ValueError(f"--record={record!r} exists and is not a directory")
    if episodes_out is not None:
        check_episodes_out(episodes_out)
    presets, spread = load_presets_file(presets)
    table = presets if presets is not None else presets_mod.paper()
    if behavior != "mixed" and behavior not in table:
        raise ValueError(f"unknown behavior {behavior!r}; accepted: {', '.join((*table, 'mixed'))}")
    options = dict(presets=presets, mission=mission, layout=layout, preset_spread=spread, **scenario_options)
    resolved = ScenarioOptions.from_dict(
        {"scenario": scenario, "behavior": behavior, "n_avs": n_avs, "n_hvs": n_hvs, **options}
    )  # every option checked before any work
    if render:
        render_first_episode(scenario, behavior, render, seed, n_avs, n_hvs, av_policy, **options)
    from tqdm import tqdm

    record_dir = Path(record) if record else None

    def save(k, metrics, trajectory):
        if record_dir is not None and trajectory is not None:
            trajectory.save(record_dir / f"episode_{k:05d}.parquet")

    bar = tqdm(
        total=episodes,
        desc=f"simulate {scenario}/{behavior}",
        unit="ep",
        file=sys.stderr,
        disable=episodes < 10 if progress is None else not progress,
        leave=False,
    )
    try:
        metrics = simulated_metrics(
            scenario,
            behavior,
            episodes,
            seed,
            backend,
            n_avs,
            n_hvs,
            av_policy,
            record=bool(record),
            on_episode=save,
            progress=bar,
            **options,
        )
    finally:
        bar.close()
    if episodes_out is not None:
        write_episode_table(episode_table(metrics, seed), episodes_out)
    summary = summarize(metrics)
    out = {k: _jsonable(summary[k]) for k in JSON_KEYS}
    out.update({k: _jsonable(v) for k, v in summary.items() if k not in out})
    out.update(
        {
            "scenario": scenario,
            "behavior": behavior,
            "seed": seed,
            "n_avs": n_avs,
            "n_hvs": n_hvs,
            "backend": backend,
            "layout": layout,
            "av_policy": av_policy,
            "traffic": resolved.resolved_traffic,
            "speed_floor": resolved.resolved_speed_floor,
            "driver_spread": resolved.driver_spread,
        }
    )
    if resolved.road.kind.has_exit_rule:
        out["exit_rule"] = resolved.resolved_exit_rule
    return out


def load_presets_file(path: str | None):
    """(presets, spread) of a presets file (``"authors"``: the shipped one); (None, None) without."""
    if not path:
        return None, None
    doc = presets_mod.read(path)
    return doc["presets"], doc["spread"] or None


def render_first_episode(
    scenario: str, behavior: str, path: str, seed: int, n_avs: int, n_hvs: int, av_policy: str, **options
) -> None:
    """A GIF of episode 0 of ``seed`` on highway-env, the AVs driven by ``av_policy``."""
    from socialdrive.traffic import make_env
    from socialdrive.traffic.av_policies import policy_actions
    from socialdrive.traffic.highway import render_episode

    env = make_env(scenario, behavior, n_avs=n_avs, n_hvs=n_hvs, render_mode="rgb_array", **options)
    try:

        def policy(obs, info):
            a = policy_actions(av_policy, env.traffic_state()) if n_avs else None
            return None if a is None else a[0]

        render_episode(env, path, seed=seed, episode=0, policy=policy)
    finally:
        env.close()


def evaluate_scripted(
    av_policy: str,
    checkpoint: str | None = None,
    scenario: str | None = None,
    behavior: str | None = None,
    presets: str | None = None,
    layout: str | None = None,
    episodes: int = 100,
    seed: int = EVAL_SEED,
    backend: str | None = None,
    num_envs: int = 8,
    episodes_out: str | None = None,
    n_avs: int | None = None,
    n_hvs: int | str | None = None,
    **scenario_changes,
) -> dict[str, Any]:
    """``socialdrive evaluate --av-policy``: scripted AVs in a trained run's configuration
    (``checkpoint``; ``scenario`` / ``behavior`` / ``layout`` / ``presets`` taking precedence),
    else in ``scenario`` (merge) / ``behavior`` (aggressive) / ``layout`` (dense); the keys of
    ``evaluate --json`` (``traffic.av_policies.evaluate_policy``)."""
    from socialdrive.traffic.av_policies import evaluate_policy

    given_avs, given_hvs = n_avs, n_hvs
    n_avs, n_hvs, options = 4, None, {}
    if checkpoint:
        from socialdrive.marl.env import scenario_options
        from socialdrive.marl.run import read_config

        cfg = read_config(checkpoint)
        scenario, behavior = scenario or cfg.scenario_options.scenario, behavior or cfg.scenario_options.behavior
        presets, n_avs, n_hvs = (
            presets or cfg.simulation.presets or None,
            cfg.scenario_options.n_avs,
            cfg.scenario_options.n_hvs,
        )
        options = scenario_options(cfg, testing=True)
        if layout is not None and layout != cfg.scenario_options.layout:
            options.pop("av_target_speeds")  # the other layout's own grid
        if cfg.scenario_options.duration is not None:
            options["duration"] = cfg.scenario_options.duration
    if layout is not None and layout != options.get("layout"):
        options["traffic"] = None  # the other layout's own start rule
    options["layout"] = layout or options.get("layout", DEFAULT_LAYOUT)
    options.update(scenario_changes)
    n_avs = n_avs if given_avs is None else given_avs
    n_hvs = n_hvs if given_hvs is None else given_hvs
    backend = DEFAULT_BACKEND if backend in (None, "auto") else backend
    table, spread = load_presets_file(presets)
    s = evaluate_policy(
        av_policy,
        scenario or "merge",
        behavior or "aggressive",
        episodes=episodes,
        seed=seed,
        backend=backend,
        num_envs=max(num_envs, 64),
        n_avs=n_avs,
        n_hvs=layout_counts(options["layout"], n_hvs, options.get("traffic")),
        presets=table,
        preset_spread=spread,
        episodes_out=episodes_out,
        **options,
    )
    s.update({"checkpoint": checkpoint, "safe_th": 0.0, "interventions_per_episode": 0.0})
    return s
