"""The ``animatronic`` command.

Each subcommand lives in its own module under :mod:`animatronic.commands` and exposes
``register(subparsers)``. Heavy libraries are imported inside the command handlers, so
``animatronic --help`` stays fast.

Every :class:`~animatronic.errors.UserError` becomes one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
from collections.abc import Callable, Sequence
from types import FrameType
from typing import Any, NoReturn

from animatronic import __version__
from animatronic.errors import EXIT_USAGE, Stopped, UserError, one_line

__all__ = ["main", "build_parser", "COMMANDS"]

#: What ``signal.signal`` takes and gives back.
_Handler = Callable[[int, FrameType | None], Any] | int | signal.Handlers | None

#: Subcommand modules, in the order ``--help`` lists them.
COMMANDS: list[str] = ["new", "regen", "features", "edit", "play", "servos", "info", "check", "render", "rig", "simulate", "analyse", "tune", "regions"]


class Parser(argparse.ArgumentParser):
    """argparse with the promise's one-line errors: ``animatronic: error: render:
    argument --rate: ... (see 'animatronic render --help')`` and exit status 2.
    Subcommand parsers are of this class too (argparse copies the class)."""

    def error(self, message: str) -> NoReturn:
        sub = self.prog.removeprefix("animatronic").strip()
        where = f"{sub}: " if sub else ""
        hint = f"animatronic {sub} --help" if sub else "animatronic --help"
        _quiet_print(one_line(f"animatronic: error: {where}{message}") + f" (see '{hint}')")
        raise SystemExit(EXIT_USAGE)


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(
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
    _tolerant_streams()
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:
        if exc.code == EXIT_USAGE:  # a bad option: the one line is out, say the status
            return EXIT_USAGE
        raise  # --help, --version
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_USAGE
    old = _stop_on_signals()
    from contextlib import nullcontext

    from animatronic.fileio import all_or_nothing

    # A command's outputs are written all or none (a CSV and its plot, a video and its
    # regions: a full disk at the second left the first). Not the editor: it saves as it goes.
    outputs = nullcontext() if args.command == "edit" else all_or_nothing()
    try:
        with outputs:
            return int(args.func(args) or 0)
    except UserError as exc:
        print(f"animatronic: error: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("animatronic: interrupted", file=sys.stderr)
        return 130
    except Stopped as exc:
        _quiet_print(f"animatronic: stopped by {signal.Signals(exc.signum).name}")
        return 128 + exc.signum
    except BrokenPipeError:
        # Output piped into `head` and closed: not an error worth a traceback.
        try:
            sys.stdout = None
        finally:
            return 0
    finally:
        for s, h in old.items():
            # The command line itself (no argv) is about to exit: a SIGTERM/SIGHUP now
            # would kill it by the default action after its work is done and written
            # (exit -1 beside a complete file). Ignored instead; callers in-process get
            # their handlers back.
            signal.signal(s, signal.SIG_IGN if argv is None and h == signal.SIG_DFL else h)


def _tolerant_streams() -> None:
    """Output that the terminal's encoding cannot show (a track named 'jäw 😀' under an
    ASCII or Latin-1 locale, a file name that is not UTF-8) is written escaped
    (``\\xe4``) instead of ending the command with UnicodeEncodeError."""
    for stream in (sys.stdout, sys.stderr):
        reconfigure = getattr(stream, "reconfigure", None)
        encoding = (getattr(stream, "encoding", None) or "").lower().replace("-", "")
        if reconfigure is not None and encoding != "utf8":
            try:
                reconfigure(errors="backslashreplace")
            except (ValueError, OSError):  # a closed or detached stream
                pass


def _stop_on_signals() -> dict[signal.Signals, _Handler]:
    """SIGTERM and SIGHUP unwind the command like Ctrl-C (temporary files removed,
    ports closed) instead of killing it on the spot. Commands that drive servos install
    their own handlers on top (rest pose first). A signal that is ignored (``nohup``)
    stays ignored. Only possible in the main thread (tests may call :func:`main` elsewhere).
    """
    import threading

    if threading.current_thread() is not threading.main_thread():
        return {}

    def stop(signum: int, _frame: object) -> None:
        raise Stopped(signum)

    old: dict[signal.Signals, _Handler] = {}
    for s in (signal.SIGTERM, signal.SIGHUP):
        if signal.getsignal(s) is signal.SIG_DFL:
            old[s] = signal.signal(s, stop)
    return old


def _quiet_print(text: str) -> None:
    try:
        print(text, file=sys.stderr)
    except (OSError, ValueError):
        pass  # the terminal is gone (SIGHUP)
