"""AV_S vs AV_E over training seeds: the evaluations `train_av_s_vs_av_e.sh` wrote, per seed and pooled.

Per network: C, MF (authors' rule), missions completed, DT. Pooled over the seeds of an arm:
Wilson intervals and the AV_S - AV_E difference with Newcombe's interval, which treat every
evaluation episode as independent. On the paper layout a greedy network's episodes are nearly
one episode (each cell is 0 or 100 %), so the test that respects that is on networks: Fisher's
exact test of "networks whose MF is below 50 %" (they guide) between the arms.

    python experiments/paper_layout/seed_table.py --seeds 0 1 2            # the authors' weights
    python experiments/paper_layout/seed_table.py --seeds 0 1 2 --tag w30  # 3x mission weight
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from scipy.stats import fisher_exact

from socialdrive.reports.stats import rate_difference_ci, wilson

HERE = Path(__file__).resolve().parent
MODES = ("AV_S", "AV_E")


def load(results: Path, mode: str, seed: int, tag: str) -> dict:
    path = results / f"{mode}_s{seed}{'_' + tag if tag else ''}.json"
    if not path.is_file():
        raise ValueError(f"no evaluation {path.name} in {results} (run train_av_s_vs_av_e.sh first)")
    return json.loads(path.read_text())


def pct_ci(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{100 * k / n:.3g} [{100 * lo:.3g}, {100 * hi:.3g}]"


def build(results: Path, seeds: list[int], tag: str) -> str:
    rows = {m: [load(results, m, s, tag) for s in seeds] for m in MODES}
    lines = ["| network | C % | MF % (authors') | completed % | DT m |", "|---|---|---|---|---|"]
    for m in MODES:
        for s, r in zip(seeds, rows[m]):
            lines.append(
                f"| {m}, seed {s} | {100 * r['crash_rate']:.3g} | {100 * r['mission_failure_rate']:.3g} | "
                f"{100 * r['mission_completed_rate']:.3g} | {r['distance_travelled_av']:.0f} |"
            )
    pooled = {}
    for m in MODES:
        n = sum(r["episodes"] for r in rows[m])
        pooled[m] = {
            key: (round(sum(r[key] * r["episodes"] for r in rows[m])), n)
            for key in ("crash_rate", "mission_failure_rate")
        }
        lines.append(
            f"| {m}, pooled ({n} episodes) | {pct_ci(*pooled[m]['crash_rate'])} | "
            f"{pct_ci(*pooled[m]['mission_failure_rate'])} | | |"
        )
    lines.append("")
    for key, label in (("crash_rate", "C"), ("mission_failure_rate", "MF")):
        (k1, n1), (k2, n2) = pooled["AV_S"][key], pooled["AV_E"][key]
        d, lo, hi = rate_difference_ci(k1, n1, k2, n2)
        lines.append(
            f"- AV_S - AV_E, {label}: {100 * d:+.3g} pp, Newcombe 95 % CI [{100 * lo:+.3g}, {100 * hi:+.3g}] "
            "(episodes pooled as independent)"
        )
    guides = {m: sum(r["mission_failure_rate"] < 0.5 for r in rows[m]) for m in MODES}
    _, p = fisher_exact(
        [[guides["AV_S"], len(seeds) - guides["AV_S"]], [guides["AV_E"], len(seeds) - guides["AV_E"]]],
        alternative="greater",
    )
    lines.append(
        f"- networks that let the merger in (MF < 50 %): AV_S {guides['AV_S']} of {len(seeds)}, "
        f"AV_E {guides['AV_E']} of {len(seeds)}; Fisher's exact test, one-sided (AV_S more): p = {p:.3g}"
    )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    ap.add_argument("--tag", default="", help="the TAG the runs were trained with (e.g. w30); default none")
    ap.add_argument("--results", type=Path, default=HERE / "results" / "train")
    args = ap.parse_args(argv)
    try:
        table = build(args.results, args.seeds, args.tag)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(table, end="")
    return 0


if __name__ == "__main__":
    sys.exit(main())
