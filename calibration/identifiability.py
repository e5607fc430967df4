"""Which driver parameters a sweep's style estimates respond to, and presets that say so.

A calibrated preset is one sample of its class; a field the SLE does not respond to takes whatever
value that sample happened to draw (a moderate ``comfort_decel`` of 11.9 m/s^2 says nothing about
moderate drivers). Per varied field and per output y (the aggressiveness score, log(1 + SLE_l),
log(1 + SLE_o)) over the sweep's samples:

    eta^2 = Var(E[y | bin(x)]) / Var(y)

the correlation ratio with x cut into ``bins`` quantile bins: the share of y's variance explained
by the field alone (the first-order sensitivity index, any monotone or not). Under no effect eta^2
is about (bins - 1) / (n - 1), not 0, so it is compared with the ``1 - alpha`` quantile of eta^2
over ``permutations`` random permutations of y. A field is *identified* when, for some output,
eta^2 exceeds that quantile and is at least ``min_share``. :func:`keep_identified` gives each
preset the reference preset's value (the paper preset of the same name) for every field that is not.

>>> import numpy as np, pandas as pd
>>> rng = np.random.default_rng(0)
>>> s = pd.DataFrame({"time_headway": rng.uniform(0.3, 3, 400), "min_gap": rng.uniform(0.5, 8, 400)})
>>> s["score"] = -s["time_headway"] + rng.normal(0, 0.3, 400)
>>> s["sle_l"], s["sle_o"] = 0.001, np.exp(-s["time_headway"])
>>> sensitivity(s, ["time_headway", "min_gap"])["identified"].tolist()
[True, False]
"""
from __future__ import annotations

from typing import Mapping, Sequence

import numpy as np

from traffic.params import DriverParams

OUTPUTS = ("score", "sle_l", "sle_o")


def correlation_ratio(x: np.ndarray, y: np.ndarray, bins: int = 10) -> float:
    """eta^2 of y on x cut into ``bins`` quantile bins (module docstring); NaN if y is constant."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    edges = np.unique(np.quantile(x, np.linspace(0, 1, bins + 1)))
    group = np.clip(np.searchsorted(edges, x, side="right") - 1, 0, max(len(edges) - 2, 0))
    total = np.var(y)
    if total <= 0:
        return float("nan")
    counts = np.bincount(group)
    means = np.bincount(group, weights=y) / np.maximum(counts, 1)
    return float(np.sum(counts * (means - y.mean()) ** 2) / (len(y) * total))


def sensitivity(samples, names: Sequence[str], outputs: Sequence[str] = OUTPUTS, bins: int = 10,
                permutations: int = 200, alpha: float = 0.01, min_share: float = 0.02, seed: int = 0):
    """One row per field: ``eta2_<output>``, ``null_<output>`` (the permutation quantile) and
    ``identified``. SLE outputs are taken as log(1 + SLE), as the classifier uses them."""
    import pandas as pd

    rng = np.random.default_rng(seed)
    rows = []
    ys = {}
    for out in outputs:
        y = samples[out].to_numpy(dtype=float)
        ys[out] = np.log1p(y) if out.startswith("sle") else y
    ok = np.all([np.isfinite(y) for y in ys.values()], axis=0)
    for name in names:
        x = samples[name].to_numpy(dtype=float)[ok]
        rec = {"field": name}
        identified = False
        if np.unique(x).size > 1:
            for out, y in ys.items():
                y = y[ok]
                eta = correlation_ratio(x, y, bins)
                null = np.quantile([correlation_ratio(x, rng.permutation(y), bins) for _ in range(permutations)],
                                   1 - alpha)
                rec[f"eta2_{out}"], rec[f"null_{out}"] = eta, float(null)
                identified |= bool(np.isfinite(eta) and eta > null and eta >= min_share)
        rec["identified"] = identified
        rows.append(rec)
    return pd.DataFrame(rows)


def keep_identified(presets: Mapping[str, DriverParams], reference: Mapping[str, DriverParams],
                    identified: Mapping[str, bool]) -> tuple[dict[str, DriverParams], dict[str, list[str]]]:
    """Each preset with its not-identified fields set to the reference preset of the same name
    (unchanged where there is no such reference); and per preset the fields replaced."""
    out, replaced = {}, {}
    for name, params in presets.items():
        ref = reference.get(name)
        fields = [f for f, ok in identified.items() if not ok] if ref is not None else []
        out[name] = params.replace(**{f: getattr(ref, f) for f in fields}) if fields else params
        replaced[name] = fields
    return out, replaced
