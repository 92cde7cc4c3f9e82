"""The editor's modal screens: help, quit guard, recovery, add track, gestures."""

from __future__ import annotations

from collections.abc import Callable, Sequence

from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.content import Content
from textual.screen import ModalScreen
from textual.widgets import Button, DataTable, Input, Label, OptionList, Select, Static
from textual.widgets.button import ButtonVariant
from textual.widgets.option_list import Option

from animatronic.rig import Rig
from animatronic.tui.gestures import Gesture, parts_summary

__all__ = ["HelpScreen", "QuitScreen", "RecoveryScreen", "AddTrackScreen", "GestureScreen", "NameScreen"]

_DIALOG_CSS = """
{name} {{ align: center middle; }}
{name} > Vertical {{
    width: 76; max-width: 95%; height: auto; max-height: 90%;
    padding: 1 2; border: thick $primary; background: $surface;
}}
{name} .title {{ text-style: bold; margin-bottom: 1; }}
{name} Horizontal {{ height: auto; margin-top: 1; }}
{name} Button {{ margin-right: 1; }}
"""


class HelpScreen(ModalScreen[None]):
    """Every key binding, and what the mouse does."""

    DEFAULT_CSS = _DIALOG_CSS.format(name="HelpScreen") + """
    HelpScreen > Vertical { width: 90; }
    HelpScreen DataTable { height: auto; max-height: 40; width: auto; }
    """
    BINDINGS = [Binding("escape,q,question_mark,f1", "dismiss", "Close")]

    def __init__(self, rows: Sequence[tuple[str, str]]) -> None:
        super().__init__()
        self.rows = list(rows)

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Static("Keys of the timeline editor  (escape closes; ctrl+p searches every command)", classes="title")
            table: DataTable[Text] = DataTable(show_cursor=False, zebra_stripes=True)
            table.add_columns("key", "action")
            for k, d in self.rows:
                table.add_row(Text(k), Text(d))  # a key such as [ is not markup
            yield table
            yield Static(
                "Mouse: click the ruler to seek (drag to scrub); click a track to select it; "
                "drag a keyframe ◆ to move it in time and value; the wheel scrolls the tracks.",
                classes="info",
            )

    async def action_dismiss(self, result: None = None) -> None:
        self.dismiss(None)


class _ChoiceScreen(ModalScreen[str]):
    """A question with a few answers, each a button and a key; dismisses with the answer's id."""

    #: ``(keys, id, button label, variant)``; the last one is also the escape answer.
    CHOICES: tuple[tuple[str, str, str, ButtonVariant], ...] = ()

    def __init__(self, title: str, note: str) -> None:
        super().__init__()
        self.title_text, self.note = title, note
        for keys, cid, label, _ in self.CHOICES:
            self._bindings.bind(keys, f"choose({cid!r})", label)

    def compose(self) -> ComposeResult:
        with Vertical():
            # Titles and notes carry file and track names: plain text, never markup.
            yield Static(self.title_text, classes="title", markup=False)
            yield Label(self.note, markup=False)
            with Horizontal():
                for keys, cid, label, variant in self.CHOICES:
                    # The key hint in brackets must not be read as markup ("[r]" is a style).
                    hint = "/".join("esc" if k == "escape" else k for k in keys.split(","))
                    yield Button(Content(f"{label} [{hint}]"), id=cid, variant=variant)

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss(event.button.id or self.CHOICES[-1][1])

    def action_choose(self, what: str) -> None:
        self.dismiss(what)


class QuitScreen(_ChoiceScreen):
    """Unsaved changes: dismisses with ``"save"``, ``"discard"`` or ``"cancel"``."""

    DEFAULT_CSS = _DIALOG_CSS.format(name="QuitScreen")
    CHOICES = (
        ("s", "save", "Save, quit", "primary"),
        ("d", "discard", "Don't save", "error"),
        ("c,escape", "cancel", "Cancel", "default"),
    )

    def __init__(self, name: str) -> None:
        super().__init__(f"{name} has unsaved changes.", "Save them before quitting?")


class RecoveryScreen(_ChoiceScreen):
    """A recovery file was found: dismisses with ``"restore"``, ``"discard"`` or ``"keep"``."""

    DEFAULT_CSS = _DIALOG_CSS.format(name="RecoveryScreen")
    CHOICES = (
        ("r", "restore", "Restore", "primary"),
        ("d", "discard", "Discard", "error"),
        ("k,escape", "keep", "Not now", "default"),
    )

    def __init__(self, show_name: str, when: str, note: str) -> None:
        super().__init__(f"Unsaved edits of {show_name} were recovered (from {when}).", note)


class AddTrackScreen(ModalScreen[tuple[str, str, str] | None]):
    """Name and target of a new track. Dismisses with ``(name, "control"|"string", target)``."""

    DEFAULT_CSS = _DIALOG_CSS.format(name="AddTrackScreen") + """
    AddTrackScreen Input, AddTrackScreen Select { width: 48; }
    """
    BINDINGS = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, rig: Rig, unique: Callable[[str], str]) -> None:
        super().__init__()
        self.rig = rig
        self.unique = unique
        first = next(iter(rig.controls), None)
        self._auto = unique(first if first is not None else f"string {next(iter(rig.strings))}")

    def compose(self) -> ComposeResult:
        # A rig file's names and descriptions are the user's text: Content, not markup.
        opts = [(Content(f"control {c.name} ({c.lo:g}..{c.hi:g}) {c.description}"[:60]), f"control:{c.name}")
                for c in self.rig.controls.values()]
        opts += [(Content(f"string {s.id} (0..{s.travel_mm:g} mm) {s.description}"[:60]), f"string:{s.id}")
                 for s in self.rig.strings.values()]
        with Vertical():
            yield Static("Add a track", classes="title")
            yield Label("drives")
            yield Select(opts, value=opts[0][1], allow_blank=False, id="target")
            yield Label("name")
            yield Input(self._auto, id="name")
            with Horizontal():
                # Content: "[enter]" read as markup is a style, and the hint vanished.
                yield Button(Content("Add [enter]"), id="add", variant="primary")
                yield Button(Content("Cancel [esc]"), id="cancel")

    def on_select_changed(self, event: Select.Changed) -> None:
        # Follow the target with the name until the user types one of their own.
        name = self.query_one("#name", Input)
        if name.value == self._auto:
            kind, _, target = str(event.value).partition(":")
            self._auto = self.unique(target if kind == "control" else f"string {target}")
            name.value = self._auto

    def on_mount(self) -> None:
        self.query_one("#name", Input).focus()

    def _result(self) -> tuple[str, str, str] | None:
        kind, _, target = str(self.query_one("#target", Select).value).partition(":")
        return self.query_one("#name", Input).value.strip(), kind, target

    def on_input_submitted(self, event: Input.Submitted) -> None:
        self.dismiss(self._result())

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss(self._result() if event.button.id == "add" else None)

    def action_cancel(self) -> None:
        self.dismiss(None)


class GestureScreen(ModalScreen[Gesture | None]):
    """Pick a gesture to insert at the playhead."""

    DEFAULT_CSS = _DIALOG_CSS.format(name="GestureScreen") + """
    GestureScreen OptionList { width: 68; height: auto; max-height: 20; }
    """
    BINDINGS = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, gestures: Sequence[Gesture], at: str) -> None:
        super().__init__()
        self.gestures = list(gestures)
        self.at = at

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Static(f"Insert a gesture at {self.at}", classes="title", markup=False)
            opts = [
                Option(Content(f"{g.name:<12} {parts_summary(g):<22} {'' if g.builtin else '(yours) '}{g.description}"[:62]), id=str(i))
                for i, g in enumerate(self.gestures)
            ]
            yield OptionList(*opts, id="gestures")
            yield Static("enter inserts · escape cancels · save your own with G over an i…o span", classes="info")

    def on_option_list_option_selected(self, event: OptionList.OptionSelected) -> None:
        self.dismiss(self.gestures[int(event.option.id or 0)])

    def action_cancel(self) -> None:
        self.dismiss(None)


class NameScreen(ModalScreen[str | None]):
    """Ask for a name (e.g. of a gesture to save)."""

    DEFAULT_CSS = _DIALOG_CSS.format(name="NameScreen") + """
    NameScreen Input { width: 48; }
    """
    BINDINGS = [Binding("escape", "cancel", "Cancel")]

    def __init__(self, title: str, note: str = "", value: str = "") -> None:
        super().__init__()
        self.title_text, self.note, self.value = title, note, value

    def compose(self) -> ComposeResult:
        with Vertical():
            yield Static(self.title_text, classes="title", markup=False)
            if self.note:
                yield Label(self.note, markup=False)
            yield Input(self.value, id="name")

    def on_mount(self) -> None:
        self.query_one("#name", Input).focus()

    def on_input_submitted(self, event: Input.Submitted) -> None:
        self.dismiss(event.value.strip() or None)

    def action_cancel(self) -> None:
        self.dismiss(None)
