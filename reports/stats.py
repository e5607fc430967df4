"""Performance gains, adaptation error and the paper's hypotheses, computed from results tables.

Definitions (DESIGN.md "Definitions used in reports", paper "Performance Metrics"):

- ``PG_safety = C(AV_E) - C(AV_S)``                 [percentage points]
- ``PG_efficiency = (DT(AV_S) - DT(AV_E)) / DT(AV_E)``  [fraction; x 100 for %]
- ``A_error = w_s C + w_e 100 (1 - DT / DT_max)``, ``w_s = 2/3``, ``w_e = 1/3``, C in %, and
  ``DT_max`` the largest DT in the test domain.

Hypotheses (each a ``Hypothesis`` with its statistic and a verdict computed from the data):

- H1: the gain rises with aggressiveness -> Spearman rho of PG against the level and its one-sided p.
- H2: lower A_error on the diagonal (train domain = test domain) than off it -> the difference of
  means and a one-sided Mann-Whitney U p; also conservative-trained tested on aggressive.
- H3: the prioritizer lowers crashes -> C(none) - C(prioritizer) with Newcombe's 95 % interval.

Verdicts: ``"supported"``, ``"not supported"`` (the effect is absent or reversed) or
``"inconclusive"`` (too little data to tell).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
import pandas as pd
from scipy import stats as sps

from socialdrive.traffic.metrics import percentile_interval, resampled_means, wilson_interval

W_S = 2.0 / 3.0
W_E = 1.0 / 3.0
ALPHA = 0.05
#: fewest levels at which a perfect rank order can reach p < 0.05 (exact one-sided p = 1/24)
MIN_LEVELS_H1 = 4
#: up to this many points Spearman's p is exact (all permutations), above it scipy's t approximation
EXACT_MAX_N = 8
#: H3 is 'not supported' when no reduction of this many crash points (as a fraction) is plausible
H3_MARGIN = 0.05
Z95 = 1.959963984540054


def wilson(k: int, n: int, z: float = Z95) -> tuple[float, float]:
    """Wilson score interval of k successes in n (NaN, NaN for n = 0): ``traffic.metrics.wilson_interval``."""
    return wilson_interval(k, n, z)


def rate_difference_ci(k1: int, n1: int, k2: int, n2: int, z: float = Z95) -> tuple[float, float, float]:
    """p1 - p2 and Newcombe's hybrid score interval (method 10), from the two Wilson intervals:

    lower = d - sqrt((p1 - l1)^2 + (u2 - p2)^2),  upper = d + sqrt((u1 - p1)^2 + (p2 - l2)^2).

    >>> d, lo, hi = rate_difference_ci(30, 100, 10, 100)
    >>> round(d, 2), lo > 0
    (0.2, True)
    """
    if n1 <= 0 or n2 <= 0:
        return (float("nan"), float("nan"), float("nan"))
    p1, p2 = k1 / n1, k2 / n2
    l1, u1 = wilson(k1, n1, z)
    l2, u2 = wilson(k2, n2, z)
    d = p1 - p2
    return (d, d - math.sqrt((p1 - l1) ** 2 + (u2 - p2) ** 2), d + math.sqrt((u1 - p1) ** 2 + (p2 - l2) ** 2))


def _se_from_ci(lo: float, hi: float) -> float:
    return (hi - lo) / (2 * Z95) if np.isfinite(lo) and np.isfinite(hi) else float("nan")


def a_error(crash_pct, dt, dt_max, w_s: float = W_S, w_e: float = W_E):
    """Adaptation error [%] = w_s C + w_e 100 (1 - DT / DT_max); C in %, DT and DT_max in m.

    >>> a_error(0.0, 300.0, 300.0)
    0.0
    >>> round(a_error(30.0, 150.0, 300.0), 6)
    36.666667
    """
    out = w_s * np.asarray(crash_pct, float) + w_e * 100.0 * (1.0 - np.asarray(dt, float) / np.asarray(dt_max, float))
    return float(out) if np.ndim(out) == 0 else out


def adaptation_matrices(df: pd.DataFrame, w_s: float = W_S, w_e: float = W_E) -> dict[str, pd.DataFrame]:
    """C %, DT and A_error matrices (rows: train domain, columns: test domain) from rows with
    ``train_domain``, ``test_domain``, ``crash_rate`` (in [0, 1]) and ``distance_travelled_av``.
    DT_max of a test domain is the largest DT in its column."""
    need = {"train_domain", "test_domain", "crash_rate", "distance_travelled_av"}
    missing = need - set(df.columns)
    if missing:
        raise ValueError(f"adaptation results lack column(s) {', '.join(sorted(missing))}")
    order = list(dict.fromkeys(df["train_domain"]))
    cols = list(dict.fromkeys([*order, *df["test_domain"]]))
    c = df.pivot_table(index="train_domain", columns="test_domain", values="crash_rate", aggfunc="mean") * 100.0
    dt = df.pivot_table(index="train_domain", columns="test_domain", values="distance_travelled_av", aggfunc="mean")
    c = c.reindex(index=order, columns=[k for k in cols if k in c.columns])
    dt = dt.reindex(index=order, columns=c.columns)
    dt_max = dt.max(axis=0)
    ae = w_s * c + w_e * 100.0 * (1.0 - dt / dt_max)
    for m in (c, dt, ae):
        m.index.name, m.columns.name = "train", "test"
    return {"C": c, "DT": dt, "A_error": ae, "DT_max": dt_max.to_frame("DT_max").T}


def _mode_pairs(df: pd.DataFrame, by: Sequence[str]):
    """``(keys, S, E)`` for each group of ``by`` columns (in sorted order) that has both arms: its
    key values as a tuple, and its ``AV_S`` and ``AV_E`` rows."""
    for keys, g in df.groupby(list(by), sort=True):
        s, e = g[g["mode"] == "AV_S"], g[g["mode"] == "AV_E"]
        if not (s.empty or e.empty):
            yield (keys if isinstance(keys, tuple) else (keys,)), s, e


def performance_gains(df: pd.DataFrame, by: Sequence[str]) -> pd.DataFrame:
    """PG_safety [pp] and PG_efficiency [%] of AV_S over AV_E for each group of ``by`` columns.

    ``df`` has a ``mode`` column (``AV_S`` / ``AV_E``), ``episodes``, ``crash_count``,
    ``crash_rate`` and ``distance_travelled_av`` with ``_lo`` / ``_hi``. The PG_safety interval is
    Newcombe's for the difference of the two crash rates; PG_efficiency's is the delta method on
    the two DT intervals (normal approximation)."""
    rows = []
    for keys, s, e in _mode_pairs(df, by):
        s, e = s.iloc[0], e.iloc[0]
        d, lo, hi = rate_difference_ci(
            int(e["crash_count"]), int(e["episodes"]), int(s["crash_count"]), int(s["episodes"])
        )
        dts, dte = float(s["distance_travelled_av"]), float(e["distance_travelled_av"])
        pg_e = (dts - dte) / dte if dte else float("nan")
        ses = _se_from_ci(s["distance_travelled_av_lo"], s["distance_travelled_av_hi"])
        see = _se_from_ci(e["distance_travelled_av_lo"], e["distance_travelled_av_hi"])
        # Var(S/E) ~ (S/E)^2 (se_S^2 / S^2 + se_E^2 / E^2)
        ratio = dts / dte if dte else float("nan")
        se_pg = abs(ratio) * math.sqrt((ses / dts) ** 2 + (see / dte) ** 2) if dts and dte else float("nan")
        rows.append(
            {
                **dict(zip(by, keys)),
                "PG_safety": 100 * d,
                "PG_safety_lo": 100 * lo,
                "PG_safety_hi": 100 * hi,
                "PG_efficiency": 100 * pg_e,
                "PG_efficiency_lo": 100 * (pg_e - Z95 * se_pg),
                "PG_efficiency_hi": 100 * (pg_e + Z95 * se_pg),
                "C_S": 100 * float(s["crash_rate"]),
                "C_E": 100 * float(e["crash_rate"]),
                "DT_S": dts,
                "DT_E": dte,
                "episodes_S": int(s["episodes"]),
                "episodes_E": int(e["episodes"]),
            }
        )
    return pd.DataFrame(rows)


@dataclass
class Hypothesis:
    """A hypothesis tested on the data: ``verdict`` and ``summary`` are computed, never fixed."""

    name: str
    claim: str
    verdict: str
    summary: str
    statistics: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "claim": self.claim,
            "verdict": self.verdict,
            "summary": self.summary,
            "statistics": self.statistics,
        }


def _fmt(x: float, digits: int = 3) -> str:
    return "nan" if x is None or not np.isfinite(x) else f"{x:.{digits}g}"


def spearman_trend(levels: Sequence[float], values: Sequence[float]) -> tuple[float, float, int]:
    """Spearman rho of ``values`` against ``levels``, the one-sided p for rho > 0, and n.
    Fewer than 3 finite points or constant input give (nan, nan, n).

    >>> rho, p, n = spearman_trend([0, 0.5, 1], [1, 2, 3])
    >>> round(rho, 6), round(p, 4), n
    (1.0, 0.1667, 3)
    """
    x, y = np.asarray(levels, float), np.asarray(values, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    n = int(x.size)
    if n < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return (float("nan"), float("nan"), n)
    rho = float(sps.spearmanr(x, y).statistic)
    if n <= EXACT_MAX_N:
        # Exact permutation p: scipy's t approximation gives p = 0 for a perfect order of 3 points.
        rx = sps.rankdata(x)
        ry = sps.rankdata(y)
        perms = np.array(list(itertools.permutations(ry)))
        rhos = np.array([np.corrcoef(rx, r)[0, 1] for r in perms])
        p = float(np.mean(rhos >= rho - 1e-12))
    else:
        p = float(sps.spearmanr(x, y, alternative="greater").pvalue)
    return (rho, p, n)


def h1(
    gains: pd.DataFrame,
    level: str = "level",
    metrics: Sequence[str] = ("PG_safety", "PG_efficiency"),
    group: str | None = "n_avs",
    alpha: float = ALPHA,
) -> Hypothesis:
    """H1: the altruistic gain rises with aggressiveness.

    For each gain metric and each ``group`` value (e.g. the number of AVs), a series: the Spearman
    rho of the gain against the aggressiveness level, one-sided p for rho > 0. The verdict:

    - supported: every series with enough points has rho > 0, and at least one has p < alpha;
    - inconclusive: no series has 3 distinct levels with varying gains, or every rho > 0 but
      there are fewer than 4 levels (with 3, even a perfect rank order has p = 1/6);
    - not supported: otherwise (some rho <= 0, or no p < alpha with enough levels).
    """
    series = []
    groups = [(None, gains)] if group is None or group not in gains.columns else list(gains.groupby(group, sort=True))
    for gval, g in groups:
        for m in metrics:
            if m not in g.columns:
                continue
            rho, p, n = spearman_trend(g[level], g[m])
            series.append(
                {
                    "metric": m,
                    group or "group": None if gval is None else (gval.item() if hasattr(gval, "item") else gval),
                    "rho": rho,
                    "p": p,
                    "n": n,
                }
            )
    tested = [s for s in series if np.isfinite(s["rho"])]
    if not tested:
        verdict = "inconclusive"
    elif all(s["rho"] > 0 for s in tested) and any(s["p"] < alpha for s in tested):
        verdict = "supported"
    elif all(s["rho"] > 0 for s in tested) and max(s["n"] for s in tested) < MIN_LEVELS_H1:
        verdict = "inconclusive"  # rising, but too few levels for any p < alpha
    else:
        verdict = "not supported"
    parts = []
    for s in series:
        label = s["metric"] + (f" ({group}={s[group]})" if group and s.get(group) is not None else "")
        parts.append(f"{label}: rho = {_fmt(s['rho'])}, p = {_fmt(s['p'])}, n = {s['n']}")
    summary = f"{verdict}: " + ("; ".join(parts) if parts else "no performance-gain data")
    return Hypothesis(
        "H1",
        "the higher the HVs' aggressiveness, the larger the altruistic performance gain",
        verdict,
        summary,
        {"series": series, "alpha": alpha},
    )


def h2(
    a_err: pd.DataFrame, conservative: str = "conservative", aggressive: str = "aggressive", alpha: float = ALPHA
) -> Hypothesis:
    """H2: adaptation error is lowest where the test domain equals the training domain.

    Statistic: mean A_error off the diagonal minus on it, and a one-sided Mann-Whitney U p
    (diagonal values smaller). Supported when the difference is > 0 and p < alpha; inconclusive
    with fewer than 2 diagonal or off-diagonal cells, or a positive difference on a matrix too small
    for any p < alpha (2 x 2: p >= 1/6); not supported otherwise.
    Also reports the A_error of agents trained with conservative HVs and tested with aggressive
    ones in the same scenario, and its rank among the off-diagonal cells (1 = worst)."""
    m = a_err.copy()
    diag, off = [], []
    for r in m.index:
        for c in m.columns:
            v = m.at[r, c]
            if not np.isfinite(v):
                continue
            (diag if r == c else off).append(float(v))
    stats_: dict[str, Any] = {"n_diagonal": len(diag), "n_off_diagonal": len(off)}
    if len(diag) < 2 or len(off) < 2:
        verdict = "inconclusive"
        summary = f"inconclusive: {len(diag)} diagonal and {len(off)} off-diagonal A_error cells (need >= 2 each)"
    else:
        md, mo = float(np.mean(diag)), float(np.mean(off))
        res = sps.mannwhitneyu(diag, off, alternative="less")
        stats_.update(
            mean_diagonal=md, mean_off_diagonal=mo, difference=mo - md, U=float(res.statistic), p=float(res.pvalue)
        )
        # The smallest p a one-sided U test can give is 1 / C(n1 + n2, n1): below alpha or not at all.
        min_p = 1.0 / math.comb(len(diag) + len(off), len(diag))
        stats_["min_attainable_p"] = min_p
        if (mo - md) > 0 and res.pvalue < alpha:
            verdict = "supported"
        elif (mo - md) > 0 and min_p >= alpha:
            verdict = "inconclusive"
        else:
            verdict = "not supported"
        summary = (
            f"{verdict}: mean A_error {_fmt(md)} % on the diagonal vs {_fmt(mo)} % off it "
            f"(difference {_fmt(mo - md)} pp, Mann-Whitney U = {_fmt(res.statistic)}, one-sided p = {_fmt(res.pvalue)})"
        )
    ca = []
    for r in m.index:
        if not str(r).endswith(f", {conservative})") and not str(r).endswith(f"{conservative}"):
            continue
        scen = str(r).split(",")[0]
        for c in m.columns:
            if str(c).split(",")[0] == scen and (str(c).endswith(f", {aggressive})") or str(c).endswith(aggressive)):
                v = float(m.at[r, c])
                if np.isfinite(v):
                    rank = 1 + sum(1 for o in off if o > v)
                    ca.append({"train": str(r), "test": str(c), "A_error": v, "rank_among_off_diagonal": rank})
    stats_["conservative_to_aggressive"] = ca
    if ca:
        summary += "; conservative-trained on aggressive: " + ", ".join(
            f"{x['A_error']:.3g} % (rank {x['rank_among_off_diagonal']} of {len(off)} off-diagonal, 1 = worst)"
            for x in ca
        )
    return Hypothesis(
        "H2", "A_error is lowest when the test domain matches the training domain", verdict, summary, stats_
    )


def h3(
    none_crashes: int,
    none_episodes: int,
    prio_crashes: int,
    prio_episodes: int,
    none_dt: float | None = None,
    prio_dt: float | None = None,
    alpha: float = ALPHA,
) -> Hypothesis:
    """H3: the safety prioritizer reduces crashes.

    Statistic: d = C(no prioritizer) - C(prioritizer) with Newcombe's (1 - alpha) interval.
    Supported when the interval's lower end is > 0; not supported when the upper end is < 0 (the
    prioritizer crashes more), or when d <= 0 and the interval rules out a reduction of
    ``H3_MARGIN`` (5 percentage points) or more; inconclusive otherwise (too few episodes to tell,
    e.g. 0 % vs 0 % on 4 episodes each)."""
    z = float(sps.norm.ppf(1 - alpha / 2))
    d, lo, hi = rate_difference_ci(none_crashes, none_episodes, prio_crashes, prio_episodes, z)
    stats_ = {
        "C_none": 100 * none_crashes / none_episodes if none_episodes else float("nan"),
        "C_prioritizer": 100 * prio_crashes / prio_episodes if prio_episodes else float("nan"),
        "difference_pp": 100 * d,
        "ci_pp": [100 * lo, 100 * hi],
        "episodes_none": none_episodes,
        "episodes_prioritizer": prio_episodes,
    }
    if none_dt is not None and prio_dt is not None:
        stats_["DT_none"], stats_["DT_prioritizer"] = float(none_dt), float(prio_dt)
    if not np.isfinite(d):
        verdict = "inconclusive"
    elif lo > 0:
        verdict = "supported"
    elif hi < 0 or (d <= 0 and hi < H3_MARGIN):
        verdict = "not supported"
    else:
        verdict = "inconclusive"
    summary = (
        f"{verdict}: C = {_fmt(stats_['C_none'])} % without the prioritizer ({none_episodes} episodes) vs "
        f"{_fmt(stats_['C_prioritizer'])} % with it ({prio_episodes} episodes); difference "
        f"{_fmt(100 * d)} pp, 95 % CI [{_fmt(100 * lo)}, {_fmt(100 * hi)}]"
    )
    if "DT_none" in stats_:
        summary += f"; DT {_fmt(stats_['DT_none'], 4)} m vs {_fmt(stats_['DT_prioritizer'], 4)} m"
    return Hypothesis(
        "H3", "with the safety prioritizer the AVs crash less than without (safe_th = 0)", verdict, summary, stats_
    )


def episodes_to_threshold(
    episode: Sequence[float], value: Sequence[float], threshold: float, window: int = 10, higher_is_better: bool = True
) -> float:
    """First episode at which the trailing mean of ``value`` over ``window`` episodes reaches
    ``threshold`` (NaN if never).

    >>> episodes_to_threshold([1, 2, 3, 4], [0, 0, 1, 1], 1.0, window=2)
    4.0
    """
    ep = np.asarray(episode, float)
    v = pd.Series(np.asarray(value, float)).rolling(window, min_periods=1).mean().to_numpy()
    hit = v >= threshold if higher_is_better else v <= threshold
    idx = np.nonzero(hit)[0]
    return float(ep[idx[0]]) if idx.size else float("nan")


#: Resamples of the seed-level bootstrap and its seed (the same networks always give the same interval).
SEED_BOOTSTRAP_RESAMPLES = 10000
SEED_BOOTSTRAP_SEED = 20261218


def _finite(per_network: Sequence[float]) -> np.ndarray:
    """The per-network figures that exist (None and NaN: a network without that figure)."""
    return np.asarray([x for x in per_network if x is not None and np.isfinite(x)], dtype=float)


def seed_level_ci(
    per_network: Sequence[float],
    level: float = 0.95,
    resamples: int = SEED_BOOTSTRAP_RESAMPLES,
    seed: int = SEED_BOOTSTRAP_SEED,
) -> tuple[float, float, float]:
    """(mean, lo, hi): the mean over networks (training seeds) of a per-network figure (a rate or a
    mean over its evaluation episodes) and its percentile bootstrap interval over networks.

    The networks are the sample: a greedy network's evaluation episodes are far from independent
    draws of the policy class (they share one set of weights), so an interval that treats the
    episodes as independent (Wilson over all of them) understates the spread over training seeds.
    One network gives a zero-width interval, which the tables flag ("1 network").

    >>> seed_level_ci([0.0, 1.0, 0.0, 1.0])[0]
    0.5
    >>> seed_level_ci([0.2])
    (0.2, 0.2, 0.2)
    """
    v = _finite(per_network)
    if v.size == 0:
        return (float("nan"), float("nan"), float("nan"))
    lo, hi = percentile_interval(resampled_means(v, np.random.default_rng(seed), resamples), level)
    return (float(v.mean()), lo, hi)


def seed_level_difference_ci(
    a: Sequence[float],
    b: Sequence[float],
    level: float = 0.95,
    resamples: int = SEED_BOOTSTRAP_RESAMPLES,
    seed: int = SEED_BOOTSTRAP_SEED,
) -> tuple[float, float, float]:
    """(mean(a) - mean(b), lo, hi): the difference of two arms' per-network means, each arm's
    networks resampled on their own (a two-sample bootstrap over training seeds).

    >>> seed_level_difference_ci([1.0, 1.0], [0.0, 0.0])
    (1.0, 1.0, 1.0)
    """
    va, vb = _finite(a), _finite(b)
    if va.size == 0 or vb.size == 0:
        return (float("nan"), float("nan"), float("nan"))
    rng = np.random.default_rng(seed)
    da, db = resampled_means(va, rng, resamples), resampled_means(vb, rng, resamples)
    lo, hi = percentile_interval(da - db, level)
    return (float(va.mean() - vb.mean()), lo, hi)


def k_of_n(flags: Sequence[bool], what: str) -> str:
    """ "k of N networks WHAT" (e.g. "2 of 5 networks guide"), the count a table gives where the
    networks of one cell split into different policies.

    >>> k_of_n([True, False, True], "guide")
    '2 of 3 networks guide'
    """
    flags = [bool(f) for f in flags]
    return f"{sum(flags)} of {len(flags)} network{'s' if len(flags) != 1 else ''} {what}"


def seed_level_gains(networks: pd.DataFrame, by: Sequence[str]) -> pd.DataFrame:
    """Seed-level 95 % intervals of the performance gains for each group of ``by`` columns, from
    one row per network (``mode``, ``crash_rate``, ``distance_travelled_av``, ``train_seed``):
    PG_safety = mean C(AV_E) - mean C(AV_S) over the two arms' networks (two-sample bootstrap over
    networks, ``seed_level_difference_ci``); PG_efficiency from the networks paired by training
    seed, (DT_S - DT_E) / DT_E per seed, bootstrapped over the seeds. Columns ``PG_safety_seed_lo``,
    ``_hi``, ``PG_efficiency_seed_lo``, ``_hi`` [pp, %] and ``networks_S``, ``networks_E``."""
    rows = []
    if networks is None or networks.empty:
        return pd.DataFrame(rows)
    seeds = networks["train_seed"] if "train_seed" in networks else pd.Series(0, index=networks.index)
    nets = networks.assign(train_seed=seeds)
    for keys, s, e in _mode_pairs(nets, by):
        _, lo, hi = seed_level_difference_ci(e["crash_rate"], s["crash_rate"])
        paired = (
            s.set_index("train_seed")["distance_travelled_av"]
            .to_frame("S")
            .join(e.set_index("train_seed")["distance_travelled_av"].to_frame("E"), how="inner")
        )
        _, elo, ehi = seed_level_ci(((paired["S"] - paired["E"]) / paired["E"]).to_numpy(float))
        rows.append(
            {
                **dict(zip(by, keys)),
                "PG_safety_seed_lo": 100 * lo,
                "PG_safety_seed_hi": 100 * hi,
                "PG_efficiency_seed_lo": 100 * elo,
                "PG_efficiency_seed_hi": 100 * ehi,
                "networks_S": len(s),
                "networks_E": len(e),
            }
        )
    return pd.DataFrame(rows)
