"""Which driver parameters a sweep's style estimates respond to, and presets that say so.

A calibrated preset is one sample of its class; a field the SLE does not respond to takes whatever
value that sample happened to draw (a moderate ``comfort_decel`` of 11.9 m/s^2 says nothing about
moderate drivers). Over the sweep's samples, for a score s (what the classes are cut from: each
axis of the two-axis classifier has its own, ``score_lateral`` and ``score_longitudinal`` in
moderate bands, and the combined ``score``):

- ``eta2``: the correlation ratio ``Var(E[s | bin(x)]) / Var(s)``, x cut into ``bins`` quantile
  bins: the share of the score's variance the field explains alone (reported, with the same for
  log(1 + figure) of each of the score's ``features``, default SLE_l and SLE_o);
- ``effect``: how far the field moves the score over its sampled range, the range of the bin
  means of s. One field can mask the others (time_headway explains most of the score on the
  default sweep), so fields are taken in order of ``eta2`` and each field's binned effect is
  removed from s before the next one is measured (one pass of additive backfitting);
- ``null``: the ``1 - alpha`` quantile of the same effect over ``permutations`` random
  permutations of the residual (bin means of noise have a range too).

A field is *identified* when its effect exceeds the null and is at least ``min_effect`` times the
width of the moderate band (``t_high - t_low`` of the classifier): a field that moves the score by
less than that across its whole range cannot place a driver within a class, and the sample's value
would be an accident. :func:`keep_identified` then gives each preset the reference preset's value
(the paper preset of the same name) for every field that is not identified.

>>> import numpy as np, pandas as pd
>>> rng = np.random.default_rng(0)
>>> s = pd.DataFrame({"time_headway": rng.uniform(0.3, 3, 400), "min_gap": rng.uniform(0.5, 8, 400)})
>>> s["score"] = -s["time_headway"] + rng.normal(0, 0.3, 400)
>>> s["sle_l"], s["sle_o"] = 0.001, np.exp(-s["time_headway"])
>>> sensitivity(s, ["time_headway", "min_gap"], band=1.0)["identified"].tolist()
[True, False]
"""

from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from socialdrive.traffic.params import DriverParams

OUTPUTS = ("score", "sle_l", "sle_o")  # eta^2 reported for each; the effect is measured on the score


def _bins(x: np.ndarray, bins: int) -> np.ndarray:
    edges = np.unique(np.quantile(x, np.linspace(0, 1, bins + 1)))
    return np.clip(np.searchsorted(edges, x, side="right") - 1, 0, max(len(edges) - 2, 0))


def _bin_means(group: np.ndarray, y: np.ndarray) -> np.ndarray:
    counts = np.bincount(group)
    return np.bincount(group, weights=y) / np.maximum(counts, 1)


def correlation_ratio(x: np.ndarray, y: np.ndarray, bins: int = 10) -> float:
    """eta^2 of y on x cut into ``bins`` quantile bins (module docstring); NaN if y is constant."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    group = _bins(x, bins)
    total = np.var(y)
    if total <= 0:
        return float("nan")
    means = _bin_means(group, y)
    return float(np.sum(np.bincount(group) * (means - y.mean()) ** 2) / (len(y) * total))


def sensitivity(
    samples,
    names: Sequence[str],
    band: float,
    bins: int = 10,
    permutations: int = 200,
    alpha: float = 0.01,
    min_effect: float = 0.2,
    seed: int = 0,
    score: str = "score",
    features: Sequence[str] = OUTPUTS[1:],
):
    """One row per field, in the order measured: ``field, eta2_score, eta2_<feature>...,
    effect, null, effect_per_band, identified`` (module docstring). ``band``: the moderate band's
    width ``t_high - t_low`` in score units (1 for a band-unit score); ``score``: the column of
    ``samples`` measured; ``features``: figure columns whose log(1 + x) eta^2 is reported too."""
    import pandas as pd

    if not band > 0:
        raise ValueError(f"band={band!r} must be > 0 (the classifier's t_high - t_low)")
    rng = np.random.default_rng(seed)
    ys = {"score": samples[score].to_numpy(dtype=float)}
    for f in features:
        ys[f] = np.log1p(samples[f].to_numpy(dtype=float))
    outputs = tuple(ys)
    ok = np.all([np.isfinite(y) for y in ys.values()], axis=0)
    xs = {n: samples[n].to_numpy(dtype=float)[ok] for n in names}
    varied = [n for n in names if np.unique(xs[n]).size > 1]
    eta = {n: {out: correlation_ratio(xs[n], y[ok], bins) for out, y in ys.items()} for n in varied}
    residual = ys["score"][ok].copy()
    rows = []
    for name in sorted(varied, key=lambda n: -eta[n]["score"]):
        group = _bins(xs[name], bins)
        means = _bin_means(group, residual)
        effect = float(means.max() - means.min())
        null = float(
            np.quantile([np.ptp(_bin_means(group, rng.permutation(residual))) for _ in range(permutations)], 1 - alpha)
        )
        identified = effect > null and effect >= min_effect * band
        rows.append(
            {
                "field": name,
                **{f"eta2_{out}": eta[name][out] for out in outputs},
                "effect": effect,
                "null": null,
                "effect_per_band": effect / band,
                "identified": bool(identified),
            }
        )
        residual = residual - means[group]  # the next field is measured without this one's effect
    for name in names:
        if name not in varied:
            rows.append({"field": name, "identified": False})
    return pd.DataFrame(rows)


def keep_identified(
    presets: Mapping[str, DriverParams], reference: Mapping[str, DriverParams], identified: Mapping[str, bool]
) -> tuple[dict[str, DriverParams], dict[str, list[str]]]:
    """Each preset with its not-identified fields set to the reference preset of the same name
    (unchanged where there is no such reference); and per preset the fields replaced."""
    out, replaced = {}, {}
    for name, params in presets.items():
        ref = reference.get(name)
        fields = [f for f, ok in identified.items() if not ok] if ref is not None else []
        out[name] = params.replace(**{f: getattr(ref, f) for f in fields}) if fields else params
        replaced[name] = fields
    return out, replaced
