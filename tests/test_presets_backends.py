"""A presets file changes the HVs only: the AVs drive with ``traffic.presets.AV_DRIVER_PARAMS`` on
both backends, and the backends agree step by step and in ``validate-backends``."""

import dataclasses
import json

import numpy as np

from socialdrive.cli import main
from socialdrive.traffic import make_simulator
from socialdrive.traffic import presets as tp


def _custom_presets(tmp_path):
    table = tp.paper()
    # A moderate preset far from Table 3's: before one definition, the fast backend's AVs drove it.
    table["moderate"] = dataclasses.replace(table["moderate"], time_headway=2.5, min_gap=5.0, max_accel=1.5)
    table["aggressive"] = dataclasses.replace(table["aggressive"], desired_speed=27.0)
    path = tmp_path / "presets.json"
    tp.save(table, path)
    return path, table


def test_avs_drive_the_same_parameters_on_both_backends_with_a_presets_file(tmp_path):
    _, table = _custom_presets(tmp_path)
    kw = dict(num_envs=1, n_avs=2, n_hvs=3, seed=2, lanes=2, duration=8, presets=table)
    h = make_simulator("exit", "aggressive", backend="highway", **kw)
    f = make_simulator("exit", "aggressive", backend="fast", **kw)
    sh, sf = h.reset(), f.reset()
    for _ in range(8):
        for name in ("x", "y", "speed"):
            np.testing.assert_allclose(getattr(sf, name), getattr(sh, name), atol=1e-6, rtol=0, err_msg=name)
        (sh, ih), (sf, _) = h.step(None), f.step(None)
        if ih.episode_metrics[0] is not None:
            break
    assert f.av_params == tp.AV_DRIVER_PARAMS


def test_validate_backends_with_a_presets_file(tmp_path, capsys):
    path, _ = _custom_presets(tmp_path)
    code = main(
        [
            "validate-backends",
            "--episodes",
            "2",
            "--scenario",
            "exit",
            "--behaviors",
            "aggressive",
            "--n-avs",
            "2",
            "--presets",
            str(path),
            "--no-sle",
            "--json",
        ]
    )
    out = json.loads(capsys.readouterr().out)
    assert out["presets"] == str(path)
    assert out["highway_env_version"].count(".") >= 1
    assert [b["traffic"] for b in out["blocks"]] == ["HV only", "2 AVs"]
    # The backends agree with this presets file: exit 0, every figure within its tolerance, and
    # equal (the same episodes, stepped identically on both).
    assert out["agrees"] is True and code == 0, out["blocks"]
    for block in out["blocks"]:
        assert all(block["agrees"].values()) and block["highway"] == block["fast"], block
