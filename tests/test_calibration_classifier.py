"""socialdrive.calibration.classifier: the score, the fitted weights and boundaries, the file form."""

import numpy as np
import pytest

from socialdrive.calibration.classifier import Classifier, fit
from socialdrive.calibration.protocol import min_time_to_collision


def _sweep(seed=0, n=60):
    rng = np.random.default_rng(seed)
    sle_o = rng.uniform(0.0, 3.0, n)
    sle_l = 0.01 + 0.001 * rng.standard_normal(n).clip(-5, 5)  # SLE_l barely moves, as measured
    return np.abs(sle_l), sle_o


ANCHORS = {"aggressive": (0.011, 2.9), "moderate": (0.010, 1.7), "conservative": (0.011, 0.4)}


def test_anchor_rule_puts_boundaries_midway_between_anchor_scores():
    sle_l, sle_o = _sweep()
    clf = fit(sle_l, sle_o, anchors=ANCHORS)
    s = {n: clf.score(*ANCHORS[n]) for n in ANCHORS}
    assert clf.rule == "anchors"
    assert s["conservative"] < s["moderate"] < s["aggressive"]
    assert clf.thresholds[0] == pytest.approx((s["conservative"] + s["moderate"]) / 2)
    assert clf.thresholds[1] == pytest.approx((s["moderate"] + s["aggressive"]) / 2)
    assert {n: clf.classify(*ANCHORS[n]) for n in ANCHORS} == {n: n for n in ANCHORS}


def test_weights_follow_the_feature_that_separates_the_anchors():
    sle_l, sle_o = _sweep()
    clf = fit(sle_l, sle_o, anchors=ANCHORS)
    # SLE_l is *higher* for conservative than moderate and equal to aggressive: it gets weight 0.
    assert clf.weights == (0.0, 1.0)
    both = {"aggressive": (0.03, 2.9), "moderate": (0.02, 1.7), "conservative": (0.01, 0.4)}
    clf2 = fit(sle_l, sle_o, anchors=both)
    assert clf2.weights[0] > 0 and clf2.weights[1] > 0 and sum(clf2.weights) == pytest.approx(1.0)


def test_score_rises_with_either_sle_when_weights_are_positive():
    clf = Classifier(center=(0.0, 0.0), scale=(1.0, 1.0), weights=(0.3, 0.7), thresholds=(-0.1, 0.1))
    assert clf.score(0.0, 1.0) < clf.score(0.0, 2.0) < clf.score(0.5, 2.0)
    assert clf.classify(0.0, 0.0) == "moderate" and clf.classify(0.0, 1.0) == "aggressive"
    assert list(clf.classify([0.0, 0.0], [0.0, 5.0])) == ["moderate", "aggressive"]


def test_unordered_anchors_fall_back_to_tertiles():
    sle_l, sle_o = _sweep()
    bad = {"aggressive": (0.01, 2.9), "moderate": (0.01, 0.2), "conservative": (0.01, 0.4)}
    clf = fit(sle_l, sle_o, anchors=bad)
    assert clf.rule == "tertiles" and "not ordered" in clf.note
    classes = clf.classify(sle_l, sle_o)
    counts = {n: int((classes == n).sum()) for n in ("aggressive", "moderate", "conservative")}
    assert all(19 <= c <= 21 for c in counts.values())


def test_tertile_rule_without_anchors():
    sle_l, sle_o = _sweep(n=90)
    clf = fit(sle_l, sle_o, rule="tertiles")
    assert clf.weights == (0.5, 0.5)
    with pytest.raises(ValueError, match="needs the three anchors"):
        fit(sle_l, sle_o)


def test_round_trip_and_bad_documents():
    sle_l, sle_o = _sweep()
    clf = fit(sle_l, sle_o, anchors=ANCHORS, protocol={"scenario": "merge"}, seeds=3)
    again = Classifier.from_dict(clf.to_dict())
    assert again == clf
    with pytest.raises(ValueError, match="not a socialdrive SLE classifier"):
        Classifier.from_dict({"kind": "other"})
    doc = clf.to_dict()
    doc["thresholds"] = [1.0, 0.0]
    with pytest.raises(ValueError, match="low <= high"):
        Classifier.from_dict(doc)
    doc = clf.to_dict()
    del doc["weights"]
    with pytest.raises(ValueError, match="missing 'weights'"):
        Classifier.from_dict(doc)


def test_too_few_samples_and_negative_sle():
    with pytest.raises(ValueError, match="at least 3"):
        fit([0.1, 0.2], [0.1, 0.2], rule="tertiles")
    with pytest.raises(ValueError, match=">= 0"):
        fit([0.1, -0.2, 0.3], [0.1, 0.2, 0.3], rule="tertiles")


def test_min_time_to_collision():
    # Vehicle 0 closes on vehicle 1 (same lane) at 10 m/s with a 25 m bumper gap: 2.5 s; vehicle 2
    # in another lane is ignored; vehicle 1 never closes on anybody: inf.
    x = np.array([[0.0, 30.0, 8.0], [5.0, 34.0, 13.0]])
    lane = np.array([[0, 0, 1], [0, 0, 1]])
    vx = np.array([[20.0, 10.0, 30.0], [20.0, 10.0, 30.0]])
    ttc = min_time_to_collision(x, lane, vx, [0, 1])
    assert ttc[0] == pytest.approx(min(25.0 / 10.0, 24.0 / 10.0)) and np.isinf(ttc[1])


# -- several features and the two axes ----------------------------------------------------------
from socialdrive.calibration.classifier import BAND_THRESHOLDS, StyleClassifier, classify_band_units, fit_axis  # noqa: E402
from socialdrive.calibration.classifier import from_dict as classifier_from_dict  # noqa: E402


def _axis(features, weights, thresholds, axis):
    k = len(features)
    return Classifier(
        center=(0.0,) * k, scale=(1.0,) * k, weights=weights, thresholds=thresholds, features=features, axis=axis
    )


def _style():
    lat = _axis(("lane_change_rate", "imposed_braking"), (0.5, 0.5), (1.0, 3.0), "lateral")
    lon = _axis(("sle_l", "sle_o"), (0.0, 1.0), (-1.0, 1.0), "longitudinal")
    return StyleClassifier(lateral=lat, longitudinal=lon)


def test_fit_axis_with_named_features_and_three_anchors():
    rng = np.random.default_rng(1)
    values = {"a": rng.uniform(0, 2, 80), "b": rng.uniform(0, 1, 80), "c": rng.uniform(0, 5, 80)}
    anchors = {
        "aggressive": {"a": 1.8, "b": 0.5, "c": 4.0},
        "moderate": {"a": 1.0, "b": 0.5, "c": 2.0},
        "conservative": {"a": 0.2, "b": 0.6, "c": 0.5},
    }
    clf = fit_axis(values, ["a", "b", "c"], anchors=anchors, axis="lateral")
    assert clf.features == ("a", "b", "c") and clf.axis == "lateral"
    assert clf.weights[1] == 0.0 and clf.weights[0] > 0 and clf.weights[2] > 0  # b does not separate them
    assert sum(clf.weights) == pytest.approx(1.0)
    # positional and mapping forms agree; extra keys are ignored
    point = {"a": 1.7, "b": 0.1, "c": 3.9, "other": 99.0}
    assert clf.score(point) == pytest.approx(clf.score(1.7, 0.1, 3.9))
    assert {n: clf.classify(anchors[n]) for n in anchors} == {n: n for n in anchors}
    with pytest.raises(ValueError, match="needs the figure"):
        clf.score({"a": 1.0, "b": 0.0})
    with pytest.raises(ValueError, match="takes 3 figures"):
        clf.score(1.0, 2.0)


def test_band_units_put_the_boundaries_at_plus_minus_one_half():
    clf = _axis(("x",), (1.0,), (2.0, 6.0), "lateral")
    # z = log1p(x); thresholds 2 and 6 in score units: band 4, middle 4
    assert clf.band == 4.0
    assert clf.band_units(2.0) == pytest.approx(-0.5) and clf.band_units(6.0) == pytest.approx(0.5)
    assert clf.band_units(4.0) == pytest.approx(0.0)
    assert classify_band_units([-0.6, -0.5, 0.0, 0.5, 0.6]).tolist() == [
        "conservative",
        "moderate",
        "moderate",
        "moderate",
        "aggressive",
    ]
    assert BAND_THRESHOLDS == (-0.5, 0.5)


def test_style_classifier_combines_the_axes_by_hand():
    clf = _style()
    # lateral: s = 0.5 log1p(lcr) + 0.5 log1p(ib); band [1, 3] -> u = (s - 2) / 2
    # longitudinal: s = log1p(sle_o); band [-1, 1] -> u = s / 2
    figures = {"lane_change_rate": np.e**4 - 1, "imposed_braking": np.e**4 - 1, "sle_l": 0.0, "sle_o": 0.0}
    s = clf.scores(figures)
    assert s["lateral"] == pytest.approx(1.0) and s["longitudinal"] == pytest.approx(0.0)
    assert s["combined"] == pytest.approx(0.5)
    assert clf.classes(figures) == {"lateral": "aggressive", "longitudinal": "moderate", "behavior": "moderate"}
    # aggressive on one axis and conservative on the other: moderate
    figures2 = dict(figures)
    figures2["lane_change_rate"] = figures2["imposed_braking"] = 0.0  # lateral u = -1
    figures2["sle_o"] = np.e**2.4 - 1  # longitudinal u = 1.2
    c = clf.classes(figures2)
    assert (c["lateral"], c["longitudinal"], c["behavior"]) == ("conservative", "aggressive", "moderate")
    assert clf.score(figures2) == pytest.approx((-1.0 + 1.2) / 2)
    assert clf.classify(figures2) == "moderate" and clf.classify_score(0.51) == "aggressive"
    # the legacy call with two numbers scores the longitudinal axis (the only one they determine)
    assert clf.score(0.0, np.e**2.4 - 1) == pytest.approx(1.2)
    # arrays
    arr = {k: np.array([v, v]) for k, v in figures.items()}
    assert list(clf.classes(arr)["lateral"]) == ["aggressive", "aggressive"]


def test_style_classifier_file_form():
    clf = _style()
    doc = clf.to_dict()
    assert doc["kind"] == "socialdrive/style-classifier"
    assert StyleClassifier.from_dict(doc) == clf and classifier_from_dict(doc) == clf
    one = fit(*_sweep(), anchors=ANCHORS)
    assert classifier_from_dict(one.to_dict()) == one
    bad = dict(doc)
    del bad["lateral"]
    with pytest.raises(ValueError, match="missing its 'lateral' axis"):
        StyleClassifier.from_dict(bad)
    bad = {**doc, "format": 9}
    with pytest.raises(ValueError, match="style classifier format 9"):
        StyleClassifier.from_dict(bad)


def test_format_1_documents_still_load():
    # the shipped files before the lateral axis: no "features", format 1
    doc = {
        "kind": "socialdrive/sle-score",
        "format": 1,
        "rule": "anchors",
        "center": [0.0, 0.0],
        "scale": [1.0, 1.0],
        "weights": [0.5, 0.5],
        "thresholds": [-1.0, 1.0],
    }
    clf = Classifier.from_dict(doc)
    assert clf.features == ("sle_l", "sle_o") and clf.classify(0.0, 20.0) == "aggressive"
    with pytest.raises(ValueError, match="format 3"):
        Classifier.from_dict({**doc, "format": 3})
