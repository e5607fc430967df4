"""The backend comparison (``socialdrive validate-backends``): does the fast backend reproduce
highway-env?

For each scenario x each paper preset x {HV-only, with scripted AVs} it runs the same episodes
(episode k of ``--seed``, k < ``--episodes``) on both backends and compares, per block:

======================================  =========================================
HV mean speed                           within 5 % (relative)
lane changes per vehicle-minute         within 25 % (relative)
crash rate                              within 3 percentage points
mission success rate                    within 10 percentage points
SLE class of each paper preset          the same on both backends
======================================  =========================================

The SLE class comes from the calibrated classifier shipped in ``calibration/presets/SCENARIO.json``
when there is one (``calibration.classify.classify_params`` on each backend); otherwise the
presets are ranked by the SLE figures (``centrality.style_estimates``: mean over HVs of
SLE_o max, then SLE_l max) of the HV-only episodes, the highest rank called aggressive.
The command exits with status 1 when any figure is outside its tolerance.

    socialdrive validate-backends --episodes 50
    socialdrive validate-backends --layout paper --episodes 20
"""

from __future__ import annotations

import math
import sys
import time
from typing import Any, Mapping, Sequence

import numpy as np

from socialdrive.traffic import presets as presets_mod

from .simulate import episode_simulator, run_episodes

#: metric -> (kind, tolerance, floor): "rel" compares |f - h| / max(|h|, floor) with tolerance,
#: "abs" compares |f - h| (rates in [0, 1]). The floor keeps a relative test meaningful where the
#: reference is near zero (e.g. lane changes of conservative traffic).
TOLERANCES: dict[str, tuple[str, float, float]] = {
    "mean_speed_hv": ("rel", 0.05, 1.0),
    "lane_changes_per_vehicle_minute": ("rel", 0.25, 0.1),
    "crash_rate": ("abs", 0.03, 0.0),
    "mission_success_rate": ("abs", 0.10, 0.0),
}
LABELS = {
    "mean_speed_hv": "HV speed [m/s]",
    "lane_changes_per_vehicle_minute": "LC/veh-min",
    "crash_rate": "crash %",
    "mission_success_rate": "mission %",
}
SLE_RADIUS = 20.0  # [m], the traffic-graph radius of the calibration protocol


def block_figures(metrics: Sequence[Mapping[str, Any]]) -> dict[str, float]:
    """The compared figures of one block of episodes."""

    def mean(key):
        v = np.array([m[key] for m in metrics], dtype=float)
        v = v[~np.isnan(v)]
        return float(v.mean()) if v.size else float("nan")

    return {
        "mean_speed_hv": mean("mean_speed_hv"),
        "lane_changes_per_vehicle_minute": mean("lane_changes_per_vehicle_minute"),
        "crash_rate": float(np.mean([bool(m["crashed"]) for m in metrics])),
        "mission_success_rate": float(np.mean([bool(m["mission_success"]) for m in metrics])),
    }


def within(metric: str, reference: float, value: float) -> tuple[bool, float]:
    """(agrees, difference in the tolerance's unit: relative or absolute)."""
    kind, tol, floor = TOLERANCES[metric]
    if math.isnan(reference) and math.isnan(value):
        return True, 0.0
    diff = abs(value - reference)
    if kind == "rel":
        diff = diff / max(abs(reference), floor)
    return bool(diff <= tol + 1e-12), float(diff)


# -- SLE classes -----------------------------------------------------------------------------
def sle_figures(trajectories) -> tuple[float, float]:
    """Mean over HV-only episodes and their non-mission HVs of (SLE_o max, SLE_l max)."""
    from socialdrive.centrality import style_estimates

    o, lat = [], []
    for tr in trajectories:
        est = style_estimates(tr.positions, tr.speeds, tr.dt, SLE_RADIUS)
        keep = ~tr.is_mission & (tr.kind.astype(str) == "HV")
        o.extend(est["sle_o_max"].to_numpy()[keep])
        lat.extend(est["sle_l_max"].to_numpy()[keep])
    return float(np.nanmean(o)), float(np.nanmean(lat))


def rank_classes(figures: Mapping[str, tuple[float, float]]) -> dict[str, str]:
    """Rank presets by (SLE_o, SLE_l): the highest is called aggressive, the lowest conservative."""
    names = sorted(figures, key=lambda n: figures[n], reverse=True)
    labels = {3: ("aggressive", "moderate", "conservative"), 2: ("aggressive", "conservative"), 1: ("moderate",)}.get(
        len(names)
    )
    if labels is None:
        return {n: f"rank {i + 1}" for i, n in enumerate(names)}
    return dict(zip(names, labels))


def calibrated_classes(scenario: str, behaviors: Sequence[str], backend: str, presets=None) -> dict[str, str] | None:
    """Classes from the shipped calibrated classifier, or None when the scenario has none."""
    try:
        from socialdrive.calibration.classify import classify_params, shipped_presets
    except ImportError:
        return None
    path = shipped_presets(scenario)
    if not path.exists():
        return None
    try:
        table = presets or presets_mod.paper()
        return {b: classify_params(table[b], scenario, path, backend=backend)["behavior"] for b in behaviors}
    except ValueError:  # a presets file without a classifier
        return None


# -- the comparison --------------------------------------------------------------------------
def validate(
    scenarios: Sequence[str],
    behaviors: Sequence[str],
    episodes: int,
    seed: int,
    n_avs: int,
    sle: bool = True,
    progress: bool = True,
    presets: str | None = None,
    layout: str = "paper",
    **scenario_options,
) -> dict[str, Any]:
    """Run every block on both backends; the result behind the table (see the module docstring).
    ``presets``: a presets file the HVs drive (default: the paper's Table 3);
    ``scenario_options``: ``traffic``, ``speed_floor``, ``driver_spread`` ... (``ScenarioOptions``)."""
    from importlib.metadata import version

    from tqdm import tqdm

    table = presets_mod.load(presets) if presets else None

    traffic_kinds = (("HV only", 0), (f"{n_avs} AVs", n_avs)) if n_avs else (("HV only", 0),)
    total = len(scenarios) * len(behaviors) * len(traffic_kinds) * episodes * 2
    bar = tqdm(total=total, desc="validate-backends", unit="episode", file=sys.stderr, disable=not progress)
    blocks, seconds = [], {"highway": 0.0, "fast": 0.0}
    sle_rows = []
    for scenario in scenarios:
        sle_data: dict[str, dict[str, list]] = {"highway": {}, "fast": {}}
        for behavior in behaviors:
            for label, k_avs in traffic_kinds:
                figures = {}
                for backend in ("highway", "fast"):
                    bar.set_postfix_str(f"{scenario} {behavior} {label} {backend}")
                    t0 = time.perf_counter()
                    sim = episode_simulator(
                        scenario,
                        behavior,
                        episodes,
                        seed,
                        backend,
                        n_avs=k_avs,
                        record=sle and k_avs == 0,
                        presets=table,
                        layout=layout,
                        **scenario_options,
                    )
                    metrics, trajs = run_episodes(sim, episodes, progress=bar)
                    seconds[backend] += time.perf_counter() - t0
                    figures[backend] = block_figures(metrics)
                    if sle and k_avs == 0:
                        sle_data[backend][behavior] = trajs
                checks = {m: within(m, figures["highway"][m], figures["fast"][m]) for m in TOLERANCES}
                blocks.append(
                    {
                        "scenario": scenario,
                        "behavior": behavior,
                        "traffic": label,
                        "n_avs": k_avs,
                        "episodes": episodes,
                        "highway": figures["highway"],
                        "fast": figures["fast"],
                        "agrees": {m: c[0] for m, c in checks.items()},
                        "difference": {m: c[1] for m, c in checks.items()},
                    }
                )
        if sle:
            sle_rows.extend(_sle_block(scenario, behaviors, sle_data, table))
    bar.close()
    ok = all(all(b["agrees"].values()) for b in blocks) and all(r["agrees"] for r in sle_rows)
    return {
        "episodes": episodes,
        "seed": seed,
        "layout": layout,
        "presets": presets,
        **scenario_options,
        "highway_env_version": version("highway-env"),
        "tolerances": {m: t[:2] for m, t in TOLERANCES.items()},
        "blocks": blocks,
        "sle": sle_rows,
        "seconds": seconds,
        "agrees": ok,
    }


def _sle_block(scenario: str, behaviors: Sequence[str], sle_data, presets=None) -> list[dict[str, Any]]:
    try:
        from socialdrive import centrality  # noqa: F401
    except ImportError:
        return []
    figures = {backend: {b: sle_figures(sle_data[backend][b]) for b in behaviors} for backend in sle_data}
    classes = {}
    method = "calibrated classifier"
    for backend in ("highway", "fast"):
        classes[backend] = calibrated_classes(scenario, behaviors, backend, presets)
    if classes["highway"] is None or classes["fast"] is None:
        method = "rank of (SLE_o max, SLE_l max) over the HV-only episodes"
        classes = {backend: rank_classes(figures[backend]) for backend in figures}
    return [
        {
            "scenario": scenario,
            "behavior": b,
            "method": method,
            "sle_o_max": {k: figures[k][b][0] for k in figures},
            "sle_l_max": {k: figures[k][b][1] for k in figures},
            "highway": classes["highway"][b],
            "fast": classes["fast"][b],
            "agrees": classes["highway"][b] == classes["fast"][b],
        }
        for b in behaviors
    ]


def format_table(result: Mapping[str, Any]) -> str:
    lines = [
        f"validate-backends: {result['episodes']} episodes per block and backend, seed {result['seed']}, "
        f"layout {result.get('layout', 'dense')}, traffic {result.get('traffic') or 'the layout' + chr(39) + 's'} "
        f"(highway | fast; tolerance: speed 5 %, LC 25 %, crash 3 pp, mission 10 pp)",
        f"highway-env {result['highway_env_version']}; presets: {result['presets'] or 'paper Table 3'}",
    ]
    head = f"{'scenario':8} {'behavior':12} {'traffic':8}"
    for m in TOLERANCES:
        head += f" {LABELS[m]:>21}"
    lines += [head + "  result", "-" * len(head + "  result")]
    for b in result["blocks"]:
        row = f"{b['scenario']:8} {b['behavior']:12} {b['traffic']:8}"
        for m in TOLERANCES:
            h, f = b["highway"][m], b["fast"][m]
            if TOLERANCES[m][0] == "abs":
                cell = f"{100 * h:6.1f} | {100 * f:5.1f}"
            else:
                cell = f"{h:6.2f} | {f:5.2f}"
            cell += " " if b["agrees"][m] else "!"
            row += f" {cell:>21}"
        bad = [LABELS[m] for m, ok in b["agrees"].items() if not ok]
        lines.append(row + ("  ok" if not bad else "  OUTSIDE: " + ", ".join(bad)))
    if result["sle"]:
        lines.append("")
        lines.append(f"SLE class ({result['sle'][0]['method']}):")
        for r in result["sle"]:
            lines.append(
                f"{r['scenario']:8} {r['behavior']:12} highway {r['highway']:12} fast {r['fast']:12} "
                f"SLE_o max {r['sle_o_max']['highway']:.3f} | {r['sle_o_max']['fast']:.3f}  "
                f"SLE_l max {r['sle_l_max']['highway']:.4f} | {r['sle_l_max']['fast']:.4f}  "
                + ("ok" if r["agrees"] else "DIFFERENT")
            )
    s = result["seconds"]
    ratio = s["highway"] / s["fast"] if s["fast"] > 0 else float("nan")
    lines.append("")
    lines.append(f"wall time: highway {s['highway']:.1f} s, fast {s['fast']:.1f} s ({ratio:.0f}x)")
    lines.append("all figures agree" if result["agrees"] else "SOME FIGURES ARE OUTSIDE THEIR TOLERANCE")
    return "\n".join(lines)
