"""``socialdrive show-observation``: a figure of one VelocityMap observation, channel by channel
(rows: the 5 channels; columns: the oldest, a middle and the newest frame of the stack).

    socialdrive show-observation --scenario merge --behavior aggressive --steps 5 --out obs.png
"""

from __future__ import annotations

from ._common import add_set_argument, flags


def add_arguments(parser):
    parser.add_argument("--scenario", choices=("merge", "exit"), default="merge")
    parser.add_argument("--behavior", default="aggressive")
    parser.add_argument("--agent", type=int, default=0, help="which AV's observation (av_K)")
    parser.add_argument("--steps", type=int, default=5, help="policy steps (autopilot) before the snapshot")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--backend", choices=("auto", "fast", "highway"), default="highway")
    add_set_argument(
        parser,
        "VelocityMap keys: grid_w, grid_h, extent_along, extent_across, see_behind, frames, vm_alpha, vm_beta, vm_v0",
    )
    parser.add_argument("--out", required=True, metavar="FILE.png")


def run(args) -> int:
    from socialdrive.reports.observation import show_observation

    path = show_observation(
        args.out, **flags(args, "scenario", "behavior", "agent", "steps", "seed", "backend", "overrides")
    )
    print(f"wrote {path}")
    return 0
