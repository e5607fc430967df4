"""The standard reference on the paper layout beside the old (dense) layout and the chapter.

Reads the tables `socialdrive report` wrote for both references and puts each cell side by side:
comparison with related architectures (C and MF per HV behaviour), SAA vs MAA (C), the
diagonal of the adaptation matrix (C), and the H1-H3 verdicts. Writes markdown to stdout or --out.

    python experiments/paper_layout/reference_tables.py \
        --paper-layout data/reference/standard --dense data/reference/standard_dense \
        --out experiments/paper_layout/results/reference_vs_dense.md
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
from pathlib import Path

from socialdrive.traffic.atomic import atomic_write

BEHAVIORS = ("aggressive", "moderate", "conservative")


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def point(cell: str | None) -> str:
    """'12 [7, 19.8]' -> '12'; missing -> '-'."""
    if not cell:
        return "-"
    head = cell.split(" [")[0].strip()
    try:
        return f"{float(head):.3g}"
    except ValueError:
        return head


def paired_rows(new: Path, old: Path, table: str, key: str) -> tuple[dict, dict]:
    """The rows of ``tables/TABLE.csv`` of both references, by their ``key`` column."""
    return tuple({r[key]: r for r in read_csv(ref / "tables" / f"{table}.csv")} for ref in (new, old))


def markdown(head: list[str], rows: list[list[str]]) -> list[str]:
    return ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)] + ["| " + " | ".join(r) + " |" for r in rows]


def comparison(new: Path, old: Path) -> list[str]:
    rows_new, rows_old = paired_rows(new, old, "comparison", "approach")
    head = ["approach"]
    for b in BEHAVIORS:
        head += [
            f"{b} C % paper layout / dense / chapter",
            f"{b} MF % paper layout / dense / chapter",
            f"{b} completed % (paper layout)",
        ]
    rows = []
    for approach, r in rows_new.items():
        o = rows_old.get(approach, {})
        cells = [approach]
        for b in BEHAVIORS:
            chapter = (r.get(f"{b} paper C/MF/DT") or "- / - / -").split(" / ")
            cells.append(f"{point(r.get(f'{b} C %'))} / {point(o.get(f'{b} C %'))} / {chapter[0]}")
            cells.append(f"{point(r.get(f'{b} MF %'))} / {point(o.get(f'{b} MF %'))} / {chapter[1]}")
            cells.append(point(r.get(f"{b} completed %")))
        rows.append(cells)
    return markdown(head, rows)


def coordination(new: Path, old: Path) -> list[str]:
    rows_new, rows_old = paired_rows(new, old, "coordination", "agents")
    head = ["agents"] + [f"{b} C % paper layout / dense / chapter" for b in BEHAVIORS]
    return markdown(
        head,
        [
            [agents]
            + [
                f"{point(r.get(b))} / {point(rows_old.get(agents, {}).get(b))} / {r.get(f'{b} (paper)', '-')}"
                for b in BEHAVIORS
            ]
            for agents, r in rows_new.items()
        ],
    )


def adaptation_diagonal(new: Path, old: Path) -> list[str]:
    def diagonal(path: Path) -> dict[str, str]:
        return {r["train"]: r.get(r["train"], "") for r in read_csv(path / "tables" / "adaptation_C.csv")}

    d_new, d_old = diagonal(new), diagonal(old)
    out = ["| trained and tested on | C % paper layout | C % dense |", "|---|---|---|"]
    out += [f"| {domain} | {point(c)} | {point(d_old.get(domain))} |" for domain, c in d_new.items()]
    return out


def hypotheses(new: Path, old: Path) -> list[str]:
    def verdicts(path: Path) -> dict[str, dict]:
        return {h["name"]: h for h in json.loads((path / "hypotheses.json").read_text())}

    h_new, h_old = verdicts(new), verdicts(old)
    out = ["| hypothesis | paper layout | dense |", "|---|---|---|"]
    for name in sorted(h_new):
        out.append(
            f"| {name}: {h_new[name]['claim']} | {h_new[name]['summary']} | {h_old.get(name, {}).get('summary', '-')} |"
        )
    return out


def build(new: Path, old: Path) -> str:
    parts = [
        f"# Standard reference: paper layout (`{new}`) beside the dense layout (`{old}`) and the chapter",
        "",
        "Point estimates; the intervals and episode counts are in each reference's report.md.",
        "",
        "## Comparison with related architectures (merge)",
        "",
        *comparison(new, old),
        "",
        "## SAA vs MAA (merge), C %",
        "",
        *coordination(new, old),
        "",
        "## Adaptation matrix, diagonal (trained and tested in the same domain), C %",
        "",
        *adaptation_diagonal(new, old),
        "",
        "## Hypotheses",
        "",
        *hypotheses(new, old),
        "",
    ]
    return "\n".join(parts)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--paper-layout", type=Path, default=Path("data/reference/standard"))
    ap.add_argument("--dense", type=Path, default=Path("data/reference/standard_dense"))
    ap.add_argument("--out", type=Path, default=None, help="markdown file (default: stdout)")
    args = ap.parse_args(argv)
    for label, path in (("--paper-layout", args.paper_layout), ("--dense", args.dense)):
        if not (path / "tables" / "comparison.csv").is_file():
            print(
                f"error: {label} {path} has no tables/comparison.csv (a `socialdrive report` output folder)",
                file=sys.stderr,
            )
            return 2
    text = build(args.paper_layout, args.dense)
    if args.out is None:
        print(text)
        return 0
    args.out.parent.mkdir(parents=True, exist_ok=True)
    atomic_write(args.out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
