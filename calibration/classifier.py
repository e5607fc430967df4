"""From a sample's style figures to aggressive / moderate / conservative, on two axes.

One **axis** (:class:`Classifier`) is a score over named features and two boundaries, fitted on a
sweep (the rule is written to ``presets.json`` so any parameter set can be classified later):

1. Features: ``f = log(1 + x)`` of each figure (rates with a long upper tail; the log keeps one
   burst from dominating the scale).
2. Standardise on the sweep: ``z = (f - median) / scale`` with ``scale`` the inter-quartile range
   / 1.349 over the sweep's samples (the standard deviation for normal data, robust to outliers);
   a feature that does not vary gets scale 1.
3. Score: ``s = sum_i w_i z_i``. The weights are the direction, in z space, from the
   conservative anchor to the aggressive anchor (presets simulated with the same protocol), with
   negative components set to 0 (higher figures mean more aggressive) and normalised to sum 1. A
   feature that does not separate the anchors thus gets a small weight instead of adding its
   noise. Without anchors, or when no feature separates them, the weights are equal.
4. Boundaries (``rule="anchors"``, the default): midway between the anchors' scores,
   ``t_low = (s_cons + s_mod) / 2`` and ``t_high = (s_mod + s_aggr) / 2``: a sample takes the class
   of the nearest anchor along the score. ``rule="tertiles"`` (also the fallback when the anchors
   are not ordered ``s_cons < s_mod < s_aggr``) puts them at the sweep's score tertiles.
   ``s < t_low`` is conservative, ``s > t_high`` aggressive, moderate in between (inclusive).

The **two axes** (:class:`StyleClassifier`, the chapter's 2-D sensitivity): a *longitudinal*
axis on SLE_l and SLE_o (Euclidean closeness and degree; anchors: the moderate preset with Table
3's IDM fields of each class) and a *lateral* axis on the lane-change figures of
``centrality.lateral`` (anchors: the moderate preset with Table 3's MOBIL fields of each class).
Each axis score is expressed in moderate bands from the middle of its band,
``u = (s - (t_low + t_high) / 2) / (t_high - t_low)``, so its classes are ``u < -1/2``
conservative, ``u > 1/2`` aggressive. The single label is the combination: the class of
``u = (u_lateral + u_longitudinal) / 2`` by the same boundaries (a driver aggressive on one axis
and conservative on the other is moderate).

>>> clf = Classifier(center=(0.0, 0.0), scale=(1.0, 1.0), weights=(0.5, 0.5), thresholds=(-1.0, 1.0))
>>> clf.classify(0.0, 10.0), clf.classify(0.0, 0.0)
('aggressive', 'moderate')
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Mapping, Sequence

import numpy as np

from socialdrive.traffic.checks import check_choice

from .protocol import LONGITUDINAL_FEATURES

CLASSES = ("aggressive", "moderate", "conservative")
RULES = ("anchors", "tertiles")
#: the features of a classifier that names none (format 1 files): the longitudinal axis
FEATURES = LONGITUDINAL_FEATURES
#: the axes of a :class:`StyleClassifier`, in the order ``(lateral, longitudinal)``
AXES = ("lateral", "longitudinal")
KIND = "socialdrive/sle-score"
FORMAT_VERSION = 2
READS = (1, 2)  # format 1: the two-feature (SLE_l, SLE_o) classifier without "features"
STYLE_KIND = "socialdrive/style-classifier"
STYLE_FORMAT = 1
#: a :class:`StyleClassifier`'s boundaries on the band-unit scores of its axes and their mean
BAND_THRESHOLDS = (-0.5, 0.5)


def features(*columns) -> np.ndarray:
    """(n, k) log(1 + x) features of k figure columns (each a scalar or a 1-D array)."""
    a = np.column_stack([np.atleast_1d(np.asarray(c, dtype=float)) for c in columns])
    if np.any(a < 0):
        raise ValueError("style figures (SLE |dC/dt|, rates) are magnitudes and must be >= 0")
    return np.log1p(a)


def _classes(score, thresholds):
    """Class of scores: below ``thresholds[0]`` conservative, above ``thresholds[1]`` aggressive,
    else moderate (a str for a scalar, an object array otherwise)."""
    s = np.asarray(score, dtype=float)
    low, high = thresholds
    out = np.where(s < low, "conservative", np.where(s > high, "aggressive", "moderate"))
    return str(out) if out.ndim == 0 else out.astype(object)


def classify_band_units(u):
    """Class of band-unit scores: ``u < -1/2`` conservative, ``u > 1/2`` aggressive, else moderate."""
    return _classes(u, BAND_THRESHOLDS)


def _band_score(axis: Classifier, figures):
    """One axis' band-unit score of ``figures`` (a float for scalars, else an array)."""
    u = axis.band_units(axis.score(figures))
    return float(u) if np.ndim(u) == 0 else u


def _tuple(name: str, value, k: int | None = None) -> tuple[float, ...]:
    try:
        v = tuple(float(x) for x in value)
    except (TypeError, ValueError):
        raise ValueError(f"classifier {name} must be a list of numbers, got {value!r}") from None
    if (k is not None and len(v) != k) or not all(np.isfinite(v)):
        raise ValueError(f"classifier {name} must be {k} finite numbers, got {value!r}")
    return v


def _check_kind(data, kind: str, what: str, expected: str = "") -> None:
    """Raise ``ValueError`` unless ``data`` is a mapping whose ``"kind"`` is ``kind``; the message
    names ``what`` was expected and the accepted kind(s) (``expected``, default ``kind``)."""
    if not isinstance(data, Mapping) or data.get("kind") != kind:
        expected = expected or f'"{kind}"'
        raise ValueError(f'not a socialdrive {what} (expected "kind": {expected})')


def _provenance(c) -> dict[str, Any]:
    """The file form of the fields both classifiers carry: anchors, protocol, seeds, note."""
    return {
        "anchors": {k: dict(v) for k, v in c.anchors.items()},
        "protocol": dict(c.protocol),
        "seeds": int(c.seeds),
        "note": c.note,
    }


def _provenance_from(data: Mapping[str, Any]) -> dict[str, Any]:
    """Those fields read back from a file form (each with its default when missing)."""
    return {
        "anchors": data.get("anchors", {}),
        "protocol": data.get("protocol", {}),
        "seeds": int(data.get("seeds", 0)),
        "note": data.get("note", ""),
    }


@dataclass(frozen=True)
class Classifier:
    """One axis: the fitted rule of the module docstring (all numbers in feature / z space).

    Figures are passed positionally in ``features`` order (``clf.score(sle_l, sle_o)`` for the
    default features) or as one mapping ``{feature: value(s)}`` (extra keys ignored)."""

    center: tuple[float, ...]
    scale: tuple[float, ...]
    weights: tuple[float, ...]
    thresholds: tuple[float, float]
    rule: str = "anchors"
    anchors: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    protocol: Mapping[str, Any] = field(default_factory=dict)
    seeds: int = 0
    note: str = ""
    features: tuple[str, ...] = FEATURES
    axis: str = ""

    def __post_init__(self):
        names = tuple(str(f) for f in self.features)
        if not names or len(set(names)) != len(names):
            raise ValueError(f"classifier features must be distinct names, got {self.features!r}")
        object.__setattr__(self, "features", names)
        for name in ("center", "scale", "weights"):
            object.__setattr__(self, name, _tuple(name, getattr(self, name), len(names)))
        object.__setattr__(self, "thresholds", _tuple("thresholds", self.thresholds, 2))
        if min(self.scale) <= 0:
            raise ValueError(f"classifier scale must be > 0, got {self.scale}")
        if self.thresholds[0] > self.thresholds[1]:
            raise ValueError(f"classifier thresholds must be (low, high) with low <= high, got {self.thresholds}")
        check_choice("classifier rule", self.rule, RULES)

    # -- scoring ------------------------------------------------------------------------------
    def _columns(self, values) -> list:
        if len(values) == 1 and isinstance(values[0], Mapping):
            figures = values[0]
            missing = [f for f in self.features if f not in figures]
            if missing:
                raise ValueError(
                    f"classifier{' ' + self.axis if self.axis else ''} needs the figure(s) "
                    f"{', '.join(missing)}; got {', '.join(map(str, figures)) or 'none'}"
                )
            return [figures[f] for f in self.features]
        if len(values) != len(self.features):
            raise ValueError(
                f"classifier takes {len(self.features)} figures ({', '.join(self.features)}) "
                f"or one mapping of them; got {len(values)} values"
            )
        return list(values)

    def _scalar(self, values) -> bool:
        return all(np.ndim(c) == 0 for c in self._columns(values))

    def z(self, *values) -> np.ndarray:
        """(n, k) standardised features."""
        return (features(*self._columns(values)) - np.array(self.center)) / np.array(self.scale)

    def score(self, *values):
        """Aggressiveness score s = w . z (a float for scalars, an array otherwise)."""
        s = self.z(*values) @ np.array(self.weights)
        return float(s[0]) if self._scalar(values) else s

    @property
    def band(self) -> float:
        """Width of the moderate band ``t_high - t_low`` in score units (1 when it is empty)."""
        width = self.thresholds[1] - self.thresholds[0]
        return width if width > 0 else 1.0

    def band_units(self, score):
        """``(s - (t_low + t_high) / 2) / (t_high - t_low)``: 0 mid-band, classes at +-1/2."""
        return (np.asarray(score, dtype=float) - sum(self.thresholds) / 2.0) / self.band

    def classify_score(self, score):
        return _classes(score, self.thresholds)

    def classify(self, *values):
        return self.classify_score(self.score(*values))

    # -- file form ----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": KIND,
            "format": FORMAT_VERSION,
            "axis": self.axis,
            "features": list(self.features),
            "transform": "log1p",
            "rule": self.rule,
            "center": list(self.center),
            "scale": list(self.scale),
            "weights": list(self.weights),
            "thresholds": list(self.thresholds),
            **_provenance(self),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "Classifier":
        _check_kind(data, KIND, "SLE classifier")
        if data.get("format") not in READS:
            raise ValueError(
                f"classifier format {data.get('format')!r}; this socialdrive reads {', '.join(map(str, READS))}"
            )
        names = FEATURES if data.get("format") == 1 else data.get("features")
        if not isinstance(names, (list, tuple)):
            raise ValueError("classifier is missing 'features' (a list of figure names)")
        try:
            return cls(
                center=data["center"],
                scale=data["scale"],
                weights=data["weights"],
                thresholds=data["thresholds"],
                rule=data.get("rule", "anchors"),
                **_provenance_from(data),
                features=tuple(names),
                axis=str(data.get("axis", "")),
            )
        except KeyError as exc:
            raise ValueError(f"classifier is missing {exc.args[0]!r}") from None


def _robust_scale(f: np.ndarray) -> np.ndarray:
    q1, q3 = np.percentile(f, [25, 75], axis=0)
    scale = (q3 - q1) / 1.349
    std = f.std(axis=0)
    # A feature whose IQR is 0 but which varies (many ties) falls back to its standard deviation.
    scale = np.where(scale > 1e-12, scale, np.where(std > 1e-12, std, 1.0))
    return scale


def fit_axis(
    values: Mapping[str, Sequence[float]],
    names: Sequence[str],
    anchors: Mapping[str, Mapping[str, float]] | None = None,
    rule: str = "anchors",
    protocol: Mapping[str, Any] | None = None,
    seeds: int = 0,
    axis: str = "",
) -> Classifier:
    """Fit one axis (module docstring) on a sweep's per-sample figures ``values[name]``.

    ``anchors``: ``{"aggressive": {name: value}, "moderate": ..., "conservative": ...}``, the
    anchor presets' figures under the same protocol (needed for ``rule="anchors"`` and for the
    fitted weights).

    >>> clf = fit_axis({"a": [0.1, 0.2, 0.3, 0.4], "b": [0.5, 1.0, 2.0, 3.0]}, ["a", "b"],
    ...                anchors={"aggressive": {"a": 0.25, "b": 3.0}, "moderate": {"a": 0.25, "b": 1.5},
    ...                         "conservative": {"a": 0.25, "b": 0.5}})
    >>> clf.weights, clf.classify({"a": 0.25, "b": 2.9}), clf.classify(0.25, 0.4)
    ((0.0, 1.0), 'aggressive', 'conservative')
    """
    check_choice("classifier rule", rule, RULES)
    names = tuple(names)
    f = features(*[values[n] for n in names])
    f = f[np.all(np.isfinite(f), axis=1)]
    if len(f) < 3:
        raise ValueError(f"fitting the classifier needs at least 3 samples with finite figures, got {len(f)}")
    center = np.median(f, axis=0)
    scale = _robust_scale(f)
    notes = []

    def zscore(point):
        return (features(*[point[n] for n in names])[0] - center) / scale

    weights = np.full(len(names), 1.0 / len(names))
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
            notes.append("no feature separates the aggressive and conservative anchors; equal weights")
    elif rule == "anchors":
        raise ValueError("rule='anchors' needs the three anchors (the anchor presets' figures)")
    scores = (f - center) / scale @ weights
    anchor_scores = {name: float(z @ weights) for name, z in anchor_z.items()}
    used = rule
    if rule == "anchors":
        s_a, s_m, s_c = (anchor_scores[n] for n in CLASSES)
        if s_c < s_m < s_a:
            thresholds = ((s_c + s_m) / 2.0, (s_m + s_a) / 2.0)
        else:
            used = "tertiles"
            notes.append(
                f"anchor scores not ordered (conservative {s_c:.3g}, moderate {s_m:.3g}, "
                f"aggressive {s_a:.3g}); boundaries at the sweep's tertiles"
            )
    if used == "tertiles":
        thresholds = tuple(float(v) for v in np.quantile(scores, [1 / 3, 2 / 3]))
    anchors_out = {
        name: {**{n: float(anchors[name][n]) for n in names}, "score": anchor_scores[name]} for name in anchor_z
    }
    return Classifier(
        center=tuple(center),
        scale=tuple(scale),
        weights=tuple(weights),
        thresholds=tuple(thresholds),
        rule=used,
        anchors=anchors_out,
        protocol=dict(protocol or {}),
        seeds=int(seeds),
        note="; ".join(notes),
        features=names,
        axis=axis,
    )


def fit(
    sle_l: Sequence[float],
    sle_o: Sequence[float],
    anchors: Mapping[str, tuple[float, float]] | None = None,
    rule: str = "anchors",
    protocol: Mapping[str, Any] | None = None,
    seeds: int = 0,
) -> Classifier:
    """The (SLE_l, SLE_o) axis fitted on a sweep's per-sample ``sle_l`` / ``sle_o``
    (:func:`fit_axis` with ``FEATURES``); ``anchors``: ``{"aggressive": (sle_l, sle_o), ...}``.

    >>> clf = fit([0.1, 0.2, 0.3, 0.4], [0.5, 1.0, 2.0, 3.0],
    ...           anchors={"aggressive": (0.25, 3.0), "moderate": (0.25, 1.5), "conservative": (0.25, 0.5)})
    >>> clf.weights, clf.classify(0.25, 2.9), clf.classify(0.25, 0.4)
    ((0.0, 1.0), 'aggressive', 'conservative')
    """
    named = {k: dict(zip(FEATURES, v)) for k, v in anchors.items()} if anchors else None
    return fit_axis({"sle_l": sle_l, "sle_o": sle_o}, FEATURES, named, rule, protocol, seeds)


@dataclass(frozen=True)
class StyleClassifier:
    """The two axes and their combination (module docstring).

    ``scores(figures)`` -> ``{"lateral", "longitudinal", "combined"}`` in band units;
    ``classes(figures)`` -> ``{"lateral", "longitudinal", "behavior"}`` (behavior: the combination).
    ``score`` / ``classify`` / ``classify_score`` give the combination (the single label), so code
    written for one score keeps its meaning; ``score(sle_l, sle_o)`` with two numbers has no
    lateral figures and gives the longitudinal axis' band-unit score (say so where it is used).
    ``anchors``: the paper presets under the sweep's protocol (figures and band-unit scores).
    """

    lateral: Classifier
    longitudinal: Classifier
    anchors: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    protocol: Mapping[str, Any] = field(default_factory=dict)
    seeds: int = 0
    note: str = ""

    thresholds = BAND_THRESHOLDS
    rule = "axes"

    def __post_init__(self):
        for axis in AXES:
            if not isinstance(getattr(self, axis), Classifier):
                raise ValueError(f"style classifier {axis} axis must be a Classifier")

    @property
    def features(self) -> tuple[str, ...]:
        return self.lateral.features + tuple(f for f in self.longitudinal.features if f not in self.lateral.features)

    def axis(self, name: str) -> Classifier:
        check_choice("axis", name, AXES)
        return getattr(self, name)

    def scores(self, figures: Mapping[str, Any]) -> dict[str, Any]:
        """Band-unit scores of both axes and their mean (floats for scalar figures, else arrays)."""
        out = {name: _band_score(self.axis(name), figures) for name in AXES}
        out["combined"] = (out["lateral"] + out["longitudinal"]) / 2.0
        return out

    def classes(self, figures: Mapping[str, Any]) -> dict[str, Any]:
        """``{"lateral", "longitudinal", "behavior"}``: each axis' class and the combination's."""
        s = self.scores(figures)
        return {
            "lateral": classify_band_units(s["lateral"]),
            "longitudinal": classify_band_units(s["longitudinal"]),
            "behavior": classify_band_units(s["combined"]),
        }

    def score(self, figures, sle_o=None):
        """The combined band-unit score of a figures mapping; with two numbers ``(sle_l, sle_o)``
        the longitudinal axis' (the only one they determine)."""
        if isinstance(figures, Mapping):
            return self.scores(figures)["combined"]
        if sle_o is None:
            raise ValueError(
                "score takes a mapping of figures (e.g. calibration.protocol.aggregate's) "
                "or the two numbers sle_l, sle_o"
            )
        return _band_score(self.longitudinal, {"sle_l": figures, "sle_o": sle_o})

    def classify_score(self, score):
        return classify_band_units(score)

    def classify(self, figures, sle_o=None):
        return classify_band_units(self.score(figures, sle_o))

    def z(self, figures: Mapping[str, Any]) -> np.ndarray:
        """(n, 2) band-unit scores (lateral, longitudinal): the plane the presets are chosen in."""
        s = self.scores(figures)
        return np.column_stack([np.atleast_1d(s["lateral"]), np.atleast_1d(s["longitudinal"])])

    # -- file form ----------------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": STYLE_KIND,
            "format": STYLE_FORMAT,
            "rule": "each axis in moderate bands u = (s - band middle) / band width; classes at u = "
            "-1/2, +1/2; the single label: the class of (u_lateral + u_longitudinal) / 2",
            "thresholds": list(BAND_THRESHOLDS),
            "lateral": self.lateral.to_dict(),
            "longitudinal": self.longitudinal.to_dict(),
            **_provenance(self),
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> "StyleClassifier":
        _check_kind(data, STYLE_KIND, "style classifier")
        if data.get("format") != STYLE_FORMAT:
            raise ValueError(f"style classifier format {data.get('format')!r}; this socialdrive reads {STYLE_FORMAT}")
        try:
            axes = {name: Classifier.from_dict(data[name]) for name in AXES}
        except KeyError as exc:
            raise ValueError(f"style classifier is missing its {exc.args[0]!r} axis") from None
        except ValueError as exc:
            raise ValueError(f"style classifier axis: {exc}") from None
        return cls(**axes, **_provenance_from(data))


def from_dict(data: Mapping[str, Any]) -> Classifier | StyleClassifier:
    """A classifier of either kind from its file form (``"kind"`` decides)."""
    if isinstance(data, Mapping) and data.get("kind") == STYLE_KIND:
        return StyleClassifier.from_dict(data)
    _check_kind(data, KIND, "SLE classifier", expected=f'"{STYLE_KIND}" or "{KIND}"')
    return Classifier.from_dict(data)
