"""The recovery experiment's intervals with and without the leader's measurement error propagated.

    python experiments/tracks_recovery/recovery_intervals.py                    # all episodes
    python experiments/tracks_recovery/recovery_intervals.py --episodes 40      # the first 40
    python experiments/tracks_recovery/recovery_intervals.py --leader-speed-filter savgol4 --leader-draws 200

Re-fits every car-following episode of ``results/tracks.parquet`` (written by ``recovery.py``)
from its stored no-prior optimum (``results/calibration/episodes.parquet``: ``fit_episode(...,
start=...)``, no new global search) with the recovery run's settings (literature prior,
``--fit-dt 0.04``), twice: ``leader_draws=0`` (the intervals conditional on the recorded leader,
as ``recovery.py`` made them) and the default ``FitConfig().leader_draws`` (the leader's
measurement error propagated, ``calibration.idm_intervals``; ``--leader-draws`` chooses), with the
leader's speed as recorded (the tracker's 1 s order-2 Savitzky-Golay derivative) or, with
``--leader-speed-filter savgol2|savgol4``, re-derived in the fit from the leader's positions over
``--leader-speed-window`` seconds (``FitConfig.leader_speed_filter``; the result file is then
``coverage_leader_<filter>[_w<s>].json``). ``results/tracks.parquet`` (not kept in the repository)
is made again from ``recovery.py``'s recording, same seed, when it is missing. ``--seed N``: a
held-out recording of the same kind instead (``results/heldout_seed<N>/``), its episodes found as
``calibrate --from-tracks`` finds them and each fitted from a global search (no stored fits). Per driver the episodes are combined
as ``calibrate --from-tracks`` does. Prints and writes ``results/coverage_leader.json``: per
setting and field, identified drivers, how many intervals hold the true value, the median relative
width ``(hi - lo) / truth``, the leader noise the fits estimated, and the largest change of a point
estimate between the two settings and against the stored fits.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from script_setup import HERE  # first: one thread, this checkout on sys.path (script_setup.py)

# isort: split
import numpy as np
from leader_flags import add_leader_speed_arguments  # this folder: sys.path[0] when run as a script
from recovery import holds_truth, simulate, with_truth

FIELDS = ("time_headway", "min_gap", "max_accel", "comfort_decel", "desired_speed")


def main(argv=None) -> int:
    import pandas as pd

    from socialdrive.calibration import tracks as T
    from socialdrive.calibration.idm_fit import FitConfig, literature_prior
    from socialdrive.traffic.tracks import read_tracks

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(HERE / "results"), help="recovery results folder")
    parser.add_argument("--episodes", type=int, default=0, help="only the first N episodes (0: all)")
    parser.add_argument("--fit-dt", type=float, default=0.04)
    add_leader_speed_arguments(
        parser,
        FitConfig().leader_speed_window,
        "window of the leader's speed derivative [s] (default: FitConfig's, the recording's tracker)",
    )
    parser.add_argument(
        "--leader-draws",
        default=f"0,{FitConfig().leader_draws}",
        metavar="N[,N]",
        help="settings: leader perturbations propagated (0: intervals given the recorded leader)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        default=0,
        help="0: recovery.py's recording and its stored fits; another: a held-out recording of the same "
        "kind with that seed, in <out>/heldout_seed<N>/, each episode fitted from a global search",
    )
    args = parser.parse_args(argv)
    try:
        settings = [int(n) for n in args.leader_draws.split(",")]
    except ValueError:
        parser.error(f"--leader-draws {args.leader_draws!r}: give comma-separated integers >= 0")
    if not settings or min(settings) < 0:
        parser.error(f"--leader-draws {args.leader_draws!r}: give comma-separated integers >= 0")
    out = Path(args.out) if args.seed == 0 else Path(args.out) / f"heldout_seed{args.seed}"
    out.mkdir(parents=True, exist_ok=True)
    if not (out / "tracks.parquet").exists():
        # the recording is not kept in the repository: recovery.py's, made again (same seed)
        from socialdrive.traffic.tracks import import_tracks

        print(f"making {out.name}/tracks.parquet from recovery.py's recording, seed {args.seed}", flush=True)
        import_tracks(simulate(out, 12, 10, 60.0, args.seed), "highd", out / "tracks.parquet", progress=False)
    stored = pd.read_parquet(out / "calibration" / "episodes.parquet") if args.seed == 0 else None
    df, header = read_tracks(out / "tracks.parquet", columns=("frame", "vehicle", "x", "y", "vx", "vy", "lane"))
    dt = float(header["dt"])
    vehicles = T.vehicle_table(header)
    d = T.add_leaders(df, vehicles)
    if stored is not None:
        episodes = stored[["vehicle", "leader", "first_frame", "last_frame"]].copy()
        episodes["duration"] = (episodes["last_frame"] - episodes["first_frame"]) * dt
    else:
        episodes = T.following_episodes(d, dt, T.TracksConfig()).reset_index(drop=True)
    if args.episodes:
        episodes = episodes.iloc[: args.episodes]
        stored = None if stored is None else stored.iloc[: args.episodes]
    data = T._episode_data(d, episodes, vehicles)
    gaps = {}
    for ep, (lx, lv, fx, fv, half) in zip(episodes.itertuples(index=False), data):
        gaps.setdefault(int(ep.vehicle), []).append((lx - fx - half, fv))
    pooled = {v: (np.concatenate([g for g, _ in p]), np.concatenate([s for _, s in p])) for v, p in gaps.items()}
    starts = None if stored is None else stored.to_dict("records")
    result: dict = {
        "episodes": int(len(episodes)),
        "leader_speed_filter": args.leader_speed_filter,
        "leader_speed_window_s": args.leader_speed_window,
        "settings": {},
    }
    fits_by = {}
    for draws in settings:
        fit_config = FitConfig(
            fit_dt=args.fit_dt,
            leader_draws=draws,
            leader_speed_filter=args.leader_speed_filter,
            leader_speed_window=args.leader_speed_window,
        )
        cfg = T.TracksConfig(prior="literature", fit=fit_config)
        t0 = time.process_time()
        rows = T._fit_all(data, episodes, dt, cfg, literature_prior(), False, "", starts=starts)
        cpu = time.process_time() - t0
        fits = pd.DataFrame(rows)
        fits_by[draws] = fits
        drivers = T._drivers_table(fits, pooled, cfg.fit.bounds).merge(
            vehicles[["vehicle", "vehicle_id"]], on="vehicle"
        )
        j = with_truth(drivers, out / "truth.csv")
        per, covered, identified, widths = {}, 0, 0, []
        for f in FIELDS:
            ok = j[f"{f}_identified"].astype(bool)
            inside = holds_truth(j, f)
            w = ((j[f"{f}_hi"] - j[f"{f}_lo"]) / j[f"{f}_true"])[ok]
            per[f] = {
                "identified": int(ok.sum()),
                "covered": int(inside[ok].sum()),
                "median_relative_width": float(w.median()) if len(w) else None,
                # identified intervals that miss the truth: which drivers (the first of a platoon
                # follows the scripted leader, the others an IDM follower)
                "missed_vehicle_ids": [int(v) for v in j.loc[ok & ~inside, "vehicle_id"]],
            }
            covered, identified = covered + int(inside[ok].sum()), identified + int(ok.sum())
            widths.extend(w.tolist())
        name = "given_leader" if draws == 0 else f"leader_propagated_{draws}"
        result["settings"][name] = {
            "drivers": int(len(j)),
            "fields": per,
            "covered": covered,
            "identified": identified,
            "coverage": covered / max(identified, 1),
            "median_relative_width": float(np.median(widths)) if widths else None,
            "leader_noise_median_m": float(fits["leader_noise"].median()),
            "cpu_seconds": cpu,
        }
        print(
            f"{name}: "
            + "; ".join(f"{f} {c['covered']}/{c['identified']}" for f, c in per.items())
            + f"; all {covered}/{identified} = {covered / max(identified, 1):.1%}; median relative width "
            + ", ".join(f"{f} {c['median_relative_width'] or float('nan'):.4f}" for f, c in per.items())
            + f"; leader noise median {fits['leader_noise'].median():.4f} m; {cpu:.0f} CPU s",
            flush=True,
        )
    a, b = fits_by[settings[0]], fits_by[settings[-1]]
    result["max_rel_change_estimate_between_settings"] = float(
        max(np.max(np.abs(a[f] - b[f]) / np.abs(a[f])) for f in FIELDS)
    )
    if stored is not None:
        result["max_rel_change_estimate_vs_stored"] = float(
            max(np.max(np.abs(a[f].to_numpy() - stored[f].to_numpy()) / np.abs(stored[f].to_numpy())) for f in FIELDS)
        )
    print(
        f"point estimates: largest relative change between the settings "
        f"{result['max_rel_change_estimate_between_settings']:.2e}, against the stored fits "
        f"{result.get('max_rel_change_estimate_vs_stored', float('nan')):.2e}"
    )
    suffix = (
        ("" if args.leader_speed_filter == "recorded" else f"_{args.leader_speed_filter}")
        + ("" if args.leader_speed_window == FitConfig().leader_speed_window else f"_w{args.leader_speed_window:g}")
        + ("" if settings == [0, FitConfig().leader_draws] else "_draws" + "_".join(map(str, settings)))
        + (f"_first{args.episodes}" if args.episodes else "")
    )
    (out / f"coverage_leader{suffix}.json").write_text(json.dumps(result, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
