"""``socialdrive simulate``: run episodes of a scenario with scripted AVs (``--av-policy``, default
the IDM autopilot) and print C %, MF % (the authors' rule), the completed-mission rate and DT
with 95 % confidence intervals (or one JSON object with ``--json``).

    socialdrive simulate --scenario merge --behavior aggressive --episodes 20 --seed 0 --json
    socialdrive simulate --scenario merge --behavior aggressive --layout paper --av-policy guide
"""

from __future__ import annotations

import json

from socialdrive.traffic.av_policies import AV_POLICIES
from socialdrive.traffic.backends import BACKENDS
from socialdrive.traffic.defaults import DEFAULT_BACKEND, RUN_SEED
from socialdrive.traffic.scenarios import BEHAVIORS, SCENARIOS

from ._common import add_scenario_arguments, flags, scenario_arguments


def add_arguments(parser) -> None:
    parser.add_argument("--scenario", required=True, help=f"one of {', '.join(SCENARIOS)}")
    parser.add_argument(
        "--behavior", required=True, help=f"HV behaviour: {', '.join(BEHAVIORS)}, or a preset name of --presets"
    )
    parser.add_argument("--episodes", type=int, default=20, help="number of episodes (default 20)")
    parser.add_argument("--seed", type=int, default=RUN_SEED, help="run seed: episode k uses episode_rng(seed, k)")
    parser.add_argument("--n-avs", type=int, default=4, help="AVs (driven by --av-policy; default 4)")
    add_scenario_arguments(parser)
    parser.add_argument(
        "--av-policy", default="idm", help=f"scripted AVs: {', '.join(AV_POLICIES)} (default idm, the IDM autopilot)"
    )
    parser.add_argument(
        "--backend",
        default=DEFAULT_BACKEND,
        help=f"one of {', '.join(BACKENDS)} (default fast: it agrees with highway-env, "
        "see `socialdrive validate-backends`)",
    )
    parser.add_argument("--presets", metavar="FILE", help="presets JSON file (default: the paper's Table 3)")
    parser.add_argument("--mission", default="HV", help="the mission vehicle: HV (default) or AV")
    parser.add_argument("--record", metavar="DIR", help="write one Parquet Trajectory per episode into DIR")
    parser.add_argument("--render", metavar="FILE.gif", help="also write a GIF of the first episode (highway-env)")
    parser.add_argument("--episodes-out", metavar="FILE", help="one row per episode (.parquet or .csv)")
    parser.add_argument("--json", action="store_true", help="print exactly one JSON object")


def _fmt_rate(s: dict, key: str) -> str:
    if s[key] is None:  # NaN in the summary: the highway scenario has no mission vehicle
        return "   n/a (no mission vehicle)"
    lo, hi = s[f"{key}_ci"]
    return f"{100 * s[key]:6.1f} %   [{100 * lo:5.1f}, {100 * hi:5.1f}]"


def _fmt_mean(s: dict, key: str, unit: str) -> str:
    if s[key] is None:  # NaN in the summary: no vehicles of this kind
        return "     n/a (no vehicles of this kind)"
    lo, hi = s[f"{key}_ci"]
    return f"{s[key]:8.1f} {unit} [{lo:.1f}, {hi:.1f}]"


def run(args) -> int:
    from socialdrive.reports.simulate import simulate

    summary = simulate(
        args.scenario,
        args.behavior,
        **flags(args, "episodes", "seed", "n_avs", "av_policy", "backend", "presets", "mission"),
        **flags(args, "record", "render", "episodes_out"),  # what it writes besides the summary
        **scenario_arguments(args),
    )
    print(json.dumps(summary) if args.json else format_summary(summary, args.render, args.record))
    return 0


def format_summary(s: dict, render: str | None = None, record: str | None = None) -> str:
    """The table ``simulate`` prints without ``--json``."""
    lines = [
        f"{s['scenario']} / {s['behavior']}: {s['episodes']} episodes, seed {s['seed']}, "
        f"{s['n_avs']} AVs ({s['av_policy']}) + {s['n_hvs']} HVs, layout {s['layout']}, traffic {s['traffic']}, "
        f"speed floor {s['speed_floor']:g} m/s, backend {s['backend']}",
        f"  C  (crash rate)        {_fmt_rate(s, 'crash_rate')}",
        f"  MF (mission failure)   {_fmt_rate(s, 'mission_failure_rate')}  (no decision, or in the last 3 s)",
        f"  mission completed      {_fmt_rate(s, 'mission_completed_rate')}  (physically merged / exited)",
        f"  DT AVs                 {_fmt_mean(s, 'distance_travelled_av', 'm')}",
        f"  DT all vehicles        {_fmt_mean(s, 'distance_travelled_all', 'm')}",
        f"  mean speed, all        {_fmt_mean(s, 'mean_speed_all', 'm/s')}",
        f"  distinct outcomes      {s['distinct_outcomes']} of {s['episodes']}  (crash, MF, AV distance to 0.1 m)",
        "  (95 % intervals: Wilson for rates, bootstrap for means)",
    ]
    if render:
        lines.append(f"  GIF of episode 0: {render}")
    if record:
        lines.append(f"  trajectories: {record}/episode_*.parquet")
    return "\n".join(lines)
