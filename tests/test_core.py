"""DriverParams, presets, the IDM / MOBIL equations and Trajectory round trips."""

import json
import math

import numpy as np
import pytest

from socialdrive.traffic import DriverParamArrays, DriverParams, Trajectory, drivers, presets
from socialdrive.traffic.params import FIELD_RANGES


# -- DriverParams ---------------------------------------------------------------------------
def test_fields_are_the_design_names():
    assert list(FIELD_RANGES) == [
        "politeness",
        "lane_change_threshold",
        "safe_braking",
        "time_headway",
        "min_gap",
        "max_accel",
        "comfort_decel",
        "desired_speed",
        "accel_exponent",
    ]
    assert set(DriverParams().to_dict()) == set(FIELD_RANGES)


def test_driver_params_are_immutable():
    p = DriverParams()
    with pytest.raises(Exception):
        p.time_headway = 2.0  # type: ignore[misc]


@pytest.mark.parametrize(
    "field,value",
    [
        ("politeness", 1.5),
        ("time_headway", 0.0),
        ("time_headway", -1),
        ("max_accel", float("nan")),
        ("min_gap", -0.1),
        ("desired_speed", "fast"),
    ],
)
def test_invalid_values_name_field_value_and_range(field, value):
    with pytest.raises(ValueError) as err:
        DriverParams(**{field: value})
    message = str(err.value)
    assert field in message and repr(value) in message
    if isinstance(value, (int, float)):
        assert "range" in message


def test_from_dict_rejects_unknown_fields_and_fills_from_base():
    with pytest.raises(ValueError, match="unknown driver parameter.*headway_time"):
        DriverParams.from_dict({"headway_time": 1.0})
    base = presets.paper()["moderate"]
    p = DriverParams.from_dict({"time_headway": 0.5}, base=base)
    assert p.time_headway == 0.5 and p.min_gap == base.min_gap


# -- presets ----------------------------------------------------------------------------------
def test_paper_presets_are_table_3():
    p = presets.paper()
    assert set(p) == {"aggressive", "moderate", "conservative"}
    table = {  # field: (aggressive, moderate, conservative)
        "politeness": (0, 0.3, 1),
        "lane_change_threshold": (0, 0.1, 0.4),
        "safe_braking": (12, 6, 2),
        "time_headway": (0.5, 1, 3),
        "min_gap": (1, 2, 6),
        "max_accel": (7, 3, 1),
        "comfort_decel": (12, 7, 2),
    }
    for field, values in table.items():
        assert tuple(getattr(p[name], field) for name in ("aggressive", "moderate", "conservative")) == values
    for preset in p.values():
        assert preset.desired_speed == 30 and preset.accel_exponent == 4


def test_presets_round_trip_and_versioned_schema(tmp_path):
    path = presets.save(presets.paper(), tmp_path / "p.json", provenance={"scenario": "merge"})
    doc = json.loads(path.read_text())
    assert doc["schema"] == presets.SCHEMA and doc["version"] == presets.VERSION
    assert presets.load(path) == presets.paper()
    assert presets.read(path)["provenance"] == {"scenario": "merge"}


@pytest.mark.parametrize(
    "content,match",
    [
        ("not json", "not valid JSON"),
        ('{"a": 1}', "not a socialdrive presets"),
        ('{"schema": "socialdrive/presets", "version": 99, "presets": {}}', "version"),
        ('{"schema": "socialdrive/presets", "version": 1, "presets": {"x": {"politeness": 0}}}', "exactly the fields"),
    ],
)
def test_corrupt_or_foreign_presets_file_is_a_clear_error(tmp_path, content, match):
    path = tmp_path / "bad.json"
    path.write_text(content)
    with pytest.raises(ValueError, match=match):
        presets.load(path)


def test_missing_presets_file(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        presets.load(tmp_path / "none.json")


def test_interpolation_endpoints_and_partial_fields():
    p = presets.paper()
    cons, aggr = p["conservative"], p["aggressive"]
    assert presets.interpolate(cons, aggr, 0.0) == cons
    assert presets.interpolate(cons, aggr, 1.0) == aggr
    mid = presets.interpolate(cons, aggr, 0.5)
    assert mid.time_headway == pytest.approx(1.75) and mid.politeness == pytest.approx(0.5)
    lat = presets.interpolate_lateral(cons, aggr, 1.0)
    assert lat.politeness == aggr.politeness and lat.time_headway == cons.time_headway
    lon = presets.interpolate_longitudinal(cons, aggr, 1.0)
    assert lon.politeness == cons.politeness and lon.time_headway == aggr.time_headway
    both = presets.aggressiveness(0.0, lateral=1.0, longitudinal=0.0)
    assert both == lat
    with pytest.raises(ValueError, match="t=1.5"):
        presets.interpolate(cons, aggr, 1.5)


# -- IDM --------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ["aggressive", "moderate", "conservative"])
def test_free_road_at_standstill_gives_max_accel(name):
    p = presets.paper()[name]
    assert drivers.idm_acceleration(p, 0.0, np.inf, 0.0) == pytest.approx(p.max_accel)


@pytest.mark.parametrize("name", ["aggressive", "moderate", "conservative"])
@pytest.mark.parametrize("speed", [5.0, 15.0, 25.0])
def test_equilibrium_gap_gives_zero_acceleration(name, speed):
    p = presets.paper()[name]
    gap = (p.min_gap + speed * p.time_headway) / math.sqrt(1 - (speed / p.desired_speed) ** p.accel_exponent)
    assert drivers.equilibrium_gap(p, speed) == pytest.approx(gap)
    assert drivers.idm_acceleration(p, speed, gap, 0.0) == pytest.approx(0.0, abs=1e-9)


def test_idm_against_the_equation():
    p = DriverParams(time_headway=1.2, min_gap=2.5, max_accel=2.0, comfort_decel=3.0)
    v, gap, dv = 20.0, 30.0, 2.0
    d_star = p.min_gap + v * p.time_headway + v * dv / (2 * math.sqrt(p.max_accel * p.comfort_decel))
    expected = p.max_accel * (1 - (v / p.desired_speed) ** p.accel_exponent - (d_star / gap) ** 2)
    assert drivers.idm_acceleration(p, v, gap, dv) == pytest.approx(expected)


def test_idm_limits():
    p = DriverParams()
    # At the desired speed on a free road: no acceleration. Above it: braking.
    assert drivers.idm_acceleration(p, p.desired_speed, np.inf, 0.0) == pytest.approx(0.0)
    assert drivers.idm_acceleration(p, 35.0, np.inf, 0.0) < 0
    # Closing in on a slow leader brakes harder than following at the same speed.
    assert drivers.idm_acceleration(p, 20.0, 20.0, 10.0) < drivers.idm_acceleration(p, 20.0, 20.0, 0.0)
    # A leader pulling away quickly never makes d* negative (Treiber's max(0, .)).
    assert drivers.desired_gap(p, 20.0, -100.0) == pytest.approx(p.min_gap)


def test_idm_vectorised_over_drivers():
    p = DriverParamArrays.stack(presets.paper().values())
    acc = drivers.idm_acceleration(p, np.zeros(3), np.full(3, np.inf), np.zeros(3))
    np.testing.assert_allclose(acc, [7.0, 3.0, 1.0])
    assert len(p) == 3 and p[1:].max_accel.tolist() == [3.0, 1.0]


# -- MOBIL ------------------------------------------------------------------------------------
def test_mobil_incentive_and_safety():
    p = DriverParams(politeness=0.5, lane_change_threshold=0.2, safe_braking=4.0)
    # ego gains 1.0, new follower loses 0.6, old follower gains 0.2 -> 1 + 0.5 (-0.6 + 0.2) = 0.8 > 0.2
    assert drivers.mobil_incentive(p, 0.0, 1.0, 0.0, -0.6, 0.0, 0.2) == pytest.approx(0.8)
    assert drivers.mobil_accepts(p, 0.0, 1.0, 0.0, -0.6, 0.0, 0.2)
    # the same gain, but the new follower would brake harder than b_safe
    assert not drivers.mobil_accepts(p, 0.0, 1.0, 0.0, -4.5, 0.0, 3.0)
    # gain below threshold
    assert not drivers.mobil_accepts(p, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0)


def test_mobil_politeness_zero_ignores_others_and_threshold_is_strict():
    p = DriverParams(politeness=0.0, lane_change_threshold=0.0, safe_braking=12.0)
    assert drivers.mobil_accepts(p, 0.0, 0.5, 0.0, -3.0, 0.0, -3.0)
    assert not drivers.mobil_accepts(p, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # no gain, no change


def test_mobil_vectorised():
    p = DriverParamArrays.stack(presets.paper().values())
    out = drivers.mobil_accepts(
        p, np.zeros(3), np.full(3, 0.35), np.zeros(3), np.full(3, -1.0), np.zeros(3), np.zeros(3)
    )
    # aggressive: 0.35 > 0; moderate: 0.35 - 0.3 = 0.05 < 0.1; conservative: 0.35 - 1 < 0.4
    assert out.tolist() == [True, False, False]


# -- Trajectory -------------------------------------------------------------------------------
def _trajectory():
    T, N = 4, 3
    rng = np.random.default_rng(0)
    x = np.cumsum(rng.uniform(1, 2, size=(T, N)), axis=0)
    x[0, 2] = np.nan  # vehicle 2 absent in the first frame
    y = np.tile([0.0, 4.0, 8.0], (T, 1))
    y[0, 2] = np.nan
    lane = np.tile([0, 1, 2], (T, 1))
    lane[0, 2] = -1
    crashed = np.zeros((T, N), dtype=bool)
    crashed[3, 1] = True
    vx, vy, heading = np.ones((T, N)), np.zeros((T, N)), np.zeros((T, N))
    vx[0, 2] = vy[0, 2] = heading[0, 2] = np.nan
    return Trajectory(
        x=x,
        y=y,
        vx=vx,
        vy=vy,
        heading=heading,
        lane=lane,
        crashed=crashed,
        kind=["AV", "HV", "HV"],
        is_mission=[False, True, False],
        dt=0.2,
        mission_status="failed",
        meta={"scenario": "merge", "seed": 3},
    )


def test_trajectory_parquet_round_trip(tmp_path):
    tr = _trajectory()
    path = tr.save(tmp_path / "ep.parquet")
    back = Trajectory.load(path)
    for name in ("x", "y", "vx", "vy", "heading"):
        np.testing.assert_array_equal(getattr(back, name), getattr(tr, name))
    np.testing.assert_array_equal(back.lane, tr.lane)
    np.testing.assert_array_equal(back.crashed, tr.crashed)
    assert back.kind.tolist() == ["AV", "HV", "HV"] and back.is_mission.tolist() == [False, True, False]
    assert back.dt == 0.2 and back.mission_status == "failed" and back.meta == {"scenario": "merge", "seed": 3}
    assert back.positions.shape == (4, 3, 2) and np.isnan(back.speeds[0, 2])


def test_trajectory_validation():
    tr = _trajectory()
    with pytest.raises(ValueError, match="kind"):
        Trajectory(**{**tr.__dict__, "kind": ["AV", "XX", "HV"]})
    with pytest.raises(ValueError, match="shape"):
        Trajectory(**{**tr.__dict__, "y": np.zeros((2, 3))})
    with pytest.raises(ValueError, match="dt"):
        Trajectory(**{**tr.__dict__, "dt": 0.0})
