"""The ``animatronic`` command.

Each subcommand lives in its own module under :mod:`animatronic.commands` and exposes
``register(subparsers)``. Heavy libraries are imported inside the command handlers, so
``animatronic --help`` stays fast.

Every :class:`~animatronic.errors.UserError` becomes one line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import importlib
import os
import signal
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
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
    from contextlib import nullcontext

    from animatronic.fileio import all_or_nothing

    # A command's outputs are written all or none (a CSV and its plot, a video and its
    # regions: a full disk at the second left the first). Not the editor: it saves as it goes.
    outputs = nullcontext() if args.command == "edit" else all_or_nothing()
    # The command line itself (no argv) exits right after: a SIGTERM/SIGHUP then is ignored,
    # not left to kill it by the default action after its work is done and written.
    try:
        with _stop_on_signals(ignore_after=argv is None), outputs:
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


@contextmanager
def _stop_on_signals(*, ignore_after: bool = False) -> Iterator[None]:
    """Ctrl-C, SIGTERM and SIGHUP unwind the command (temporary files removed, ports
    closed) instead of killing it on the spot. Commands that drive servos install their own
    handlers on top (rest pose first). A signal that is ignored (``nohup``) stays ignored.
    Only possible in the main thread (tests may call :func:`main` elsewhere).

    A signal that lands in a ctypes callback is put off: raised there, the exception would
    be printed as "Exception ignored on calling ctypes callback function" and dropped, and
    the command would go on to exit 0. numba loading its cached kernels runs such callbacks
    (llvmlite's object cache) in the first second of ``new`` and ``features``.

    Parameters
    ----------
    ignore_after : bool
        On the way out, ignore SIGTERM/SIGHUP (the process is about to exit) instead of
        giving back their default action.
    """
    import threading

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    later = _Later()

    def stop(signum: int, frame: FrameType | None) -> None:
        if _in_llvmlite(frame):
            later.send(signum)
        elif signum == signal.SIGINT:
            raise KeyboardInterrupt
        else:
            raise Stopped(signum)

    old: dict[signal.Signals, _Handler] = {}
    for s, default in ((signal.SIGINT, signal.default_int_handler), (signal.SIGTERM, signal.SIG_DFL), (signal.SIGHUP, signal.SIG_DFL)):
        if signal.getsignal(s) is default:
            old[s] = signal.signal(s, stop)
    hook = sys.unraisablehook

    def unraisable(what: Any) -> None:
        # Any other callback that Python cannot raise out of (ctypes, cffi, __del__): the
        # swallowed stop is sent again, to be raised in ordinary code.
        if what.exc_type is not None and issubclass(what.exc_type, (Stopped, KeyboardInterrupt)):
            later.send(getattr(what.exc_value, "signum", signal.SIGINT))
        else:
            hook(what)

    sys.unraisablehook = unraisable
    try:
        yield
    finally:
        later.cancel()
        sys.unraisablehook = hook
        for s, h in old.items():
            signal.signal(s, signal.SIG_IGN if ignore_after and h == signal.SIG_DFL else h)


class _Later:
    """Signals put off: each is sent to the process again shortly, by a timer thread, until
    the main thread is out of the callback; none after :meth:`cancel` (the handlers are
    being given back: a SIGTERM then would kill by the default action)."""

    #: Seconds until a signal is sent again (a cached kernel loads in a few ms).
    DELAY = 0.02

    def __init__(self) -> None:
        import threading

        self._lock = threading.Lock()
        self._armed = True

    def send(self, signum: int) -> None:
        import threading

        timer = threading.Timer(self.DELAY, self._fire, (signum,))
        timer.daemon = True
        timer.start()

    def _fire(self, signum: int) -> None:
        import os

        with self._lock:
            if self._armed:
                os.kill(os.getpid(), signum)

    def cancel(self) -> None:
        with self._lock:
            self._armed = False


def _in_llvmlite(frame: FrameType | None) -> bool:
    """Whether ``frame`` runs inside llvmlite's bindings (where its ctypes callbacks are:
    an exception raised there is dropped). Python cannot tell a callback's frame from an
    ordinary call, so the whole binding layer counts; the thin wrappers return at once."""
    binding = sys.modules.get("llvmlite.binding")
    where = getattr(binding, "__file__", None)
    if where is None:
        return False
    root = os.path.dirname(where) + os.sep
    while frame is not None:
        if frame.f_code.co_filename.startswith(root):
            return True
        frame = frame.f_back
    return False


def _quiet_print(text: str) -> None:
    try:
        print(text, file=sys.stderr)
    except (OSError, ValueError):
        pass  # the terminal is gone (SIGHUP)
