"""``socialdrive render --checkpoint RUN --out episode.gif``: one greedy episode of a trained run
on the highway backend, as a GIF."""

from __future__ import annotations


def add_arguments(parser):
    parser.add_argument("--checkpoint", required=True, metavar="RUN")
    parser.add_argument("--out", required=True, metavar="FILE.gif")
    from socialdrive.traffic.scenarios import SCENARIOS

    parser.add_argument("--scenario", choices=SCENARIOS)
    parser.add_argument("--behavior")
    parser.add_argument("--presets", metavar="FILE", help="presets JSON the HVs drive (default: the run's own)")
    from ._common import add_scenario_arguments

    add_scenario_arguments(parser, layout_default=None)
    parser.add_argument("--safe-th", type=float, default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episode", type=int, default=0)
    parser.add_argument("--fps", type=float, default=5.0)


def run(args) -> int:
    from socialdrive.marl.evaluate import render_gif

    if not str(args.out).lower().endswith(".gif"):
        raise ValueError(f"--out {args.out!r} must end in .gif")
    from ._common import flags, scenario_arguments

    changes = scenario_arguments(args)
    path = render_gif(
        args.checkpoint,
        args.out,
        **flags(args, "scenario", "behavior", "safe_th", "seed", "episode", "fps", "presets"),
        layout=changes.pop("layout", None),
        scenario_changes=changes,
    )
    print(f"wrote {path}")
    return 0
