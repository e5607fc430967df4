"""`simulate` defaults to the fast backend; both backends give the same figures for a seed."""

import json

from socialdrive.cli import main


def _simulate(capsys, *extra):
    assert (
        main(
            [
                "simulate",
                "--scenario",
                "exit",
                "--behavior",
                "mixed",
                "--episodes",
                "3",
                "--seed",
                "11",
                "--n-hvs",
                "10",
                "--n-avs",
                "2",
                "--json",
                *extra,
            ]
        )
        == 0
    )
    return json.loads(capsys.readouterr().out)


def test_fast_is_the_default_and_matches_highway(capsys):
    default = _simulate(capsys)
    highway = _simulate(capsys, "--backend", "highway")
    assert default.pop("backend") == "fast" and highway.pop("backend") == "highway"
    assert default == highway
