"""``socialdrive train``: train social AVs (multi-agent double DQN, or the A2C baseline).

    socialdrive train --profile smoke --out runs/smoke
    socialdrive train --config my.toml --set safe_th=0 --set mode=AV_E --out runs/ego
    socialdrive train --profile standard --out runs/transfer --init-from runs/merge  # transfer

The run folder holds the resolved config, checkpoints, metrics.csv, TensorBoard logs (tb/) and
learning_curve.png. Killed at any moment, the same command resumes from the last checkpoint.
"""

from __future__ import annotations

import sys

from ._common import add_device_argument, add_set_argument


def add_arguments(parser):
    src = parser.add_mutually_exclusive_group(required=True)
    src.add_argument("--config", metavar="FILE.toml", help="a TOML file of TrainConfig keys")
    src.add_argument("--profile", choices=("smoke", "standard", "paper"), help="a shipped profile")
    add_set_argument(parser, "override one config key (repeatable), e.g. --set safe_th=0 --set phi=pi/4")
    parser.add_argument("--out", required=True, metavar="RUN", help="the run folder (created, or resumed)")
    parser.add_argument("--init-from", metavar="RUN", help="start from another run's network (transfer learning)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_device_argument(
        parser,
        "where the networks and replay batches live (auto: CUDA when present); "
        "not part of the run's config: a run resumes on either",
    )


def run(args) -> int:
    from socialdrive.marl.config import load_config
    from socialdrive.marl.ddqn import TrainingDiverged
    from socialdrive.marl.training import trainer

    cfg = load_config(profile=args.profile, path=args.config, overrides=args.overrides)
    try:
        summary = trainer(cfg)(
            cfg,
            args.out,
            init_from=args.init_from,
            progress=not args.no_progress,
            log=lambda m: print(m, file=sys.stderr, flush=True),
            device=args.device,
        )
    except TrainingDiverged as exc:
        print(f"socialdrive train: error: {exc}", file=sys.stderr)
        return 3
    print(
        f"trained {summary['episodes']} episodes, {summary['grad_steps']} gradient steps, "
        f"{summary['interventions']} safety interventions; run folder {args.out}"
    )
    return 0
