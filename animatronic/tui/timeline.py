"""The timeline: ruler, audio strip, one row per track, playhead — one Line-API widget.

The widget owns only its scroll position and its caches; what it shows (selection,
playhead, zoom, marks, solo, the show's version, generated tracks, waveform) is the
screen's :class:`~animatronic.tui.state.EditorState`, which it watches.

Only the visible time span is drawn. Each track row (and the ruler and audio strip) is
rendered once into :class:`Strip` objects and kept in an LRU cache under everything that
can change its look (the track object — edits replace it —, scroll position, zoom, width,
selection); moving the playhead reuses the cached strips and only restyles one cell per
line.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

import numpy as np
from rich.segment import Segment
from rich.style import Style
from textual import events
from textual.cache import LRUCache
from textual.geometry import Region, Size
from textual.message import Message
from textual.scroll_view import ScrollView
from textual.strip import Strip

from animatronic.render import track_values
from animatronic.show.model import Track
from animatronic.tui.draw import KeyCurve, braille_rows, dot_lines, format_time, grid_envelope, key_envelope, ruler_text
from animatronic.tui.edits import ShowEditor, display_range

if TYPE_CHECKING:
    from animatronic.tui.state import EditorState

__all__ = ["Timeline", "MouthBand", "GUTTER", "ROW_H", "AUDIO_H", "MIN_TIME_CELLS"]

_T = TypeVar("_T")
#: A cache entry's key: ``id(track)`` first, then whatever changes its look.
_Key = tuple[Any, ...]

#: Width of the track names' gutter (cells); narrower in a narrow terminal.
GUTTER = 20
GUTTER_NARROW = 12
ROW_H = 3
AUDIO_H = 2
#: The timeline keeps at least this many cells for time (the inspector gives way first).
MIN_TIME_CELLS = 40

_PALETTE = ["#5fd7ff", "#87ff87", "#ffd75f", "#ff87d7", "#d7afff", "#ffaf5f", "#5fffd7", "#afd7ff"]
_BG = "#1c1c1c"
_BG_SEL = "#2e3440"
_BG_SPAN = "#26263e"
_BG_SPAN_SEL = "#363656"
_BG_GUTTER = "#121212"
_S_GUTTER = Style(color="#bcbcbc", bgcolor=_BG_GUTTER)
_S_GUTTER_SEL = Style(color="#ffffff", bgcolor="#005f87", bold=True)
_S_SCALE = Style(color="#87d7ff", bgcolor="#005f87")
_S_DIM = Style(color="#6c6c6c", bgcolor=_BG_GUTTER)
_S_RULER = Style(color="#a8a8a8", bgcolor="#262626")
_S_MARKED = Style(color="#ffffff", bgcolor="#3a3a6a")
_S_WAVE = Style(color="#87afaf", bgcolor="#101820")
_S_PLAYHEAD = Style(bgcolor="#d70000", color="#ffffff")
_S_PLAYHEAD_RULER = Style(color="#ff5f5f", bgcolor="#262626", bold=True)
_S_KEY_SEL = Style(color="#000000", bgcolor="#ffff00", bold=True)
_S_KEY_PICKED = Style(color="#000000", bgcolor="#ffaf00", bold=True)


@dataclass
class MouthBand:
    """Mouth classes along the audio, drawn as a thin coloured band.

    ``codes[i]`` is the class from ``t[i]`` (s) on; ``names`` and ``colors`` are per code.
    ``words`` (start s, text) are written over the band where they fit: the transcript's
    aligned words (voices, issue 10).
    """

    t: np.ndarray
    codes: np.ndarray
    names: Sequence[str]
    colors: Sequence[str]
    words: Sequence[tuple[float, str]] = ()


class Timeline(ScrollView, can_focus=True, inherit_bindings=False):
    """The show's tracks over time.

    Horizontal virtual position ``x`` (cells) is time ``x / cps``; the gutter with the track
    names stays put. The ruler and audio strip stay at the top when the tracks scroll; the
    tracks scroll a whole track at a time.
    """

    DEFAULT_CSS = """
    Timeline {
        background: #1c1c1c;
        scrollbar-size-horizontal: 0;
        scrollbar-size-vertical: 1;
    }
    """

    # -- messages to the screen -------------------------------------------------------------

    class Seek(Message):
        def __init__(self, t: float) -> None:
            super().__init__()
            self.t = t

    class Select(Message):
        """Click on a track (``key``: the keyframe under the pointer); ``extend``: shift-click."""

        def __init__(self, track: int, key: int | None, *, extend: bool = False) -> None:
            super().__init__()
            self.track = track
            self.key = key
            self.extend = extend

    class KeyDrag(Message):
        """The user drags key ``key`` of track ``track`` to ``(t, v)``; ``drag`` names the gesture."""

        def __init__(self, track: int, key: int, t: float, v: float, drag: int) -> None:
            super().__init__()
            self.track, self.key, self.t, self.v, self.drag = track, key, t, v, drag

    class DragEnd(Message):
        pass

    class RangeSelect(Message):
        """Keys of ``track`` between ``t0`` and ``t1`` (a drag over empty track area)."""

        def __init__(self, track: int, t0: float, t1: float) -> None:
            super().__init__()
            self.track, self.t0, self.t1 = track, t0, t1

    def __init__(self, state: EditorState, *, id: str | None = None) -> None:
        super().__init__(id=id)
        self.state = state
        # Per track object (edits replace the tracks they change), as toolong keeps lines.
        self._arrays: LRUCache[_Key, tuple[Track, KeyCurve]] = LRUCache(64)
        self._rows: LRUCache[_Key, tuple[Track, list[Strip]]] = LRUCache(64)
        self._full: LRUCache[_Key, tuple[Track, np.ndarray]] = LRUCache(32)
        self._fixed: dict[str, tuple[_Key, list[Strip]]] = {}
        self._drag: dict[str, Any] | None = None
        self._drag_serial = 0
        self._scrub = False
        self.paints = 0  # lines painted, for the benchmark
        self._width: int | None = None
        self.on_paint: Callable[[float], None] | None = None

    # -- geometry ---------------------------------------------------------------------------

    @property
    def editor(self) -> ShowEditor:
        return self.state.editor

    @property
    def cps(self) -> float:
        return self.state.cps

    @property
    def has_audio(self) -> bool:
        return self.editor.show.audio is not None

    @property
    def top(self) -> int:
        """Lines above the tracks: ruler, audio strip, mouth band."""
        return 1 + (AUDIO_H if self.has_audio else 0) + (1 if self.state.mouth is not None else 0)

    def _content_width(self) -> int:
        return self._width if self._width is not None else self.scrollable_content_region.width

    @property
    def gutter_w(self) -> int:
        return GUTTER if self._content_width() >= 72 else GUTTER_NARROW

    @property
    def view_width(self) -> int:
        """Cells of the time area."""
        return max(self._content_width() - self.gutter_w, 1)

    @property
    def tracks_height(self) -> int:
        """Lines of the track area."""
        return max(self.scrollable_content_region.height - self.top, ROW_H)

    @property
    def x0(self) -> int:
        return int(self.scroll_x)

    def time_at(self, cell: int) -> float:
        """Time of a cell of the time area (0 = first visible)."""
        return (self.x0 + cell) / self.cps

    def cell_of(self, t: float) -> int:
        return int(math.floor(t * self.cps + 1e-9)) - self.x0

    def update_size(self) -> None:
        n = len(self.editor.show.tracks)
        # Room below the last track so that every scroll position shows whole tracks.
        pad = (-(n * ROW_H - self.tracks_height)) % ROW_H if n * ROW_H > self.tracks_height else 0
        w = self.gutter_w + int(math.ceil(self.state.duration * self.cps)) + 2
        self.virtual_size = Size(w, self.top + n * ROW_H + pad)

    def on_mount(self) -> None:
        s = self.state
        self.scroll_sensitivity_y = float(ROW_H)
        self.watch(s, "playhead", self._playhead_moved, init=False)
        self.watch(s, "cps", self._zoomed, init=False)
        for attr in ("track", "key", "keys", "mark_in", "mark_out", "solo", "generated", "envelope", "audio_note"):
            self.watch(s, attr, self._look_changed, init=False)
        self.watch(s, "version", self._show_changed, init=False)
        self.watch(s, "mouth", self._show_changed, init=False)
        self.watch(s, "track", self._track_changed, init=False)
        self.update_size()

    def on_resize(self, event: events.Resize) -> None:
        self.update_size()
        self.state.cps = self.state.cps  # the whole-show zoom depends on the width
        self.ensure_track_visible()
        self.follow_playhead()
        self.refresh()

    def _whole_tracks(self, value: float, current: float) -> float:
        # Whole tracks only: never half a track at the top of the track area. A scroll of
        # less than a track still moves one track, in its direction.
        rows = value / ROW_H
        snapped = (math.ceil(rows - 1e-9) if value > current else math.floor(rows + 1e-9)) * ROW_H
        return snapped if snapped <= self.max_scroll_y else math.floor(self.max_scroll_y / ROW_H) * ROW_H

    def validate_scroll_y(self, value: float) -> float:
        return self._whole_tracks(super().validate_scroll_y(value), self.scroll_y)

    def validate_scroll_target_y(self, value: float) -> float:
        return self._whole_tracks(super().validate_scroll_target_y(value), self.scroll_target_y)

    # -- reacting to the state -----------------------------------------------------------------

    def _look_changed(self) -> None:
        self.refresh()

    def _show_changed(self) -> None:
        self.update_size()
        self.refresh()

    def _track_changed(self) -> None:
        self.ensure_track_visible()

    def _zoomed(self, old: float, new: float) -> None:
        """Keep the playhead where it is on screen."""
        t = self.state.playhead
        col = t * old - self.x0
        if not 0 <= col < self.view_width:
            col = self.view_width / 3
        self.update_size()
        self.scroll_to(x=max(t * new - col, 0), animate=False, immediate=True)
        self.refresh()

    def _playhead_moved(self, old: float, new: float) -> None:
        old_cell, x_before = self.cell_of(old), self.scroll_x
        self.follow_playhead()
        if self.scroll_x != x_before:
            self.refresh()
            return
        # Only the ruler and the two playhead columns change: repaint just those.
        h = self.size.height
        g = self.gutter_w
        regions = [Region(0, 0, self.size.width, 1)]
        for c in {old_cell, self.cell_of(new)}:
            if 0 <= c < self.view_width:
                regions.append(Region(g + c, 0, 1, h))
        self.refresh(*regions)

    def follow_playhead(self) -> None:
        """Scroll so the playhead is visible (a page at a time, as players do)."""
        t = self.state.playhead
        c = self.cell_of(t)
        w = self.view_width
        if c < 0 or c >= w:
            self.scroll_to(x=max(t * self.cps - w // 10, 0), animate=False, immediate=True)

    def ensure_track_visible(self) -> None:
        y = self.state.track * ROW_H
        h = self.tracks_height
        if y < self.scroll_y:
            self.scroll_to(y=y, animate=False, immediate=True)
        elif y + ROW_H > self.scroll_y + h:
            self.scroll_to(y=y + ROW_H - h, animate=False, immediate=True)

    def page_tracks(self) -> int:
        """Tracks in one screenful."""
        return max(self.tracks_height // ROW_H, 1)

    def invalidate(self) -> None:
        """Forget cached rows (after something not in the cache keys changed)."""
        self._rows.clear()
        self._fixed.clear()
        self.update_size()
        self.refresh()

    # -- data per track -------------------------------------------------------------------------

    def _cached(self, cache: LRUCache[_Key, tuple[Track, _T]], key: _Key, tr: Track, make: Callable[[], _T]) -> _T:
        """``make()`` once per key; the key starts with ``id(tr)``, so the entry also holds
        ``tr`` (an id can be reused once a track is gone). ``LRUCache.set`` keeps an entry
        that exists, so a stale one is discarded first."""
        hit = cache.get(key)
        if hit is not None and hit[0] is tr:
            return hit[1]
        value = make()
        cache.grow(4 * len(self.editor.show.tracks) + 16)
        cache.discard(key)
        cache.set(key, (tr, value))
        return value

    def _curve_of(self, tr: Track) -> KeyCurve:
        """The track's keyframe curve, prepared once per track object."""
        return self._cached(self._arrays, (id(tr),), tr, lambda: KeyCurve.of(tr))

    def _full_values(self, tr: Track, gen: np.ndarray, rate: float) -> np.ndarray:
        """A generated track's output (generator + keys, × gain) on the show's grid, cached."""
        return self._cached(self._full, (id(tr), id(gen)), tr, lambda: track_values(tr, np.arange(len(gen)) / rate, gen))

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
        width = self._content_width()
        top = self.top
        if y == 0:
            strip = self._ruler(width)
            if self.on_paint is not None:
                self.on_paint(self.state.playhead)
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
        c = self.cell_of(self.state.playhead)
        if not 0 <= c < self.view_width:
            return strip
        x = self.gutter_w + c
        left, mid, right = strip.divide([x, x + 1, strip.cell_length])[:3]
        if ruler:
            mid = Strip([Segment("▼", _S_PLAYHEAD_RULER)], 1)
        else:
            # On top of the cell's own style (Strip.apply_style would put it underneath,
            # where the row's background hides it).
            mid = Strip([Segment(seg.text, (seg.style or Style()) + _S_PLAYHEAD) for seg in mid], 1)
        return Strip.join([left, mid, right])

    def _span_cells(self, w: int) -> tuple[int, int] | None:
        """The visible cells ``[a, b)`` of the i…o span (an open end reaches the edge)."""
        s = self.state
        if s.mark_in is None and s.mark_out is None:
            return None
        a = 0 if s.mark_in is None else min(max(self.cell_of(s.mark_in), 0), w)
        b = w if s.mark_out is None else min(max(self.cell_of(s.mark_out) + 1, 0), w)
        return (a, b) if b > a else None

    def _ruler(self, width: int) -> Strip:
        g = self.gutter_w
        w = max(width - g, 1)
        s = self.state
        key = (self.x0, w, g, self.cps, s.mark_in, s.mark_out, s.duration, round(s.playhead, 3))
        hit = self._fixed.get("ruler")
        if hit is not None and hit[0] == key:
            return hit[1][0]
        text, _ = ruler_text(self.x0, w, self.cps, s.duration)
        segs = [Segment(_fit(f" {format_time(s.playhead, step=0.001, clock=s.duration >= 60)}", g - 1), _S_GUTTER),
                Segment("│", _S_DIM)]
        span = self._span_cells(w)
        if span is not None:
            lo, hi = span
            chars = list(text)
            a = self.cell_of(s.mark_in) if s.mark_in is not None else None
            b = self.cell_of(s.mark_out) if s.mark_out is not None else None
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
        g = self.gutter_w
        w = max(width - g, 1)
        env = self.state.envelope
        key = (self.x0, w, g, self.cps, id(env), self.state.audio_note)
        hit = self._fixed.get("audio")
        if hit is not None and hit[0] == key:
            return hit[1]
        labels = [_fit(" audio", g - 1), _fit(f" {self.state.audio_note}", g - 1)]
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
        g = self.gutter_w
        w = max(width - g, 1)
        m = self.state.mouth
        key = (self.x0, w, g, self.cps, id(m))
        hit = self._fixed.get("mouth")
        if hit is not None and hit[0] == key:
            return hit[1][0]
        segs = [Segment(_fit(" mouth", g - 1), _S_DIM), Segment("│", _S_DIM)]
        if m is not None and len(m.t):
            centres = (self.x0 + np.arange(w) + 0.5) / self.cps
            idx = np.clip(np.searchsorted(m.t, centres, side="right") - 1, 0, len(m.codes) - 1)
            codes = np.where(centres <= self.state.duration, m.codes[idx], -1)
            starts = np.flatnonzero(np.concatenate(([True], codes[1:] != codes[:-1])))
            ends = np.concatenate((starts[1:], [w]))
            chars = [" "] * w
            for s in starts:  # each run of a class starts with its initial: readable without colour
                c = int(codes[s])
                if 0 < c < len(m.names):
                    chars[s] = m.names[c][0]
            # Aligned words over the band, each up to the cell before the next word.
            cells = [int((t0 * self.cps) - self.x0) for t0, _ in m.words]
            for k, (x, (_, word)) in enumerate(zip(cells, m.words)):
                stop = min(w, cells[k + 1] - 1 if k + 1 < len(cells) else w)
                for j, ch in enumerate(word[: max(stop - x, 0)]):
                    if 0 <= x + j < w:
                        chars[x + j] = ch
            for s, e in zip(starts, ends):
                c = int(codes[s])
                style = _style(None, _BG) if c <= 0 else _style("#000000", m.colors[c % len(m.colors)])  # rest / past the end: no band
                segs.append(Segment("".join(chars[s:e]), style))
        strip = Strip(segs).adjust_cell_length(width, _style(None, _BG))
        self._fixed["mouth"] = (key, [strip])
        return strip

    def _track_rows(self, ti: int, tr: Track, width: int) -> list[Strip]:
        s = self.state
        g = self.gutter_w
        w = max(width - g, 1)
        selected = ti == s.track
        gen = s.generated.get(tr.name)
        muted = s.effective_mute(tr)
        key = (id(tr), ti, self.x0, w, g, self.cps, selected, (s.key, s.keys) if selected else None, muted,
               tr.name in s.solo, None if gen is None else id(gen), s.duration, self._span_cells(w))
        return self._cached(self._rows, key, tr, lambda: self._paint_track(ti, tr, w, width, selected, muted))

    def _paint_track(self, ti: int, tr: Track, w: int, width: int, selected: bool, muted: bool) -> list[Strip]:
        s = self.state
        rig = self.editor.rig
        g = self.gutter_w
        vmin, vmax = display_range(tr, rig)
        edges = (self.x0 + np.arange(2 * w + 1) / 2.0) / self.cps
        curve = self._curve_of(tr)
        tk, vk = curve.t, curve.v
        hit = s.generated.get(tr.name)
        gen = None if hit is None else hit.values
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
        past = edges[1:] > s.duration + 1e-9
        lo, hi = np.where(past, np.nan, lo), np.where(past, np.nan, hi)
        rows = braille_rows(lo, hi, vmin, vmax, ROW_H)

        color = "#6c6c6c" if muted else _PALETTE[ti % len(_PALETTE)]
        bg = _BG_SEL if selected else _BG
        span = self._span_cells(w)
        s_curve = _style(color, bg)
        s_span = _style(color, _BG_SPAN_SEL if selected else _BG_SPAN)
        s_key = _style("#ffff00", bg, bold=True) if not muted else _style("#a8a8a8", bg)
        picked = set(s.keys) if selected else set()

        # Keyframe markers, one per cell. When there are more visible keys than half the
        # cells, markers would hide the curve: only the selected keys are marked then.
        marks: list[dict[int, Style]] = [{} for _ in range(ROW_H)]
        if len(tk):
            a = int(np.searchsorted(tk, self.x0 / self.cps - 1e-9))
            b = int(np.searchsorted(tk, (self.x0 + w) / self.cps, side="right"))
            if b - a <= w // 2:
                idx = np.arange(a, b)
            else:
                shown = picked if s.key is None else picked | {s.key}
                idx = np.array(sorted(i for i in shown if a <= i < b), int) if selected else np.array([], int)
            if len(idx):
                cells = np.floor(tk[idx] * self.cps + 1e-9).astype(int) - self.x0
                lines = dot_lines(kv[idx], vmin, vmax, ROW_H)
                for j, c, ln in zip(idx.tolist(), cells.tolist(), lines.tolist()):
                    if not 0 <= c < w:
                        continue
                    if selected and j == s.key:
                        marks[ln][c] = _S_KEY_SEL
                    elif j in picked:
                        if marks[ln].get(c) is not _S_KEY_SEL:
                            marks[ln][c] = _S_KEY_PICKED
                    elif c not in marks[ln]:
                        marks[ln][c] = s_key

        g_style = _S_GUTTER_SEL if selected else _S_GUTTER
        flags = []
        if tr.mute:
            flags.append("M")
        if tr.name in s.solo:
            flags.append("S")
        if tr.generator is not None:
            flags.append(f"gen {tr.generator.kind}")
        flags.append(f"{len(tr.keys)} keys")
        if tr.gain != 1.0:
            flags.append(f"×{tr.gain:g}")
        err = None if hit is None else hit.error
        gutter = [
            ("▶ " if selected else "  ") + tr.name,
            f"  → {tr.target}",
            "  " + (" ".join(flags) if err is None else "⚠ " + err),
        ]
        # The selected track carries its value scale in the gutter: top, middle, bottom.
        scale = [_num(vmax), _num((vmin + vmax) / 2), _num(vmin)] if selected else None
        strips = []
        for li in range(ROW_H):
            if scale is not None:
                n = min(max(len(x) for x in scale) + 2, g - 5)
                segs = [Segment(_fit(gutter[li], g - 1 - n), g_style), Segment(_fit(scale[li], n - 1, right=True) + " ", _S_SCALE),
                        Segment("┤", _S_SCALE)]
            else:
                segs = [Segment(_fit(gutter[li], g - 1), g_style if li == 0 else _S_DIM), Segment("│", _S_DIM)]
            row = rows[li]
            if li == ROW_H - 1 and tr.generator is not None and gen is None:
                row = _fit("  (generated: " + (err or "computing…") + ")", w)
            segs += _row_segments(row, marks[li], s_curve, s_span, span)
            strips.append(Strip(segs).adjust_cell_length(width, _style(None, bg)))
        return strips

    # -- mouse ---------------------------------------------------------------------------------------

    def _hit(self, event: events.MouseEvent) -> tuple[str, int | None, int]:
        """What is under the pointer: ("ruler"|"track"|"other", track index, cell)."""
        x, y = event.x, event.y
        cell = x - self.gutter_w
        if y == 0:
            return "ruler", None, cell
        if y < self.top:
            return "other", None, cell
        ti = (y - self.top + int(self.scroll_y)) // ROW_H
        if 0 <= ti < len(self.editor.show.tracks):
            return "track", ti, cell
        return "other", None, cell

    def _nearest_key(self, ti: int, cell: int) -> int | None:
        tk = self._curve_of(self.editor.show.tracks[ti]).t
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
            self.post_message(self.Select(ti, ki, extend=event.shift))
            if ki is not None and not event.shift:
                k = self.editor.show.tracks[ti].keys[ki]
                vmin, vmax = display_range(self.editor.show.tracks[ti], self.editor.rig)
                self._drag_serial += 1
                self._drag = {"track": ti, "key": ki, "x": event.x, "y": event.y, "t": k.t, "v": k.v,
                              "per_line": (vmax - vmin) * 4 / (4 * ROW_H - 1), "serial": self._drag_serial}
                self.capture_mouse()
            elif ki is None and cell >= 0:
                self.post_message(self.Seek(self.time_at(cell)))
                self._drag = {"range": ti, "x": event.x, "t": self.time_at(cell)}
                self.capture_mouse()
        event.stop()

    def on_mouse_move(self, event: events.MouseMove) -> None:
        if self._scrub:
            self.post_message(self.Seek(max(self.time_at(event.x - self.gutter_w), 0.0)))
            event.stop()
            return
        d = self._drag
        if d is None or "range" in d:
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
            d = self._drag
            if d is not None and "range" in d:
                if abs(event.x - d["x"]) >= 1:
                    t1 = max(self.time_at(event.x - self.gutter_w), 0.0)
                    self.post_message(self.RangeSelect(d["range"], min(d["t"], t1), max(d["t"], t1) + 1.0 / self.cps))
            elif d is not None:
                self.post_message(self.DragEnd())
            self._scrub = False
            self._drag = None
            event.stop()


def _row_segments(row: str, marks: dict[int, Style], s_curve: Style, s_span: Style, span: tuple[int, int] | None) -> list[Segment]:
    """Segments of one text line of a track: the curve, the keyframe markers, the i…o span shaded."""
    w = len(row)
    cuts = {0, w}
    if span is not None:
        cuts |= {span[0], span[1]}
    for c in marks:
        cuts |= {c, c + 1}
    segs = []
    edges = sorted(x for x in cuts if 0 <= x <= w)
    for a, b in zip(edges[:-1], edges[1:]):
        if a in marks:
            segs.append(Segment("◆", marks[a]))
            continue
        inside = span is not None and span[0] <= a < span[1]
        segs.append(Segment(row[a:b], s_span if inside else s_curve))
    return segs


@functools.lru_cache(maxsize=256)
def _style(color: str | None, bgcolor: str, *, bold: bool = False) -> Style:
    # Parsing colours is the slowest part of making a Style: make each one once.
    return Style(color=color, bgcolor=bgcolor, bold=bold or None)


def _fit(text: str, n: int, *, right: bool = False) -> str:
    """Pad or cut ``text`` to exactly ``n`` cells (with an ellipsis when cut)."""
    if n <= 0:
        return ""
    if len(text) <= n:
        return text.rjust(n) if right else text.ljust(n)
    return text[: n - 1] + "…"


def _num(v: float) -> str:
    """A scale label: ``1``, ``0.5``, ``-1``, ``2.7``."""
    v = round(v, 2) + 0.0
    return f"{v:g}" if abs(v) < 1000 else f"{v:.0f}"
