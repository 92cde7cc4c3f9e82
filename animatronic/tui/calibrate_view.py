"""Drawing for the calibrate screen: the position gauge, the steps, the summary dialog.

Plain functions of the calibration state returning rich ``Text``, so they are tested
without a terminal; :class:`SummaryScreen` is the dialog that ends the flow.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

from rich.markup import escape
from rich.text import Text
from textual.app import ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal, Vertical
from textual.screen import ModalScreen
from textual.widgets import Button, DataTable, Static

from animatronic.servo import controltable as ct
from animatronic.servo.monitor import ServoStatus
from animatronic.show.model import Channel

__all__ = ["StringOutcome", "gauge", "load_bar", "steps_text", "SummaryScreen"]

Status = Literal["calibrated", "left", "skipped", "lost"]


@dataclass(frozen=True)
class StringOutcome:
    """How one string ended: calibrated (``channel`` holds the new values), left as it was
    (Esc), skipped (its servo did not answer) or lost (stopped answering on the way)."""

    string: str
    id: int
    status: Status
    note: str
    channel: Channel | None = None

    def line(self) -> str:
        if self.status == "calibrated" and self.channel is not None:
            c = self.channel
            return f"string {self.string}: zero {c.zero:g}, direction {c.direction:+d}, limits {c.min:g}..{c.max:g}"
        what = {"left": "left as it was", "skipped": "skipped", "lost": "left as it was"}[self.status]
        return f"string {self.string}: {what}" + (f" ({self.note})" if self.note else "")


def gauge(width: int, present: int | None, goal: int | None, zero: int | None, max_pull: int | None) -> Text:
    """One line: the positions around the marks, ``│`` taut, ``┃`` max pull, ``○`` goal,
    ``●`` present; the window follows what is marked (±512 ticks around the horn first)."""
    points = [p for p in (present, goal, zero, max_pull) if p is not None]
    if not points:
        return Text("·" * width, style="dim")
    if zero is not None and max_pull is not None:
        span = abs(max_pull - zero)
        lo, hi = min(zero, max_pull) - max(32, span // 4), max(zero, max_pull) + max(32, span // 4)
    else:
        c = points[0]
        lo, hi = c - 512, c + 512
    lo, hi = min(lo, *points), max(hi, *points)
    cells = ["┄"] * width
    styles = ["dim"] * width

    def put(p: int | None, ch: str, style: str) -> None:
        if p is None:
            return
        i = round((p - lo) / max(1, hi - lo) * (width - 1))
        cells[i], styles[i] = ch, style

    put(zero, "│", "bold green")
    put(max_pull, "┃", "bold yellow")
    put(goal, "○", "cyan")
    put(present, "●", "bold cyan")
    out = Text()
    for ch, style in zip(cells, styles):
        out.append(ch, style=style)
    out.append(f"  {lo}..{hi}", style="dim")
    return out


def load_bar(st: ServoStatus, current_limit: int, width: int = 16) -> Text:
    """``load ████░░░░ 38 % (640 mA)`` from Present Current against the current limit."""
    if st.current is None:
        return Text("load ?", style="dim")
    value, unit = ct.current_reading(st.model, st.current)
    if unit == "%":
        frac = abs(value) / 100.0
    else:
        frac = abs(st.current) / max(1, current_limit)
    frac = min(1.0, frac)
    n = round(frac * width)
    style = "bold red" if frac >= 0.9 else "yellow" if frac >= 0.5 else "green"
    out = Text("load ")
    out.append("█" * n, style=style)
    out.append("░" * (width - n), style="dim")
    out.append(f" {frac * 100:3.0f} %")
    if unit == "mA":
        out.append(f" ({abs(value):.0f} mA)", style="dim")
    return out


def steps_text(phase: str, zero: int | None, max_pull: int | None, swept: str | None, channel: Channel, travel_mm: float) -> Text:
    """The four steps, the current one marked ▶ and done ones ✓."""
    tpm = channel.ticks_per_mm_eff()
    done_taut = zero is not None
    done_max = max_pull is not None
    done_sweep = swept is not None
    rows = [
        (done_taut, phase == "taut",
         f"taut at {zero}" if done_taut else "jog (←/→ fine, ↑/↓ coarse, g types a position) until the string is just taut, then t"),
        (done_max, phase == "max",
         _max_text(zero, max_pull, tpm, travel_mm, channel.string) if max_pull is not None and zero is not None
         else "jog on the way that pulls, as far as the figure may go without binding, then m"),
        (done_sweep, phase in ("ready", "sweeping"),
         swept if swept is not None else "s sweeps taut → max → taut: watch the figure move through its whole range"),
        (False, phase == "swept", f"enter keeps these values for string {channel.string}; esc leaves it as it was"),
    ]
    out = Text()
    for n, (done, current, text) in enumerate(rows, start=1):
        mark, style = ("✓", "green") if done else ("▶", "bold") if current else ("·", "dim")
        out.append(f" {n} {mark} ", style=style)
        out.append(text + "\n", style="" if done or current else "dim")
    return out


def _max_text(zero: int, max_pull: int, tpm: float, travel_mm: float, sid: str) -> str:
    ticks = max_pull - zero
    mm = abs(ticks) / tpm
    d = 1 if ticks > 0 else -1
    text = f"max pull at {max_pull}: {ticks:+d} ticks = {mm:.1f} mm, direction {d:+d}"
    if mm + 1e-9 < travel_mm:
        text += f" (the rig's string {sid} travels {travel_mm:g} mm: pulls beyond {mm:.1f} mm will be clamped)"
    return text


class SummaryScreen(ModalScreen[str]):
    """What the flow did per string; dismisses with ``"write"`` or ``"quit"``."""

    DEFAULT_CSS = """
    SummaryScreen { align: center middle; }
    SummaryScreen > Vertical {
        width: 96; max-width: 95%; height: auto; max-height: 90%;
        padding: 1 2; border: thick $primary; background: $surface;
    }
    SummaryScreen .title { text-style: bold; margin-bottom: 1; }
    SummaryScreen DataTable { height: auto; max-height: 16; }
    SummaryScreen Horizontal { height: auto; margin-top: 1; }
    SummaryScreen Button { margin-right: 1; }
    """
    BINDINGS = [Binding("enter,w", "choose('write')", "Write"), Binding("escape,q", "choose('quit')", "Quit without writing")]

    def __init__(self, show_name: str, outcomes: Sequence[StringOutcome], old: dict[str, Channel]) -> None:
        super().__init__()
        self.show_name = show_name
        self.outcomes = list(outcomes)
        self.old = old

    def compose(self) -> ComposeResult:
        n = sum(o.status == "calibrated" for o in self.outcomes)
        with Vertical():
            title = f"Write {n} calibrated string{'s' * (n != 1)} into {self.show_name}?" if n else f"No string was calibrated; {self.show_name} stays as it is."
            yield Static(title, classes="title", markup=False)  # the show's name is not markup
            table: DataTable[Text] = DataTable(show_cursor=False, zebra_stripes=True)
            table.add_columns("string", "servo", "was: zero dir min..max", "now", "")
            for o in self.outcomes:
                c = self.old.get(o.string)
                was = f"{c.zero:g} {c.direction:+d} {c.min:g}..{c.max:g}" if c else ""
                now = f"{o.channel.zero:g} {o.channel.direction:+d} {o.channel.min:g}..{o.channel.max:g}" if o.channel else "unchanged"
                table.add_row(*(Text(c) for c in (o.string, str(o.id), was, now, o.note if o.status != "calibrated" else "calibrated")))
            yield table
            with Horizontal():
                if n:
                    yield Button(escape("Write [enter]"), id="write", variant="primary")
                    yield Button(escape("Quit without writing [esc]"), id="quit", variant="error")
                else:
                    yield Button(escape("Done [enter]"), id="write", variant="primary")

    def on_button_pressed(self, event: Button.Pressed) -> None:
        self.dismiss(event.button.id or "quit")

    def action_choose(self, what: str) -> None:
        self.dismiss(what)
