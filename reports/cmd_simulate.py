"""``socialdrive simulate``: run episodes of a scenario with scripted AVs (``--av-policy``, default
the IDM autopilot) and print C %, MF % (the authors' rule), the completed-mission rate and DT
with 95 % confidence intervals (or one JSON object with ``--json``).

    socialdrive simulate --scenario merge --behavior aggressive --episodes 20 --seed 0 --json
    socialdrive simulate --scenario merge --behavior aggressive --layout paper --av-policy guide
"""
from __future__ import annotations

import json
import math
import sys
from pathlib import Path

from traffic import presets as presets_mod
from traffic.backends import BACKENDS, make_simulator
from traffic.av_policies import AV_POLICIES
from traffic.av_policies import run_episodes as run_policy
from traffic.metrics import summarize
from traffic.scenarios import BEHAVIORS, LAYOUTS, PAPER_COUNTS, SCENARIOS, check_choice

JSON_KEYS = ("episodes", "crash_rate", "crash_rate_ci", "mission_failure_rate", "mission_failure_rate_ci",
             "mission_completed_rate", "mission_completed_rate_ci", "distance_travelled_av", "distance_travelled_av_ci", "distance_travelled_all",
             "distance_travelled_all_ci")


def add_arguments(parser) -> None:
    parser.add_argument("--scenario", required=True, help=f"one of {', '.join(SCENARIOS)}")
    parser.add_argument("--behavior", required=True,
                        help=f"HV behaviour: {', '.join(BEHAVIORS)}, or a preset name of --presets")
    parser.add_argument("--episodes", type=int, default=20, help="number of episodes (default 20)")
    parser.add_argument("--seed", type=int, default=0, help="run seed: episode k uses episode_rng(seed, k)")
    parser.add_argument("--n-avs", type=int, default=4, help="AVs (driven by --av-policy; default 4)")
    parser.add_argument("--n-hvs", type=int, default=None,
                        help="human-driven vehicles incl. an HV mission vehicle (default: dense 18, paper 12)")
    add_layout_arguments(parser)
    parser.add_argument("--av-policy", default="idm",
                        help=f"scripted AVs: {', '.join(AV_POLICIES)} (default idm, the IDM autopilot)")
    parser.add_argument("--backend", default="fast",
                        help=f"one of {', '.join(BACKENDS)} (default fast: it agrees with highway-env, "
                             "see `socialdrive validate-backends`)")
    parser.add_argument("--presets", metavar="FILE", help="presets JSON file (default: the paper's Table 3)")
    parser.add_argument("--mission", default="HV", help="the mission vehicle: HV (default) or AV")
    parser.add_argument("--record", metavar="DIR", help="write one Parquet Trajectory per episode into DIR")
    parser.add_argument("--render", metavar="FILE.gif", help="also write a GIF of the first episode (highway-env)")
    parser.add_argument("--json", action="store_true", help="print exactly one JSON object")


def add_layout_arguments(parser) -> None:
    """``--layout`` and ``--speed-floor`` of ``simulate``."""
    parser.add_argument("--layout", default="dense",
                        help=f"road and start: {', '.join(LAYOUTS)} (default dense; paper: the authors' configuration)")
    parser.add_argument("--speed-floor", type=float, default=0.0,
                        help="no vehicle that has not crashed drives slower [m/s] (default 0: no reversing; "
                             "10: the authors')")


def layout_counts(layout: str, n_hvs: int | None) -> int:
    """``--n-hvs`` or the layout's default."""
    check_choice("layout", layout, LAYOUTS)
    return n_hvs if n_hvs is not None else (PAPER_COUNTS["n_hvs"] if layout == "paper" else 18)


def _check(args) -> None:
    check_choice("scenario", args.scenario, SCENARIOS)
    check_choice("av_policy", args.av_policy, AV_POLICIES)
    args.n_hvs = layout_counts(args.layout, args.n_hvs)
    check_choice("backend", args.backend, BACKENDS)
    check_choice("mission", args.mission, ("HV", "AV"))
    if args.episodes < 1:
        raise ValueError(f"--episodes={args.episodes} must be >= 1")
    if args.seed < 0:
        raise ValueError(f"--seed={args.seed} must be >= 0")
    if args.n_avs < 0 or args.n_hvs < 0:
        raise ValueError(f"--n-avs={args.n_avs} and --n-hvs={args.n_hvs} must be >= 0")
    if args.render and not args.render.lower().endswith(".gif"):
        raise ValueError(f"--render={args.render!r} must name a .gif file")
    if args.record and Path(args.record).exists() and not Path(args.record).is_dir():
        raise ValueError(f"--record={args.record!r} exists and is not a directory")


def _fmt_rate(s: dict, key: str) -> str:
    lo, hi = s[f"{key}_ci"]
    return f"{100 * s[key]:6.1f} %   [{100 * lo:5.1f}, {100 * hi:5.1f}]"


def _fmt_mean(s: dict, key: str, unit: str) -> str:
    if math.isnan(s[key]):
        return "     n/a (no vehicles of this kind)"
    lo, hi = s[f"{key}_ci"]
    return f"{s[key]:8.1f} {unit} [{lo:.1f}, {hi:.1f}]"


def _jsonable(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, (list, tuple)):
        return [_jsonable(x) for x in v]
    return v


def run_episodes(args, presets):
    """Run ``args.episodes`` episodes; their metrics in episode order (trajectories written to
    ``--record``)."""
    # The fast backend steps the episodes as one batch (outcomes do not depend on the batch size).
    num_envs = min(args.episodes, 256) if args.backend == "fast" else 1
    sim = make_simulator(args.scenario, args.behavior, num_envs=num_envs, n_avs=args.n_avs, n_hvs=args.n_hvs,
                         backend=args.backend, seed=args.seed, presets=presets, record=bool(args.record),
                         mission=args.mission, layout=args.layout, speed_floor=args.speed_floor)
    from tqdm import tqdm

    record_dir = Path(args.record) if args.record else None

    def save(k, metrics, trajectory):
        if record_dir is not None and trajectory is not None:
            trajectory.save(record_dir / f"episode_{k:05d}.parquet")

    bar = tqdm(total=args.episodes, desc=f"simulate {args.scenario}/{args.behavior}", unit="ep", file=sys.stderr,
               disable=args.episodes < 10, leave=False)
    try:
        return run_policy(sim, args.episodes, args.av_policy, on_episode=save, progress=bar)
    finally:
        bar.close()
        getattr(sim, "close", lambda: None)()


def run(args) -> int:
    _check(args)
    presets = presets_mod.load(args.presets) if args.presets else None  # "authors": the shipped file
    table = presets if presets is not None else presets_mod.paper()
    if args.behavior != "mixed" and args.behavior not in table:
        raise ValueError(f"unknown behavior {args.behavior!r}; accepted: {', '.join((*table, 'mixed'))}")
    if args.render:
        from traffic import make_env
        from traffic.highway import render_episode

        from traffic.av_policies import policy_actions

        env = make_env(args.scenario, args.behavior, n_avs=args.n_avs, n_hvs=args.n_hvs, presets=presets,
                       mission=args.mission, render_mode="rgb_array", layout=args.layout,
                       speed_floor=args.speed_floor)
        try:
            def policy(obs, info):
                a = policy_actions(args.av_policy, env.traffic_state()) if args.n_avs else None
                return None if a is None else a[0]
            render_episode(env, args.render, seed=args.seed, episode=0, policy=policy)
        finally:
            env.close()
    metrics = run_episodes(args, presets)
    summary = summarize(metrics)
    if args.json:
        out = {k: _jsonable(summary[k]) for k in JSON_KEYS}
        out.update({k: _jsonable(v) for k, v in summary.items() if k not in out})
        out.update({"scenario": args.scenario, "behavior": args.behavior, "seed": args.seed, "n_avs": args.n_avs,
                    "n_hvs": args.n_hvs, "backend": args.backend, "layout": args.layout,
                    "av_policy": args.av_policy, "speed_floor": args.speed_floor})
        print(json.dumps(out))
        return 0
    print(f"{args.scenario} / {args.behavior}: {summary['episodes']} episodes, seed {args.seed}, "
          f"{args.n_avs} AVs ({args.av_policy}) + {args.n_hvs} HVs, layout {args.layout}, backend {args.backend}")
    print(f"  C  (crash rate)        {_fmt_rate(summary, 'crash_rate')}")
    print(f"  MF (mission failure)   {_fmt_rate(summary, 'mission_failure_rate')}  (no decision, or in the last 3 s)")
    print(f"  mission completed      {_fmt_rate(summary, 'mission_completed_rate')}  (physically merged / exited)")
    print(f"  DT AVs                 {_fmt_mean(summary, 'distance_travelled_av', 'm')}")
    print(f"  DT all vehicles        {_fmt_mean(summary, 'distance_travelled_all', 'm')}")
    print(f"  mean speed, all        {_fmt_mean(summary, 'mean_speed_all', 'm/s')}")
    print("  (95 % intervals: Wilson for rates, bootstrap for means)")
    if args.render:
        print(f"  GIF of episode 0: {args.render}")
    if args.record:
        print(f"  trajectories: {args.record}/episode_*.parquet")
    return 0
