"""``socialdrive validate-backends``: does the fast backend reproduce highway-env?

Runs the same episodes on both backends for each scenario x paper preset x {HV-only, with
scripted AVs} and compares HV speed, lane changes, crash and mission rates and the presets' SLE
classes within the tolerances of ``reports.validate`` (which says how each is measured). Exits
with status 1 when any figure is outside its tolerance.

    socialdrive validate-backends --episodes 50
    socialdrive validate-backends --traffic mixed --episodes 50
    socialdrive validate-backends --layout dense --episodes 20
"""

from __future__ import annotations

import json

from socialdrive.traffic import presets as presets_mod
from socialdrive.traffic.checks import check_choice, check_int
from socialdrive.traffic.scenarios import LAYOUTS, SCENARIOS

from ._common import add_scenario_arguments, scenario_arguments


def add_arguments(parser) -> None:
    parser.add_argument(
        "--episodes",
        type=int,
        default=50,
        help="episodes (seeds) per block and backend (default 50; the tolerances assume >= 50)",
    )
    parser.add_argument("--scenario", default="all", help=f"{', '.join(SCENARIOS)} or all (default all)")
    parser.add_argument(
        "--behaviors",
        default="aggressive,moderate,conservative",
        help="comma-separated paper presets (default: all three)",
    )
    parser.add_argument("--seed", type=int, default=0, help="run seed (episode k uses episode_rng(seed, k))")
    parser.add_argument("--n-avs", type=int, default=4, help="scripted AVs in the 'with AVs' blocks (default 4)")
    parser.add_argument(
        "--presets",
        metavar="FILE",
        default=None,
        help="presets JSON the HVs drive (default: the paper's Table 3); the AVs keep theirs",
    )
    add_scenario_arguments(parser, counts=False)
    parser.add_argument("--no-sle", action="store_true", help="skip the SLE class comparison")
    parser.add_argument("--json", action="store_true", help="print one JSON object instead of the table")


def run(args) -> int:
    from socialdrive.reports.validate import format_table, validate

    check_int("--episodes", args.episodes, low=1)
    check_int("--seed", args.seed, low=0)
    check_int("--n-avs", args.n_avs, low=0)
    scenarios = list(SCENARIOS) if args.scenario == "all" else [check_choice("scenario", args.scenario, SCENARIOS)]
    behaviors = [b.strip() for b in args.behaviors.split(",") if b.strip()]
    for b in behaviors:
        check_choice("behavior", b, presets_mod.NAMES)
    if not behaviors:
        raise ValueError("--behaviors names no preset; accepted: " + ", ".join(presets_mod.NAMES))
    options = scenario_arguments(args)
    layout = check_choice("layout", options.pop("layout"), LAYOUTS)
    result = validate(
        scenarios,
        behaviors,
        args.episodes,
        args.seed,
        args.n_avs,
        sle=not args.no_sle,
        progress=not args.json,
        presets=args.presets,
        layout=layout,
        **options,
    )
    if args.json:
        print(json.dumps(result, default=float))
    else:
        print(format_table(result))
    return 0 if result["agrees"] else 1
