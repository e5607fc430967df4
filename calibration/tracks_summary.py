"""``summary.md`` of ``calibration.tracks.calibrate_from_tracks``: the fits (identified fields with
their medians and inter-quartile ranges, the direct gap = s0 + v T estimate beside them, what the
prior changed, the correlations between fields), the classes with their stability and the drivers
whose class is uncertain, the presets with their spread, MOBIL and the recording's SLE."""

from __future__ import annotations

from typing import Mapping

import numpy as np

from .classifier import CLASSES
from .idm_fit import FIT_FIELDS, LITERATURE_RANGES, correlation_columns
from .summary import _fmt, preset_table

UNITS = {"desired_speed": "m/s", "time_headway": "s", "min_gap": "m", "max_accel": "m/s²", "comfort_decel": "m/s²"}


def median_iqr(values) -> str:
    """'median [q25, q75]' of the finite values, '–' if none.

    >>> median_iqr([1.0, 2.0, 3.0, 4.0, 5.0])
    '3 [2, 4]'
    """
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not len(v):
        return "–"
    q25, q50, q75 = np.percentile(v, [25, 50, 75])
    return f"{_fmt(q50)} [{_fmt(q25)}, {_fmt(q75)}]"


def fit_table(drivers) -> list[str]:
    """Per field: drivers identified, median [IQR] of the identified, the direct least squares
    beside T0 / d0, the statuses of the others, and the published range."""
    lines = [
        "| field | identified for | median [IQR], identified | direct gap = s0 + v T, all drivers | "
        "not identified: why | published range |",
        "|---|---|---|---|---|---|",
    ]
    n = len(drivers)
    for f in FIT_FIELDS:
        ok = drivers[f"{f}_identified"].astype(bool)
        direct = {"time_headway": median_iqr(drivers["gap_speed_T"]), "min_gap": median_iqr(drivers["gap_speed_s0"])}
        why = drivers.loc[~ok, f"{f}_status"].value_counts()
        lo, hi = LITERATURE_RANGES[f]
        lines.append(
            f"| `{f}` ({UNITS[f]}) | {int(ok.sum())} of {n} | {median_iqr(drivers.loc[ok, f])} | "
            f"{direct.get(f, '')} | {', '.join(f'{k} {v}' for k, v in why.items()) or '–'} | "
            f"{lo:g}–{hi:g} |"
        )
    return lines


def prior_table(drivers, prior: Mapping) -> list[str]:
    """What the prior changed: per field the median estimate without and with it, and the corner
    solutions (estimate within 2 % of a bound) without and with it."""
    lines = [
        f"Prior `{prior.get('name', 'none')}`"
        + (": log-normal per field, centre and log-sd below." if prior.get("centre") else ": none."),
        "",
    ]
    lines += [
        "| field | prior centre | prior log-sd | source | median, no prior | median, with prior | "
        "at a bound, no prior | at a bound, with prior |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for f in FIT_FIELDS:
        at_bound = drivers[f"{f}_at_bound"].astype(bool)
        lines.append(
            f"| `{f}` | {_fmt(prior.get('centre', {}).get(f, float('nan')))} | "
            f"{_fmt(prior.get('log_sd', {}).get(f, float('nan')))} | {prior.get('source', {}).get(f, '–')} | "
            f"{_fmt(np.median(drivers[f'{f}_noprior']))} | {_fmt(np.median(drivers[f]))} | "
            f"{int(drivers[f'{f}_noprior_at_bound'].sum())} | {int(at_bound.sum())} |"
        )
    return lines


def correlation_lines(fits) -> list[str]:
    if fits is None or not len(fits):
        return []
    lines = ["| fields | median correlation over episodes | share with abs(correlation) > 0.8 |", "|---|---|---|"]
    for c in correlation_columns():
        v = fits[c].to_numpy(dtype=float)
        a, b = c[len("corr_") :].split("__")
        lines.append(f"| `{a}` – `{b}` | {_fmt(np.nanmedian(v))} | {np.mean(np.abs(v) > 0.8):.0%} |")
    return lines


def render_tracks(result, provenance, drivers, presets, sources, reference, spread=None, fits=None) -> str:
    """The markdown of the module docstring."""
    fit = provenance["fit"]
    lines = [
        f"# Presets calibrated from recorded tracks: {provenance['tracks']}",
        "",
        f"{provenance['vehicles']} vehicles, {result['drivers']} drivers with at least one car-following "
        f"episode ({result['episodes']} episodes of >= {fit['min_episode']:g} s, gap <= "
        f"{fit['max_gap']:g} m); socialdrive {provenance['package_version']}.",
        "",
        "## Fits",
        "",
        f"{fit['method']}; step {fit['fit_dt']:g} s. Median spacing RMSPE over drivers "
        f"{result['median_rmspe']:.4f} (without prior {np.median(drivers['rmspe_noprior']):.4f}). A field is "
        f"identified when {fit['identified_if']}.",
        "",
    ]
    lines += fit_table(drivers)
    lines += [
        "",
        "The direct least squares fits the measured gap against the follower's speed over its "
        "car-following frames (no dynamics); in stop-and-go traffic it mixes approach and release.",
        "",
        "### What the prior changes",
        "",
    ]
    lines += prior_table(drivers, provenance.get("prior") or {})
    corr = correlation_lines(fits)
    if corr:
        lines += ["", "### Correlation between fields (Gauss-Newton, at each episode's estimate)", ""] + corr
    stab = provenance["stability"]
    lines += [
        "",
        "## Classes",
        "",
        f"Classifier of `{provenance['classifier_from']}`: each driver's identified fields (the others at the "
        "moderate preset's, class-neutral; `drivers.parquet` column `neutral_fields`) simulated under its "
        f"protocol ({provenance['seeds']} seeds) beside the paper presets; the class is relative to them on the "
        f"same episodes. Stability: share of {stab['resamples']} resamples ({stab['how']}) that give the same "
        f"class; median {_fmt(stab['median'])}.",
        "",
        "| class | drivers | share |",
        "|---|---|---|",
    ]
    for n in CLASSES:
        c = result["class_counts"][n]
        lines.append(f"| {n} | {c} | {c / max(result['drivers'], 1):.1%} |")
    uncertain = drivers[drivers["class_uncertain"].astype(bool)]
    lines += [
        "",
        f"Drivers whose class is uncertain (stability < {stab['uncertain_below']:g}): {len(uncertain)}"
        + ("." if not len(uncertain) else ":"),
        "",
    ]
    if len(uncertain):
        lines += ["| vehicle | class | stability | classified at the neutral value |", "|---|---|---|---|"]
        for r in uncertain.sort_values("stability").itertuples(index=False):
            lines.append(f"| {r.vehicle_id} | {r.behavior} | {r.stability:.0%} | {r.neutral_fields or '–'} |")
    neutral_all = int((drivers["neutral_fields"].str.len() > 0).sum())
    lines += [
        "",
        f"{neutral_all} of {len(drivers)} drivers have at least one field at the neutral value.",
        "",
        "## Presets (class medians | reference = paper Table 3)",
        "",
    ]
    lines += preset_table(presets, reference, ("", " ref."))
    if spread:
        lines += [
            "",
            "Spread (standard deviation of the identified drivers' values, written to `presets.json` `spread`):",
            "",
            "| class | " + " | ".join(f"`{f}`" for f in FIT_FIELDS) + " |",
            "|---|" + "---|" * len(FIT_FIELDS),
        ]
        for n in CLASSES:
            lines.append(
                f"| {n} | " + " | ".join(_fmt(spread.get(n, {}).get(f, float("nan"))) for f in FIT_FIELDS) + " |"
            )
    lines += ["", "Where each value comes from:", ""]
    for n in CLASSES:
        lines.append(f"- **{n}**: " + "; ".join(f"`{f}` {sources[n][f]}" for f in sources[n]))
    lines += ["", "## MOBIL (politeness, threshold) per class", ""]
    for n in CLASSES:
        m = result["mobil"][n]
        lines.append(
            f"- {n}: "
            + (
                f"politeness {m['politeness']:.2f}, threshold {m['lane_change_threshold']:.2f} "
                f"m/s² (balanced accuracy {m['accuracy']:.2f}, {m['accepted']} changes, "
                f"{m['rejected']} stays)"
                if m["identified"]
                else m["reason"]
            )
        )
    lines += [
        "",
        "## SLE on the recording",
        "",
        f"`centrality.style_estimates`, radius {provenance['sle']['radius']:g} m, windows of "
        f"{provenance['sle']['window']:g} s at {provenance['sle']['frequency']:g} Hz, per driving direction; "
        "per driver the frame-weighted mean of the windows' mean SLE (`sle_windows.parquet`).",
        "",
        "| class | median SLE_l | median SLE_o |",
        "|---|---|---|",
    ]
    for n in CLASSES:
        part = drivers[drivers["behavior"] == n]
        lines.append(
            f"| {n} | {_fmt(part['sle_l'].median()) if len(part) else '–'} | "
            f"{_fmt(part['sle_o'].median()) if len(part) else '–'} |"
        )
    lines += [
        "",
        f"Time: {result['seconds']:.1f} s in all (fits {result['fit_seconds']:.1f} s, classification and "
        f"stability {result['classify_seconds']:.1f} s).",
        "",
        "Files: `presets.json`, `drivers.parquet`, `episodes.parquet`, `stability.parquet`, `sle_windows.parquet`, "
        "`lane_changes.parquet`, `figures/parameter_distributions.png`, `figures/sle_scatter.png`.",
        "",
    ]
    return "\n".join(lines)
