"""The editor's recovery file: unsaved edits survive a crash or a closed terminal.

While a show has unsaved edits the editor keeps a copy of it beside the show, in
``.<name>.show.recovery`` (a complete show file, written atomically a moment after every
edit). Saving or quitting on purpose removes it; finding one when the show is opened means
the last session ended without either, and the editor offers to restore it.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path

from animatronic.errors import UserError
from animatronic.fileio import atomic_write_text
from animatronic.rig import Rig
from animatronic.show import Show, dumps_show, loads_show
from animatronic.show.file import TrackTextCache

__all__ = ["recovery_path", "write_recovery", "read_recovery", "discard_recovery", "Recovery", "TrackTexts"]

_HEADER = "# animatronic editor recovery file: unsaved edits of {name} (based on sha256 {sha})\n"


def recovery_path(show_path: Path) -> Path:
    return show_path.with_name(f".{show_path.name}.recovery")


def _sha(path: Path) -> str:
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError:
        return "-"


#: Per-track text cache of the show writer: a recovery write after an edit rewrites only
#: the edited track (a few ms on a 1-hour show instead of most of a second).
TrackTexts = TrackTextCache


def write_recovery(show: Show, show_path: Path, *, texts: TrackTexts | None = None) -> Path:
    """Write the show's current state to its recovery file (atomically)."""
    p = recovery_path(show_path)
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


def read_recovery(show_path: Path, rig: Rig) -> Recovery | None:
    """The recovery file of a show, if there is one that differs from the saved show.

    A recovery file that cannot be read is left alone (returns None): it is never deleted
    behind the user's back.
    """
    p = recovery_path(show_path)
    if not p.exists():
        return None
    try:
        text = p.read_text(encoding="utf-8")
        show, _ = loads_show(text, file=p, rig=rig)
    except (OSError, UnicodeDecodeError, UserError):
        return None
    show.path = show_path
    first = text.splitlines()[0] if text else ""
    same = f"sha256 {_sha(show_path)})" in first
    return Recovery(path=p, show=show, modified=datetime.fromtimestamp(p.stat().st_mtime), same_base=same)


def discard_recovery(show_path: Path) -> None:
    try:
        recovery_path(show_path).unlink()
    except FileNotFoundError:
        pass
