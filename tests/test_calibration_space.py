"""socialdrive.calibration.space: parameter space validation and the four seeded samplers."""

import numpy as np
import pytest

from socialdrive.calibration.space import DEFAULT_RANGES, ParameterSpace, grid_levels
from socialdrive.traffic import presets


def test_default_space_covers_the_paper_table():
    space = ParameterSpace.default()
    for name, (low, high) in space.ranges.items():
        values = [getattr(p, name) for p in presets.paper().values()]
        assert low <= min(values) and max(values) <= high, name
    assert space.fixed == {"desired_speed": 30.0, "accel_exponent": 4.0}
    assert space.names == tuple(DEFAULT_RANGES)


@pytest.mark.parametrize("sampler", ["random", "lhs", "sobol"])
def test_samplers_are_seeded_and_inside_the_ranges(sampler):
    space = ParameterSpace.default()
    a = space.sample(16, sampler, seed=3)
    b = space.sample(16, sampler, seed=3)
    c = space.sample(16, sampler, seed=4)
    assert a == b and a != c and len(a) == 16
    for p in a:
        assert p.desired_speed == 30.0 and p.accel_exponent == 4.0
        for name, (low, high) in space.ranges.items():
            assert low <= getattr(p, name) <= high


def test_lhs_uses_every_stratum_once():
    space = ParameterSpace(ranges={"time_headway": (0.5, 3.0), "politeness": (0.0, 1.0)}, fixed={})
    u = space.unit_points(10, "lhs", seed=1)
    for j in range(2):
        assert sorted(np.floor(u[:, j] * 10).astype(int).tolist()) == list(range(10))


def test_grid_takes_the_largest_full_grid():
    space = ParameterSpace(ranges={"time_headway": (1.0, 3.0), "min_gap": (2.0, 6.0)}, fixed={})
    samples = space.sample(10, "grid")
    assert len(samples) == 9  # 3 levels x 3 levels
    assert sorted({p.time_headway for p in samples}) == [1.0, 2.0, 3.0]
    assert grid_levels(128, 7) == 2 and grid_levels(2186, 7) == 2 and grid_levels(2187, 7) == 3
    with pytest.raises(ValueError, match="at least 2\\^7"):
        ParameterSpace.default().sample(100, "grid")


def test_unvaried_fields_take_moderate_values():
    space = ParameterSpace(ranges={"time_headway": (0.5, 0.5)}, fixed={})
    p = space.sample(1, "random")[0]
    assert p.replace(time_headway=1.0) == presets.paper()["moderate"]


@pytest.mark.parametrize(
    "ranges,fixed,match",
    [
        ({"time_headway": (3.0, 1.0)}, {}, "low=3 > high=1"),
        ({"politeness": (0.0, 1.5)}, {}, "politeness"),
        ({"time_headway": (0.0, 1.0)}, {}, "time_headway"),
        ({"speed": (1.0, 2.0)}, {}, "unknown driver parameter 'speed'"),
        ({"time_headway": (1.0, 2.0)}, {"time_headway": 1.0}, "both varied and fixed"),
        ({}, {}, "varies no field"),
        ({"time_headway": (1.0, 2.0)}, {"desired_speed": -1}, "desired_speed"),
    ],
)
def test_bad_spaces_name_the_problem(ranges, fixed, match):
    with pytest.raises(ValueError, match=match):
        ParameterSpace(ranges=ranges, fixed=fixed)


@pytest.mark.parametrize("n", [0, -3, 2.5])
def test_samples_must_be_positive_integers(n):
    with pytest.raises(ValueError, match="samples"):
        ParameterSpace.default().sample(n, "lhs")


def test_unknown_sampler():
    with pytest.raises(ValueError, match="accepted: grid, random, lhs, sobol"):
        ParameterSpace.default().sample(4, "halton")


def test_toml_and_flags(tmp_path):
    path = tmp_path / "space.toml"
    path.write_text("[ranges]\ntime_headway = [0.5, 2.0]\npolitenesss = [0, 1]\n")
    with pytest.raises(ValueError, match="politenesss"):
        ParameterSpace.from_toml(path)
    path.write_text("[ranges]\ntime_headway = [0.5, 2.0]\n[fixed]\ndesired_speed = 28.0\n")
    space = ParameterSpace.from_toml(path)
    assert space.ranges == {"time_headway": (0.5, 2.0)} and space.fixed == {"desired_speed": 28.0}
    space = space.with_flags(ranges=["min_gap=1:4"], fixed=["time_headway=1.5"])
    assert space.ranges == {"min_gap": (1.0, 4.0)}
    assert space.fixed == {"time_headway": 1.5, "desired_speed": 28.0}
    with pytest.raises(ValueError, match="low=4 > high=1"):
        space.with_flags(ranges=["min_gap=4:1"])
    with pytest.raises(ValueError, match="field=low:high"):
        space.with_flags(ranges=["min_gap=4"])
    (tmp_path / "bad.toml").write_text("[ranges\n")
    with pytest.raises(ValueError, match="not valid TOML"):
        ParameterSpace.from_toml(tmp_path / "bad.toml")


def test_shipped_defaults_toml_is_the_default_space():
    from pathlib import Path

    import socialdrive.calibration.space

    path = Path(socialdrive.calibration.space.__file__).parent / "defaults.toml"
    assert ParameterSpace.from_toml(path) == ParameterSpace.default()
