"""The live warnings: what ``animatronic check`` says about the show as it is now.

The main screen runs :func:`animatronic.pipeline.check_show` (the checker of ``check``) in
a thread a moment after each edit, with the generated tracks it already has; the list
shows every warning, and choosing one (enter or a click) moves the playhead to where it
starts and selects the track it names.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from textual.content import Content
from textual.message import Message
from textual.widgets import OptionList
from textual.widgets.option_list import Option

from animatronic.errors import ShowWarning
from animatronic.show.model import Show

if TYPE_CHECKING:
    from animatronic.tui.state import EditorState

__all__ = ["WarningsList", "warning_tracks", "warning_label"]


def warning_tracks(w: ShowWarning, show: Show) -> list[int]:
    """Indices of the tracks a warning names (its message quotes their names)."""
    return [i for i, tr in enumerate(show.tracks) if repr(tr.name) in w.message]


def warning_label(w: ShowWarning) -> str:
    where = ""
    if w.start is not None:
        where = f"{w.start:.2f} s" if w.end is None or abs(w.end - w.start) < 0.005 else f"{w.start:.2f}–{w.end:.2f} s"
    return f"⚠ {w.kind:<7} {where:<14} {w.message}"


class WarningsList(OptionList):
    """The checker's warnings for the show as it is; :class:`Jump` when one is chosen."""

    DEFAULT_CSS = """
    WarningsList { height: 8; border-top: solid $warning 50%; background: $panel; }
    """

    class Jump(Message):
        def __init__(self, warning: ShowWarning) -> None:
            super().__init__()
            self.warning = warning

    def __init__(self, state: EditorState, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.state = state
        self._shown: Sequence[ShowWarning] | None = None

    def on_mount(self) -> None:
        self.border_title = "warnings (enter jumps; w hides)"
        self.watch(self.state, "warnings", self._update, init=True)

    def _update(self) -> None:
        ws = self.state.warnings
        if self._shown is not None and list(ws) == list(self._shown):
            return
        self._shown = ws
        highlighted = self.highlighted
        self.clear_options()
        if not ws:
            self.add_option(Option("no warnings: the show is as `animatronic check` wants it", disabled=True))
            return
        # Warnings name tracks and files: Content (plain), never markup.
        self.add_options([Option(Content(warning_label(w)), id=str(i)) for i, w in enumerate(ws)])
        # Always one highlighted (the first at first), so enter jumps at once.
        self.highlighted = 0 if highlighted is None else min(highlighted, len(ws) - 1)

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        event.stop()
        if event.option.id is not None and self._shown:
            self.post_message(self.Jump(self._shown[int(event.option.id)]))
