"""Qualitative: one greedy episode per scenario and HV behaviour, as a trajectory figure and a GIF."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import figures
from ..html import Figure, Section
from .common import Plan, Study, checkpoint_or_train, domain


class Qualitative(Study, name="qualitative", title="Qualitative: trajectories and episodes per behaviour"):
    def specs(self, grid):
        for s in grid["scenarios"]:
            for b in grid["behaviors"]:
                yield s, b, checkpoint_or_train(grid, domain(s, b), scenario=s, behavior=b, mode="AV_S")

    def plan(self, grid, ctx) -> Plan:
        return Plan(trainings=[spec for _, _, spec in self.specs(grid)])

    def run(self, grid, ctx) -> list[str]:
        """Render a GIF (``marl.evaluate.render_gif``, the ``socialdrive render`` command; the grid's
        ``render`` table adds its options, e.g. ``fps``) and record a trajectory per (scenario,
        behaviour)."""
        from socialdrive.marl.evaluate import render_gif

        failures = []
        for s, b, spec in self.specs(grid):
            if not ctx.runner.is_trained(spec):
                failures.append(f"qualitative {domain(s, b)}: its training is not finished")
                continue
            stem = ctx.out_dir / "qualitative" / f"{s}_{b}"
            traj = stem.with_suffix(".parquet")
            if not traj.exists():
                try:
                    record_trajectory(ctx.runner.run_dir(spec), s, b, int(grid.get("eval_seed", 0)), traj)
                except Exception as exc:
                    failures.append(f"trajectory {domain(s, b)}: {exc}")
            gif = stem.with_suffix(".gif")
            if gif.exists() or not grid.get("gif", True):
                continue
            try:
                render_gif(
                    ctx.runner.run_dir(spec),
                    gif,
                    scenario=s,
                    behavior=b,
                    seed=int(grid.get("eval_seed", 0)),
                    **grid.get("render", {}),
                )
            except Exception as exc:
                failures.append(f"render {domain(s, b)}: {exc}")
        return failures

    def analyze(self, grid, ctx, df, plan) -> Section:
        sec = Section(
            self.name,
            self.title,
            "One evaluation episode per scenario and HV behaviour with the AV_S "
            "trained there: AVs green, HVs blue, the mission vehicle red; circle size = speed.",
        )
        from socialdrive.traffic import Trajectory

        for s, b, spec in self.specs(grid):
            stem = ctx.out_dir / "qualitative" / f"{s}_{b}"
            traj = stem.with_suffix(".parquet") if stem.with_suffix(".parquet").exists() else None
            if traj is not None:
                try:
                    t = Trajectory.load(traj)
                    kind = np.where(t.is_mission, "M", t.kind.astype(str))
                    every = max(1, int(round(1.0 / t.dt)))  # one circle per second
                    png = figures.trajectories(
                        t.x,
                        t.y,
                        t.speeds,
                        kind,
                        ctx.figures_dir / f"trajectory_{s}_{b}.png",
                        f"{s}, {b} HVs",
                        every=every,
                    )
                    sec.figures.append(Figure(f"trajectories, {s} with {b} HVs (circle size = speed)", str(png)))
                except Exception as exc:
                    sec.notes.append(f"{domain(s, b)}: trajectory {traj} unreadable ({exc})")
            gif = stem.with_suffix(".gif")
            if gif.exists():
                sec.figures.append(Figure(f"episode, {s} with {b} HVs (GIF)", str(gif)))
            elif traj is None:
                sec.notes.append(f"{domain(s, b)}: no rendered episode (see {ctx.out_dir / 'failures.json'})")
        return sec


def record_trajectory(run: Path, scenario: str, behavior: str, seed: int, path: Path) -> Path:
    """Play one greedy episode (episode 0 of ``seed``) of a trained run with marl's evaluation
    policy (prioritizer in test mode) and save its ``Trajectory``, one frame per policy step."""
    from socialdrive.marl.config import from_dict
    from socialdrive.marl.env import BatchedMARLEnv
    from socialdrive.marl.evaluate import GreedyPolicy
    from socialdrive.traffic.recording import Recorder

    policy = GreedyPolicy(run)
    cfg = from_dict(
        {
            **policy.cfg.to_dict(),
            "scenario": scenario,
            "behavior": behavior,
            "seed": int(seed),
            "safe_th": policy.safe_th,
            "num_envs": 1,
        }
    )
    env = BatchedMARLEnv(cfg, num_envs=1)
    try:
        obs = env.reset(seed=int(seed))
        t0 = float(np.asarray(env.state.time)[0])
        rec = None
        for _ in range(10_000):
            if rec is None:
                frames = [env.state]
            actions, _ = policy.act(obs, env.state)
            obs, _, _, info = env.step(actions)
            post = info["post_state"]
            if rec is None:  # the policy period is known after the first step
                dt = float(np.asarray(post.time)[0]) - t0
                rec = Recorder(
                    dt=dt if dt > 0 else 1.0, meta={"scenario": scenario, "behavior": behavior, "seed": int(seed)}
                )
                rec.add(frames[0])
            rec.add(post)
            if bool(info["ended"][0]):
                break
    finally:
        env.close()
    traj = rec.build(final=True)
    path.parent.mkdir(parents=True, exist_ok=True)
    traj.save(path)
    return path
