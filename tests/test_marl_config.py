"""The nested training config: sections, flat names, number parsing, and run identities."""

import dataclasses
import json
import math
from pathlib import Path

import pytest

from socialdrive.marl.config import (
    FLAT,
    LATER_FIELDS,
    LearnerConfig,
    SimulationConfig,
    TrainConfig,
    from_dict,
    load_config,
    parse_float,
    read_toml,
)
from socialdrive.marl.reward import SVOConfig
from socialdrive.marl.safety import SafetyConfig
from socialdrive.marl.velocity_map import VelocityMapConfig
from socialdrive.traffic import ScenarioOptions
from socialdrive.traffic.controller import TAU_ACC
from socialdrive.traffic.scenarios import AV_TARGET_SPEEDS, PAPER_AV_TARGET_SPEEDS

SHIPPED_RUNS = sorted(Path(__file__).resolve().parent.parent.glob("data/reference/*/runs/*/config.json"))


def test_shipped_runs_keep_their_identity():
    """Each shipped run folder is named by the runner's key of its resolved config (reports.specs
    TrainSpec.key: the fingerprint of ``{"resolved": key_dict, "init_from": ...}``): the config read
    back from its config.json must give the same key, or `report --reuse-runs` would train again."""
    from socialdrive.reports.profiles import fingerprint
    from socialdrive.reports.specs import _canonical

    assert len(SHIPPED_RUNS) >= 30
    for path in SHIPPED_RUNS:
        cfg = from_dict(json.loads(path.read_text()))
        spec = json.loads((path.parent / "spec.json").read_text())
        ident = {"resolved": _canonical(cfg.key_dict())}
        if spec.get("init_from"):
            ident["init_from"] = spec["init_from"]
        assert ident == spec["resolved"], path.parent.name
        assert fingerprint(ident) == path.parent.name
        # written back, the flat config.json is the same settings
        assert from_dict(cfg.to_dict()) == cfg


def test_old_flat_config_without_later_fields_loads_with_their_old_values():
    # a run written before config.json had a schema_version (version 1), its later fields removed
    v1 = next(p for p in SHIPPED_RUNS if "schema_version" not in json.loads(p.read_text()))
    old = {k: v for k, v in json.loads(v1.read_text()).items() if k not in LATER_FIELDS}
    cfg = from_dict(old)
    assert {k: cfg.to_dict()[k] for k in LATER_FIELDS} == LATER_FIELDS
    assert not set(LATER_FIELDS) & set(cfg.key_dict())


def test_sections_match_the_tables_and_flat_names():
    cfg = load_config(profile="paper", overrides=["safe_th=0.5", "a2c_rollout=7", "k_nearest=3"])
    assert isinstance(cfg.scenario_options, ScenarioOptions) and isinstance(cfg.reward, SVOConfig)
    assert isinstance(cfg.simulation, SimulationConfig) and cfg.scenario_options.end_on_crash == "any"
    assert isinstance(cfg.safety, SafetyConfig) and isinstance(cfg.observation, VelocityMapConfig)
    assert isinstance(cfg.learner, LearnerConfig)
    flat = cfg.to_dict()
    assert cfg.observation.resolution == (512, 64) == (flat["grid_w"], flat["grid_h"])
    assert cfg.safety.safe_th == flat["safe_th"] == 0.5 and cfg.learner.a2c.rollout == flat["a2c_rollout"] == 7
    assert cfg.scenario_options.scenario == "merge" and cfg.learner.k_nearest == 3
    # the prioritizer plans on the scenario's grid of target speeds
    assert cfg.safety.target_speeds == cfg.scenario_options.av_target_speeds == PAPER_AV_TARGET_SPEEDS
    assert set(cfg.to_dict()) == set(FLAT)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.mode = "AV_E"
    # One name per setting inside the code: no flat alias reads as an attribute.
    for name in set(FLAT) - {f.name for f in dataclasses.fields(TrainConfig)}:
        assert not hasattr(cfg, name), name


def test_defaults_are_those_of_the_dataclasses_that_use_them():
    flat = TrainConfig().to_dict()
    assert flat["safe_th"] == SafetyConfig().safe_th and flat["plan_dt"] == SafetyConfig().dt
    assert SafetyConfig().target_speeds == AV_TARGET_SPEEDS and SafetyConfig().tau_acc == TAU_ACC
    assert flat["phi"] == SVOConfig().phi and flat["reward_speed_range"] == SVOConfig().speed_range
    assert (flat["extent_along"], flat["extent_across"]) == VelocityMapConfig().extent


def test_a_sections_own_field_names_work_in_its_table(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text(
        '[safety]\ndt = 0.5\ncoordination = "sequential"\n[reward]\nspeed_range = [10, 30]\n'
        "[observation]\nalpha = 2.0\ngrid_w = 64\n"
    )
    cfg = load_config(path=f)
    assert (cfg.safety.dt, cfg.safety.coordination, cfg.reward.speed_range) == (0.5, "sequential", (10.0, 30.0))
    assert (cfg.observation.alpha, cfg.observation.resolution) == (2.0, (64, 16))
    f.write_text("[safety]\nalpha = 2.0\n")  # another section's field
    with pytest.raises(ValueError, match="unknown config key 'alpha'"):
        read_toml(f)


@pytest.mark.parametrize(
    "text, value",
    [
        ("pi/4", math.pi / 4),
        ("3*pi/8", 3 * math.pi / 8),
        ("0.785", 0.785),
        ("-pi/4", -math.pi / 4),
        ("pi", math.pi),
        ("2pi/3", 2 * math.pi / 3),
        ("1e-3", 1e-3),
        ("1/3", 1 / 3),
        (".5", 0.5),
    ],
)
def test_numbers_and_multiples_of_pi_parse_without_eval(text, value):
    assert parse_float("phi", text) == value
    assert load_config(overrides=[f"lr={text}"] if value > 0 else ["lr=1"]).learner.lr == (value if value > 0 else 1.0)


@pytest.mark.parametrize("text", ["__import__('os')", "pi*pi", "4/0", "", "pi/", "45deg", "0.5*0.5"])
def test_bad_numbers_are_one_line_errors_naming_the_key(text):
    with pytest.raises(ValueError, match="config key 'theta'") as err:
        load_config(overrides=[f"theta={text}"])
    assert "\n" not in str(err.value)


def test_each_section_names_its_bad_value():
    for item, name in (
        ("n_avs=0", "n_avs"),
        ("a2c_rollout=0", "a2c_rollout"),
        ("grid_w=1", "resolution"),
        ("safe_th=9", "safe_th"),
        ("gamma=2", "gamma"),
        ("backend=gpu", "backend"),
        ("safety_coordination=x", "safety_coordination"),
        ("threads=0", "threads"),
    ):
        with pytest.raises(ValueError, match=name):
            load_config(overrides=[item])


@pytest.mark.parametrize(
    "override, needle",
    [
        ("plan_dt=0", "plan_dt ([safety] dt): dt=0.0 must be > 0 s"),
        ("grid_w=0", "grid_w ([observation] resolution)"),
        ("safe_th=-1", "safe_th=-1.0 must be >= 0 s"),
    ],
)
def test_a_bad_override_is_named_by_the_key_the_user_typed(override, needle):
    with pytest.raises(ValueError) as err:
        load_config(profile="smoke", overrides=[override])
    assert str(err.value).startswith(needle.split(":")[0]) and needle in str(err.value)


@pytest.mark.parametrize(
    "name, text, match",
    [
        ("bad.json", "[1, 2]", "must hold a table of settings, not a list"),
        ("x.toml", "[learner]\nepisodes = 3\nlearning_rate = 0.1\n", "unknown config key 'learning_rate'"),
    ],
)
def test_a_bad_config_file_is_named(tmp_path, name, text, match):
    path = tmp_path / name
    path.write_text(text)
    with pytest.raises(ValueError, match=match):
        load_config(path=path)


def test_config_json_carries_its_schema_version_and_older_documents_migrate(tmp_path):
    from socialdrive.marl.config import CONFIG_VERSION, config_document

    cfg = load_config(profile="smoke", overrides=["safe_th=0.5"])
    doc = config_document(cfg)
    assert doc["schema_version"] == CONFIG_VERSION and from_dict(doc).to_dict() == cfg.to_dict()
    # a version-1 document (no schema_version, written before it existed) lacking later fields
    old = {k: v for k, v in cfg.to_dict().items() if k not in LATER_FIELDS}
    assert from_dict(old).to_dict()["safety_coordination"] == LATER_FIELDS["safety_coordination"]
    with pytest.raises(ValueError, match="schema_version 99"):
        from_dict({**doc, "schema_version": 99})
