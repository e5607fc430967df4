"""The ``socialdrive`` command line.

Each sub-command lives in its own module of ``socialdrive.commands`` with two functions:
``add_arguments(parser)`` and ``run(args) -> int``. Modules are imported only when their
command runs, so ``socialdrive --help`` stays fast.

A user mistake (``ValueError`` / ``UsageError``, bad flags) prints one line
``socialdrive <command>: error: ...`` to stderr and exits with status 2, without a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

#: command -> one-line help; each lives in the module of its name (``import-tracks``: ``socialdrive.commands.import_tracks``)
COMMANDS: dict[str, str] = {
    "simulate": "simulate episodes of a scenario and print C %%, MF %%, DT",
    "validate-backends": "compare the fast backend with highway-env",
    "calibrate": "sweep driver parameters and write calibrated presets",
    "import-tracks": "import highD / NGSIM recorded tracks to a trajectory Parquet file",
    "classify": "classify one parameter set with calibrated presets",
    "train": "train social AVs (multi-agent double DQN)",
    "evaluate": "evaluate a trained run",
    "render": "render one episode of a trained run as a GIF",
    "show-observation": "plot one VelocityMap observation, channel by channel",
    "report": "run a study and write the HTML report",
    "ablate": "run a user-written grid of settings (an ablation) and write its page",
    "demo": "the smoke pipeline end to end (make demo)",
    "bench": "benchmarks: speed measured against references in the same run",
}


class UsageError(ValueError):
    """A user mistake: reported as one line and exit status 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message):  # one line, no usage dump
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="socialdrive", description="Mixed-autonomy traffic research toolkit.")
    parser.add_argument("--version", action="version", version=_version())
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name, help_text in COMMANDS.items():
        module = f"socialdrive.commands.{name.replace('-', '_')}"
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        if name in _selected_commands():
            _load(module).add_arguments(p)
    return parser


_SELECTED: set[str] = set()


def _selected_commands() -> set[str]:
    return _SELECTED


def _load(module: str):
    return importlib.import_module(module)


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("socialdrive")
    except Exception:  # pragma: no cover - running from a checkout without install
        return "unknown"


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    # Only the chosen command's module is imported (and its arguments registered).
    _SELECTED.clear()
    _SELECTED.update(a for a in argv if a in COMMANDS)
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    try:
        return int(_load(args._module).run(args) or 0)
    except KeyboardInterrupt:
        print(
            f"socialdrive {args.command}: interrupted; finished work is kept, run the same command to resume",
            file=sys.stderr,
        )
        return 130
    except ValueError as exc:  # user mistakes are ValueErrors with a message naming what is wrong
        message = str(exc).splitlines()[0] if str(exc) else exc.__class__.__name__
        print(f"socialdrive {args.command}: error: {message}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
