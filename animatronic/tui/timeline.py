"""The timeline: ruler, audio strip, one row per track, playhead — one Line-API widget.

Only the visible time span is drawn. Each track row (and the ruler and audio strip) is
rendered once into :class:`Strip` objects and cached under everything that can change its
look (the track object — edits replace it —, scroll position, zoom, width, selection);
moving the playhead reuses the cached strips and only restyles one cell per line.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from rich.segment import Segment
from rich.style import Style
from textual import events
from textual.geometry import Region, Size
from textual.message import Message
from textual.scroll_view import ScrollView
from textual.strip import Strip

from animatronic.render import track_values
from animatronic.show.model import Track
from animatronic.tui.draw import KeyCurve, braille_rows, dot_lines, format_time, grid_envelope, key_envelope, ruler_text
from animatronic.tui.edits import ShowEditor, display_range
from animatronic.tui.waveform import Envelope

__all__ = ["Timeline", "MouthBand"]

GUTTER = 20
ROW_H = 3
AUDIO_H = 2

_PALETTE = ["#5fd7ff", "#87ff87", "#ffd75f", "#ff87d7", "#d7afff", "#ffaf5f", "#5fffd7", "#afd7ff"]
_BG = "#1c1c1c"
_BG_SEL = "#2e3440"
_BG_GUTTER = "#121212"
_S_GUTTER = Style(color="#bcbcbc", bgcolor=_BG_GUTTER)
_S_GUTTER_SEL = Style(color="#ffffff", bgcolor="#005f87", bold=True)
_S_DIM = Style(color="#6c6c6c", bgcolor=_BG_GUTTER)
_S_RULER = Style(color="#a8a8a8", bgcolor="#262626")
_S_MARKED = Style(color="#ffffff", bgcolor="#3a3a6a")
_S_WAVE = Style(color="#87afaf", bgcolor="#101820")
_S_PLAYHEAD = Style(bgcolor="#d70000", color="#ffffff")
_S_PLAYHEAD_RULER = Style(color="#ff5f5f", bgcolor="#262626", bold=True)
_S_KEY_SEL = Style(color="#000000", bgcolor="#ffff00", bold=True)


@dataclass
class MouthBand:
    """Mouth classes along the audio, drawn as a thin coloured band.

    ``codes[i]`` is the class from ``t[i]`` (s) on; ``names`` and ``colors`` are per code.
    """

    t: np.ndarray
    codes: np.ndarray
    names: Sequence[str]
    colors: Sequence[str]


class Timeline(ScrollView, can_focus=True, inherit_bindings=False):
    """The show's tracks over time.

    Horizontal virtual position ``x`` (cells) is time ``x / cps``; the gutter with the track
    names stays put. The ruler and audio strip stay at the top when the tracks scroll.
    """

    DEFAULT_CSS = """
    Timeline {
        background: #1c1c1c;
        scrollbar-size-horizontal: 1;
        scrollbar-size-vertical: 1;
    }
    """

    # -- messages to the app --------------------------------------------------------------

    class Seek(Message):
        def __init__(self, t: float) -> None:
            super().__init__()
            self.t = t

    class Select(Message):
        def __init__(self, track: int, key: int | None) -> None:
            super().__init__()
            self.track = track
            self.key = key

    class KeyDrag(Message):
        """The user drags key ``key`` of track ``track`` to ``(t, v)``; ``drag`` names the gesture."""

        def __init__(self, track: int, key: int, t: float, v: float, drag: int) -> None:
            super().__init__()
            self.track, self.key, self.t, self.v, self.drag = track, key, t, v, drag

    class DragEnd(Message):
        pass

    def __init__(self, editor: ShowEditor, duration: float, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.editor = editor
        self.duration = max(float(duration), 0.01)
        self.cps = 20.0  # cells per second
        self.playhead = 0.0
        self.track_index = 0
        self.key_index: int | None = None
        self.mark_in: float | None = None
        self.mark_out: float | None = None
        self.solo: set[str] = set()
        self.envelope: Envelope | None = None
        self.audio_note = ""
        self.has_audio = False
        self.mouth: MouthBand | None = None
        #: Generated output per track name: (the Track it was made for, values on the show's grid).
        self.generated: dict[str, tuple[Track, np.ndarray]] = {}
        self.generated_error: dict[str, str] = {}
        self._arrays: dict[int, tuple[Track, tuple[KeyCurve, np.ndarray]]] = {}
        self._rows: dict[int, tuple[tuple, Any]] = {}
        self._full: dict[int, tuple[Track, np.ndarray, np.ndarray]] = {}
        self._fixed: dict[str, tuple[tuple, list[Strip]]] = {}
        self._drag: dict[str, Any] | None = None
        self._drag_serial = 0
        self._scrub = False
        self.paints = 0  # lines painted, for the benchmark
        self._width: int | None = None
        self.on_paint: Callable[[float], None] | None = None

    # -- geometry ---------------------------------------------------------------------------

    @property
    def top(self) -> int:
        """Lines above the tracks: ruler, audio strip, mouth band."""
        return 1 + (AUDIO_H if self.has_audio else 0) + (1 if self.mouth is not None else 0)

    @property
    def view_width(self) -> int:
        """Cells of the time area."""
        width = self._width if self._width is not None else self.scrollable_content_region.width
        return max(width - GUTTER, 1)

    @property
    def x0(self) -> int:
        return int(self.scroll_x)

    def time_at(self, cell: int) -> float:
        """Time of a cell of the time area (0 = first visible)."""
        return (self.x0 + cell) / self.cps

    def cell_of(self, t: float) -> int:
        return int(math.floor(t * self.cps + 1e-9)) - self.x0

    def visible_span(self) -> tuple[float, float]:
        return self.x0 / self.cps, (self.x0 + self.view_width) / self.cps

    def update_size(self) -> None:
        n = len(self.editor.show.tracks)
        self.virtual_size = Size(GUTTER + int(math.ceil(self.duration * self.cps)) + 2, self.top + n * ROW_H)

    def on_mount(self) -> None:
        self.update_size()

    # -- view changes --------------------------------------------------------------------------

    def set_zoom(self, cps: float) -> None:
        """Zoom to ``cps`` cells per second, keeping the playhead where it is on screen."""
        cps = min(max(cps, 0.01), 2000.0)
        col = self.cell_of(self.playhead)
        if not 0 <= col < self.view_width:
            col = self.view_width // 3
        self.cps = cps
        self.update_size()
        self.scroll_to(x=max(self.playhead * cps - col, 0), animate=False, immediate=True)
        self.refresh()

    def fit(self) -> None:
        """Zoom so that the whole show fits the width."""
        self.cps = max(self.view_width / self.duration, 0.01)
        self.update_size()
        self.scroll_to(x=0, animate=False, immediate=True)
        self.refresh()

    def set_playhead(self, t: float, *, follow: bool = True) -> None:
        t = min(max(t, 0.0), self.duration)
        if t == self.playhead:
            return
        old_cell, x_before = self.cell_of(self.playhead), self.scroll_x
        self.playhead = t
        if follow:
            self.follow_playhead()
        if self.scroll_x != x_before:
            self.refresh()
            return
        # Only the ruler and the two playhead columns change: repaint just those.
        h = self.size.height
        regions = [Region(0, 0, self.size.width, 1)]
        for c in {old_cell, self.cell_of(t)}:
            if 0 <= c < self.view_width:
                regions.append(Region(GUTTER + c, 0, 1, h))
        self.refresh(*regions)

    def follow_playhead(self) -> None:
        """Scroll so the playhead is visible (a page at a time, as players do)."""
        c = self.cell_of(self.playhead)
        w = self.view_width
        if c < 0 or c >= w:
            self.scroll_to(x=max(self.playhead * self.cps - w // 10, 0), animate=False, immediate=True)

    def ensure_track_visible(self) -> None:
        y = self.track_index * ROW_H
        h = self.scrollable_content_region.height - self.top
        if y < self.scroll_y:
            self.scroll_to(y=y, animate=False, immediate=True)
        elif y + ROW_H > self.scroll_y + h:
            self.scroll_to(y=y + ROW_H - h, animate=False, immediate=True)

    def invalidate(self) -> None:
        """Forget cached rows (after something not in the cache keys changed)."""
        self._rows.clear()
        self._fixed.clear()
        self.update_size()
        self.refresh()

    # -- data per track -------------------------------------------------------------------------

    def _curve_of(self, tr: Track) -> tuple[KeyCurve, np.ndarray]:
        """The track's keyframe curve and easing codes, prepared once per track object."""
        hit = self._arrays.get(id(tr))
        if hit is not None and hit[0] is tr:
            return hit[1]
        tk, vk, ek = tr.key_arrays()
        arr = (KeyCurve(tk, vk, ek), ek)
        if len(self._arrays) > 4 * len(self.editor.show.tracks) + 16:
            self._arrays.clear()
        self._arrays[id(tr)] = (tr, arr)
        return arr

    def _keys_of(self, tr: Track) -> tuple[np.ndarray, np.ndarray]:
        curve, _ = self._curve_of(tr)
        return curve.t, curve.v

    def _full_values(self, tr: Track, gen: np.ndarray, rate: float) -> np.ndarray:
        """A generated track's output (generator + keys, × gain) on the show's grid, cached."""
        hit = self._full.get(id(tr))
        if hit is not None and hit[0] is tr and hit[1] is gen:
            return hit[2]
        full = track_values(tr, np.arange(len(gen)) / rate, gen)
        if len(self._full) > 2 * len(self.editor.show.tracks) + 8:
            self._full.clear()
        self._full[id(tr)] = (tr, gen, full)
        return full

    def _generated_for(self, tr: Track) -> np.ndarray | None:
        hit = self.generated.get(tr.name)
        return None if hit is None else hit[1]

    def effective_mute(self, tr: Track) -> bool:
        return tr.mute or (bool(self.solo) and tr.name not in self.solo)

    # -- painting ---------------------------------------------------------------------------------

    def render_lines(self, crop: Region) -> list[Strip]:
        # Geometry is asked for by every line; work it out once per paint.
        self._width = self.scrollable_content_region.width
        try:
            return super().render_lines(crop)
        finally:
            self._width = None

    def render_line(self, y: int) -> Strip:
        self.paints += 1
        width = self._width if self._width is not None else self.scrollable_content_region.width
        top = self.top
        if y == 0:
            strip = self._ruler(width)
            if self.on_paint is not None:
                self.on_paint(self.playhead)
            return self._with_playhead(strip, ruler=True)
        if y < top:
            k = y - 1
            if self.has_audio and k < AUDIO_H:
                return self._with_playhead(self._audio(width)[k])
            return self._with_playhead(self._mouth(width))
        line = y - top + int(self.scroll_y)
        ti, li = divmod(line, ROW_H)
        tracks = self.editor.show.tracks
        if ti >= len(tracks):
            return Strip.blank(width, _style(None, _BG))
        return self._with_playhead(self._track_rows(ti, tracks[ti], width)[li])

    def _with_playhead(self, strip: Strip, *, ruler: bool = False) -> Strip:
        c = self.cell_of(self.playhead)
        if not 0 <= c < self.view_width:
            return strip
        x = GUTTER + c
        left, mid, right = strip.divide([x, x + 1, strip.cell_length])[:3]
        if ruler:
            mid = Strip([Segment("▼", _S_PLAYHEAD_RULER)], 1)
        else:
            # On top of the cell's own style (Strip.apply_style would put it underneath,
            # where the row's background hides it).
            mid = Strip([Segment(seg.text, (seg.style or Style()) + _S_PLAYHEAD) for seg in mid], 1)
        return Strip.join([left, mid, right])

    def _ruler(self, width: int) -> Strip:
        w = max(width - GUTTER, 1)
        key = (self.x0, w, self.cps, self.mark_in, self.mark_out, self.duration, round(self.playhead, 3))
        hit = self._fixed.get("ruler")
        if hit is not None and hit[0] == key:
            return hit[1][0]
        text, _ = ruler_text(self.x0, w, self.cps, self.duration)
        segs = [Segment(_fit(f" {format_time(self.playhead, step=0.001, clock=self.duration >= 60)}", GUTTER - 1), _S_GUTTER),
                Segment("│", _S_DIM)]
        a = self.cell_of(self.mark_in) if self.mark_in is not None else None
        b = self.cell_of(self.mark_out) if self.mark_out is not None else None
        if a is not None or b is not None:
            lo = 0 if a is None else min(max(a, 0), w)
            hi = w if b is None else min(max(b + 1, 0), w)
            chars = list(text)
            if a is not None and 0 <= a < w:
                chars[a] = "["
            if b is not None and 0 <= b < w:
                chars[b] = "]"
            text = "".join(chars)
            segs += [Segment(text[:lo], _S_RULER), Segment(text[lo:hi], _S_MARKED), Segment(text[hi:], _S_RULER)]
        else:
            segs.append(Segment(text, _S_RULER))
        strip = Strip(segs).adjust_cell_length(width, _style(None, _BG))
        self._fixed["ruler"] = (key, [strip])
        return strip

    def _audio(self, width: int) -> list[Strip]:
        w = max(width - GUTTER, 1)
        env = self.envelope
        key = (self.x0, w, self.cps, id(env), self.audio_note)
        hit = self._fixed.get("audio")
        if hit is not None and hit[0] == key:
            return hit[1]
        labels = [_fit(" audio", GUTTER - 1), _fit(f" {self.audio_note}", GUTTER - 1)]
        if env is None:
            rows = [" " * w] * AUDIO_H
        else:
            dt = 1.0 / (2 * self.cps)
            lo, hi = env.columns(self.x0 / self.cps, dt, 2 * w)
            rows = braille_rows(lo, hi, -env.peak, env.peak, AUDIO_H)
        strips = [
            Strip([Segment(labels[i], _S_DIM), Segment("│", _S_DIM), Segment(rows[i], _S_WAVE)]).adjust_cell_length(width, _style(None, _BG))
            for i in range(AUDIO_H)
        ]
        self._fixed["audio"] = (key, strips)
        return strips

    def _mouth(self, width: int) -> Strip:
        w = max(width - GUTTER, 1)
        m = self.mouth
        key = (self.x0, w, self.cps, id(m))
        hit = self._fixed.get("mouth")
        if hit is not None and hit[0] == key:
            return hit[1][0]
        segs = [Segment(_fit(" mouth", GUTTER - 1), _S_DIM), Segment("│", _S_DIM)]
        if m is not None and len(m.t):
            centres = (self.x0 + np.arange(w) + 0.5) / self.cps
            idx = np.clip(np.searchsorted(m.t, centres, side="right") - 1, 0, len(m.codes) - 1)
            codes = np.where(centres <= self.duration, m.codes[idx], -1)
            starts = np.flatnonzero(np.concatenate(([True], codes[1:] != codes[:-1])))
            ends = np.concatenate((starts[1:], [w]))
            for s, e in zip(starts, ends):
                c = int(codes[s])
                if c <= 0:  # rest (or past the end): no band
                    segs.append(Segment(" " * (e - s), _style(None, _BG)))
                    continue
                # Each run of a class starts with the class's initial: readable without colour.
                text = (m.names[c][0] + " " * (e - s - 1)) if c < len(m.names) else " " * (e - s)
                segs.append(Segment(text, _style("#000000", m.colors[c % len(m.colors)])))
        strip = Strip(segs).adjust_cell_length(width, _style(None, _BG))
        self._fixed["mouth"] = (key, [strip])
        return strip

    def _track_rows(self, ti: int, tr: Track, width: int) -> list[Strip]:
        w = max(width - GUTTER, 1)
        selected = ti == self.track_index
        gen = self.generated.get(tr.name)
        muted = self.effective_mute(tr)
        key = (self.x0, w, self.cps, selected, self.key_index if selected else None, muted,
               tr.name in self.solo, None if gen is None else id(gen[1]), self.generated_error.get(tr.name), self.duration)
        hit = self._rows.get(ti)
        if hit is not None and hit[0] == key and hit[1][0] is tr:
            return hit[1][1]
        strips = self._paint_track(ti, tr, w, width, selected, muted)
        self._rows[ti] = (key, (tr, strips))  # type: ignore[assignment]
        return strips

    def _paint_track(self, ti: int, tr: Track, w: int, width: int, selected: bool, muted: bool) -> list[Strip]:
        rig = self.editor.rig
        vmin, vmax = display_range(tr, rig)
        edges = (self.x0 + np.arange(2 * w + 1) / 2.0) / self.cps
        curve, _ = self._curve_of(tr)
        tk, vk = curve.t, curve.v
        gen = self._generated_for(tr)
        rate = self.editor.show.rate
        if tr.generator is not None and gen is not None:
            full = self._full_values(tr, gen, rate)
            lo, hi = grid_envelope(0.0, rate, full, edges)
            kv = full[np.clip(np.rint(tk * rate).astype(int), 0, len(full) - 1)] if len(tk) else vk
        elif tr.generator is not None:
            lo = hi = np.full(2 * w, np.nan)
            kv = vk * tr.gain
        else:
            lo, hi = key_envelope(curve, edges, gain=tr.gain)
            kv = vk * tr.gain
        past = edges[1:] > self.duration + 1e-9
        lo, hi = np.where(past, np.nan, lo), np.where(past, np.nan, hi)
        rows = braille_rows(lo, hi, vmin, vmax, ROW_H)

        color = "#6c6c6c" if muted else _PALETTE[ti % len(_PALETTE)]
        bg = _BG_SEL if selected else _BG
        s_curve = _style(color, bg)
        s_key = _style("#ffff00", bg, bold=True) if not muted else _style("#a8a8a8", bg)

        # Keyframe markers, one per cell. When there are more visible keys than half the
        # cells, markers would hide the curve: only the selected key is marked then.
        marks: list[dict[int, Style]] = [{} for _ in range(ROW_H)]
        if len(tk):
            a = int(np.searchsorted(tk, self.x0 / self.cps - 1e-9))
            b = int(np.searchsorted(tk, (self.x0 + w) / self.cps, side="right"))
            if b - a <= w // 2:
                idx = np.arange(a, b)
            else:
                idx = np.array([self.key_index] if selected and self.key_index is not None and a <= self.key_index < b else [], int)
            if len(idx):
                cells = np.floor(tk[idx] * self.cps + 1e-9).astype(int) - self.x0
                lines = dot_lines(kv[idx], vmin, vmax, ROW_H)
                for j, c, ln in zip(idx.tolist(), cells.tolist(), lines.tolist()):
                    if 0 <= c < w and (c not in marks[ln] or (selected and j == self.key_index)):
                        marks[ln][c] = _S_KEY_SEL if selected and j == self.key_index else s_key

        g_style = _S_GUTTER_SEL if selected else _S_GUTTER
        flags = []
        if tr.mute:
            flags.append("M")
        if tr.name in self.solo:
            flags.append("S")
        if tr.generator is not None:
            flags.append(f"gen {tr.generator.kind}")
        flags.append(f"{len(tr.keys)} keys")
        if tr.gain != 1.0:
            flags.append(f"×{tr.gain:g}")
        err = self.generated_error.get(tr.name)
        gutter = [
            ("▶ " if selected else "  ") + tr.name,
            f"  → {tr.target}",
            "  " + (" ".join(flags) if err is None else "⚠ " + err),
        ]
        strips = []
        for li in range(ROW_H):
            segs = [Segment(_fit(gutter[li], GUTTER - 1), g_style if li == 0 else (_S_DIM if not selected else g_style)),
                    Segment("│", _S_DIM)]
            row = rows[li]
            if li == ROW_H - 1 and tr.generator is not None and gen is None:
                msg = _fit("  (generated: " + (err or "computing…") + ")", w)
                row = msg
            pos = 0
            for c in sorted(marks[li]):
                if c > pos:
                    segs.append(Segment(row[pos:c], s_curve))
                segs.append(Segment("◆", marks[li][c]))
                pos = c + 1
            if pos < len(row):
                segs.append(Segment(row[pos:], s_curve))
            strips.append(Strip(segs).adjust_cell_length(width, _style(None, bg)))
        return strips

    # -- mouse ---------------------------------------------------------------------------------------

    def _hit(self, event: events.MouseEvent) -> tuple[str, int | None, int]:
        """What is under the pointer: ("ruler"|"track"|"other", track index, cell)."""
        x, y = event.x, event.y
        cell = x - GUTTER
        if y == 0:
            return "ruler", None, cell
        if y < self.top:
            return "other", None, cell
        ti = (y - self.top + int(self.scroll_y)) // ROW_H
        if 0 <= ti < len(self.editor.show.tracks):
            return "track", ti, cell
        return "other", None, cell

    def _nearest_key(self, ti: int, cell: int) -> int | None:
        tk, _ = self._keys_of(self.editor.show.tracks[ti])
        if not len(tk) or cell < 0:
            return None
        t = self.time_at(cell) + 0.5 / self.cps
        j = int(np.searchsorted(tk, t))
        best = None
        for k in (j - 1, j):
            if 0 <= k < len(tk):
                d = abs(self.cell_of(float(tk[k])) - cell)
                if d <= 1 and (best is None or d < best[0]):
                    best = (d, k)
        return None if best is None else best[1]

    def on_mouse_down(self, event: events.MouseDown) -> None:
        if event.button != 1:
            return
        where, ti, cell = self._hit(event)
        if where == "ruler" and cell >= 0:
            self._scrub = True
            self.capture_mouse()
            self.post_message(self.Seek(self.time_at(cell)))
        elif where == "track" and ti is not None:
            ki = self._nearest_key(ti, cell)
            self.post_message(self.Select(ti, ki))
            if ki is not None:
                k = self.editor.show.tracks[ti].keys[ki]
                vmin, vmax = display_range(self.editor.show.tracks[ti], self.editor.rig)
                self._drag_serial += 1
                self._drag = {"track": ti, "key": ki, "x": event.x, "y": event.y, "t": k.t, "v": k.v,
                              "per_line": (vmax - vmin) * 4 / (4 * ROW_H - 1), "serial": self._drag_serial}
                self.capture_mouse()
            elif cell >= 0:
                self.post_message(self.Seek(self.time_at(cell)))
        event.stop()

    def on_mouse_move(self, event: events.MouseMove) -> None:
        if self._scrub:
            self.post_message(self.Seek(max(self.time_at(event.x - GUTTER), 0.0)))
            event.stop()
            return
        d = self._drag
        if d is None:
            return
        dx, dy = event.x - d["x"], event.y - d["y"]
        if dx == 0 and dy == 0:
            return
        t = d["t"] + dx / self.cps
        v = d["v"] - dy * d["per_line"]
        self.post_message(self.KeyDrag(d["track"], d["key"], t, v, d["serial"]))
        event.stop()

    def on_mouse_up(self, event: events.MouseUp) -> None:
        if self._scrub or self._drag is not None:
            self.release_mouse()
            if self._drag is not None:
                self.post_message(self.DragEnd())
            self._scrub = False
            self._drag = None
            event.stop()


@functools.lru_cache(maxsize=256)
def _style(color: str | None, bgcolor: str, *, bold: bool = False) -> Style:
    # Parsing colours is the slowest part of making a Style: make each one once.
    return Style(color=color, bgcolor=bgcolor, bold=bold or None)


def _fit(text: str, n: int) -> str:
    """Pad or cut ``text`` to exactly ``n`` cells (with an ellipsis when cut)."""
    if len(text) <= n:
        return text.ljust(n)
    return text[: n - 1] + "…"
