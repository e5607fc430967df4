"""Training seeds in the studies (reports.seeds) and the seed-level statistics (reports.stats)."""

import numpy as np
import pandas as pd
import pytest

from socialdrive.reports import stats
from socialdrive.reports.seeds import check_seeds, pool_seeds, seed_note, seed_table, with_seeds
from socialdrive.reports.specs import EvalSpec, TrainSpec
from socialdrive.reports.studies.common import Plan


def test_with_seeds_trains_each_cell_once_per_seed_and_seeds_the_pretraining():
    pre = TrainSpec.make("smoke", {"scenario": "highway"})
    spec = TrainSpec.make("smoke", {"behavior": "aggressive"}, init_from=pre)
    plan = Plan(trainings=[spec, spec], evaluations=[EvalSpec.make("s", "cell", spec, "merge", "aggressive", 4)])
    out = with_seeds(plan, [0, 3])
    assert len(out.trainings) == 2 and {dict(t.overrides)["seed"] for t in out.trainings} == {0, 3}
    assert all(dict(t.init_from.overrides)["seed"] == dict(t.overrides)["seed"] for t in out.trainings)
    assert [dict(e.labels)["train_seed"] for e in out.evaluations] == [0, 3]
    assert len({e.key for e in out.evaluations}) == 2
    assert with_seeds(plan, None) is plan
    # seed 0 is the profile's own seed: the same run as the unseeded plan's
    assert (
        TrainSpec.make("smoke", {"behavior": "aggressive", "seed": 0}).key
        == TrainSpec.make("smoke", {"behavior": "aggressive"}).key
    )


@pytest.mark.parametrize("bad", [[], [1, 1], [-1], [0.5], "0,1", [True]])
def test_check_seeds_refuses(bad):
    with pytest.raises(ValueError, match="train_seeds"):
        check_seeds(bad, "grid x")


def test_pool_seeds_episode_and_seed_level():
    df = pd.DataFrame(
        {
            "study": "s",
            "cell": ["a", "a", "a", "b"],
            "episodes": [100, 100, 100, 100],
            "crash_rate": [0.0, 0.5, 1.0, 0.2],
            "crash_rate_lo": 0.0,
            "crash_rate_hi": 1.0,
            "mission_failure_rate": [0.1, 0.9, 0.2, 0.0],
            "distance_travelled_av": [400.0, 420.0, 440.0, 500.0],
            "distance_travelled_av_lo": [399.0, 419.0, 439.0, 499.0],
            "distance_travelled_av_hi": [401.0, 421.0, 441.0, 501.0],
            "distinct_outcomes": [10, 20, 30, 1],
            "train_seed": [0, 1, 2, 0],
        }
    )
    p = pool_seeds(df).set_index("cell")
    a = p.loc["a"]
    assert a.networks == 3 and a.episodes == 300 and a.crash_rate == pytest.approx(0.5)
    lo, hi = stats.wilson(150, 300)
    assert (a.crash_rate_lo, a.crash_rate_hi) == pytest.approx((lo, hi))
    # the seed-level interval is the bootstrap over the three networks: much wider than Wilson's
    assert a.crash_rate_seed_lo == pytest.approx(0.0) and a.crash_rate_seed_hi == pytest.approx(1.0)
    assert a.distance_travelled_av == pytest.approx(420.0)
    assert (
        a.distance_travelled_av_hi - a.distance_travelled_av_lo
        < 2.0
        < a.distance_travelled_av_seed_hi - a.distance_travelled_av_seed_lo
    )
    assert a.networks_mf_below_half == 2 and a.train_seeds == "0,1,2"
    b = p.loc["b"]
    assert b.networks == 1 and b.crash_rate_seed_lo == b.crash_rate_seed_hi == pytest.approx(0.2)
    t = seed_table(pool_seeds(df))
    assert t.loc["a", "split"] == "2 of 3 networks fail < 50 % of missions" and t.loc["b", "split"] == ""
    notes = " ".join(seed_note(pool_seeds(df)))
    assert "pool 1-3 networks" in notes and "single distinct outcome" in notes and ": b." in notes
    assert "One training seed per cell" in seed_note(pool_seeds(df[df.cell == "b"]))[0]
    assert "act alike" not in notes
    # three networks that score the same episodes alike: several outcomes, no spread between networks
    alike = df[df.cell == "a"].assign(
        cell="c", crash_rate=0.4, mission_failure_rate=0.4, distance_travelled_av=510.2, distinct_outcomes=2
    )
    notes = " ".join(seed_note(pool_seeds(pd.concat([df, alike]))))
    assert "1 cell(s) whose seed-level DT interval has zero width" in notes and "act alike" in notes
    assert notes.endswith(": c.")


def test_seed_level_intervals():
    m, lo, hi = stats.seed_level_ci([0.1, 0.2, 0.3, 0.4, 0.5])
    assert m == pytest.approx(0.3) and 0.1 < lo < 0.3 < hi < 0.5
    assert stats.seed_level_ci([0.1, 0.2, 0.3]) == stats.seed_level_ci([0.1, 0.2, 0.3])  # seeded
    d, lo, hi = stats.seed_level_difference_ci([0.9, 0.8, 1.0], [0.1, 0.0, 0.2])
    assert d == pytest.approx(0.8) and lo > 0.5 and hi < 1.0
    assert np.isnan(stats.seed_level_ci([])[0])
    nets = pd.DataFrame(
        {
            "level": [0.0] * 4,
            "mode": ["AV_S", "AV_S", "AV_E", "AV_E"],
            "train_seed": [0, 1, 0, 1],
            "crash_rate": [0.1, 0.1, 0.3, 0.5],
            "distance_travelled_av": [400.0, 400.0, 500.0, 400.0],
        }
    )
    g = stats.seed_level_gains(nets, ["level"]).iloc[0]
    assert g.PG_safety_seed_lo == pytest.approx(20.0) and g.PG_safety_seed_hi == pytest.approx(40.0)
    assert g.PG_efficiency_seed_lo == pytest.approx(-20.0) and g.PG_efficiency_seed_hi == pytest.approx(0.0)


def test_h1_is_tested_over_the_training_seeds_gains():
    from socialdrive.reports.studies.sensitivity import h1_over_networks, paired_seed_gains

    rows = []
    for level in (0.0, 0.25, 0.5, 1.0):
        for seed in (0, 1, 2):
            # AV_E crashes more the more aggressive the HVs; AV_S stays at 10 %: the gain rises with level
            c_e = 0.1 + 0.4 * level + 0.01 * seed
            rows += [
                {
                    "n_avs": 4,
                    "level": level,
                    "train_seed": seed,
                    "mode": "AV_S",
                    "crash_rate": 0.1,
                    "distance_travelled_av": 500.0,
                },
                {
                    "n_avs": 4,
                    "level": level,
                    "train_seed": seed,
                    "mode": "AV_E",
                    "crash_rate": c_e,
                    "distance_travelled_av": 400.0,
                },
            ]
    nets = pd.DataFrame(rows)
    gains = paired_seed_gains(nets, ["n_avs", "level"])
    assert len(gains) == 12
    assert gains.loc[(gains.level == 1.0) & (gains.train_seed == 2), "PG_safety"].item() == pytest.approx(42.0)
    assert gains["PG_efficiency"].tolist() == pytest.approx([25.0] * 12)
    h = h1_over_networks(nets, pd.DataFrame())
    safety = [s for s in h.statistics["series"] if s["metric"] == "PG_safety"][0]
    assert safety["n"] == 12 and safety["rho"] > 0.9 and safety["p"] < 0.05
    assert "seed level" in h.summary and h.statistics["unit"].startswith("network pair")
    # one seed per level: the pooled per-level gains decide, and the summary says so
    one = nets[nets.train_seed == 0]
    pooled = paired_seed_gains(one, ["n_avs", "level"])
    h1 = h1_over_networks(one, pooled)
    assert "pooled per level" in h1.summary and h1.statistics["unit"] == "level (pooled)"


def test_distribution_figure_takes_episodes_whose_values_coincide(tmp_path):
    """A network whose AV distance differs only in the last bits between episodes (idle AVs at
    a constant speed) is drawn, not refused by numpy's histogram ("Too many bins for data range")."""
    from socialdrive.reports import figures

    same = pd.DataFrame({"distance_travelled_av": [521.375, 521.3749999999998] * 50, "t": [np.nan, 3.0] * 50})
    spread = pd.DataFrame({"distance_travelled_av": np.linspace(300.0, 600.0, 100), "t": np.linspace(0, 9, 100)})
    path = figures.distributions(
        {"idle": same, "learned": spread},
        [("t", "decision time [s]", np.arange(0, 10, 0.5)), ("distance_travelled_av", "AV distance [m]", 40)],
        tmp_path / "d.png",
        "test",
    )
    assert path.exists() and path.stat().st_size > 0
    edges = figures.shared_bin_edges([same["distance_travelled_av"].to_numpy()], 40)
    assert len(edges) == 41 and edges[0] < 521.375 < edges[-1] and np.all(np.diff(edges) > 0)
