"""Lateral style: after a calibration sweep, how well do the two axes' classes hold on samples and
episodes they were not fitted on, how do the paper's and the authors' presets classify, and which
fields move each score (before / after)?

Inputs: a finished sweep of ``socialdrive calibrate`` (its ``presets.json`` holds the two-axis
classifier and the identifiability tables) and optionally the sweep of an earlier socialdrive
(``--before``: its one-score identifiability table). Outputs in ``--out`` (default ``results/``
next to this file): ``SCENARIO.json``, ``SCENARIO.md`` and ``figures/SCENARIO_*.png``.

Held-out samples: a sweep of the same space and protocol with another sampler seed (1) on other
episodes (run seed 3; the fit used 0, the preset selection 1 and the confirmation 2), classified
with the stored classifier (``calibration.classifier.StyleClassifier``). Its reference class per
axis is the parameters' own: the paper's Table 3 preset nearest in that axis' fields
(``traffic.params.LATERAL_FIELDS`` / ``LONGITUDINAL_FIELDS`` that the sweep varies, each scaled
to its sweep range); for the single label, nearest over all varied fields. Axis-only held-out
samples vary one axis' fields and hold the other axis at the moderate preset (the chapter's 2-D
sensitivity varies them so). The paper's and the authors' presets are classified on
``--seeds`` episodes of run seed 3.

    python experiments/lateral_style/lateral_style.py --sweep runs/cal-merge --before runs/cal-merge-before
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
from shared import HERE, write_results  # beside this script; it puts the checkout on sys.path

from socialdrive.calibration.classifier import AXES, CLASSES, StyleClassifier  # noqa: E402
from socialdrive.calibration.classify import load_classifier  # noqa: E402
from socialdrive.calibration.fit import aggregate_samples  # noqa: E402
from socialdrive.calibration.parts import read_rows  # noqa: E402
from socialdrive.calibration.protocol import Protocol, aggregate, run_samples  # noqa: E402
from socialdrive.calibration.space import ParameterSpace  # noqa: E402
from socialdrive.calibration.sweep import SweepConfig, run_sweep  # noqa: E402
from socialdrive.traffic import presets as tp  # noqa: E402
from socialdrive.traffic.params import LATERAL_FIELDS, LONGITUDINAL_FIELDS  # noqa: E402

HELDOUT_SAMPLER_SEED = 1
HELDOUT_RUN_SEED = 3


def reference_class(frame, fields, space: ParameterSpace) -> np.ndarray:
    """Per row, the Table 3 preset nearest in ``fields`` (each scaled by its sweep range)."""
    paper = tp.paper()
    fields = [f for f in fields if f in space.ranges]
    span = np.array([space.ranges[f][1] - space.ranges[f][0] for f in fields])
    x = frame[fields].to_numpy(dtype=float) / span
    centres = np.array([[getattr(paper[c], f) for f in fields] for c in CLASSES]) / span
    d = np.linalg.norm(x[:, None, :] - centres[None, :, :], axis=2)
    return np.array(CLASSES, dtype=object)[np.argmin(d, axis=1)]


def confusion(truth, predicted) -> dict:
    """``{"matrix": rows = reference class, columns = predicted (CLASSES order), "agreement"}``."""
    m = [[int(np.sum((np.asarray(truth) == t) & (np.asarray(predicted) == p))) for p in CLASSES] for t in CLASSES]
    n = int(np.sum(m))
    return {
        "classes": list(CLASSES),
        "matrix": m,
        "n": n,
        "agreement": float(np.trace(np.array(m)) / n) if n else float("nan"),
    }


def heldout(
    config: SweepConfig, out: Path, clf: StyleClassifier, samples: int, workers: int, label: str, space: ParameterSpace
) -> dict:
    cfg = SweepConfig(
        space=space,
        protocol=config.protocol.replace(seed=HELDOUT_RUN_SEED),
        samples=samples,
        seeds=config.seeds,
        sampler=config.sampler,
        seed=HELDOUT_SAMPLER_SEED,
    )
    run_sweep(cfg, out, workers=workers, progress=False, finish=False)
    s = aggregate_samples(read_rows(out), cfg.protocol.aggregate)
    s = s[s["role"] == "sweep"].reset_index(drop=True)
    classes = clf.classes({c: s[c].to_numpy() for c in clf.features})
    result = {
        "samples": int(len(s)),
        "sampler_seed": HELDOUT_SAMPLER_SEED,
        "run_seed": HELDOUT_RUN_SEED,
        "varied": list(space.names),
    }
    for axis, fields in (("lateral", LATERAL_FIELDS), ("longitudinal", LONGITUDINAL_FIELDS)):
        if any(f in space.ranges for f in fields):
            result[axis] = confusion(reference_class(s, fields, space), classes[axis])
    result["behavior"] = confusion(reference_class(s, list(space.names), space), classes["behavior"])
    print(
        f"  held-out {label}: "
        + ", ".join(f"{k} agreement {v['agreement']:.2f}" for k, v in result.items() if isinstance(v, dict)),
        flush=True,
    )
    return result


def classify_sets(sets: dict, protocol: Protocol, clf: StyleClassifier, seeds: int) -> dict:
    out = {}
    for (source, name), rows in zip(sets, run_samples(list(sets.values()), protocol, seeds)):
        agg = aggregate(rows, protocol.aggregate)
        s = clf.scores(agg)
        out.setdefault(source, {})[name] = {
            **clf.classes(agg),
            "score_lateral": s["lateral"],
            "score_longitudinal": s["longitudinal"],
            "score": s["combined"],
            "lane_changes_per_probe_minute": agg["lane_changes_per_vehicle_minute"],
        }
    return out


def ident_table(provenance: dict) -> dict:
    """Axis -> field -> effect in moderate bands (and identified), from a presets file's provenance:
    the two-axis form (``scores``) or the one-score form (``fields`` with ``effect_per_band``)."""
    ident = provenance.get("identifiability", {})
    if "scores" in ident:
        return {
            axis: {
                f: {
                    "effect_per_band": r.get("effect_per_band"),
                    "identified": r["identified"],
                    "eta2": r.get("eta2_score"),
                }
                for f, r in t.items()
            }
            for axis, t in ident["scores"].items()
        }
    return {
        "score (one axis)": {
            f: {"effect_per_band": r.get("effect_per_band"), "identified": r["identified"], "eta2": r.get("eta2_score")}
            for f, r in ident.get("fields", {}).items()
        }
    }


def figure(samples, clf: StyleClassifier, path: Path, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    colors = {"aggressive": "#d62728", "moderate": "#ff7f0e", "conservative": "#1f77b4"}
    sweep = samples[samples["role"] == "sweep"]
    fig, ax = plt.subplots(figsize=(6.0, 5.0))
    for name, c in colors.items():
        part = sweep[sweep["behavior"] == name]
        ax.scatter(
            part["score_longitudinal"], part["score_lateral"], s=8, alpha=0.5, color=c, label=f"{name} ({len(part)})"
        )
    for name, a in clf.anchors.items():
        ax.scatter(
            [a["score_longitudinal"]],
            [a["score_lateral"]],
            marker="*",
            s=240,
            color=colors[name],
            edgecolor="k",
            zorder=5,
        )
        ax.annotate(
            f"paper {name}",
            (a["score_longitudinal"], a["score_lateral"]),
            xytext=(6, 6),
            textcoords="offset points",
            fontsize=8,
        )
    for v in (-0.5, 0.5):
        ax.axhline(v, color="grey", lw=0.8, ls="--")
        ax.axvline(v, color="grey", lw=0.8, ls="--")
    ax.set_xlabel("longitudinal score (moderate bands)")
    ax.set_ylabel("lateral score (moderate bands)")
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8, title="single label", title_fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)


def markdown(scenario: str, r: dict) -> str:
    lines = [f"# Lateral style on {scenario}", ""]
    lines += [
        "## Identifiability: effect per field in moderate bands (* identified: above the 99 % "
        "permutation noise and >= 0.2 bands)",
        "",
    ]
    tables = {
        **({f"before: {k}": v for k, v in r["before"].items()} if r.get("before") else {}),
        **{f"after: {k}": v for k, v in r["after"].items()},
    }
    fields = list(next(iter(r["after"].values())))
    lines += ["| field | " + " | ".join(tables) + " |", "|---|" + "---|" * len(tables)]
    for f in fields:
        cells = []
        for t in tables.values():
            e = t.get(f, {})
            cells.append(
                "–"
                if e.get("effect_per_band") is None
                else f"{e['effect_per_band']:.2f}{' *' if e['identified'] else ''}"
            )
        lines.append(f"| `{f}` | " + " | ".join(cells) + " |")
    lines.append("")
    for key, block in r["heldout"].items():
        lines += [
            f"## Held-out samples ({key}): {block['samples']} samples, sampler seed {block['sampler_seed']}, "
            f"run seed {block['run_seed']}; rows = reference class, columns = predicted",
            "",
        ]
        for axis in (*AXES, "behavior"):
            if axis in block:
                c = block[axis]
                lines += [
                    f"{axis if axis != 'behavior' else 'single label'} (agreement {c['agreement']:.2f}):",
                    "",
                    "| reference \\ predicted | " + " | ".join(CLASSES) + " |",
                    "|---|---|---|---|",
                ]
                lines += [f"| {t} | " + " | ".join(str(v) for v in row) + " |" for t, row in zip(CLASSES, c["matrix"])]
                lines.append("")
    lines += [
        f"## Presets ({r['preset_seeds']} episodes of run seed {HELDOUT_RUN_SEED})",
        "",
        "| source | preset | (lateral, longitudinal) | single label | lateral u | longitudinal u | "
        "lane changes / probe-min |",
        "|---|---|---|---|---|---|---|",
    ]
    for source, block in r["presets"].items():
        for name, v in block.items():
            lines.append(
                f"| {source} | {name} | ({v['lateral']}, {v['longitudinal']}) | {v['behavior']} | "
                f"{v['score_lateral']:.2f} | {v['score_longitudinal']:.2f} | "
                f"{v['lane_changes_per_probe_minute']:.2f} |"
            )
    lines.append("")
    for source, per_axis in r["preset_confusion"].items():
        lines.append(
            f"{source}: "
            + "; ".join(
                f"{axis} {c['agreement'] * c['n']:.0f} of {c['n']} on the diagonal" for axis, c in per_axis.items()
            )
        )
    return "\n".join([*lines, ""])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sweep", required=True, help="finished sweep directory of socialdrive calibrate")
    ap.add_argument("--before", default=None, help="sweep directory of an earlier socialdrive (one-score table)")
    ap.add_argument("--heldout-samples", type=int, default=400)
    ap.add_argument("--axis-samples", type=int, default=200, help="held-out samples per axis-only sweep")
    ap.add_argument("--seeds", type=int, default=12, help="episodes per preset (default 12)")
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", default=str(HERE / "results"))
    args = ap.parse_args(argv)
    sweep = Path(args.sweep)
    doc = tp.read(sweep / "presets.json")
    scenario = doc["provenance"]["scenario"]
    clf, provenance = load_classifier(sweep / "presets.json", scenario)
    if not isinstance(clf, StyleClassifier):
        raise SystemExit(
            f"lateral_style.py: error: {sweep / 'presets.json'} holds a one-score classifier; "
            "give a sweep of this socialdrive"
        )
    config_doc = json.loads((sweep / "config.json").read_text())
    space = ParameterSpace.from_mapping(
        {"ranges": config_doc["space"]["ranges"], "fixed": config_doc["space"]["fixed"]}
    )
    config = SweepConfig(
        space=space,
        protocol=Protocol.from_dict(config_doc["protocol"]),
        samples=config_doc["samples"],
        seeds=config_doc["seeds"],
        sampler=config_doc["sampler"],
        seed=config_doc["seed"],
    )
    print(f"{scenario}: held-out sweeps and presets", flush=True)
    runs = sweep.parent / f"{sweep.name}-heldout"
    result = {"scenario": scenario, "sweep": sweep.name, "after": ident_table(provenance)}
    if args.before:
        result["before"] = ident_table(tp.read(Path(args.before) / "presets.json")["provenance"])
    result["heldout"] = {
        "full space": heldout(config, runs / "full", clf, args.heldout_samples, args.workers, "full", space)
    }
    moderate = tp.paper()["moderate"]
    for axis, fields in (("lateral", LATERAL_FIELDS), ("longitudinal", LONGITUDINAL_FIELDS)):
        ranges = {f: r for f, r in space.ranges.items() if f in fields}
        fixed = {**space.fixed, **{f: getattr(moderate, f) for f in space.ranges if f not in fields}}
        sub = ParameterSpace(ranges=ranges, fixed=fixed)
        result["heldout"][f"{axis} fields only"] = heldout(
            config, runs / axis, clf, args.axis_samples, args.workers, f"{axis} only", sub
        )
    sets = {
        **{("Table 3", n): p for n, p in tp.paper().items()},
        **{("authors", n): p for n, p in tp.authors().items()},
    }
    protocol = config.protocol.replace(seed=HELDOUT_RUN_SEED)
    result["preset_seeds"] = args.seeds
    result["presets"] = classify_sets(sets, protocol, clf, args.seeds)
    result["preset_confusion"] = {
        source: {axis: confusion(list(block), [block[n][axis] for n in block]) for axis in (*AXES, "behavior")}
        for source, block in result["presets"].items()
    }
    out = write_results(args.out, scenario, result, markdown(scenario, result), say=False, default=float).parent
    import pandas as pd

    figure(
        pd.read_parquet(sweep / "samples.parquet"),
        clf,
        out / "figures" / f"{scenario}_axes.png",
        f"{scenario}: {config.samples} samples x {config.seeds} seeds, (lateral, longitudinal) scores",
    )
    print(markdown(scenario, result))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
