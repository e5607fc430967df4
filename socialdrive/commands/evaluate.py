"""``socialdrive evaluate``: C %, MF %, DT (with 95 % CIs) of a trained run's greedy policy, or of
scripted AVs (``--av-policy idle|faster|slower|idm|guide``, in the run's configuration when
``--checkpoint`` is given, else in ``--scenario`` / ``--behavior`` / ``--layout``).

    socialdrive evaluate --checkpoint runs/merge --scenario merge --behavior aggressive --episodes 200 --json
    socialdrive evaluate --av-policy guide --scenario merge --behavior aggressive --layout paper --json

The JSON has the keys of ``socialdrive simulate --json`` (episodes, crash_rate,
mission_failure_rate (the authors' rule), mission_completed_rate, distance_travelled_av,
distance_travelled_all, each with ``_ci``) plus ``interventions_per_episode`` of the safety
prioritizer (trained runs).
"""

from __future__ import annotations

import json
import math


def add_arguments(parser):
    from socialdrive.traffic.av_policies import AV_POLICIES

    from ._common import add_device_argument, add_n_hvs_argument, add_scenario_arguments

    parser.add_argument(
        "--checkpoint", metavar="RUN", help="a run folder of `socialdrive train` (needed unless --av-policy)"
    )
    parser.add_argument(
        "--av-policy", choices=AV_POLICIES, default=None, help="evaluate scripted AVs instead of the run's network"
    )
    add_scenario_arguments(parser, layout_default=None, counts=False)
    from socialdrive.traffic.scenarios import SCENARIOS

    parser.add_argument("--scenario", choices=SCENARIOS, help="test scenario (default: the training one)")
    parser.add_argument("--behavior", help="HV behaviour: aggressive | moderate | conservative | mixed")
    parser.add_argument("--presets", metavar="FILE", help="presets JSON the HVs drive (default: the run's own)")
    parser.add_argument("--episodes", type=int, default=100)
    parser.add_argument(
        "--n-avs", type=int, default=None, help="AVs in the test traffic (default: the training number)"
    )
    add_n_hvs_argument(parser, "HVs in the test traffic, a count or LO-HI (mixed) (default: the training number)")
    parser.add_argument("--episodes-out", metavar="FILE", help="one row per episode (.parquet or .csv)")
    parser.add_argument(
        "--safe-th",
        type=float,
        default=None,
        help="safety threshold [s] at test time (0 disables; default: the training one)",
    )
    from socialdrive.marl.safety import COORDINATION

    parser.add_argument(
        "--safety-coordination",
        choices=COORDINATION,
        default=None,
        help="prioritizer: each AV alone (none) or the AVs in turn, each seeing the chosen "
        "actions of those before it (sequential); default: the training one",
    )
    parser.add_argument("--backend", choices=("auto", "fast", "highway"), default=None)
    from socialdrive.traffic.defaults import EVAL_SEED

    parser.add_argument(
        "--seed",
        type=int,
        default=EVAL_SEED,
        help=f"evaluation episodes are 0..N-1 of this seed (default {EVAL_SEED}: the studies' eval_seed)",
    )
    parser.add_argument("--num-envs", type=int, default=8, help="episodes stepped together")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--progress", action="store_true")
    add_device_argument(parser, "where the network runs (auto: CUDA when present)")


#: the flags both kinds of evaluation take, as their keyword arguments
SHARED_FLAGS = (
    "scenario",
    "behavior",
    "presets",
    "episodes",
    "seed",
    "backend",
    "num_envs",
    "episodes_out",
    "n_avs",
    "n_hvs",
)


def _pct(x):
    return "nan" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:.1f}"


def run(args) -> int:
    from ._common import flags, scenario_arguments

    if args.av_policy is None and not args.checkpoint:
        raise ValueError(
            "evaluate needs --checkpoint RUN (a trained run) or --av-policy (idle, faster, slower, idm, guide)"
        )
    changes = scenario_arguments(args)
    # the flags a trained run's network and scripted AVs are evaluated under alike, by name
    settings = flags(args, *SHARED_FLAGS)
    settings["layout"] = changes.pop("layout", None)
    changes.pop("n_hvs", None)  # a shared flag, in settings (given twice it was a TypeError on scripted AVs)
    if args.av_policy is not None:
        from socialdrive.reports.simulate import evaluate_scripted

        s = evaluate_scripted(args.av_policy, checkpoint=args.checkpoint, **settings, **changes)
    else:
        from socialdrive.marl.evaluate import evaluate

        s = evaluate(
            args.checkpoint,
            **flags(args, "safe_th", "progress", "device"),
            coordination=args.safety_coordination,
            scenario_changes=changes,
            **settings,
        )
    if args.json:
        print(json.dumps(s, sort_keys=True, default=float))
        return 0
    lo, hi = s["crash_rate_ci"]
    mlo, mhi = s["mission_failure_rate_ci"]
    clo, chi = s["mission_completed_rate_ci"]
    dlo, dhi = s["distance_travelled_av_ci"]
    who = s["checkpoint"] if args.av_policy is None else f"scripted AVs ({args.av_policy})"
    print(
        f"{who} on {s['scenario']}/{s['behavior']}, layout {s.get('layout', 'dense')}, {s['episodes']} episodes, "
        f"safe_th={s['safe_th']} ({s['backend']} backend)"
    )
    print(f"  C  = {_pct(s['crash_rate'])} %  [{_pct(lo)}, {_pct(hi)}]")
    print(f"  MF = {_pct(s['mission_failure_rate'])} %  [{_pct(mlo)}, {_pct(mhi)}]  (authors' rule)")
    print(f"  completed = {_pct(s['mission_completed_rate'])} %  [{_pct(clo)}, {_pct(chi)}]")
    print(f"  DT = {s['distance_travelled_av']:.1f} m  [{dlo:.1f}, {dhi:.1f}]")
    print(f"  safety interventions per episode: {s['interventions_per_episode']:.2f}")
    print(f"  distinct outcomes: {s['distinct_outcomes']} of {s['episodes']}")
    return 0
