"""Errors a user can act on.

Every problem caused by the user's input (a show file, an audio file, a command-line
value) is raised as :class:`UserError`. The CLI prints it as one line naming the file and
the place, and exits with status 2; it is never shown as a traceback.
"""

from __future__ import annotations

from dataclasses import dataclass
from os import PathLike

__all__ = ["UserError", "ShowWarning", "Stopped", "EXIT_USAGE", "one_line"]

#: Exit status for bad input (the convention of argparse and most Unix tools).
EXIT_USAGE = 2


class UserError(Exception):
    """A problem with the user's input.

    Parameters
    ----------
    message : str
        What is wrong and, where it helps, what was expected.
    file : path-like, optional
        The file the problem is in.
    where : str, optional
        The place in the file: a key path such as ``tracks[2].keys[5]``, a frame number.
    line : int, optional
        1-based line number in ``file`` when it is known.
    """

    def __init__(
        self,
        message: str,
        *,
        file: str | PathLike[str] | None = None,
        where: str | None = None,
        line: int | None = None,
    ) -> None:
        super().__init__(message)
        self.message = message
        self.file = None if file is None else str(file)
        self.where = where
        self.line = line

    def __str__(self) -> str:
        prefix = ""
        if self.file:
            prefix = self.file
            if self.line:
                prefix += f":{self.line}"
            prefix += ": "
        if self.where:
            prefix += f"{self.where}: "
        return one_line(prefix + self.message)


#: Characters escaped in a message: C0 and C1 controls (U+009B is CSI to some terminals),
#: line and paragraph separators, and the bidirectional overrides and isolates that make a
#: terminal show text in another order than it is (a name could reverse the error line).
_CONTROL = (
    {c: f"\\x{c:02x}" for c in [*range(0x20), *range(0x7F, 0xA0)]}
    | {c: f"\\u{c:04x}" for c in [0x2028, 0x2029, *range(0x202A, 0x202F), *range(0x2066, 0x206A)]}
    | {0x0A: "\\n", 0x0D: "\\r", 0x09: "\\t"}
)


def one_line(text: str) -> str:
    """``text`` with control characters escaped (``\\n``, ``\\x1b``, ``\\u202e``): a file
    name or a value with a line break, a terminal escape or a bidi override in it cannot
    split the error line, repaint the user's terminal or reorder what it shows."""
    return text.translate(_CONTROL)


class Stopped(BaseException):
    """SIGTERM or SIGHUP arrived: unwinds like Ctrl-C, so ``finally`` blocks and the
    atomic writer's clean-up run, and the CLI exits with 128 + the signal number.

    A BaseException, like KeyboardInterrupt, so that ``except Exception`` does not
    swallow it.
    """

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


@dataclass(frozen=True)
class ShowWarning:
    """Something in a show that works but probably is not what the artist wants.

    Attributes
    ----------
    message : str
        Human-readable text naming the track, string and time span.
    kind : str
        A short tag: ``"travel"``, ``"speed"``, ``"force"``, ``"channel"``, ``"hash"``,
        ``"audio"``, ...
    string : str or None
        The string concerned, if any.
    start, end : float or None
        The time span in seconds, if any.
    """

    message: str
    kind: str = "general"
    string: str | None = None
    start: float | None = None
    end: float | None = None

    def __str__(self) -> str:
        return self.message
