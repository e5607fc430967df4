"""``summary.md`` of a calibration sweep (calibrated presets beside the paper's Table 3, the
classifier's rule and numbers, the figures per class, and the provenance). The summary of a
calibration from recorded tracks is ``calibration.tracks_summary``."""
from __future__ import annotations

from pathlib import Path
from typing import Callable, Mapping

import numpy as np

from traffic import presets as _presets
from traffic.atomic import atomic_write
from traffic.params import FIELD_RANGES

from .classifier import CLASSES

SYMBOLS = {"politeness": "sin φ_e", "lane_change_threshold": "Δa_th (m/s²)", "safe_braking": "b_safe (m/s²)",
           "time_headway": "T0 (s)", "min_gap": "d0 (m)", "max_accel": "acc_max (m/s²)",
           "comfort_decel": "acc_des (m/s²)", "desired_speed": "v0 (m/s)", "accel_exponent": "δ"}


def _fmt(v) -> str:
    if isinstance(v, str):
        return v
    v = float(v)
    if np.isinf(v):
        return "∞"
    if np.isnan(v):
        return "–"
    return f"{v:.3g}"


def preset_table(presets: Mapping, reference: Mapping, suffixes: tuple[str, str],
                 label: Callable[[str], str] = lambda f: f"`{f}`") -> list[str]:
    """Markdown rows of every ``DriverParams`` field: per class the preset and the reference
    value, in columns named with ``suffixes``; ``label`` writes a field's first cell."""
    lines = ["| field | " + " | ".join(f"{n}{suffixes[0]} | {n}{suffixes[1]}" for n in CLASSES) + " |",
             "|---|" + "---|" * (2 * len(CLASSES))]
    for f in FIELD_RANGES:
        cells = []
        for n in CLASSES:
            cells += [_fmt(getattr(presets[n], f)), _fmt(getattr(reference[n], f))]
        lines.append(f"| {label(f)} | " + " | ".join(cells) + " |")
    return lines


def render(config, samples, clf, presets: Mapping, validation: Mapping, provenance: Mapping) -> str:
    paper = _presets.paper()
    protocol = config.protocol
    lines = [f"# Calibrated driver presets: {protocol.scenario}", ""]
    lines += [f"{config.samples} samples ({config.sampler}, seed {config.seed}) x {config.seeds} seeds, "
              f"backend `{protocol.backend}`, socialdrive {provenance.get('package_version', '?')}.", ""]
    lines += ["## Presets (calibrated | paper Table 3)", ""]
    lines += preset_table(presets, paper, (" cal.", " paper"),
                          lambda f: f"`{f}` {SYMBOLS[f]}" + ("" if f in config.space.ranges else " (fixed)"))
    lines += ["", "Representative preset of a class: the nearest of the class's samples to its anchor (the paper preset) in SLE space "
              "that stays in its class on fresh episodes (run seed "
              f"{validation[CLASSES[0]].get('selection_run_seed', '?')}), relative to the paper presets on the same episodes; "
              + "; ".join(f"{n}: sample {validation[n].get('sample', '?')}, candidate {validation[n].get('candidate', '?')} "
                          f"of {validation[n].get('candidates', '?')}" for n in CLASSES) + ".", ""]

    lines += ["## Classifier", "",
              "- score s = w_l z_l + w_o z_o with z = (log(1 + SLE) - median) / (IQR / 1.349) over the sweep;",
              f"  centre {_fmt(clf.center[0])}, {_fmt(clf.center[1])}; scale {_fmt(clf.scale[0])}, {_fmt(clf.scale[1])}",
              f"- weights w_l = {clf.weights[0]:.3f}, w_o = {clf.weights[1]:.3f} (direction from the conservative to "
              "the aggressive anchor, negative parts set to 0)",
              f"- rule `{clf.rule}`: conservative if s < {clf.thresholds[0]:.3f}, aggressive if s > "
              f"{clf.thresholds[1]:.3f}, moderate otherwise" + (f" ({clf.note})" if clf.note else ""), ""]
    lines += ["| preset (same protocol) | SLE_l | SLE_o | score | class | class vs anchors on the same episodes |",
              "|---|---|---|---|---|---|"]
    for n in CLASSES:
        a = clf.anchors.get(n)
        if a:
            lines.append(f"| paper {n} (sweep episodes) | {_fmt(a['sle_l'])} | {_fmt(a['sle_o'])} | {a['score']:.3f} | "
                         f"{clf.classify(a['sle_l'], a['sle_o'])} | {n} |")
    for n in CLASSES:
        v = validation[n]
        lines.append(f"| calibrated {n} (confirmation: run seed {v.get('run_seed', '?')}, {v.get('seeds', '?')} seeds) | "
                     f"{_fmt(v['sle_l'])} | {_fmt(v['sle_o'])} | {v['score']:.3f} | {v['behavior']} | {v.get('behavior_relative', '?')} |")
    fresh = provenance.get("validation_anchors", {})
    if fresh:
        lines += ["", "Paper presets on the confirmation episodes: " + ", ".join(
            f"{n} score {fresh[n]['score']:.3f} ({fresh[n]['behavior']})" for n in CLASSES if n in fresh) + "."]
    lines.append("")

    sweep = samples[samples["role"] == "sweep"]
    cols = ("sle_l", "sle_o", "mean_speed", "lane_changes_per_vehicle_minute", "min_ttc", "crash_rate")
    lines += ["## Samples per class (medians over the class's samples)", "",
              "| class | samples | " + " | ".join(cols) + " |", "|---|---|" + "---|" * len(cols)]
    for n in CLASSES:
        part = sweep[sweep["behavior"] == n]
        vals = [_fmt(np.median(part[c])) if len(part) else "–" for c in cols]
        lines.append(f"| {n} | {len(part)} | " + " | ".join(vals) + " |")
    lines.append("")
    # How strongly each varied field drives the score: Spearman rank correlation over the sweep.
    from scipy.stats import spearmanr

    lines += ["## Which parameters drive the score (Spearman ρ over the sweep)", "", "| field | ρ |", "|---|---|"]
    for f in config.space.names:
        rho = spearmanr(sweep[f], sweep["score"]).statistic if sweep[f].nunique() > 1 else float("nan")
        lines.append(f"| `{f}` | {_fmt(rho)} |")
    lines.append("")

    ident = provenance.get("identifiability")
    if ident:
        lines += ["## Identifiability: which fields the style estimates respond to", "",
                  f"{ident['method']}. A preset's not-identified fields keep the paper preset's value "
                  "(the sample's draw would be arbitrary).", "",
                  "| field | η² score | η² log(1+SLE_l) | η² log(1+SLE_o) | effect on the score | noise (99 %) "
                  "| effect / moderate band | identified |", "|---|---|---|---|---|---|---|---|"]
        nan = float("nan")
        for f, r in ident["fields"].items():
            lines.append(f"| `{f}` | {_fmt(r.get('eta2_score', nan))} | {_fmt(r.get('eta2_sle_l', nan))} | "
                         f"{_fmt(r.get('eta2_sle_o', nan))} | {_fmt(r.get('effect', nan))} | {_fmt(r.get('null', nan))} | "
                         f"{_fmt(r.get('effect_per_band', nan))} | {'yes' if r['identified'] else 'no'} |")
        kept = {n: f for n, f in ident.get("reference_values_kept", {}).items() if f}
        lines += ["", "Paper values kept: " + ("; ".join(f"{n}: {', '.join(f)}" for n, f in kept.items()) if kept
                                               else "none (every varied field is identified)") + ".", ""]
    lines += ["## Protocol", "",
              f"{protocol.n_probes} probe HVs carry the sample among {protocol.n_hvs - protocol.n_probes} background HVs "
              f"(the `moderate` preset, desired speeds spread over {protocol.background_speed[0]:g}-"
              f"{protocol.background_speed[1]:g} m/s), {protocol.n_avs} AVs; {protocol.duration:g} s at "
              f"{protocol.policy_frequency:g} Hz, radius {protocol.radius:g} m, SLE statistic `{protocol.statistic}`; "
              f"episode seeds {protocol.seed}..{protocol.seed + config.seeds - 1} for every sample. "
              f"Per sample: SLE = {'20 % trimmed mean' if protocol.aggregate == 'trimmed' else protocol.aggregate} over probes and seeds; mean speed, lane changes per vehicle-minute and "
              "crash rate = means over seeds; min TTC = median over seeds of the probes' minimum.", "",
              "Figures: `figures/sle_scatter.png`, `figures/params_vs_score.png`, `figures/sle_timeseries.png`.", ""]
    if provenance.get("notes"):
        lines += ["Notes: " + "; ".join(provenance["notes"]), ""]
    return "\n".join(lines)


def write_summary(path: Path, config, samples, clf, presets, validation, provenance) -> Path:
    return atomic_write(path, render(config, samples, clf, presets, validation, provenance))
