"""The ``animatronic`` command.

Each subcommand lives in its own module under :mod:`animatronic.commands` and exposes
``register(subparsers)``. Heavy libraries are imported inside the command handlers, so
``animatronic --help`` stays fast.

Every :class:`~animatronic.errors.UserError` becomes one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from animatronic import __version__
from animatronic.errors import EXIT_USAGE, UserError

__all__ = ["main", "build_parser", "COMMANDS"]

#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS: list[str] = ["new", "regen", "features", "edit", "play", "servos", "info", "check", "render", "rig", "simulate", "analyse", "regions"]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="animatronic",
        description=(
            "Audio-animatronics sequencing for string-driven robots: turn a voice recording "
            "into string-pull tracks, edit them, play them on servos in sync with the audio, "
            "render them to servo CSV, and check a video of the robot."
        ),
        epilog="Run 'animatronic COMMAND --help' for the options of a command.",
    )
    parser.add_argument("--version", action="version", version=f"animatronic {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"animatronic.commands.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    try:
        return int(args.func(args) or 0)
    except UserError as exc:
        print(f"animatronic: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("animatronic: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # Output piped into `head` and closed: not an error worth a traceback.
        try:
            sys.stdout = None  # type: ignore[assignment]
        finally:
            return 0
