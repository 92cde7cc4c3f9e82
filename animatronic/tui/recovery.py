"""The editor's recovery file: unsaved edits survive a crash or a closed terminal.

While a show has unsaved edits the editor keeps a copy of it beside the show, in
``.<name>.show.recovery`` (a complete show file, written atomically a moment after every
edit). Finding one when the show is opened means the last session ended without saving or
quitting on purpose, and the editor offers to restore it.

A session only ever removes a recovery file it wrote (or restored from) itself, and only
when the user saves, discards on purpose or quits cleanly; a file found at start is left
exactly as it is until the user restores or discards it ("not now" keeps it, and this
session's own edits then go to ``.<name>.show.recovery-2``, the first free name).
:class:`RecoveryKeeper` does the file work on a thread of its own, so that writing a
1-hour show never holds up the keyboard.
"""

from __future__ import annotations

import hashlib
import os
import queue
import sys
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Literal

from animatronic.errors import UserError
from animatronic.fileio import atomic_write_text, read_user_text
from animatronic.rig import Rig
from animatronic.show import Show, Track, dumps_show, loads_show
from animatronic.show.file import TrackTextCache

__all__ = [
    "recovery_path", "recovery_files", "write_recovery", "read_recovery", "discard_recovery", "Recovery",
    "RecoveryKeeper", "TrackTexts",
]

#: The keeper thread's work: an operation and its argument.
_Op = (
    tuple[Literal["write"], Show] | tuple[Literal["discard", "adopt"], Path] | tuple[Literal["warm"], list[Track]]
    | tuple[Literal["drop", "stop"], None]
)

#: GIL switch interval while a recovery file is serialised (the default is 5 ms).
_SWITCH_S = 0.0005

_HEADER = "# animatronic editor recovery file: unsaved edits of {name} (based on sha256 {sha})\n"


def recovery_path(show_path: Path, n: int = 1) -> Path:
    """``.NAME.show.recovery`` (``n`` = 1), or ``.NAME.show.recovery-N``.

    A show name too long for that (over 200 bytes: the file name would pass the 255 of a
    folder entry, and a crash would lose the edits) is shortened, with a hash of the whole.
    """
    raw = os.fsencode(show_path.name)
    name = show_path.name
    if len(raw) > 200:
        name = f"{os.fsdecode(raw[:180])}~{hashlib.sha256(raw).hexdigest()[:8]}"
    return show_path.with_name(f".{name}.recovery" + (f"-{n}" if n > 1 else ""))


def recovery_files(show_path: Path) -> list[Path]:
    """Every recovery file of a show, newest first."""
    base = recovery_path(show_path).name
    found = []
    for p in show_path.parent.glob(f"{glob_escape(base)}*"):
        tail = p.name[len(base):]
        if tail == "" or (tail.startswith("-") and tail[1:].isdigit()):
            try:
                found.append((p.stat().st_mtime, p))
            except OSError:
                continue
    return [p for _, p in sorted(found, key=lambda x: (-x[0], x[1].name))]


def glob_escape(name: str) -> str:
    return "".join(f"[{c}]" if c in "*?[" else c for c in name)


def _sha(path: Path) -> str:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return "-"


#: Per-track text cache of the show writer: a recovery write after an edit rewrites only
#: the edited track (a few ms on a 1-hour show instead of most of a second).
TrackTexts = TrackTextCache


def write_recovery(show: Show, show_path: Path, *, texts: TrackTexts | None = None, path: Path | None = None) -> Path:
    """Write the show's current state to its recovery file (atomically)."""
    p = path or recovery_path(show_path)
    body = texts.dumps(show) if texts is not None else dumps_show(show)
    atomic_write_text(p, _HEADER.format(name=show_path.name, sha=_sha(show_path)) + body)
    return p


@dataclass
class Recovery:
    """A recovery file found when a show was opened."""

    path: Path
    show: Show
    modified: datetime
    #: False when the show file was changed after the recovery file was made.
    same_base: bool


def read_recovery(show_path: Path, rig: Rig, path: Path | None = None) -> Recovery | None:
    """A recovery file of a show (``path``, by default ``.NAME.show.recovery``).

    Returns None when there is none, or when it cannot be read: such a file is left
    alone, never deleted behind the user's back (:func:`recovery_problem` says why).
    """
    p = path or recovery_path(show_path)
    if not os.path.exists(p):
        return None
    try:
        text = read_user_text(p, what="recovery file")  # a regular file only: a FIFO would hang
        show, _ = loads_show(text, file=p, rig=rig)
    except (OSError, UnicodeDecodeError, UserError):
        return None
    show.path = show_path
    first = text.splitlines()[0] if text else ""
    same = f"sha256 {_sha(show_path)})" in first
    return Recovery(path=p, show=show, modified=datetime.fromtimestamp(p.stat().st_mtime), same_base=same)


def recovery_problem(path: Path, rig: Rig) -> str | None:
    """Why a recovery file cannot be read (None if it can)."""
    try:
        loads_show(read_user_text(path, what="recovery file"), file=path, rig=rig)
    except (OSError, UnicodeDecodeError) as exc:
        return str(exc)
    except UserError as exc:
        return str(exc)
    return None


def discard_recovery(show_path: Path, path: Path | None = None) -> None:
    try:
        (path or recovery_path(show_path)).unlink()
    except FileNotFoundError:
        pass


@contextmanager
def _short_switch() -> Iterator[None]:
    """Serialising is pure Python and holds the GIL; a short switch interval while it runs
    lets the UI thread in at once when a key arrives. It is put back after, unless someone
    (the live player) changed it meanwhile."""
    old = sys.getswitchinterval()
    short = min(old, _SWITCH_S)
    sys.setswitchinterval(short)
    try:
        yield
    finally:
        if sys.getswitchinterval() == short:
            sys.setswitchinterval(old)


class RecoveryKeeper:
    """Writes and removes this session's recovery file, on a thread of its own.

    Every call returns at once; the thread does the work in order, and of several writes
    waiting only the newest is done. Files found when the session started belong to the
    user, not to this session: they are never written over and removed only through
    :meth:`discard` (the user said so).

    Parameters
    ----------
    show_path : Path
    on_error : callable, optional
        Called on the keeper's thread with a message when a file cannot be written.
    """

    def __init__(self, show_path: Path, *, on_error: Callable[[str], None] | None = None) -> None:
        self.show_path = show_path
        self.on_error = on_error
        self.texts = TrackTexts()
        #: The file this session writes to (chosen at the first write), or None.
        self.own: Path | None = None
        self._q: queue.SimpleQueue[_Op] = queue.SimpleQueue()
        self._idle = threading.Event()
        self._idle.set()
        self._pending = 0
        self._count_lock = threading.Lock()
        self._thread = threading.Thread(target=self._run, name="recovery", daemon=True)
        self._thread.start()
        #: Seconds each write took (for the benchmark).
        self.write_seconds: list[float] = []

    # -- called from the UI thread -----------------------------------------------------------

    def write(self, show: Show) -> None:
        """Copy ``show`` (a snapshot: its track list must not change afterwards) to the file."""
        self._put(("write", show))

    def drop(self) -> None:
        """Remove this session's own file (after a save, a discard or a clean quit)."""
        self._put(("drop", None))

    def discard(self, path: Path) -> None:
        """Remove a recovery file the user chose to discard."""
        self._put(("discard", path))

    def adopt(self, path: Path) -> None:
        """Make a found file this session's own (its edits were restored): later writes go
        there, and a save removes it."""
        self._put(("adopt", path))

    def warm(self, tracks: list[Track]) -> None:
        """Serialise tracks ahead of time, so the first write after an edit is quick."""
        self._put(("warm", tracks))

    def flush(self, timeout: float | None = 10.0) -> bool:
        """Wait until everything asked so far is done."""
        return self._idle.wait(timeout)

    def close(self, timeout: float | None = 10.0) -> None:
        self._put(("stop", None))
        self._thread.join(timeout)

    # -- the thread ----------------------------------------------------------------------------

    def _put(self, item: _Op) -> None:
        with self._count_lock:
            self._pending += 1
            self._idle.clear()
        self._q.put(item)

    def _done(self, n: int) -> None:
        with self._count_lock:
            self._pending -= n
            if self._pending == 0:
                self._idle.set()

    def _run(self) -> None:
        import time

        while True:
            batch = [self._q.get()]
            while True:
                try:
                    batch.append(self._q.get_nowait())
                except queue.Empty:
                    break
            # Of consecutive writes only the newest matters.
            ops = [b for i, b in enumerate(batch) if not (b[0] == "write" and i + 1 < len(batch) and batch[i + 1][0] == "write")]
            stop = False
            for item in ops:  # (indexed, not unpacked: mypy narrows the argument by the operation)
                try:
                    if item[0] == "write":
                        t0 = time.perf_counter()
                        self._write(item[1])
                        self.write_seconds.append(time.perf_counter() - t0)
                    elif item[0] == "drop":
                        if self.own is not None:
                            discard_recovery(self.show_path, self.own)
                            self.own = None
                    elif item[0] == "discard":
                        discard_recovery(self.show_path, item[1])
                        if item[1] == self.own:
                            self.own = None
                    elif item[0] == "adopt":
                        self.own = item[1]
                    elif item[0] == "warm":
                        with _short_switch():
                            for tr in item[1]:
                                self.texts.text(tr)
                    elif item[0] == "stop":
                        stop = True
                except OSError as exc:
                    if self.on_error is not None:
                        self.on_error(f"recovery file: {exc.strerror or exc}")
            self._done(len(batch))
            if stop:
                return

    def _write(self, show: Show) -> None:
        if self.own is None:
            n = 1
            while os.path.exists(recovery_path(self.show_path, n)):  # a file of another session
                n += 1
            self.own = recovery_path(self.show_path, n)
        with _short_switch():
            write_recovery(show, self.show_path, texts=self.texts, path=self.own)
