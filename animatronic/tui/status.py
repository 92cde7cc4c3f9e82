"""The status line under the timeline: time (when stopped), zoom, selection, span,
warnings, background work."""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING

from textual.widgets import Static

from animatronic.tui.draw import format_time

if TYPE_CHECKING:
    from animatronic.tui.state import EditorState

__all__ = ["StatusLine", "zoom_label"]


def zoom_label(cps: float) -> str:
    """``"20 cells/s"``, ``"46.5 cells/s"``, ``"0.31 cells/s"`` (three figures at most)."""
    return f"{cps:.3g} cells/s"


class StatusLine(Static):
    """One line that watches the editor's state; ``transport`` says whether it plays."""

    DEFAULT_CSS = """
    StatusLine { height: 1; background: $primary-background; color: $text; padding: 0 1; }
    """

    def __init__(self, state: EditorState, *, playing: Callable[[], bool], device: Callable[[], str], id: str | None = None) -> None:
        super().__init__("", id=id, markup=False)
        self.state = state
        self._playing = playing
        self._device = device
        self._text = ""

    def on_mount(self) -> None:
        for attr in ("playhead", "cps", "track", "key", "keys", "mark_in", "mark_out", "busy", "version", "warnings"):
            self.watch(self.state, attr, self.update_status, init=False)
        self.update_status()

    def on_resize(self) -> None:
        self.update_status()

    def update_status(self) -> None:
        s = self.state
        clock = s.duration >= 60
        narrow = self.size.width < 100
        if self._playing():
            # While playing, the time is read on the ruler (one readout, at the playhead):
            # this line stays as it is, so a tick repaints the timeline and nothing else.
            clock_text = f"▶ playing / {format_time(s.duration, clock=clock)}"
        else:
            clock_text = f"■ {format_time(s.playhead, clock=clock)} / {format_time(s.duration, clock=clock)}"
        parts = [clock_text, ("" if narrow else "zoom ") + zoom_label(s.cps)]
        tracks = s.show.tracks
        tr = s.selected_track
        if tr is not None:
            text = f"{s.track + 1}/{len(tracks)} {tr.name}" if narrow else f"track {s.track + 1}/{len(tracks)} {tr.name}"
            if s.key is not None:
                k = tr.keys[s.key]
                text += f" · key {s.key + 1}/{len(tr.keys)}" + ("" if narrow else f" t={k.t:.3f} v={k.v:g} {k.ease}")
                if len(s.keys) > 1:
                    text += f" ({len(s.keys)} selected)"
            parts.append(text)
        if s.mark_in is not None or s.mark_out is not None:
            a = "…" if s.mark_in is None else f"{s.mark_in:.3f}"
            b = "…" if s.mark_out is None else f"{s.mark_out:.3f}"
            parts.append(f"span {a}–{b}")
        if s.warnings:
            n = len(s.warnings)
            parts.append(f"⚠ {n} warning{'s' * (n != 1)} (w)")
        if s.busy:
            parts.append(s.busy)
        if not narrow:
            parts.append(self._device())
        elif self.size.width < 70:
            parts.insert(1, "? help")
        text = " │ ".join(parts)
        if text != self._text:
            # One line of a fixed size: a repaint, never a new layout (this runs with
            # every move of the playhead).
            self._text = text
            self.update(text, layout=False)
