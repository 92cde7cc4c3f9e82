"""The inspector: the selected track, keyframe and generator, with fields to edit them.

The inspector only shows and collects text; it posts :class:`Inspector.Changed` and the
app turns that into a show edit (so every change goes through the undo history).
"""

from __future__ import annotations

import json
import math
import tomllib
from typing import TYPE_CHECKING, Any

from textual.app import ComposeResult
from textual.containers import Vertical, VerticalScroll
from textual.message import Message
from textual.widgets import Input, Label, Select, Static

from animatronic.show.model import EASINGS, Track
from animatronic.tui.audio_link import generator_params
from animatronic.tui.edits import value_range

if TYPE_CHECKING:
    from animatronic.tui.state import EditorState

__all__ = ["Inspector", "format_value", "parse_value"]


def format_value(v: Any) -> str:
    """A parameter value as TOML inline text (what the user edits)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list):
        return "[" + ", ".join(format_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {format_value(x)}" for k, x in v.items()) + " }" if v else "{}"
    return str(v)


def parse_value(text: str) -> Any:
    """Parse a TOML inline value; a bare word that is not TOML is taken as a string."""
    text = text.strip()
    if not text:
        raise ValueError("empty value")
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        if all(c.isalnum() or c in "_-." for c in text):
            return text
        raise ValueError(f"not a value: {text!r} (numbers, \"text\", true/false, [arrays], {{tables}})") from None


class Inspector(VerticalScroll):
    """Fields of the selection. Submitting a field (enter) posts :class:`Changed`."""

    DEFAULT_CSS = """
    Inspector {
        width: 36;
        background: $panel;
        padding: 0 1;
        border-left: vkey $primary-background;
    }
    Inspector .section { margin-top: 1; text-style: bold; color: $accent; }
    Inspector Label { color: $text-muted; margin-top: 0; }
    Inspector Input { border: none; height: 1; padding: 0 1; background: $boost; }
    Inspector Input:focus { border: none; background: $primary 40%; }
    Inspector Select { height: 3; }
    Inspector .info { color: $text-muted; }
    """

    class Changed(Message):
        """``field`` is ``track.name``, ``track.gain``, ``key.t``, ``key.v``, ``key.ease``,
        ``key.h`` (bezier handles), ``gen.<param>`` or ``gen+`` (a new ``name = value``)."""

        def __init__(self, field: str, value: str) -> None:
            super().__init__()
            self.field = field
            self.value = value

    def __init__(self, state: EditorState, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.state = state
        self.rig = state.editor.rig
        #: (track name, generator kind, parameter names) of the parameter inputs shown.
        self._gen_sig: tuple[str, str, tuple[str, ...]] | None = None
        self._track: Track | None = None
        self._key: int | None = None
        self._updating = False
        self._scheduled = False
        # The field last submitted, and whether the edit it asked for is made: then it is
        # shown again, focused or not (the value may have been clamped or rounded); other
        # focused fields keep what is being typed.
        self._last_submitted: Input | None = None
        self._submitted: Input | None = None

    def on_mount(self) -> None:
        for attr in ("track", "key", "keys", "version", "generated", "solo"):
            self.watch(self.state, attr, self._state_changed, init=False)
        self._show_state()

    def _state_changed(self) -> None:
        # Several attributes change in one action: show the selection once, after it.
        if not self._scheduled:
            self._scheduled = True
            self.call_later(self._show_state)

    def show_submitted(self) -> None:
        """The edit of the last submitted field is made: show that field as it is now."""
        self._submitted = self._last_submitted
        self._state_changed()

    def _show_state(self) -> None:
        self._scheduled = False
        s = self.state
        tr = s.selected_track
        note = ""
        if tr is not None and tr.generator is not None:
            hit = s.generated.get(tr.name)
            if hit is not None and hit.error:
                note = f"⚠ {hit.error}"
            else:
                note = "computing…" if hit is None or not hit.fresh_for(tr) else "up to date"
        self.show_selection(tr, s.key, solo=tr is not None and tr.name in s.solo, generated_note=note, picked=len(s.keys))
        self._submitted = None

    def compose(self) -> ComposeResult:
        yield Static("Track", classes="section", markup=False, id="track-title")
        yield Static("", classes="info", markup=False, id="track-info")
        yield Label("name")
        yield Input(id="track-name")
        yield Label("gain")
        yield Input(id="track-gain")
        yield Static("Keyframe", classes="section", markup=False, id="key-title")
        yield Static("", classes="info", markup=False, id="key-info")
        yield Label("time (s)")
        yield Input(id="key-t")
        yield Label("value")
        yield Input(id="key-v")
        yield Label("easing to the next key")
        yield Select([(e, e) for e in EASINGS], allow_blank=True, prompt="(no keyframe)", id="key-ease")
        yield Label("bezier handles x1 y1 x2 y2")
        yield Input(placeholder="e.g. 0.42 0 0.58 1", id="key-h")
        yield Static("", classes="section", markup=False, id="gen-title")
        yield Vertical(id="gen-params")

    # -- showing the selection ---------------------------------------------------------------

    def _set(self, wid: str, value: str) -> None:
        w = self.query_one(f"#{wid}", Input)
        if (not w.has_focus or w is self._submitted) and w.value != value:
            w.value = value

    def show_selection(self, track: Track | None, key: int | None, *, solo: bool = False, generated_note: str = "",
                       picked: int = 0) -> None:
        """Show a track (or nothing) and one of its keys (or none); ``picked`` keys are selected."""
        self._track, self._key = track, key
        self._updating = True
        try:
            self._show(track, key, solo, generated_note, picked)
        finally:
            self._updating = False

    def _show(self, tr: Track | None, key: int | None, solo: bool, note: str, picked: int) -> None:
        info = self.query_one("#track-info", Static)
        if tr is None:
            self.query_one("#track-title", Static).update("Track: none")
            info.update("add a track with a")
            for wid in ("track-name", "track-gain", "key-t", "key-v", "key-h"):
                self._set(wid, "")
            self._show_generator(None, note)
            return
        lo, hi = value_range(tr, self.rig)
        what = f"control {tr.control}" if tr.control else f"string {tr.string} (mm)"
        flags = [f for f, on in (("muted", tr.mute), ("solo", solo)) if on]
        self.query_one("#track-title", Static).update(f"Track: {tr.name}")
        info.update(f"drives {what}\nkeys {lo:g}..{hi:g} · {len(tr.keys)} keys" + (f"\n{', '.join(flags)}" if flags else ""))
        self._set("track-name", tr.name)
        self._set("track-gain", f"{tr.gain:g}")
        ease = self.query_one("#key-ease", Select)
        if key is not None and 0 <= key < len(tr.keys):
            k = tr.keys[key]
            self.query_one("#key-title", Static).update(f"Keyframe {key + 1}/{len(tr.keys)}")
            self.query_one("#key-info", Static).update(
                f"{picked} keys selected: time and value keys move them all" if picked > 1 else "")
            self._set("key-t", f"{k.t:.3f}")
            self._set("key-v", f"{k.v:.4f}".rstrip("0").rstrip("."))
            self._set("key-h", "" if k.handles is None else " ".join(f"{h:g}" for h in k.handles))
            # Showing a value is not choosing one: no Changed message (it would arrive
            # later, when the selection may have moved on, and be taken for an edit).
            with ease.prevent(Select.Changed):
                if ease.value != k.ease:
                    ease.value = k.ease
            ease.disabled = False
        else:
            self.query_one("#key-title", Static).update("Keyframe: none")
            self.query_one("#key-info", Static).update("k adds one at the playhead")
            self._set("key-t", "")
            self._set("key-v", "")
            self._set("key-h", "")
            with ease.prevent(Select.Changed):
                ease.clear()
            ease.disabled = True
        self._show_generator(tr, note)

    def _show_generator(self, tr: Track | None, note: str) -> None:
        title = self.query_one("#gen-title", Static)
        box = self.query_one("#gen-params", Vertical)
        g = None if tr is None else tr.generator
        sig = None if tr is None or g is None else (tr.name, g.kind, tuple(g.params))
        if g is None:
            title.update("")
            if self._gen_sig is not None:
                box.remove_children()
            self._gen_sig = None
            return
        title.update(f"Generator: {g.kind}" + (f"\n{note}" if note else ""))
        if sig != self._gen_sig:
            self._gen_sig = sig
            box.remove_children()
            rows = []
            known = generator_params(g.kind)
            # Every parameter of the generator: set ones show their value, the others
            # their default (an empty field means "the default").
            for p in known:
                value = format_value(g.params[p.name]) if p.name in g.params else ""
                field = Input(value, placeholder=f"{format_value(p.default)} (default)", name=p.name, classes="gen")
                field.tooltip = p.help or None
                rows += [Label(p.name, markup=False), field]
            for name, v in g.params.items():
                if name not in {p.name for p in known}:
                    rows += [Label(name, markup=False), Input(format_value(v), name=name, classes="gen")]
            rows += [Label("add a parameter"), Input(placeholder="name = value", name="+", classes="gen")]
            box.mount_all(rows)
        else:
            for w in box.query("Input.gen"):
                assert isinstance(w, Input)
                if w.name != "+" and (not w.has_focus or w is self._submitted):
                    text = format_value(g.params[w.name]) if w.name in g.params else ""
                    if w.value != text:
                        w.value = text

    # -- collecting edits -------------------------------------------------------------------------

    def on_input_submitted(self, event: Input.Submitted) -> None:
        event.stop()
        wid = event.input.id or ""
        if event.input.has_class("gen"):
            field = "gen+" if event.input.name == "+" else f"gen.{event.input.name}"
        else:
            field = wid.replace("-", ".", 1)
        self._last_submitted = event.input
        self.post_message(self.Changed(field, event.value))
        if field == "gen+":
            event.input.value = ""

    def on_select_changed(self, event: Select.Changed) -> None:
        event.stop()
        if self._updating or event.value == Select.NULL:
            return
        tr, key = self._track, self._key
        if tr is not None and key is not None and 0 <= key < len(tr.keys) and tr.keys[key].ease == event.value:
            return
        self.post_message(self.Changed("key.ease", str(event.value)))


def parse_number(text: str, what: str) -> float:
    try:
        v = float(text.strip())
    except ValueError:
        raise ValueError(f"{what}: expected a number, got {text!r}") from None
    if not math.isfinite(v):
        raise ValueError(f"{what}: expected a finite number")
    return v
