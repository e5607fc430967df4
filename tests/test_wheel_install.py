"""The wheel, installed (not editable) into a fresh virtual environment, works from a directory
outside the checkout: shipped presets, profiles and grids are package data, found through
``importlib.resources``, and ``import socialdrive`` registers the gymnasium ids. The wheel's only
top-level name is ``socialdrive``, and decoy ``traffic`` / ``marl`` / ``reports`` packages on the
path change nothing.

The new environment gets the project from the wheel only; its dependencies are this
environment's (a ``.pth`` line appends our site-packages after its own, which does not run our
editable-install hooks), so no download is needed."""

import dataclasses
import json
import os
import subprocess
import sys
import sysconfig
import venv
import zipfile
from pathlib import Path

from helpers import run_cli

from socialdrive.traffic import presets

ROOT = Path(__file__).resolve().parent.parent


def _run(cmd, cwd, env=None, timeout=300):
    out = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{cmd}: {out.stderr[-3000:]}"
    return out.stdout


def test_wheel_installed_outside_the_checkout(tmp_path, capsys):
    wheels = tmp_path / "wheels"
    _run(
        [sys.executable, "-m", "pip", "wheel", "-q", "--no-deps", "--no-build-isolation", "-w", str(wheels), str(ROOT)],
        cwd=tmp_path,
    )
    wheel = next(wheels.glob("socialdrive-*.whl"))
    # One import namespace: the wheel installs no top-level name but socialdrive (the source
    # folders traffic/, marl/, ... are mapped into it by pyproject's package-dir).
    with zipfile.ZipFile(wheel) as zf:
        top = {n.split("/")[0] for n in zf.namelist() if not n.split("/")[0].endswith((".dist-info", ".data"))}
    assert top == {"socialdrive"}, top
    env_dir = tmp_path / "venv"
    venv.EnvBuilder(with_pip=False).create(env_dir)
    py = env_dir / "bin" / "python"
    site = Path(_run([str(py), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"], tmp_path).strip())
    (site / "zz_parent_site.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    # --ignore-installed: the parent environment seen through the .pth may hold an editable socialdrive,
    # which pip would otherwise count as installed and skip
    _run(
        [
            sys.executable,
            "-m",
            "pip",
            "--python",
            str(py),
            "install",
            "-q",
            "--no-deps",
            "--ignore-installed",
            str(wheel),
        ],
        cwd=tmp_path,
    )

    outside = tmp_path / "elsewhere"
    outside.mkdir()
    # Decoys: other packages' `traffic`, `marl` and `reports` importable beside socialdrive (as
    # PyPI's would be), on the path of every command below; socialdrive must not pick them up.
    decoys = tmp_path / "decoys"
    for name in ("traffic", "marl", "reports"):
        (decoys / name).mkdir(parents=True)
        (decoys / name / "__init__.py").write_text(f"DECOY = {name!r}\n")
    env = {**{k: v for k, v in os.environ.items() if k != "PYTHONPATH"}, "PYTHONPATH": str(decoys)}
    where = _run(
        [
            str(py),
            "-c",
            "import socialdrive.traffic, socialdrive.calibration, traffic, marl; "
            "print(socialdrive.traffic.__file__); print(socialdrive.calibration.__file__); "
            "print(traffic.DECOY, marl.DECOY)",
        ],
        outside,
        env,
    )
    assert str(ROOT) not in where and str(site) in where and "traffic marl" in where, where

    script = env_dir / "bin" / "socialdrive"
    # The paper's aggressive driver, classified with the wheel's shipped classifier (package data):
    # aggressive, with the SLE figures the checkout computes.
    aggressive = json.dumps(dataclasses.asdict(presets.paper()["aggressive"]))
    classify = ["classify", "--params", aggressive, "--scenario", "merge", "--json"]
    classified = json.loads(_run([str(script), *classify], outside, env))
    assert classified["behavior"] == "aggressive", classified
    code, here, _ = run_cli(capsys, *classify)
    assert code == 0 and classified == json.loads(here)
    # simulate: the same figures as in the checkout
    simulate = ["simulate", "--scenario", "merge", "--behavior", "moderate", "--episodes", "2", "--json"]
    simulated = json.loads(_run([str(script), *simulate], outside, env))
    code, here, _ = run_cli(capsys, *simulate)
    assert code == 0 and simulated["episodes"] == 2 and simulated == json.loads(here)
    made = _run(
        [
            str(py),
            "-c",
            "import socialdrive, gymnasium as gym; env = gym.make('socialdrive/merge-v0'); "
            "obs, info = env.reset(seed=0); print(obs.shape)",
        ],
        outside,
        env,
    )
    import gymnasium as gym

    from socialdrive.marl.config import load_config
    from socialdrive.reports.profiles import load_grid

    assert made.strip() == str(gym.make("socialdrive/merge-v0").reset(seed=0)[0].shape)
    profiles = _run(
        [
            str(py),
            "-c",
            "from socialdrive.marl.config import load_config; print(load_config('smoke').learner.episodes)",
        ],
        outside,
        env,
    )
    assert int(profiles.strip()) == load_config("smoke").learner.episodes > 0
    grid = _run(
        [
            str(py),
            "-c",
            "from socialdrive.reports.profiles import load_grid; print(sorted(load_grid('safety', 'smoke')))",
        ],
        outside,
        env,
    )
    assert grid.strip() == str(sorted(load_grid("safety", "smoke"))) and "profile" in grid
