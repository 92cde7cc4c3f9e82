"""Helpers shared by the subcommands: loading a show, printing warnings, number options."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager

from animatronic.errors import ShowWarning, UserError, one_line
from animatronic.limits import (
    MAX_DURATION_S, MAX_INT_DIGITS, MAX_LEAD_MS, MAX_NUMBER, MAX_RATE_HZ, MAX_SEED, MAX_VIDEO_FPS, MIN_RATE_HZ,
)

__all__ = [
    "add_show_argument", "print_warnings", "number", "show_time", "frame_rate", "lead_ms", "seed",
    "duration", "video_fps", "udp_port", "baud", "port", "require_terminal", "positive_float", "nonneg_float", "check_span",
]


def add_show_argument(p: argparse.ArgumentParser) -> None:
    p.add_argument("show", metavar="SHOW", help="the show file (*.show)")


def print_warnings(warnings: Iterable[ShowWarning], *, file=None) -> int:
    out = file or sys.stderr
    n = 0
    for w in warnings:
        print(one_line(f"warning: {w}"), file=out)
        n += 1
    return n


# -- option types -----------------------------------------------------------------------
#
# Every number a command takes goes through :func:`number`, with its bounds from
# :mod:`animatronic.limits`, so a bad value is argparse's one-line usage error (exit 2)
# before any work starts: no NaN, no infinity, nothing that allocates gigabytes.


def number(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    integer: bool = False,
    unit: str = "",
) -> Callable[[str], float]:
    """An argparse ``type`` for a finite number in ``lo .. hi`` (``lo_open``: above ``lo``)."""

    def parse(text: str):
        t = text.strip()
        if integer:
            if len(t.lstrip("+-")) > MAX_INT_DIGITS:
                raise argparse.ArgumentTypeError(f"expected {_range_words(lo, hi, lo_open, True, unit)}, got {_short(text)}")
            try:
                v: float = int(t)
            except ValueError:
                raise argparse.ArgumentTypeError(f"expected an integer, got {_short(text)}") from None
        else:
            try:
                v = float(t)
            except ValueError:
                raise argparse.ArgumentTypeError(f"expected a number, got {_short(text)}") from None
            if not math.isfinite(v):
                raise argparse.ArgumentTypeError(f"expected a finite number, got {_short(text)}")
        if (lo is not None and (v <= lo if lo_open else v < lo)) or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"expected {_range_words(lo, hi, lo_open, integer, unit)}, got {_short(text)}")
        return v

    parse.__name__ = "integer" if integer else "number"
    return parse


def _range_words(lo: float | None, hi: float | None, lo_open: bool, integer: bool, unit: str) -> str:
    what = "an integer" if integer else "a number"
    u = f" {unit}" if unit else ""
    if lo is not None and hi is not None:
        return f"{what} {'above' if lo_open else 'from'} {_fmt(lo)} {'up to' if lo_open else 'to'} {_fmt(hi)}{u}"
    if lo is not None:
        return f"{what} {'above' if lo_open else '≥'} {_fmt(lo)}{u}"
    if hi is not None:
        return f"{what} ≤ {_fmt(hi)}{u}"
    return what


def _fmt(x: float) -> str:
    """Bounds as people write them: 4294967295, 14400, 0.05, 1e+15."""
    return str(int(x)) if float(x).is_integer() and abs(x) < 1e12 else f"{x:g}"


def _short(text: str) -> str:
    return repr(text) if len(text) <= 24 else repr(text[:20] + "…")


#: Seconds into a show (``--start``, ``--end``).
show_time = number(0.0, MAX_DURATION_S, unit="s")
#: A frame rate of a show (``--rate``).
frame_rate = number(MIN_RATE_HZ, MAX_RATE_HZ, unit="Hz")
#: The servos' lead over the sound (``--lead-ms``).
lead_ms = number(-MAX_LEAD_MS, MAX_LEAD_MS, unit="ms")
#: A random seed.
seed = number(0, MAX_SEED, integer=True)
#: The length of a new show (``edit --new --duration``).
duration = number(0.0, MAX_DURATION_S, lo_open=True, unit="s")
#: A video frame rate (``simulate --fps``, ``analyse --fps``).
video_fps = number(1.0, MAX_VIDEO_FPS, unit="frames/s")
#: A UDP port (``play --osc``, ``--sync-port``; 0: any free port).
udp_port = number(0, 65535, integer=True)

# Kept for the commands that still name them; both are bounded now.
positive_float = number(0.0, MAX_NUMBER, lo_open=True)
nonneg_float = number(0.0, MAX_NUMBER)


def baud(text: str) -> int:
    """An argparse ``type`` for a Dynamixel bit rate (one the X series can run at)."""
    from animatronic.servo.controltable import BAUD_CODES

    try:
        v = number(1, 10**8, integer=True)(text)
    except argparse.ArgumentTypeError:
        v = -1
    if v not in BAUD_CODES.values():
        raise argparse.ArgumentTypeError(
            f"Dynamixel X-series servos cannot run at {_short(text).strip(chr(39))} baud; choose one of {', '.join(map(str, BAUD_CODES.values()))}"
        )
    return int(v)


def port(text: str) -> str:
    """An argparse ``type`` for ``--port``: ``sim``, a serial port, or ``maestro:PATH``.

    A path that exists must be a terminal device (a serial port): a folder, a regular
    file or ``/dev/null`` is refused here (exit 2) rather than failing to open (exit 1).
    A path that does not exist is left to the bus (a USB adapter may be plugged in later;
    opening says so).
    """
    import os
    import stat

    spec = text.strip()
    if not spec:
        raise argparse.ArgumentTypeError("expected sim, a serial port such as /dev/ttyUSB0, or maestro:PATH; got ''")
    if spec == "sim":
        return spec
    path = spec.split(":", 1)[1] if spec.startswith(("maestro:", "dynamixel:")) else spec
    if not path:
        raise argparse.ArgumentTypeError(f"{spec!r}: the serial port's path is missing, e.g. maestro:/dev/ttyACM0")
    try:
        st = os.stat(path)
    except FileNotFoundError:
        return spec
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"{path}: {exc.strerror}") from None
    if not stat.S_ISCHR(st.st_mode):
        from animatronic.fileio import file_kind

        kind = "a regular file" if stat.S_ISREG(st.st_mode) else file_kind(st.st_mode)
        raise argparse.ArgumentTypeError(f"{path} is {kind}, not a serial port")
    try:
        fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    except OSError:
        return spec  # busy or not permitted: opening the bus says so (exit 1)
    try:
        tty = os.isatty(fd)
    finally:
        os.close(fd)
    if not tty:
        raise argparse.ArgumentTypeError(f"{path} is a character device but not a serial port")
    return spec


class TerminalGone:
    """What to do when the terminal hangs up (SIGHUP): point the standard streams that
    were the terminal at ``/dev/null``. A full-screen program (Textual) otherwise blocks
    for good on its output queue once writes to the dead terminal fail, and the servos
    would never get to rest. Made before the program starts, called from the handler."""

    def __init__(self) -> None:
        import os

        self.fds = [fd for fd in (0, 1, 2) if _isatty(fd)]
        self._os = os

    def __call__(self) -> None:
        os = self._os
        try:
            null = os.open(os.devnull, os.O_RDWR)
        except OSError:
            return
        for fd in self.fds:
            try:
                os.dup2(null, fd)
            except OSError:
                pass
        os.close(null)

    #: Seconds between two looks at the terminal, and from a hang-up until a full-screen
    #: program that has not ended is ended by force.
    PERIOD = 0.5
    GRACE = 15.0

    @contextmanager
    def watch(self, hang_up: Callable[[], None]) -> Iterator[None]:
        """While the block runs, a thread checks twice a second that the terminal is still
        there. A hung-up terminal reads as end of file and stops being a tty; without a
        SIGHUP (ignored under ``nohup``, or tmux killed) Textual's input thread spins on it
        (44 % CPU) and the program never ends. Then ``hang_up`` is called (in a thread of
        its own: it may wait on the program's loop), as the SIGHUP handler would; if the
        process has not ended :attr:`GRACE` s after the terminal went (a stuck loop, even
        after a real SIGHUP), it exits with status 129.

        The watch outlives the block (a daemon thread, gone with the process): a terminal
        that goes while the program is ending (``q`` pressed as tmux was killed) can leave
        Textual's input and output threads alive, and the interpreter's shutdown waits on
        them for good."""
        import os
        import signal
        import threading
        import time

        done = threading.Event()

        def look() -> None:
            while all(_isatty(fd) for fd in self.fds):
                time.sleep(self.PERIOD)
            if not done.is_set():
                threading.Thread(target=hang_up, name="terminal-gone", daemon=True).start()
            time.sleep(self.GRACE)
            os._exit(128 + signal.SIGHUP)

        watcher = threading.Thread(target=look, name="terminal-watch", daemon=True)
        if self.fds:
            watcher.start()
        try:
            yield
        finally:
            done.set()


def _isatty(fd: int) -> bool:
    import os

    try:
        return os.isatty(fd)
    except OSError:
        return False


def require_terminal(what: str, *, file=None) -> None:
    """Refuse to start a full-screen program without a terminal (it would draw into a
    pipe and wait for keys that never come)."""
    if not (sys.stdin.isatty() and sys.stdout.isatty()):
        raise UserError(f"{what} needs a terminal (stdin and stdout are not a tty)", file=file)


def check_span(start: float | None, end: float | None, duration: float, *, file=None) -> None:
    """Validate ``--start``/``--end`` against a show's duration."""
    if start is not None and start > duration:
        raise UserError(f"--start {start:g} s is after the end of the show ({duration:.2f} s)", file=file)
    if start is not None and end is not None and end <= start:
        raise UserError(f"--end {end:g} s must be after --start {start:g} s", file=file)
