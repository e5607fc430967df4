"""``summary.md`` of a calibration sweep (calibrated presets beside the paper's Table 3, the
classifier's rule and numbers, the figures per class, and the provenance). The summary of a
calibration from recorded tracks is ``calibration.tracks_summary``."""

from __future__ import annotations

from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from socialdrive.traffic import presets as _presets
from socialdrive.traffic.atomic import atomic_write
from socialdrive.traffic.params import FIELD_RANGES

from .classifier import CLASSES
from .protocol import LATERAL_FEATURES, LONGITUDINAL_FEATURES, TRAFFIC_FIGURES

SYMBOLS = {
    "politeness": "sin φ_e",
    "lane_change_threshold": "Δa_th (m/s²)",
    "safe_braking": "b_safe (m/s²)",
    "time_headway": "T0 (s)",
    "min_gap": "d0 (m)",
    "max_accel": "acc_max (m/s²)",
    "comfort_decel": "acc_des (m/s²)",
    "desired_speed": "v0 (m/s)",
    "accel_exponent": "δ",
}


def _fmt(v) -> str:
    if isinstance(v, str):
        return v
    v = float(v)
    if np.isinf(v):
        return "∞"
    if np.isnan(v):
        return "–"
    return f"{v:.3g}"


def preset_table(
    presets: Mapping, reference: Mapping, suffixes: tuple[str, str], label: Callable[[str], str] = lambda f: f"`{f}`"
) -> list[str]:
    """Markdown rows of every ``DriverParams`` field: per class the preset and the reference
    value, in columns named with ``suffixes``; ``label`` writes a field's first cell."""
    lines = [
        "| field | " + " | ".join(f"{n}{suffixes[0]} | {n}{suffixes[1]}" for n in CLASSES) + " |",
        "|---|" + "---|" * (2 * len(CLASSES)),
    ]
    for f in FIELD_RANGES:
        cells = []
        for n in CLASSES:
            cells += [_fmt(getattr(presets[n], f)), _fmt(getattr(reference[n], f))]
        lines.append(f"| {label(f)} | " + " | ".join(cells) + " |")
    return lines


def _axis_lines(clf) -> list[str]:
    """The two axes' rules (``calibration.classifier.StyleClassifier``)."""
    lines = []
    for axis in ("lateral", "longitudinal"):
        ax = clf.axis(axis)
        terms = " + ".join(f"{w:.3f} z({f})" for f, w in zip(ax.features, ax.weights))
        lines.append(
            f"- **{axis}**: s = {terms}, z = (log(1 + x) - median) / (IQR / 1.349) over the sweep "
            f"(medians {', '.join(_fmt(c) for c in ax.center)}; scales {', '.join(_fmt(c) for c in ax.scale)}); "
            f"rule `{ax.rule}`: conservative if s < {ax.thresholds[0]:.3f}, aggressive if s > "
            f"{ax.thresholds[1]:.3f}" + (f" ({ax.note})" if ax.note else "")
        )
    lines += [
        "- each axis in moderate bands u = (s - band middle) / band width (classes at u = -1/2, +1/2); "
        "the single label: the class of (u_lateral + u_longitudinal) / 2",
        "",
    ]
    return lines


def render(config, samples, clf, presets: Mapping, validation: Mapping, provenance: Mapping) -> str:
    from .classifier import AXES

    paper = _presets.paper()
    protocol = config.protocol
    lines = [f"# Calibrated driver presets: {protocol.scenario}", ""]
    lines += [
        f"{config.samples} samples ({config.sampler}, seed {config.seed}) x {config.seeds} seeds, "
        f"backend `{protocol.backend}`, socialdrive {provenance.get('package_version', '?')}.",
        "",
    ]
    lines += ["## Presets (calibrated | paper Table 3)", ""]
    lines += preset_table(
        presets,
        paper,
        (" cal.", " paper"),
        lambda f: f"`{f}` {SYMBOLS[f]}" + ("" if f in config.space.ranges else " (fixed)"),
    )
    lines += [
        "",
        "Representative preset of a class: the nearest of the class's samples to the paper preset in the "
        "(lateral, longitudinal) score plane that stays in its class on fresh episodes (run seed "
        f"{validation[CLASSES[0]].get('selection_run_seed', '?')}), relative to the paper presets on the same episodes; "
        + "; ".join(
            f"{n}: sample {validation[n].get('sample', '?')}, candidate {validation[n].get('candidate', '?')} "
            f"of {validation[n].get('candidates', '?')}"
            for n in CLASSES
        )
        + ".",
        "",
    ]

    lines += ["## Classifier: two axes and their combination", ""] + _axis_lines(clf)
    lines += [
        "| preset (same protocol) | lateral u | longitudinal u | combined u | (lateral, longitudinal) | "
        "single label | lane changes / probe-min |",
        "|---|---|---|---|---|---|---|",
    ]
    for n in CLASSES:
        a = clf.anchors.get(n)
        if a:
            c = clf.classes(a)
            lines.append(
                f"| paper {n} (sweep episodes) | {a['score_lateral']:.2f} | {a['score_longitudinal']:.2f} | "
                f"{a['score']:.2f} | ({c['lateral']}, {c['longitudinal']}) | {c['behavior']} | "
                f"{_fmt(samples.loc[(samples['role'] == 'anchor') & (samples['name'] == n), 'lane_changes_per_vehicle_minute'].mean())} |"
            )
    fresh = provenance.get("validation_anchors", {})
    for n in CLASSES:
        a = fresh.get(n)
        if a:
            lines.append(
                f"| paper {n} (confirmation episodes) | {a['score_lateral']:.2f} | {a['score_longitudinal']:.2f} | "
                f"{a['score']:.2f} | ({a['lateral']}, {a['longitudinal']}) | {a['behavior']} | "
                f"{_fmt(a['lane_changes_per_vehicle_minute'])} |"
            )
    for n in CLASSES:
        v = validation[n]
        lines.append(
            f"| calibrated {n} (confirmation: run seed {v.get('run_seed', '?')}, {v.get('seeds', '?')} seeds) | "
            f"{v['score_lateral']:.2f} | {v['score_longitudinal']:.2f} | {v['score']:.2f} | "
            f"({v['lateral']}, {v['longitudinal']}) | {v['behavior']} (vs paper presets on the same "
            f"episodes: {v.get('behavior_relative', '?')}) | {_fmt(v['lane_changes_per_vehicle_minute'])} |"
        )
    lines += [
        "",
        "Axis anchors (sweep episodes): "
        + "; ".join(
            f"{axis} {n} u = {_fmt(samples.loc[(samples['role'] == f'anchor_{axis}') & (samples['name'] == n), f'score_{axis}'].mean())}"
            for axis in AXES
            for n in CLASSES
        )
        + ".",
        "",
    ]

    sweep = samples[samples["role"] == "sweep"]
    cols = (*LONGITUDINAL_FEATURES, *LATERAL_FEATURES, "sle_lane", *TRAFFIC_FIGURES)
    cols = tuple(c for c in cols if c in sweep)
    lines += [
        "## Samples per class (medians over the class's samples)",
        "",
        "| axis | class | samples | " + " | ".join(cols) + " |",
        "|---|---|---|" + "---|" * len(cols),
    ]
    for axis in (*AXES, "behavior"):
        for n in CLASSES:
            part = sweep[sweep[axis] == n]
            vals = [_fmt(np.median(part[c])) if len(part) else "–" for c in cols]
            lines.append(
                f"| {axis if axis != 'behavior' else 'single label'} | {n} | {len(part)} | " + " | ".join(vals) + " |"
            )
    lines.append("")
    from scipy.stats import spearmanr

    score_cols = (("score_lateral", "lateral"), ("score_longitudinal", "longitudinal"), ("score", "combined"))
    lines += [
        "## Which parameters drive the scores (Spearman ρ over the sweep)",
        "",
        "| field | " + " | ".join(label for _, label in score_cols) + " |",
        "|---|---|---|---|",
    ]
    for f in config.space.names:
        cells = [
            _fmt(spearmanr(sweep[f], sweep[c]).statistic) if sweep[f].nunique() > 1 else "–" for c, _ in score_cols
        ]
        lines.append(f"| `{f}` | " + " | ".join(cells) + " |")
    lines.append("")

    ident = provenance.get("identifiability")
    if ident:
        lines += [
            "## Identifiability: which fields the scores respond to",
            "",
            f"{ident['method']}. A preset's not-identified fields keep the paper preset's value "
            "(the sample's draw would be arbitrary). Effects are in moderate bands of each score.",
            "",
        ]
        nan = float("nan")
        for axis, table in ident["scores"].items():
            extra = sorted({k[5:] for r in table.values() for k in r if k.startswith("eta2_") and k != "eta2_score"})
            lines += [
                f"**{axis} score**",
                "",
                "| field | η² score | "
                + " | ".join(f"η² log(1+{e})" for e in extra)
                + " | effect (bands) | noise (99 %) | identified |",
                "|---|---|" + "---|" * len(extra) + "---|---|---|",
            ]
            for f, r in table.items():
                lines.append(
                    f"| `{f}` | {_fmt(r.get('eta2_score', nan))} | "
                    + " | ".join(_fmt(r.get(f"eta2_{e}", nan)) for e in extra)
                    + f" | {_fmt(r.get('effect_per_band', nan))} | {_fmt(r.get('null', nan))} | "
                    f"{'yes' if r['identified'] else 'no'} |"
                )
            lines.append("")
        kept = {n: f for n, f in ident.get("reference_values_kept", {}).items() if f}
        lines += [
            "Paper values kept (identified on neither axis): "
            + (
                "; ".join(f"{n}: {', '.join(f)}" for n, f in kept.items())
                if kept
                else "none (every varied field is identified)"
            )
            + ".",
            "",
        ]
    road = ", ".join(
        f"{k} {getattr(protocol, k):g}" for k in ("lanes", "spawn_end") if getattr(protocol, k) is not None
    )
    lines += [
        "## Protocol",
        "",
        f"{protocol.n_probes} probe HVs carry the sample among {protocol.n_hvs - protocol.n_probes} background HVs "
        f"(the `moderate` preset, desired speeds spread over {protocol.background_speed[0]:g}-"
        f"{protocol.background_speed[1]:g} m/s), {protocol.n_avs} AVs"
        + (f"; road: {road}" if road else "")
        + f"; {protocol.duration:g} s at {protocol.policy_frequency:g} Hz, radius {protocol.radius:g} m, SLE statistic "
        f"`{protocol.statistic}`; lateral figures (`centrality.lateral_estimates`): lane cost {protocol.lane_cost:g} m, "
        f"tight cut-in below {protocol.cut_in_time_gap:g} s, braking horizon {protocol.braking_horizon:g} s; "
        f"episode seeds {protocol.seed}..{protocol.seed + config.seeds - 1} for every sample. "
        f"Per sample: every figure = {'20 % trimmed mean' if protocol.aggregate == 'trimmed' else protocol.aggregate} "
        "over probes and seeds; mean speed, lane changes per vehicle-minute and crash rate = means over seeds; "
        "min TTC = median over seeds of the probes' minimum.",
        "",
        "Figures: `figures/sle_scatter.png`, `figures/params_vs_score.png` (combined), "
        "`figures/params_vs_lateral_score.png`, `figures/params_vs_longitudinal_score.png`, "
        "`figures/sle_timeseries.png`.",
        "",
    ]
    if provenance.get("notes"):
        lines += ["Notes: " + "; ".join(provenance["notes"]), ""]
    return "\n".join(lines)


def write_summary(path: Path, config, samples, clf, presets, validation, provenance) -> Path:
    return atomic_write(path, render(config, samples, clf, presets, validation, provenance))
