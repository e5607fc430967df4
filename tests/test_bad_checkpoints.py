"""Every bad checkpoint is one line naming the file and what is wrong, exit status 2, and nothing
in it is ever executed."""

import json
import os
import shutil
from pathlib import Path

import pytest
import torch

from socialdrive.cli import main

SHIPPED = Path(__file__).resolve().parent.parent / "data" / "reference" / "standard" / "runs"


class _Payload:
    """Unpickling this runs code: the marker file appears if a loader executes the payload."""

    marker = ""

    def __reduce__(self):
        return (os.system, (f"touch {self.marker}",))


def _shipped_run() -> Path:
    return next(p for p in sorted(SHIPPED.iterdir()) if (p / "model.pt").is_file())


def _tamper(run: Path, marker: Path):
    _Payload.marker = str(marker)
    torch.save({"state_dict": _Payload(), "grid_key": {}}, run / "model.pt")


def _truncate(run: Path, marker):
    data = (run / "model.pt").read_bytes()
    (run / "model.pt").write_bytes(data[: len(data) // 2])


def _corrupt_inside(run: Path, marker):
    data = bytearray((run / "model.pt").read_bytes())
    at = data.index(b"data.pkl") + 40  # the zip directory survives, the pickled index does not
    data[at : at + 64] = b"\xff" * 64
    (run / "model.pt").write_bytes(bytes(data))


def _other_architecture(run: Path, marker):
    blob = torch.load(run / "model.pt", weights_only=True)
    first = next(iter(blob["state_dict"]))
    blob["state_dict"][first] = torch.zeros(3)
    torch.save(blob, run / "model.pt")


def _other_grid(run: Path, marker):
    blob = torch.load(run / "model.pt", weights_only=True)
    blob["grid_key"] = {**blob["grid_key"], "grid_w": 512, "grid_h": 64}
    torch.save(blob, run / "model.pt")


def _not_a_model(run: Path, marker):
    torch.save({"weights": torch.zeros(2)}, run / "model.pt")


CASES = {
    "tampered": (_tamper, "model.pt", "refused"),
    "truncated": (_truncate, "model.pt", "not a PyTorch checkpoint"),
    "corrupted inside": (_corrupt_inside, "model.pt", "not a readable PyTorch checkpoint (truncated or corrupted: "),
    "empty": (lambda run, m: (run / "model.pt").write_bytes(b""), "model.pt", "empty"),
    "text instead of a model": (lambda run, m: (run / "model.pt").write_text("hello"), "model.pt", "not a PyTorch"),
    "no model file": (lambda run, m: (run / "model.pt").unlink(), "model.pt", "no such file"),
    "other architecture": (_other_architecture, "model.pt", "does not match"),
    "other grid size": (_other_grid, "model.pt", "grid_w=512"),
    "not a socialdrive model": (_not_a_model, "model.pt", "missing state_dict"),
    "config not JSON": (
        lambda run, m: (run / "config.json").write_text('{"algorithm": "ddqn",'),
        "config.json",
        "not valid JSON",
    ),
    "config a list": (lambda run, m: (run / "config.json").write_text("[1, 2]"), "config.json", "JSON object"),
    "config unknown key": (
        lambda run, m: (run / "config.json").write_text(
            json.dumps({**json.loads((run / "config.json").read_text()), "bogus": 1})
        ),
        "config.json",
        "bogus",
    ),
    "no config": (lambda run, m: (run / "config.json").unlink(), "config.json", "not a training run folder"),
}


@pytest.mark.parametrize("case", list(CASES))
def test_a_bad_checkpoint_is_one_line_and_exit_2(case, tmp_path, capsys):
    make_bad, filename, words = CASES[case]
    run = tmp_path / "run"
    shutil.copytree(_shipped_run(), run)
    marker = tmp_path / "EXECUTED"
    make_bad(run, marker)
    code = main(["evaluate", "--checkpoint", str(run), "--episodes", "1", "--num-envs", "1", "--json"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert filename in err and words in err, err
    assert not marker.exists(), "the checkpoint's payload was executed"
