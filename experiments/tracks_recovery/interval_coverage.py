"""Do the 95 % intervals of ``calibration.idm_fit`` hold the truth 95 % of the time? A controlled test.

    python experiments/tracks_recovery/interval_coverage.py             # 20 noise draws per preset and mode
    python experiments/tracks_recovery/interval_coverage.py --draws 5
    python experiments/tracks_recovery/interval_coverage.py --prior none   # the data alone
    python experiments/tracks_recovery/interval_coverage.py --prior none --leader-noise 0  # an exact leader
    python experiments/tracks_recovery/interval_coverage.py --leader-draws 0   # intervals given the leader (as before)
    python experiments/tracks_recovery/interval_coverage.py --leader-speed-filter savgol4 --modes derived
    python experiments/tracks_recovery/interval_coverage.py --leader-positions euler   # the earlier construction

One scripted leader (``calibration.synthetic.leader_speed``: 40 s at 10 Hz, speeds wandering
between 4 and 28 m/s), a follower of each paper preset simulated behind it with the fit's own
integrator and step, then ``--draws`` independent draws of measurement noise (0.1 m on both
vehicles' positions; ``--leader-noise`` sets the leader's, 0 for an exactly known leader), each fitted with the prior ``--prior`` (default: the literature prior, as ``calibrate --from-tracks``). Two modes for the leader's
speed, which drives the simulated follower: ``exact`` (the true speed) and ``derived`` (a 1.1 s
order-2 Savitzky-Golay derivative of the noisy positions, as a tracker would give it; with
``--leader-speed-filter savgol2|savgol4`` the fit re-derives it from the noisy positions with that
order over ``--leader-speed-window`` seconds, ``FitConfig.leader_speed_filter``). The leader's
positions are the trapezoidal integral of its speed (``--leader-positions trapezoid``, as
``calibration.synthetic`` and the fit's own update integrate), so the exact derivative of the
positions is the leader's speed; ``euler`` (``x(t + dt) = x(t) + v(t) dt``, the construction of the
earlier rounds) makes the positions' derivative lag the speed by half a frame (a_l dt / 2, up to
0.1 m/s), an error of the experiment rather than of any tracker. Writes
``results/coverage_controlled.json`` (``coverage_controlled_<prior>[_leader<m>].json`` for another
prior or leader noise, ``..._<filter>[_w<s>]`` for a re-derived leader speed, ``..._euler`` for
the earlier positions, ``..._given_leader`` with ``--leader-draws 0``): per mode and field,
identified fits, how many of their intervals hold the true value, the median relative width
``(hi - lo) / truth`` of those intervals, and every fit's point estimates. ``--leader-draws``
(default ``FitConfig``'s 200) sets how many perturbations of the leader the intervals propagate
(``calibration.idm_intervals``); 0 gives the intervals conditional on the recorded leader.
"""

from __future__ import annotations

import argparse
import json
import sys

from script_setup import HERE  # first: one thread, this checkout on sys.path (script_setup.py)

# isort: split
import numpy as np
from leader_flags import add_leader_speed_arguments  # this folder: sys.path[0] when run as a script

DT = 0.1
NOISE = 0.1  # [m]
TRACKER_WINDOW = 11  # frames (1.1 s): the tracker's order-2 derivative of the leader's positions


def main(argv=None) -> int:
    from scipy.signal import savgol_filter

    from socialdrive.calibration.idm_fit import (
        FIT_FIELDS,
        FitConfig,
        Prior,
        fit_episode,
        literature_prior,
        simulate_gap,
    )
    from socialdrive.calibration.synthetic import leader_speed
    from socialdrive.traffic import presets

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--draws", type=int, default=20)
    parser.add_argument("--prior", choices=("literature", "none"), default="literature")
    parser.add_argument(
        "--leader-noise",
        type=float,
        default=NOISE,
        metavar="M",
        help=f"measurement noise on the leader's positions [m] (default {NOISE:g}, as the follower's)",
    )
    parser.add_argument(
        "--leader-draws",
        type=int,
        default=FitConfig().leader_draws,
        metavar="N",
        help="leader perturbations propagated into the intervals (0: intervals given the recorded leader)",
    )
    add_leader_speed_arguments(
        parser,
        TRACKER_WINDOW * DT,
        f"window of the re-derived speed [s] (default {TRACKER_WINDOW * DT:g}, the tracker's)",
        "derived mode: the tracker's speed as recorded, or re-derived in the fit (FitConfig.leader_speed_filter)",
    )
    parser.add_argument("--leader-positions", choices=("trapezoid", "euler"), default="trapezoid")
    parser.add_argument("--modes", default="exact,derived", help="comma-separated: exact, derived")
    args = parser.parse_args(argv)
    modes = [m for m in args.modes.split(",") if m]
    if not modes or set(modes) - {"exact", "derived"}:
        parser.error(f"--modes {args.modes!r}: give exact, derived or both, comma-separated")
    if not args.leader_speed_window > 0:
        parser.error(f"--leader-speed-window {args.leader_speed_window:g}: must be > 0 s")
    if args.leader_draws < 0:
        parser.error(f"--leader-draws {args.leader_draws}: must be >= 0")
    if args.draws < 1:
        parser.error(f"--draws {args.draws}: must be >= 1")
    if not args.leader_noise >= 0:
        parser.error(f"--leader-noise {args.leader_noise:g}: must be >= 0 m")
    prior = literature_prior() if args.prior == "literature" else Prior()
    v_l = leader_speed(40.0, DT, np.random.default_rng(5))
    steps = 0.5 * (v_l[:-1] + v_l[1:]) if args.leader_positions == "trapezoid" else v_l[:-1]
    x_l = 60.0 + np.concatenate(([0.0], np.cumsum(steps) * DT))
    out: dict = {
        "prior": args.prior,
        "draws": args.draws,
        "noise_m": NOISE,
        "leader_noise_m": args.leader_noise,
        "leader_draws": args.leader_draws,
        "dt": DT,
        "leader_positions": args.leader_positions,
        "leader_speed_filter": args.leader_speed_filter,
        "leader_speed_window_s": args.leader_speed_window
        if args.leader_speed_filter != "recorded"
        else TRACKER_WINDOW * DT,
        "modes": {},
    }
    for mode in modes:
        counts = {f: {"identified": 0, "covered": 0} for f in FIT_FIELDS}
        widths = {f: [] for f in FIT_FIELDS}
        estimates = []
        for name, truth in presets.paper().items():
            gap = simulate_gap(truth, x_l, v_l, x0=0.0, v0=v_l[0], dt=DT, length=5.0)
            x_f = x_l - gap - 5.0
            for draw in range(args.draws):
                rng = np.random.default_rng(1000 + draw)
                nl = x_l + args.leader_noise * rng.standard_normal(len(x_l))
                nf = x_f + rng.normal(0, NOISE, len(x_l))
                lead_v = v_l if mode == "exact" else savgol_filter(nl, TRACKER_WINDOW, 2, deriv=1, delta=DT)
                refit = mode == "derived" and args.leader_speed_filter != "recorded"
                fit = fit_episode(
                    nl,
                    lead_v,
                    nf,
                    DT,
                    5.0,
                    follower_v=savgol_filter(nf, 11, 2, deriv=1, delta=DT),
                    config=FitConfig(
                        fit_dt=DT,
                        leader_draws=args.leader_draws,
                        # the leader's speed perturbed as it was derived: not at all when it is exact
                        leader_speed_window=0.0
                        if mode == "exact"
                        else (args.leader_speed_window if refit else TRACKER_WINDOW * DT),
                        leader_speed_filter=args.leader_speed_filter if refit else "recorded",
                    ),
                    prior=prior,
                )
                estimates.append([fit[f] for f in FIT_FIELDS])
                for f in FIT_FIELDS:
                    per_preset = counts[f].setdefault("by_preset", {}).setdefault(name, [0, 0])  # identified, covered
                    if fit[f"{f}_identified"]:
                        inside = int(fit[f"{f}_lo"] <= getattr(truth, f) <= fit[f"{f}_hi"])
                        per_preset[0] += 1
                        per_preset[1] += inside
                        counts[f]["identified"] += 1
                        counts[f]["covered"] += inside
                        widths[f].append((fit[f"{f}_hi"] - fit[f"{f}_lo"]) / getattr(truth, f))
        for f in FIT_FIELDS:
            counts[f]["median_relative_width"] = float(np.median(widths[f])) if widths[f] else None
        total_i = sum(c["identified"] for c in counts.values())
        total_c = sum(c["covered"] for c in counts.values())
        out["modes"][mode] = {
            "fields": counts,
            "identified": total_i,
            "covered": total_c,
            "coverage": total_c / max(total_i, 1),
            "median_relative_width": float(np.median(np.concatenate([w for w in widths.values() if w]))),
            "estimates": estimates,
        }
        print(
            f"leader speed {mode}: "
            + "; ".join(f"{f} {c['covered']}/{c['identified']}" for f, c in counts.items())
            + f"; all {total_c}/{total_i} = {total_c / max(total_i, 1):.1%}; median relative width "
            + ", ".join(f"{f} {c['median_relative_width'] or float('nan'):.3f}" for f, c in counts.items()),
            flush=True,
        )
    suffix = (
        ("" if args.prior == "literature" else f"_{args.prior}")
        + ("" if args.leader_noise == NOISE else f"_leader{args.leader_noise:g}")
        + ("" if args.leader_speed_filter == "recorded" else f"_{args.leader_speed_filter}")
        + (
            ""
            if args.leader_speed_filter == "recorded" or abs(args.leader_speed_window - TRACKER_WINDOW * DT) < 1e-9
            else f"_w{args.leader_speed_window:g}"
        )
        + ("" if args.leader_positions == "trapezoid" else "_euler")
        + ("" if modes == ["exact", "derived"] else "_" + "_".join(modes))
        + ("_given_leader" if args.leader_draws == 0 else "")
    )
    target = f"coverage_controlled{suffix}.json"
    (HERE / "results" / target).write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
