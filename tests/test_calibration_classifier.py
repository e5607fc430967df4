"""calibration.classifier: the score, the fitted weights and boundaries, the file form."""
import numpy as np
import pytest

from calibration.classifier import Classifier, fit
from calibration.protocol import min_time_to_collision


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
