"""What the lateral-style scripts share: the protocols compared, and writing a result as
``<stem>.json`` and ``<stem>.md``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))  # the scripts run from any checkout

#: the protocol before issue 24 and the one chosen (``Protocol`` fields; the scenario is added per run)
OLD = {"lanes": 3, "n_hvs": 18, "n_probes": 5, "background_speed": (16.0, 26.0)}
CHOSEN = {"lanes": 4, "n_hvs": 24, "n_probes": 8, "background_speed": (14.0, 30.0)}


def write_results(out: str | Path, stem: str, result, markdown: str, say: bool = True, **json_options) -> Path:
    """Write ``result`` to ``out/<stem>.json`` (``json.dumps(result, indent=1, **json_options)``) and
    ``markdown`` to ``out/<stem>.md``, creating ``out``; with ``say``, print which files were
    written. Returns the markdown file's path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / f"{stem}.json").write_text(json.dumps(result, indent=1, **json_options))
    (out / f"{stem}.md").write_text(markdown)
    if say:
        print(f"wrote {out / stem}.json and {stem}.md")
    return out / f"{stem}.md"
