"""The shipped calibrated presets (calibration/presets/merge.json, exit.json) and their classifier.

Must show (issue 4): the paper's Table 3 presets classify as aggressive / moderate /
conservative on both scenarios, and the aggressiveness score rises monotonically along
interpolate(conservative, aggressive, t), t = 0, 0.25, ..., 1. Issue 24: the classifier has two
axes (lateral, longitudinal); the single label is their combination, and the lateral score rises
along the interpolation of the MOBIL fields alone.
"""

import numpy as np
import pytest

from socialdrive.calibration.classify import classify_params, load_classifier, shipped_presets
from socialdrive.calibration.protocol import Protocol, aggregate, run_samples, simulate, simulate_many
from socialdrive.traffic import presets

SCENARIOS = ("merge", "exit")
T = (0.0, 0.25, 0.5, 0.75, 1.0)


@pytest.fixture(scope="module", params=SCENARIOS)
def shipped(request):
    path = shipped_presets(request.param)
    clf, provenance = load_classifier(path, request.param)
    return request.param, path, clf, provenance


@pytest.fixture(params=[None, 7], ids=["sweep-episodes", "fresh-episodes"])
def run_seed(request):
    """None: the episodes the classifier was fitted on; 7: fresh ones."""
    return request.param


def _classifier_and_protocol(shipped, run_seed=None):
    """The shipped classifier and its protocol (on the episodes of ``run_seed`` when given)."""
    clf = shipped[2]
    protocol = Protocol.from_dict(clf.protocol)
    return clf, (protocol if run_seed is None else protocol.replace(seed=run_seed))


def test_shipped_files_carry_provenance_and_load(shipped):
    scenario, path, clf, prov = shipped
    assert prov["scenario"] == scenario and prov["samples"] >= 1000 and prov["seeds"] >= 3
    assert prov["backend"] in ("fast", "highway") and prov["package_version"]
    loaded = presets.load(path)
    assert set(loaded) == {"aggressive", "moderate", "conservative"}
    assert clf.lateral.rule == clf.longitudinal.rule == "anchors"  # anchors ordered: no tertile fallback
    # the calibrated presets, re-simulated on fresh episodes, stay in their class relative to the
    # paper presets on the same episodes
    validation = prov["validation"]
    assert {n: v["behavior_relative"] for n, v in validation.items()} == {n: n for n in validation}
    assert validation["conservative"]["score"] < validation["moderate"]["score"] < validation["aggressive"]["score"]


def test_paper_presets_classify_as_their_names(shipped):
    scenario, path, clf, _ = shipped
    got = {name: classify_params(p, scenario, path)["behavior"] for name, p in presets.paper().items()}
    assert got == {"aggressive": "aggressive", "moderate": "moderate", "conservative": "conservative"}


def test_score_rises_along_the_interpolation(shipped, run_seed):
    clf, protocol = _classifier_and_protocol(shipped, run_seed)
    p = presets.paper()
    path = [presets.interpolate(p["conservative"], p["aggressive"], t) for t in T]
    results = run_samples(path, protocol, 6)
    # the averaged score: the mean over seeds of each episode's score, with its standard error.
    # Near the conservative end neighbouring points differ by less than the seeds' noise (exit:
    # -0.56 then -0.60, standard errors 0.10 and 0.22), so a step may not fall by more than two
    # standard errors of the difference, and the whole path must rise well beyond the noise.
    scores = [[clf.score(row) for row in rows] for rows in results]
    averaged = [np.mean(s) for s in scores]
    se = [np.std(s, ddof=1) / np.sqrt(len(s)) for s in scores]
    for i in range(len(T) - 1):
        assert averaged[i + 1] - averaged[i] > -2 * np.hypot(se[i], se[i + 1]), (averaged, se)
    assert averaged[-1] - averaged[0] > 2 * np.hypot(se[0], se[-1]), (averaged, se)
    assert averaged[2] > averaged[0] and averaged[-1] > averaged[2], averaged
    if run_seed is None:
        assert clf.classify_score(averaged[0]) == "conservative" and clf.classify_score(averaged[-1]) == "aggressive"


def test_batched_fast_simulation_equals_one_batch_per_sample():
    protocol = Protocol(scenario="merge", duration=6.0)
    p = presets.paper()
    batched = simulate_many([p["aggressive"], p["conservative"]], protocol, 2)
    for params, trajs in zip([p["aggressive"], p["conservative"]], batched):
        alone = simulate(params, protocol, 2)
        for a, b in zip(trajs, alone):
            np.testing.assert_array_equal(a.x, b.x)
            np.testing.assert_array_equal(a.lane, b.lane)


def test_shipped_anchors_reproduce_with_this_code(shipped):
    # A guard against stale shipped files: the paper presets, simulated now under the stored
    # protocol, give the SLE figures the classifier was fitted with. When the simulator changes,
    # re-run `socialdrive calibrate --scenario S --samples 1000 --seeds 3 --sampler lhs --workers 2
    # --out DIR` and copy DIR/presets.json to calibration/presets/S.json.
    scenario = shipped[0]
    clf, protocol = _classifier_and_protocol(shipped)
    names = list(presets.paper())
    for name, rows in zip(names, run_samples([presets.paper()[n] for n in names], protocol, clf.seeds)):
        got = aggregate(rows, protocol.aggregate)
        for f in clf.features:
            assert got[f] == pytest.approx(clf.anchors[name][f], rel=1e-6, abs=1e-12), (scenario, name, f)


def test_lateral_score_rises_along_the_mobil_fields(shipped, run_seed):
    # Only politeness, lane_change_threshold and safe_braking move (the rest moderate): the lateral
    # score must rise from the conservative to the aggressive MOBIL fields beyond the seeds' noise,
    # and the longitudinal score must move less than the lateral one.
    clf, protocol = _classifier_and_protocol(shipped, run_seed)
    p = presets.paper()
    base = p["moderate"]
    path = [
        base.replace(
            **{
                f: (1 - t) * getattr(p["conservative"], f) + t * getattr(p["aggressive"], f)
                for f in ("politeness", "lane_change_threshold", "safe_braking")
            }
        )
        for t in (0.0, 0.5, 1.0)
    ]
    results = run_samples(path, protocol, 6)
    lat = [[clf.scores(row)["lateral"] for row in rows] for rows in results]
    lon = [[clf.scores(row)["longitudinal"] for row in rows] for rows in results]
    m = [np.mean(s) for s in lat]
    se = [np.std(s, ddof=1) / np.sqrt(len(s)) for s in lat]
    assert m[2] - m[0] > 2 * np.hypot(se[0], se[2]), (m, se)
    assert abs(np.mean(lon[2]) - np.mean(lon[0])) < m[2] - m[0], (lon, m)
