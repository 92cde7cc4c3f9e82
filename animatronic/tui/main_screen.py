"""The editor's main screen: the layout, its key bindings and their actions.

:class:`MainScreen` is the :class:`~animatronic.tui.state.EditorState` plus what shows
it: the timeline, the inspector, the face preview, the warnings list and the status
line, each of which watches the state. An action only sets state or makes an edit through
:meth:`MainScreen.edit`; what has to follow an edit (redraw, recovery file, regenerating
generated tracks, the live warnings) follows from the :attr:`~EditorState.version`
watcher, not from calls sprinkled through the actions. Work that takes long (waveform,
mouth classes, generators, the checker) runs in thread workers.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np
from textual import on, work
from textual.app import ComposeResult
from textual.binding import Binding
from textual.timer import Timer
from textual.containers import Horizontal, Vertical
from textual.widgets import Footer, Header, Input

from animatronic.errors import ShowWarning, UserError
from animatronic.show.model import Key, Show, Track
from animatronic.tui import audio_link
from animatronic.tui.edits import EditError, copy_keys, display_range, value_range
from animatronic.tui.gestures import CLIPBOARD, Gesture, capture_gesture, load_clipboard, save_clipboard, save_gesture
from animatronic.tui.inspector import Inspector, parse_number, parse_value
from animatronic.tui.screens import AddTrackScreen, GestureScreen, NameScreen
from animatronic.tui.state import EditorState
from animatronic.tui.status import StatusLine
from animatronic.tui.preview import FacePreview
from animatronic.tui.timeline import GUTTER, MIN_TIME_CELLS, Timeline
from animatronic.tui.warnings import WarningsList, warning_tracks

if TYPE_CHECKING:
    from animatronic.render import Frames
    from animatronic.tui.app import EditorApp
    from animatronic.tui.timeline import MouthBand
    from animatronic.tui.waveform import Envelope

__all__ = ["MainScreen", "SIDE_WIDTH"]

#: Width of the inspector column; it gives way (down to 24) before the timeline's minimum.
SIDE_WIDTH = 36
_SIDE_MIN = 24


def _b(keys: str, action: str, desc: str, *, short: str | None = None, key_display: str | None = None) -> Binding:
    """A binding; those with a ``short`` name are shown in the footer, ``desc`` is for help."""
    return Binding(keys, action, short or desc, show=short is not None, key_display=key_display, tooltip=desc)


class MainScreen(EditorState):
    """Timeline, inspector, preview, warnings and status of one show."""

    DEFAULT_CSS = """
    MainScreen #main { height: 1fr; }
    MainScreen #left { width: 1fr; }
    MainScreen Timeline { width: 1fr; height: 1fr; }
    MainScreen #side { width: 36; height: 1fr; }
    MainScreen #side Inspector { width: 1fr; height: 1fr; }
    MainScreen WarningsList { display: none; }
    MainScreen FacePreview { display: none; }
    """

    BINDINGS = [
        _b("space", "play_pause", "Play or pause (with sound)", short="Play"),
        _b("left", "scrub(-1)", "Back one cell"),
        _b("right", "scrub(1)", "Forward one cell"),
        _b("shift+left", "scrub(-10)", "Back ten cells"),
        _b("shift+right", "scrub(10)", "Forward ten cells"),
        _b("home", "jump_start", "Jump to the start"),
        _b("end", "jump_end", "Jump to the end"),
        _b("plus,equals_sign", "zoom(1.5)", "Zoom in"),
        _b("minus", "zoom(0.6667)", "Zoom out (down to the whole show)"),
        _b("f", "zoom_fit", "Zoom to the whole show"),
        _b("up", "track(-1)", "Select the track above"),
        _b("down", "track(1)", "Select the track below"),
        _b("pageup", "page(-1)", "A screenful of tracks up"),
        _b("pagedown", "page(1)", "A screenful of tracks down"),
        _b("comma", "key(-1)", "Previous keyframe (moves the playhead)"),
        _b("full_stop", "key(1)", "Next keyframe (moves the playhead)"),
        _b("left_curly_bracket", "extend(-1)", "Add the previous keyframe to the selection"),
        _b("right_curly_bracket", "extend(1)", "Add the next keyframe to the selection"),
        _b("ctrl+a", "select_all", "Select every keyframe of the track"),
        _b("v", "select_span", "Select the keyframes in the i…o span"),
        _b("k", "add_key", "Add a keyframe at the playhead", short="Key"),
        _b("x,delete", "delete_key", "Delete the selected keyframes", short="Del"),
        _b("ctrl+left,less_than_sign", "move_key(-1)", "Move the selected keyframes earlier (one cell)"),
        _b("ctrl+right,greater_than_sign", "move_key(1)", "Move the selected keyframes later (one cell)"),
        _b("shift+up", "nudge(5)", "Raise the selected keyframes 5 % of the range"),
        _b("shift+down", "nudge(-5)", "Lower the selected keyframes 5 % of the range"),
        _b("ctrl+up,right_square_bracket", "nudge(1)", "Raise the selected keyframes 1 %"),
        _b("ctrl+down,left_square_bracket", "nudge(-1)", "Lower the selected keyframes 1 %"),
        _b("e", "cycle_ease", "Next easing of the selected keyframes"),
        _b("h", "cycle_handles", "Next bezier handle shape of the selected keyframes (anticipate, overshoot, snap…)"),
        _b("ctrl+c", "copy", "Copy the selected keyframes (also to the gesture library's clipboard)"),
        _b("ctrl+x", "cut", "Cut the selected keyframes"),
        _b("ctrl+v", "paste", "Paste keyframes at the playhead on the selected track"),
        _b("m", "mute", "Mute/unmute the track"),
        _b("s", "solo", "Solo the track (not saved)"),
        _b("a", "add_track", "Add a track"),
        _b("X", "remove_track", "Remove the track"),
        _b("g", "insert_gesture", "Insert a gesture at the playhead", short="Gesture"),
        _b("G", "save_gesture", "Save the i…o span as a gesture"),
        _b("i", "mark_in", "Set the in point (span start)"),
        _b("o", "mark_out", "Set the out point (span end)"),
        _b("I", "toggle_inspector", "Show or hide the inspector"),
        _b("p", "toggle_preview", "Show or hide the face preview (the simulated head at the playhead)"),
        _b("w", "toggle_warnings", "Show or hide the warnings list (what check says; enter jumps to one)"),
        _b("enter", "inspect", "Edit the selection in the inspector"),
        _b("escape", "escape", "Back to the timeline; one key selected"),
        _b("ctrl+z", "undo", "Undo (many levels)", short="Undo"),
        _b("ctrl+y,ctrl+shift+z", "redo", "Redo"),
    ]

    def __init__(self, app: EditorApp) -> None:
        super().__init__(app.editor, app.duration, id="main-screen")
        self._app = app
        self.clipboard: tuple[str, list[Key]] | None = None
        self._check_timer: Timer | None = None
        self._edits_made = 0  # edits done through edit() (the inspector re-shows a field after one)

    # -- layout --------------------------------------------------------------------------------

    def compose(self) -> ComposeResult:
        app = self._app
        yield Header(show_clock=False, icon="◆")
        with Horizontal(id="main"):
            with Vertical(id="left"):
                yield Timeline(self, id="timeline")
                yield WarningsList(self, id="warnings")
            with Vertical(id="side"):
                yield FacePreview(self, id="preview")
                yield Inspector(self, id="inspector")
        yield StatusLine(self, playing=lambda: app.transport.playing, device=lambda: app.transport.description, id="status")
        yield Footer()

    @property
    def timeline(self) -> Timeline:
        return self.query_one(Timeline)

    @property
    def inspector(self) -> Inspector:
        return self.query_one(Inspector)

    @property
    def status(self) -> StatusLine:
        return self.query_one(StatusLine)

    def time_cells(self) -> int:
        try:
            return self.timeline.view_width
        except Exception:  # noqa: BLE001 - not mounted yet
            return 100

    def on_mount(self) -> None:
        if self.show.audio is not None:
            self.audio_note = "reading…"
            self._read_waveform()
            if self._app.analyse_audio:
                self._analyse()
        self.timeline.focus()
        self._title()
        self.regenerate_if_needed()
        self.schedule_check(0.0)

    def on_resize(self) -> None:
        self._layout()

    def watch_inspector_shown(self) -> None:
        self._layout()

    def watch_preview_shown(self, shown: bool) -> None:
        self.query_one(FacePreview).display = shown
        self._layout()
        if shown:
            self.query_one(FacePreview).draw()

    def watch_warnings_shown(self, shown: bool) -> None:
        self.query_one(WarningsList).display = shown

    def inspector_visible(self) -> bool:
        if self.inspector_shown is not None:
            return self.inspector_shown
        return self.size.width >= GUTTER + MIN_TIME_CELLS + SIDE_WIDTH

    def _layout(self) -> None:
        """Inspector beside the timeline when there is room for both; never less than
        the timeline's minimum unless asked for. The face preview sits above it."""
        w = self.size.width
        need = GUTTER + MIN_TIME_CELLS
        side = self.query_one("#side")
        self.inspector.display = self.inspector_visible()
        side.display = self.inspector.display or self.preview_shown
        side.styles.width = max(min(SIDE_WIDTH, w - need), _SIDE_MIN)
        footer = self.query_one(Footer)
        footer.compact = w < 100
        footer.display = w >= 70  # below that the status line says "? help"

    def _title(self) -> None:
        app = self._app
        app.title = self.show.title or app.path.stem
        app.sub_title = f"{app.path.name}" + ("  ● modified" if self.editor.dirty else "")

    # -- what follows an edit --------------------------------------------------------------------

    def watch_version(self) -> None:
        self._title()
        self._app.schedule_recovery()
        self.regenerate_if_needed()
        self.schedule_check()

    def edit(self, fn: Callable[..., Any], *args: Any, **kw: Any) -> Any:
        """Run an editor operation; a refused edit becomes a notification (None)."""
        try:
            result = fn(*args, **kw)
        except EditError as exc:
            self.notify(str(exc), severity="warning")
            return None
        except UserError as exc:
            self.notify(str(exc), severity="error")
            return None
        self._edits_made += 1
        self.edited()
        return result

    def schedule_check(self, delay: float = 0.3) -> None:
        """The live warnings: (re)start the checker a moment after the last edit."""
        if self._check_timer is not None:
            self._check_timer.stop()
        self._check_timer = self.set_timer(delay, self._start_check) if delay > 0 else None
        if delay <= 0:
            self._start_check()

    def _start_check(self) -> None:
        self._check_timer = None
        # A snapshot: edits replace track objects, so a shallow copy cannot change under
        # the thread. Generated tracks go in with what the editor has (stale or none yet:
        # the check runs again when they are computed).
        rate = self.show.rate
        n = int(np.floor(self.duration * rate + 1e-9)) + 1
        generated: dict[str, np.ndarray] = {}
        for tr in self.show.tracks:
            if tr.generator is not None:
                v = self.generated_for(tr)
                generated[tr.name] = v if v is not None and len(v) == n else np.zeros(n)
        show = dataclasses.replace(self.show, tracks=list(self.show.tracks))
        solo = self.playback_show() if self.solo else None
        self._check(show, generated, solo)

    @work(thread=True, exclusive=True, group="check")
    def _check(self, show: Show, generated: dict[str, np.ndarray], solo: Show | None) -> None:
        from animatronic.pipeline import check_show, render_show

        try:
            result = check_show(show, self.editor.rig, generated=generated, duration=self.duration, check_hash=False)
            pose = result.frames
            if solo is not None:  # the preview moves as the servos would: with solo
                pose = render_show(solo, self.editor.rig, generated=generated, duration=self.duration, check_hash=False).frames
        except UserError as exc:
            self._app.call_from_thread(self.notify, f"check: {exc}", severity="warning")
            return
        self._app.call_from_thread(self._checked, tuple(result.warnings), pose)

    def _checked(self, warnings: tuple[ShowWarning, ...], pose: Frames) -> None:
        self.warnings = warnings
        self.pose = pose

    # -- workers: waveform, mouth classes, generated tracks ----------------------------------------

    @work(thread=True, exclusive=True, group="waveform")
    def _read_waveform(self) -> None:
        from animatronic.tui.waveform import read_envelope

        path = self.show.audio_path()
        assert path is not None  # read only for a show with audio (on_mount)
        try:
            env = read_envelope(path)
        except UserError as exc:
            self._app.call_from_thread(self._set_waveform, None, "unreadable", str(exc))
            return
        self._app.call_from_thread(self._set_waveform, env, "", None)

    def _set_waveform(self, env: Envelope | None, note: str, error: str | None) -> None:
        self.envelope = env
        self.audio_note = note
        if error:
            self.notify(f"audio: {error}", severity="warning")

    def _progress(self, what: str) -> Callable[[float, float], None]:
        last = [-1]

        def cb(done: float, total: float) -> None:
            pct = int(100 * done / total) if total else 100
            if pct != last[0]:
                last[0] = pct
                self._app.call_from_thread(setattr, self, "busy", f"{what} {pct} %" if pct < 100 else "")

        return cb

    @work(thread=True, group="analysis")
    def _analyse(self) -> None:
        with self._app.analysis_lock:  # one analysis of the audio at a time
            try:
                band = audio_link.mouth_band(self.show, progress=self._progress("analysing audio"))
            except UserError as exc:
                self._app.call_from_thread(self.notify, f"mouth classes: {exc}", severity="warning")
                band = None
            except Exception as exc:  # noqa: BLE001 - the band is an aid; never take the editor down
                self._app.call_from_thread(self.notify, f"mouth classes: {type(exc).__name__}: {exc}", severity="warning")
                band = None
        self._app.call_from_thread(self._set_mouth, band)

    def _set_mouth(self, band: MouthBand | None) -> None:
        self.busy = ""
        self.mouth = band

    def regenerate_if_needed(self) -> None:
        stale = self.stale_generated()
        if stale:
            self._regenerate(stale)

    @work(thread=True, exclusive=True, group="generate")
    def _regenerate(self, tracks: list[Track]) -> None:
        from animatronic.render import frame_times

        t = frame_times(self.duration, self.show.rate)
        sub = dataclasses.replace(self.show, tracks=[dataclasses.replace(tr, mute=False) for tr in tracks])
        try:
            with self._app.analysis_lock:
                values = audio_link.generate(sub, self.editor.rig, t, progress=self._progress("generating"))
            error = None
        except UserError as exc:
            values, error = {}, exc.message
        except Exception as exc:  # noqa: BLE001 - a generator bug must not take the editor down
            values, error = {}, f"{type(exc).__name__}: {exc}"
        self._app.call_from_thread(self._set_generated, tracks, values, error)

    def _set_generated(self, tracks: list[Track], values: dict[str, np.ndarray], error: str | None) -> None:
        self.set_generated(tracks, values, error)
        if error:
            self.notify(f"generated tracks: {error}", severity="warning")
        self.regenerate_if_needed()  # parameters may have changed meanwhile
        self.schedule_check()

    # -- the clock -------------------------------------------------------------------------------------

    def seek(self, t: float) -> None:
        t = self.snap(t)
        self._app.transport.seek(t)
        self.playhead = t

    # -- actions: transport and view ---------------------------------------------------------------------

    def action_play_pause(self) -> None:
        self._app.play_pause()

    def action_scrub(self, cells: int) -> None:
        self.seek(self.playhead + cells / self.cps)

    def action_jump_start(self) -> None:
        self.seek(0.0)

    def action_jump_end(self) -> None:
        self.seek(self.duration)

    def action_zoom(self, factor: float) -> None:
        self.cps = self.cps * factor

    def action_zoom_fit(self) -> None:
        self.cps = self.fit_cps()
        self.timeline.scroll_to(x=0, animate=False, immediate=True)

    def action_track(self, step: int) -> None:
        if self.show.tracks:
            self.track = self.track + step

    def action_page(self, step: int) -> None:
        self.action_track(step * self.timeline.page_tracks())

    def _key_times(self) -> np.ndarray | None:
        tr = self.selected_track
        if tr is None:
            return None
        if not tr.keys:
            self.notify(f"track {tr.name!r} has no keyframes", severity="information")
            return None
        return np.array([k.t for k in tr.keys])

    def _step_key(self, step: int) -> int | None:
        times = self._key_times()
        if times is None:
            return None
        if self.key is not None and abs(times[self.key] - self.playhead) < 1e-9:
            ki = self.key + step
        elif step > 0:
            ki = int(np.searchsorted(times, self.playhead + 1e-9, side="left"))
        else:
            ki = int(np.searchsorted(times, self.playhead - 1e-9, side="left")) - 1
        ki = min(max(ki, 0), len(times) - 1)
        self.seek(float(times[ki]))
        return ki

    def action_key(self, step: int) -> None:
        ki = self._step_key(step)
        if ki is not None:
            self.select(key=ki)

    def action_extend(self, step: int) -> None:
        before = self.selection()
        ki = self._step_key(step)
        if ki is not None:
            self.select(key=ki, keys=(*before, ki))

    def action_select_all(self) -> None:
        tr = self.selected_track
        if tr is not None and tr.keys:
            cur = self.key if self.key is not None else 0
            self.select(key=cur, keys=tuple(range(len(tr.keys))))

    def action_select_span(self) -> None:
        tr = self.selected_track
        if self.mark_in is None or self.mark_out is None or tr is None:
            self.notify("mark a span first: i at its start, o at its end", severity="warning")
            return
        self.select_range(self.track, self.mark_in, self.mark_out)

    def select_range(self, track: int, t0: float, t1: float) -> None:
        tr = self.show.tracks[track]
        idx = tuple(i for i, k in enumerate(tr.keys) if t0 - 1e-9 <= k.t <= t1 + 1e-9)
        self.track = track
        if not idx:
            self.select(key=None)
            self.notify(f"no keyframes between {t0:.3f} and {t1:.3f} s on {tr.name!r}", severity="information")
            return
        self.select(key=idx[0], keys=idx)

    def action_mark_in(self) -> None:
        self.mark_in = None if self.mark_in == self.playhead else self.playhead

    def action_mark_out(self) -> None:
        self.mark_out = None if self.mark_out == self.playhead else self.playhead

    def action_toggle_inspector(self) -> None:
        self.inspector_shown = not self.inspector.display

    def action_toggle_preview(self) -> None:
        self.preview_shown = not self.preview_shown

    def action_toggle_warnings(self) -> None:
        self.warnings_shown = not self.warnings_shown
        if self.warnings_shown:
            self.query_one(WarningsList).focus()
        else:
            self.timeline.focus()

    def action_inspect(self) -> None:
        if not self.inspector.display:
            self.inspector_shown = True
        target = "#key-v" if self.key is not None else "#track-gain"
        self.inspector.query_one(target, Input).focus()

    def action_escape(self) -> None:
        if self.timeline.has_focus and len(self.keys) > 1:
            self.select(key=self.key)
        self.timeline.focus()

    # -- actions: editing -------------------------------------------------------------------------------

    def action_add_key(self) -> None:
        if not self.show.tracks:
            self.notify("no track: add one with a", severity="warning")
            return
        ki = self.edit(self.editor.add_key, self.track, self.playhead)
        if ki is not None:
            self.select(key=ki)

    def action_delete_key(self) -> None:
        sel = self.selection()
        if self.edit(self.editor.delete_keys, self.track, sel) is not None:
            n = len(self.show.tracks[self.track].keys)
            self.select(key=min(sel[0], n - 1) if n else None)

    def action_move_key(self, cells: int) -> None:
        sel = self.selection()
        dt = self.edit(self.editor.shift_keys, self.track, sel, dt=cells * self.cell())
        if dt is not None and self.key is not None:
            self.seek(self.show.tracks[self.track].keys[self.key].t)

    def action_nudge(self, percent: float) -> None:
        tr = self.selected_track
        if tr is None:
            return
        lo, hi = display_range(tr, self.editor.rig)
        self.edit(self.editor.shift_keys, self.track, self.selection(), dv=(hi - lo) * percent / 100.0)

    def action_cycle_ease(self) -> None:
        if self.key is None:
            self.notify("select a keyframe first (, or .)", severity="warning")
            return
        ease = self.edit(self.editor.cycle_ease_keys, self.track, self.selection(), self.key)
        if ease:
            self.notify(f"easing: {ease}", timeout=1.5)

    def action_cycle_handles(self) -> None:
        if self.key is None:
            self.notify("select a keyframe first (, or .)", severity="warning")
            return
        done = self.edit(self.editor.cycle_handle_shape, self.track, self.selection(), self.key)
        if done:
            name, h = done
            self.notify(f"handles: {name} ({' '.join(f'{x:g}' for x in h)})", timeout=2)

    def action_copy(self) -> bool:
        tr = self.selected_track
        sel = self.selection()
        if tr is None or not sel:
            self.notify("select keyframes first (, . { } ctrl+a v)", severity="warning")
            return False
        keys = copy_keys(tr, sel)
        self.clipboard = (tr.target, keys)
        try:
            save_clipboard(tr.target, keys, self._app.gesture_folder)
            where = " (and to the gesture library: other shows can paste them)"
        except UserError as exc:
            where = f" (not in the gesture library: {exc})"
        self.notify(f"copied {len(keys)} key{'s' * (len(keys) != 1)} from {tr.name!r}{where}", timeout=2.5)
        return True

    def action_cut(self) -> None:
        if self.action_copy():
            self.action_delete_key()

    def action_paste(self) -> None:
        tr = self.selected_track
        if tr is None:
            self.notify("no track: add one with a", severity="warning")
            return
        clip = load_clipboard(self._app.gesture_folder)
        keys = next(iter(clip.parts.values())) if clip is not None and clip.parts else (self.clipboard[1] if self.clipboard else [])
        idx = self.edit(self.editor.paste_keys, self.track, self.playhead, keys)
        if idx:
            self.select(key=idx[0], keys=tuple(idx))

    def action_mute(self) -> None:
        self.edit(self.editor.toggle_mute, self.track)

    def action_solo(self) -> None:
        tr = self.selected_track
        if tr is not None:
            self.solo = self.solo ^ {tr.name}

    def action_add_track(self) -> None:
        def done(result: tuple[str, str, str] | None) -> None:
            if result is None:
                return
            name, kind, target = result
            kw = {"control": target} if kind == "control" else {"string": target}
            ti = self.track + 1 if self.show.tracks else 0
            idx = self.edit(self.editor.add_track, name, index=ti, **kw)
            if idx is not None:
                self.select(track=idx)

        self.app.push_screen(AddTrackScreen(self.editor.rig, self.editor.unique_name), done)

    def action_remove_track(self) -> None:
        tr = self.edit(self.editor.remove_track, self.track)
        if tr is not None:
            self.select(key=None)
            self.notify(f"removed track {tr.name!r} (ctrl+z brings it back)")

    def action_insert_gesture(self) -> None:
        gestures = self._app.gestures
        if not gestures:
            self.notify(f"no gestures for rig {self.editor.rig.name!r}", severity="warning")
            return
        self.app.push_screen(GestureScreen(gestures, f"{self.playhead:.3f} s"), self.insert_gesture)

    def action_insert_named_gesture(self, name: str) -> None:
        g = next((g for g in self._app.gestures if g.name == name), None)
        if g is None:
            self.notify(f"no gesture named {name!r}", severity="warning")
            return
        self.insert_gesture(g)

    def insert_gesture(self, g: Gesture | None) -> None:
        if g is None:
            return
        touched = self.edit(self.editor.insert_gesture, g, self.playhead, prefer=self.track)
        if touched:
            self.select(track=touched[0])
            names = ", ".join(repr(self.show.tracks[i].name) for i in touched)
            self.notify(f"gesture {g.name!r} on {names} (ctrl+z undoes)")

    def action_save_gesture(self) -> None:
        if self.mark_in is None or self.mark_out is None or self.mark_out <= self.mark_in:
            self.notify("mark a span first: i at its start, o at its end", severity="warning")
            return
        a, b = self.mark_in, self.mark_out

        def done(name: str | None) -> None:
            if not name:
                return
            if name.strip().lower() == CLIPBOARD:
                self.notify(f"{CLIPBOARD!r} is the copy/paste clipboard: choose another name", severity="warning")
                return
            try:
                g = capture_gesture(self.show, self.editor.rig, a, b, name)
                path = save_gesture(g, self._app.gesture_folder)
            except UserError as exc:
                self.notify(str(exc), severity="error")
                return
            self._app.load_gestures()
            self.notify(f"gesture {name!r} saved to {path} ({', '.join(g.parts)}, {g.duration:.2f} s)")

        self.app.push_screen(NameScreen(f"Save {a:.3f}–{b:.3f} s as a gesture", "name of the gesture:"), done)

    def action_undo(self) -> None:
        label = self.edit(self.editor.undo)
        if label:
            self.notify(f"undone: {label}", timeout=2)

    def action_redo(self) -> None:
        label = self.edit(self.editor.redo)
        if label:
            self.notify(f"redone: {label}", timeout=2)

    # -- messages from the widgets ---------------------------------------------------------------------

    @on(Timeline.Seek)
    def _on_seek(self, msg: Timeline.Seek) -> None:
        self.seek(msg.t)

    @on(Timeline.Select)
    def _on_select(self, msg: Timeline.Select) -> None:
        if msg.extend and msg.track == self.track and msg.key is not None:
            keys = set(self.selection()) ^ {msg.key}  # shift-click toggles a key
            self.select(key=msg.key if msg.key in keys else (max(keys) if keys else None), keys=tuple(keys))
        else:
            self.select(track=msg.track, key=msg.key, keys=self.keys if msg.key in self.keys and msg.track == self.track else None)
        if msg.key is not None:
            self.seek(self.show.tracks[msg.track].keys[msg.key].t)

    @on(WarningsList.Jump)
    def _on_jump(self, msg: WarningsList.Jump) -> None:
        w = msg.warning
        named = warning_tracks(w, self.show)
        if named:
            self.select(track=named[0])
        if w.start is not None:
            self.seek(w.start)
        self.timeline.focus()

    @on(Timeline.RangeSelect)
    def _on_range(self, msg: Timeline.RangeSelect) -> None:
        self.select_range(msg.track, msg.t0, msg.t1)

    @on(Timeline.KeyDrag)
    def _on_drag(self, msg: Timeline.KeyDrag) -> None:
        tr = self.show.tracks[msg.track]
        if len(self.keys) > 1 and msg.key in self.keys and msg.track == self.track:
            k = tr.keys[msg.key]
            self.edit(self.editor.shift_keys, msg.track, self.keys, dt=msg.t - k.t, dv=msg.v - k.v, coalesce=("drag", msg.drag))
            ki = msg.key
        else:
            ki = self.edit(self.editor.move_key, msg.track, msg.key, t=msg.t, v=msg.v, coalesce=("drag", msg.drag))
        if ki is not None:
            self.seek(self.show.tracks[msg.track].keys[ki].t)

    @on(Timeline.DragEnd)
    def _on_drag_end(self) -> None:
        self.editor.end_coalescing()

    @on(Inspector.Changed)
    def _on_inspector(self, msg: Inspector.Changed) -> None:
        ti, ki = self.track, self.key
        ed = self.editor
        made = self._edits_made
        try:
            f, v = msg.field, msg.value
            if f == "track.name":
                self.edit(ed.rename_track, ti, v)
            elif f == "track.gain":
                self.edit(ed.set_gain, ti, parse_number(v, "gain"))
            elif f == "key.t":
                self.edit(ed.move_key, ti, ki, t=parse_number(v, "time"))
            elif f == "key.v":
                val = parse_number(v, "value")
                self.edit(ed.move_key, ti, ki, v=val)
                tr = self.selected_track
                if tr is not None and ki is not None:
                    lo, hi = value_range(tr, ed.rig)
                    if not lo <= val <= hi:
                        self.notify(f"value {val:g} is outside {lo:g}..{hi:g}: clamped", severity="warning")
            elif f == "key.ease":
                self.edit(ed.set_ease_keys, ti, self.selection(), v)
            elif f == "key.h":
                nums = v.replace(",", " ").replace("[", " ").replace("]", " ").split()
                handles = [parse_number(x, "bezier handle") for x in nums]
                if len(handles) != 4:
                    raise ValueError("bezier handles are four numbers: x1 y1 x2 y2 (x within 0..1)")
                self.edit(ed.set_handles, ti, ki, handles)
            elif f.startswith("gen."):
                self.edit(ed.set_generator_param, ti, f[4:], parse_value(v) if v.strip() else None)
            elif f == "gen+":
                name, eq, text = v.partition("=")
                if not eq or not name.strip():
                    raise ValueError("write the new parameter as name = value")
                self.edit(ed.set_generator_param, ti, name.strip(), parse_value(text))
        except ValueError as exc:
            self.notify(str(exc), severity="error")
        if self._edits_made != made:  # done (a refused value stays as typed, to be corrected)
            self.inspector.show_submitted()
