"""From (SLE_l, SLE_o) to aggressive / moderate / conservative: an aggressiveness score and two
boundaries, fitted on a sweep.

The rule (written to ``presets.json`` so any parameter set can be classified later):

1. Features: ``f = log(1 + SLE)`` for SLE_l and SLE_o (SLE values are rates with a long upper
   tail; the log keeps one burst from dominating the scale).
2. Standardise on the sweep: ``z = (f - median) / scale`` with ``scale`` the inter-quartile range
   / 1.349 over the sweep's samples (the standard deviation for normal data, robust to outliers);
   a feature that does not vary gets scale 1.
3. Score: ``s = w_l z_l + w_o z_o``. The weights are the direction, in z space, from the
   conservative anchor to the aggressive anchor (the paper's Table 3 presets simulated with the
   same protocol), with negative components set to 0 (the paper: higher SLE means more
   aggressive) and normalised to ``w_l + w_o = 1``. A feature that does not separate the anchors
   (SLE_l on these roads: a 4 m lateral move barely changes Euclidean closeness) thus gets a
   small weight instead of adding its noise. Without anchors, or when neither feature separates
   them, the weights are equal (1/2, 1/2).
4. Boundaries (``rule="anchors"``, the default): midway between the anchors' scores,
   ``t_low = (s_cons + s_mod) / 2`` and ``t_high = (s_mod + s_aggr) / 2``: a sample takes the class
   of the nearest anchor along the score. ``rule="tertiles"`` (also the fallback when the anchors
   are not ordered ``s_cons < s_mod < s_aggr``) puts them at the sweep's score tertiles.
   ``s < t_low`` is conservative, ``s > t_high`` aggressive, moderate in between (inclusive).

>>> clf = Classifier(center=(0.0, 0.0), scale=(1.0, 1.0), weights=(0.5, 0.5), thresholds=(-1.0, 1.0))
>>> clf.classify(0.0, 10.0), clf.classify(0.0, 0.0)
('aggressive', 'moderate')
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from traffic.checks import check_choice

CLASSES = ("aggressive", "moderate", "conservative")
RULES = ("anchors", "tertiles")
FEATURES = ("sle_l", "sle_o")
KIND = "socialdrive/sle-score"
FORMAT_VERSION = 1


def features(sle_l, sle_o) -> np.ndarray:
    """(n, 2) log(1 + SLE) features."""
    a = np.column_stack([np.atleast_1d(np.asarray(sle_l, dtype=float)),
                         np.atleast_1d(np.asarray(sle_o, dtype=float))])
    if np.any(a < 0):
        raise ValueError("SLE values are magnitudes |dC/dt| and must be >= 0")
    return np.log1p(a)


@dataclass(frozen=True)
class Classifier:
    """The fitted rule of the module docstring (all numbers in feature / z space)."""

    center: tuple[float, float]
    scale: tuple[float, float]
    weights: tuple[float, float]
    thresholds: tuple[float, float]
    rule: str = "anchors"
    anchors: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    protocol: Mapping[str, Any] = field(default_factory=dict)
    seeds: int = 0
    note: str = ""

    def __post_init__(self):
        for name in ("center", "scale", "weights", "thresholds"):
            v = getattr(self, name)
            try:
                v = tuple(float(x) for x in v)
            except (TypeError, ValueError):
                raise ValueError(f"classifier {name} must be two numbers, got {v!r}") from None
            if len(v) != 2 or not all(np.isfinite(v)):
                raise ValueError(f"classifier {name} must be two finite numbers, got {v!r}")
            object.__setattr__(self, name, v)
        if min(self.scale) <= 0:
            raise ValueError(f"classifier scale must be > 0, got {self.scale}")
        if self.thresholds[0] > self.thresholds[1]:
            raise ValueError(f"classifier thresholds must be (low, high) with low <= high, got {self.thresholds}")
        check_choice("classifier rule", self.rule, RULES)

    def z(self, sle_l, sle_o) -> np.ndarray:
        return (features(sle_l, sle_o) - np.array(self.center)) / np.array(self.scale)

    def score(self, sle_l, sle_o):
        """Aggressiveness score s = w . z (a float for scalars, an array otherwise)."""
        s = self.z(sle_l, sle_o) @ np.array(self.weights)
        return float(s[0]) if np.ndim(sle_l) == 0 and np.ndim(sle_o) == 0 else s

    def classify_score(self, score):
        s = np.asarray(score, dtype=float)
        low, high = self.thresholds
        out = np.where(s < low, "conservative", np.where(s > high, "aggressive", "moderate"))
        return str(out) if out.ndim == 0 else out.astype(object)

    def classify(self, sle_l, sle_o):
        return self.classify_score(self.score(sle_l, sle_o))

    # -- file form ----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {"kind": KIND, "format": FORMAT_VERSION, "features": "log1p(sle_l), log1p(sle_o)",
                "rule": self.rule, "center": list(self.center), "scale": list(self.scale),
                "weights": list(self.weights), "thresholds": list(self.thresholds),
                "anchors": {k: dict(v) for k, v in self.anchors.items()},
                "protocol": dict(self.protocol), "seeds": int(self.seeds), "note": self.note}

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "Classifier":
        if not isinstance(data, Mapping) or data.get("kind") != KIND:
            raise ValueError(f"not a socialdrive SLE classifier (expected \"kind\": \"{KIND}\")")
        if data.get("format") != FORMAT_VERSION:
            raise ValueError(f"classifier format {data.get('format')!r}; this socialdrive reads {FORMAT_VERSION}")
        try:
            return cls(center=data["center"], scale=data["scale"], weights=data["weights"],
                       thresholds=data["thresholds"], rule=data.get("rule", "anchors"),
                       anchors=data.get("anchors", {}), protocol=data.get("protocol", {}),
                       seeds=int(data.get("seeds", 0)), note=data.get("note", ""))
        except KeyError as exc:
            raise ValueError(f"classifier is missing {exc.args[0]!r}") from None


def _robust_scale(f: np.ndarray) -> np.ndarray:
    q1, q3 = np.percentile(f, [25, 75], axis=0)
    scale = (q3 - q1) / 1.349
    std = f.std(axis=0)
    # A feature whose IQR is 0 but which varies (many ties) falls back to its standard deviation.
    scale = np.where(scale > 1e-12, scale, np.where(std > 1e-12, std, 1.0))
    return scale


def fit(sle_l: Sequence[float], sle_o: Sequence[float],
        anchors: Mapping[str, tuple[float, float]] | None = None, rule: str = "anchors",
        protocol: Mapping[str, Any] | None = None, seeds: int = 0) -> Classifier:
    """Fit the rule of the module docstring on a sweep's per-sample ``sle_l`` / ``sle_o``.

    ``anchors``: ``{"aggressive": (sle_l, sle_o), "moderate": ..., "conservative": ...}``, the
    paper presets' figures under the same protocol (needed for ``rule="anchors"`` and for the
    fitted weights).

    >>> clf = fit([0.1, 0.2, 0.3, 0.4], [0.5, 1.0, 2.0, 3.0],
    ...           anchors={"aggressive": (0.25, 3.0), "moderate": (0.25, 1.5), "conservative": (0.25, 0.5)})
    >>> clf.weights, clf.classify(0.25, 2.9), clf.classify(0.25, 0.4)
    ((0.0, 1.0), 'aggressive', 'conservative')
    """
    check_choice("classifier rule", rule, RULES)
    f = features(sle_l, sle_o)
    f = f[np.all(np.isfinite(f), axis=1)]
    if len(f) < 3:
        raise ValueError(f"fitting the classifier needs at least 3 samples with finite SLE, got {len(f)}")
    center = np.median(f, axis=0)
    scale = _robust_scale(f)
    notes = []

    def zscore(point):
        return (features(*point)[0] - center) / scale

    weights = np.array([0.5, 0.5])
    anchor_z = {}
    if anchors:
        missing = set(CLASSES) - set(anchors)
        if missing:
            raise ValueError(f"anchors must name {', '.join(CLASSES)}; missing {', '.join(sorted(missing))}")
        anchor_z = {name: zscore(anchors[name]) for name in CLASSES}
        direction = np.maximum(anchor_z["aggressive"] - anchor_z["conservative"], 0.0)
        if direction.sum() > 1e-12:
            weights = direction / direction.sum()
        else:
            notes.append("no SLE feature separates the aggressive and conservative anchors; equal weights")
    elif rule == "anchors":
        raise ValueError("rule='anchors' needs the three anchors (the paper presets' SLE figures)")
    scores = (f - center) / scale @ weights
    anchor_scores = {name: float(z @ weights) for name, z in anchor_z.items()}
    used = rule
    if rule == "anchors":
        s_a, s_m, s_c = (anchor_scores[n] for n in CLASSES)
        if s_c < s_m < s_a:
            thresholds = ((s_c + s_m) / 2.0, (s_m + s_a) / 2.0)
        else:
            used = "tertiles"
            notes.append(f"anchor scores not ordered (conservative {s_c:.3g}, moderate {s_m:.3g}, "
                         f"aggressive {s_a:.3g}); boundaries at the sweep's tertiles")
    if used == "tertiles":
        thresholds = tuple(float(v) for v in np.quantile(scores, [1 / 3, 2 / 3]))
    anchors_out = {name: {"sle_l": float(anchors[name][0]), "sle_o": float(anchors[name][1]),
                          "score": anchor_scores[name]} for name in anchor_z}
    return Classifier(center=tuple(center), scale=tuple(scale), weights=tuple(weights),
                      thresholds=tuple(thresholds), rule=used, anchors=anchors_out,
                      protocol=dict(protocol or {}), seeds=int(seeds), note="; ".join(notes))
