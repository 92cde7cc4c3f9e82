"""``animatronic edit SHOW``: the terminal timeline editor (Textual).

The app wires the pieces together: the show model and its undo history
(:mod:`.edits`), the timeline and inspector widgets, the transport (audio clock), the
waveform and generated tracks (computed in thread workers), the recovery file and the
gesture library. Every key binding is an ``action_*`` method, so the help screen and the
command palette list the same actions as the keys.
"""

from __future__ import annotations

import asyncio
import dataclasses
import functools
import gc
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from textual import on, work
from textual.app import App, ComposeResult
from textual.binding import Binding
from textual.containers import Horizontal
from textual.widgets import Footer, Header, Input, Static

from animatronic.errors import UserError
from animatronic.rig import Rig
from animatronic.show import Show, save_show
from animatronic.tui import audio_link, live
from animatronic.tui.commands import EditorCommands
from animatronic.tui.draw import format_time
from animatronic.tui.edits import EditError, ShowEditor, display_range, value_range
from animatronic.tui.gestures import Gesture, capture_gesture, gesture_library, save_gesture
from animatronic.tui.inspector import Inspector, parse_number, parse_value
from animatronic.tui.recovery import RecoveryKeeper, read_recovery, recovery_files, recovery_problem
from animatronic.tui.screens import AddTrackScreen, GestureScreen, HelpScreen, NameScreen, QuitScreen, RecoveryScreen
from animatronic.tui.timeline import Timeline
from animatronic.tui.transport import ClockTransport, Transport

__all__ = ["EditorApp"]


def _b(keys: str, action: str, desc: str, *, short: str | None = None, key_display: str | None = None) -> Binding:
    """A binding; those with a ``short`` name are shown in the footer, ``desc`` is for help."""
    return Binding(keys, action, short or desc, show=short is not None, key_display=key_display, tooltip=desc)


class EditorApp(App[None]):
    """The timeline editor.

    Parameters
    ----------
    show, rig :
        A loaded show (``show.path`` is where it is saved) and its rig.
    duration : float
        Length of the show (s).
    audio_device : str or None
        Where the sound goes: ``"default"`` (the sound card, else the null device),
        ``"null"`` (silent, real time), a device name, or None for no sound (the system
        clock).
    gesture_folder : Path, optional
        Where user gestures are read and saved (default: :func:`~.gestures.gesture_dir`).
    recovery_delay : float
        Seconds after an edit before the recovery file is written.
    bus : ServoBus, optional
        An opened servo bus (``--port``): playing drives the servos live through
        ``animatronic.playback`` in step with the sound.
    analyse_audio : bool
        Work out the mouth classes under the waveform (needs ``animatronic.audio``).
    """

    TITLE = "animatronic edit"
    COMMANDS = App.COMMANDS | {EditorCommands}
    CSS = """
    #main { height: 1fr; }
    Timeline { width: 1fr; height: 1fr; }
    #status { height: 1; background: $primary-background; color: $text; padding: 0 1; }
    """

    BINDINGS = [
        _b("space", "play_pause", "Play or pause (with sound)", short="Play"),
        _b("left", "scrub(-1)", "Back one cell"),
        _b("right", "scrub(1)", "Forward one cell"),
        _b("shift+left", "scrub(-10)", "Back ten cells"),
        _b("shift+right", "scrub(10)", "Forward ten cells"),
        _b("home", "jump_start", "Jump to the start"),
        _b("end", "jump_end", "Jump to the end"),
        _b("plus,equals_sign", "zoom(1.5)", "Zoom in", short="Zoom", key_display="+/-"),
        _b("minus", "zoom(0.6667)", "Zoom out"),
        _b("f", "zoom_fit", "Zoom to the whole show"),
        _b("up", "track(-1)", "Select the track above"),
        _b("down", "track(1)", "Select the track below"),
        _b("comma", "key(-1)", "Previous keyframe (moves the playhead)"),
        _b("full_stop", "key(1)", "Next keyframe (moves the playhead)"),
        _b("k", "add_key", "Add a keyframe at the playhead", short="Key"),
        _b("x,delete", "delete_key", "Delete the selected keyframe", short="Del"),
        _b("ctrl+left,less_than_sign", "move_key(-1)", "Move the keyframe earlier (one cell)"),
        _b("ctrl+right,greater_than_sign", "move_key(1)", "Move the keyframe later (one cell)"),
        _b("shift+up", "nudge(5)", "Raise the keyframe 5 % of the range"),
        _b("shift+down", "nudge(-5)", "Lower the keyframe 5 % of the range"),
        _b("ctrl+up,right_square_bracket", "nudge(1)", "Raise the keyframe 1 %"),
        _b("ctrl+down,left_square_bracket", "nudge(-1)", "Lower the keyframe 1 %"),
        _b("e", "cycle_ease", "Next easing of the keyframe"),
        _b("m", "mute", "Mute/unmute the track"),
        _b("s", "solo", "Solo the track (not saved)"),
        _b("a", "add_track", "Add a track"),
        _b("X", "remove_track", "Remove the track"),
        _b("g", "insert_gesture", "Insert a gesture at the playhead", short="Gesture"),
        _b("G", "save_gesture", "Save the i…o span as a gesture"),
        _b("i", "mark_in", "Set the in point (span start)"),
        _b("o", "mark_out", "Set the out point (span end)"),
        _b("enter", "inspect", "Edit the selection in the inspector"),
        _b("escape", "focus_timeline", "Back to the timeline"),
        _b("ctrl+z", "undo", "Undo (many levels)", short="Undo"),
        _b("ctrl+y,ctrl+shift+z", "redo", "Redo", short="Redo"),
        _b("ctrl+s", "save", "Save the show (atomic)", short="Save"),
        _b("ctrl+q,q", "quit", "Quit (asks about unsaved changes)", short="Quit"),
        _b("question_mark,f1", "help", "Help: every key", short="Help", key_display="?"),
    ]

    def __init__(
        self,
        show: Show,
        rig: Rig,
        *,
        duration: float,
        audio_device: str | None = "default",
        gesture_folder: Path | None = None,
        recovery_delay: float = 0.5,
        bus: Any = None,
        tick_hz: float = 60.0,
        notes: list[str] | None = None,
        analyse_audio: bool = True,
    ) -> None:
        super().__init__()
        if show.path is None:
            raise ValueError("the editor needs a show loaded from a file")
        self.editor = ShowEditor(show, rig)
        self.duration = duration
        self.audio_device = audio_device
        self.gesture_folder = gesture_folder
        self.recovery_delay = recovery_delay
        self.bus = bus
        self.tick_hz = tick_hz
        self.analyse_audio = analyse_audio
        # Opened before Textual starts drawing: audio back-ends may silence stderr (where
        # Textual writes the screen) for a moment while they probe the devices.
        self.transport, self._transport_note = self._open_transport()
        self.gestures: list[Gesture] = []
        self._analysis_lock = threading.Lock()
        self._busy = ""
        self.recovery: RecoveryKeeper | None = None
        self._recovery_timer: Any = None
        # True while this session's recovery file holds edits restored from an earlier
        # session: it is kept even when the show is back as saved (undo), until a save,
        # a discard or a clean quit.
        self._adopted = False
        self._seen_version = self.editor.version
        self._status_t = -1.0
        self.playhead_updates = 0
        self._notes = list(notes or [])

    # -- layout -----------------------------------------------------------------------------

    @property
    def show(self) -> Show:
        return self.editor.show

    @property
    def path(self) -> Path:
        assert self.show.path is not None
        return self.show.path

    def compose(self) -> ComposeResult:
        yield Header(show_clock=False, icon="◆")
        with Horizontal(id="main"):
            yield Timeline(self.editor, self.duration, id="timeline")
            yield Inspector(self.editor.rig, id="inspector")
        yield Static("", id="status")
        yield Footer()

    # The main screen's widgets, kept so that they are found while a dialog is on top.
    @property
    def timeline(self) -> Timeline:
        return self._widgets[Timeline]  # type: ignore[return-value]

    @property
    def inspector(self) -> Inspector:
        return self._widgets[Inspector]  # type: ignore[return-value]

    def on_mount(self) -> None:
        self._widgets = {Timeline: self.query_one(Timeline), Inspector: self.query_one(Inspector), Static: self.query_one("#status", Static)}
        tl = self.timeline
        tl.has_audio = self.show.audio is not None
        if tl.has_audio:
            tl.audio_note = "reading…"
            self._read_waveform()
            if self.analyse_audio:
                self._analyse()
        tl.update_size()
        tl.focus()
        note = self._transport_note
        for n in ([note] if note else []) + self._notes:
            self.notify(n, severity="warning")
        self._load_gestures()
        # Recovery files left by earlier sessions, listed before this one can write its own.
        self._found_recovery = recovery_files(self.path)
        loop = asyncio.get_running_loop()

        def recovery_error(msg: str) -> None:  # on the keeper's thread; never wait for the UI
            if not loop.is_closed():
                loop.call_soon_threadsafe(functools.partial(self.notify, msg, severity="error"))

        self.recovery = RecoveryKeeper(self.path, on_error=recovery_error)
        self._after_change()
        self._regenerate_if_needed()
        # A long show is ~10^5 keyframe objects that live as long as the editor: moving
        # them out of the garbage collector's generations keeps its passes (which would
        # cost a few ms per repaint) short.
        gc.freeze()
        self.recovery.warm(list(self.show.tracks))
        self.set_interval(1.0 / self.tick_hz, self._tick)
        self.call_after_refresh(self._check_recovery)

    def _open_transport(self) -> tuple[Transport, str | None]:
        """Play through ``animatronic.playback``: the same audio clock and sending thread as
        ``animatronic play``, and live servos with ``--port``."""
        device = self.audio_device
        try:
            tr = live.PlaybackTransport(self.show, self.duration, device=device, bus=self.bus,
                                        frames=self._bus_frames, lead=self.show.bus.lead_ms / 1000.0)
        except (UserError, OSError, RuntimeError) as exc:
            return ClockTransport(self.duration, description="audio unavailable: clock"), f"cannot play the audio: {exc}"
        return tr, "; ".join(tr.warnings) or None

    def playback_show(self) -> Show:
        """The show as it should sound and move now: solo mutes the other tracks."""
        solo = self.timeline.solo
        if not solo:
            return self.show
        tracks = [dataclasses.replace(t, mute=t.mute or t.name not in solo) for t in self.show.tracks]
        return dataclasses.replace(self.show, tracks=tracks)

    def _bus_frames(self) -> Any:
        from animatronic.pipeline import render_show
        from animatronic.playback.player import bus_frames

        show = self.playback_show()
        frames = render_show(show, self.editor.rig).frames
        return bus_frames(show, self.editor.rig, frames, self.bus.units)

    def on_unmount(self) -> None:
        self.transport.close()
        if self.recovery is not None:
            if self._recovery_timer is not None:  # an edit of the last moment: keep it
                self._recovery_timer.stop()
                self._write_recovery()
            self.recovery.close()

    # -- workers: waveform, generated tracks, recovery --------------------------------------------

    @work(thread=True, exclusive=True, group="waveform")
    def _read_waveform(self) -> None:
        from animatronic.tui.waveform import read_envelope

        path = self.show.audio_path()
        try:
            env = read_envelope(path)  # type: ignore[arg-type]
        except UserError as exc:
            self.call_from_thread(self._set_waveform, None, "unreadable", str(exc))
            return
        self.call_from_thread(self._set_waveform, env, "", None)

    def _set_waveform(self, env: Any, note: str, error: str | None) -> None:
        tl = self.timeline
        tl.envelope = env
        tl.audio_note = note
        tl.refresh()
        if error:
            self.notify(error, severity="warning")

    def _progress(self, what: str) -> Callable[[float, float], None]:
        """A progress callback for a worker thread: shows ``what NN %`` in the status."""
        last = [-1]

        def cb(done: float, total: float) -> None:
            pct = int(100 * done / total) if total else 100
            if pct != last[0]:
                last[0] = pct
                self.call_from_thread(self._set_busy, f"{what} {pct} %" if pct < 100 else "")

        return cb

    def _set_busy(self, text: str) -> None:
        self._busy = text
        self._update_status()

    @work(thread=True, group="analysis")
    def _analyse(self) -> None:
        with self._analysis_lock:
            try:
                band = audio_link.mouth_band(self.show, progress=self._progress("analysing audio"))
            except UserError as exc:
                self.call_from_thread(self.notify, f"mouth classes: {exc}", severity="warning")
                band = None
            except Exception as exc:  # noqa: BLE001 - the band is an aid; never take the editor down
                self.call_from_thread(self.notify, f"mouth classes: {type(exc).__name__}: {exc}", severity="warning")
                band = None
        self.call_from_thread(self._set_mouth, band)

    def _set_mouth(self, band: Any) -> None:
        self._busy = ""
        tl = self.timeline
        tl.mouth = band
        tl.invalidate()
        self._update_status()

    def _regenerate_if_needed(self) -> None:
        tl = self.timeline
        stale = []
        for tr in self.show.tracks:
            if tr.generator is None:
                continue
            hit = tl.generated.get(tr.name)
            if hit is None or hit[0].generator != tr.generator:
                if tr.name in tl.generated_error and hit is None and getattr(self, "_gen_failed", {}).get(tr.name) == tr.generator:
                    continue  # already failed with these parameters
                stale.append(tr)
        if stale:
            self._regenerate(stale)

    @work(thread=True, exclusive=True, group="generate")
    def _regenerate(self, tracks: list) -> None:
        from animatronic.render import frame_times

        t = frame_times(self.duration, self.show.rate)
        sub = dataclasses.replace(self.show, tracks=[dataclasses.replace(tr, mute=False) for tr in tracks])
        try:
            with self._analysis_lock:  # one analysis of the audio at a time
                values = audio_link.generate(sub, self.editor.rig, t, progress=self._progress("generating"))
            error = None
        except UserError as exc:
            values, error = {}, exc.message
        except Exception as exc:  # noqa: BLE001 - a generator bug must not take the editor down
            values, error = {}, f"{type(exc).__name__}: {exc}"
        self.call_from_thread(self._set_generated, tracks, values, error)

    def _set_generated(self, tracks: list, values: dict[str, np.ndarray], error: str | None) -> None:
        tl = self.timeline
        failed = getattr(self, "_gen_failed", {})
        self._gen_failed = failed
        for tr in tracks:
            if tr.name in values:
                tl.generated[tr.name] = (tr, np.asarray(values[tr.name], float))
                tl.generated_error.pop(tr.name, None)
                failed.pop(tr.name, None)
            else:
                tl.generated.pop(tr.name, None)
                tl.generated_error[tr.name] = error or "no output"
                failed[tr.name] = tr.generator
        if error:
            self.notify(f"generated tracks: {error}", severity="warning")
        tl.refresh()
        self._update_inspector()
        self._regenerate_if_needed()  # parameters may have changed meanwhile

    def _schedule_recovery(self) -> None:
        if self._recovery_timer is not None:
            self._recovery_timer.stop()
        self._recovery_timer = self.set_timer(self.recovery_delay, self._write_recovery)

    def _write_recovery(self) -> None:
        self._recovery_timer = None
        if self.recovery is None:
            return
        if self.editor.dirty:
            # Edits replace track objects instead of changing them, so a shallow copy is a
            # consistent snapshot that the keeper's thread may serialise while the user
            # goes on editing.
            self.recovery.write(dataclasses.replace(self.show, tracks=list(self.show.tracks)))
        elif not self._adopted:
            self.recovery.drop()  # undone back to the saved show: nothing to recover

    def flush_recovery(self) -> None:
        """Write the recovery file now and wait for it (tests; before risky operations)."""
        if self._recovery_timer is not None:
            self._recovery_timer.stop()
        self._write_recovery()
        if self.recovery is not None:
            self.recovery.flush()

    def _drop_recovery(self) -> None:
        """The edits are saved or thrown away on purpose: this session's file goes."""
        if self._recovery_timer is not None:
            self._recovery_timer.stop()
            self._recovery_timer = None
        self._adopted = False
        if self.recovery is not None:
            self.recovery.drop()

    def _check_recovery(self) -> None:
        """Offer the newest recovery file of an earlier session (then the next, if discarded)."""
        found = self._found_recovery
        while found:
            path = found[0]
            rec = read_recovery(self.path, self.editor.rig, path)
            if rec is None:
                found.pop(0)
                if path.exists():
                    why = recovery_problem(path, self.editor.rig) or "unreadable"
                    self.notify(f"recovery file {path.name} cannot be read ({why}); it is left as it is", severity="warning")
                continue
            if rec.show.tracks == self.show.tracks:  # nothing in it that the show lacks
                found.pop(0)
                assert self.recovery is not None
                self.recovery.discard(path)
                continue
            break
        else:
            return
        note = "The show file was saved again since then." if not rec.same_base else "The show file is as it was when they were made."
        more = len(found) - 1
        if more:
            note += f" ({more} older recovery file{'s' * (more > 1)} after this one.)"

        def done(choice: str | None) -> None:
            assert self.recovery is not None
            found.pop(0)
            if choice == "restore":
                self.editor.replace_tracks(rec.show.tracks, "restore recovered edits")
                self.recovery.adopt(path)
                self._adopted = True
                self._after_change()
                self.notify("recovered edits restored (ctrl+z undoes; ctrl+s saves)")
            elif choice == "discard":
                self.recovery.discard(path)
                self.notify(f"recovery file {path.name} discarded")
                self.call_after_refresh(self._check_recovery)
            else:
                self.notify(f"kept {path.name} for later: the next 'animatronic edit' offers it again", timeout=4)

        self.push_screen(RecoveryScreen(self.path.name, rec.modified.strftime("%Y-%m-%d %H:%M:%S"), note), done)

    def _load_gestures(self) -> None:
        self.gestures, errors = gesture_library(self.editor.rig, self.gesture_folder)
        for e in errors:
            self.notify(f"gesture file skipped: {e}", severity="warning")

    # -- state after any change ------------------------------------------------------------------

    def _after_change(self) -> None:
        ed = self.editor
        tracks = self.show.tracks
        tl = self.timeline
        tl.track_index = min(max(tl.track_index, 0), max(len(tracks) - 1, 0))
        if tl.key_index is not None:
            n = len(tracks[tl.track_index].keys) if tracks else 0
            tl.key_index = min(tl.key_index, n - 1) if n else None
        tl.solo &= {t.name for t in tracks}
        if ed.version != self._seen_version:
            self._seen_version = ed.version
            tl.update_size()
            self._schedule_recovery()
            self._regenerate_if_needed()
        tl.refresh()
        self.title = self.show.title or self.path.stem
        self.sub_title = f"{self.path.name}" + ("  ● modified" if ed.dirty else "")
        self._update_inspector()
        self._update_status()

    def _update_inspector(self) -> None:
        tl = self.timeline
        tracks = self.show.tracks
        tr = tracks[tl.track_index] if tracks else None
        note = ""
        if tr is not None and tr.generator is not None:
            err = tl.generated_error.get(tr.name)
            hit = tl.generated.get(tr.name)
            note = f"⚠ {err}" if err else ("computing…" if hit is None or hit[0].generator != tr.generator else "up to date")
        self.inspector.show_selection(tr, tl.key_index, solo=tr is not None and tr.name in tl.solo, generated_note=note)

    def _update_status(self) -> None:
        tl = self.timeline
        clock = self.duration >= 60
        parts = [f"{'▶' if self.transport.playing else '■'} {format_time(tl.playhead, clock=clock)} / {format_time(self.duration, clock=clock)}",
                 f"zoom {tl.cps:g} cells/s"]
        tracks = self.show.tracks
        if tracks:
            tr = tracks[tl.track_index]
            s = f"track {tl.track_index + 1}/{len(tracks)} {tr.name}"
            if tl.key_index is not None:
                k = tr.keys[tl.key_index]
                s += f" · key {tl.key_index + 1}/{len(tr.keys)} t={k.t:.3f} v={k.v:g} {k.ease}"
            parts.append(s)
        if tl.mark_in is not None or tl.mark_out is not None:
            a = "…" if tl.mark_in is None else f"{tl.mark_in:.3f}"
            b = "…" if tl.mark_out is None else f"{tl.mark_out:.3f}"
            parts.append(f"span {a}–{b}")
        if self._busy:
            parts.append(self._busy)
        parts.append(self.transport.description)
        self._widgets[Static].update(" │ ".join(parts))

    # -- the clock ---------------------------------------------------------------------------------

    def _tick(self) -> None:
        tr = self.transport
        playing = tr.playing
        if not playing and not getattr(self, "_was_playing", False):
            return
        self._was_playing = playing
        pos = tr.position()
        tl = self.timeline
        if pos != tl.playhead:
            tl.set_playhead(pos)
            self.playhead_updates += 1
        # The status line shows milliseconds; ten updates a second are plenty.
        if abs(pos - self._status_t) >= 0.1 or not playing:
            self._status_t = pos
            self._update_status()

    def _seek(self, t: float) -> None:
        t = round(min(max(t, 0.0), self.duration), 3)  # the 1 ms grid keys are saved on
        self.transport.seek(t)
        self.timeline.set_playhead(t)
        self._update_status()

    # -- edits --------------------------------------------------------------------------------------

    def _edit(self, fn: Callable[..., Any], *args: Any, **kw: Any) -> Any:
        """Run an editor operation; a refused edit becomes a notification."""
        try:
            result = fn(*args, **kw)
        except EditError as exc:
            self.notify(str(exc), severity="warning")
            return None
        except UserError as exc:
            self.notify(str(exc), severity="error")
            return None
        self._after_change()
        return result

    def _sel(self) -> tuple[int, int | None]:
        tl = self.timeline
        return tl.track_index, tl.key_index

    def _cell(self) -> float:
        return 1.0 / self.timeline.cps

    # -- actions: transport and view -----------------------------------------------------------------

    def action_play_pause(self) -> None:
        tr = self.transport
        if tr.playing:
            tr.pause()
            self.timeline.set_playhead(tr.position())
        else:
            if abs(tr.position() - self.timeline.playhead) > 1e-6 or self.timeline.playhead >= self.duration:
                tr.seek(0.0 if self.timeline.playhead >= self.duration else self.timeline.playhead)
            tr.play()
            self._was_playing = True
        self._update_status()

    def action_scrub(self, cells: int) -> None:
        self._seek(self.timeline.playhead + cells * self._cell())

    def action_jump_start(self) -> None:
        self._seek(0.0)

    def action_jump_end(self) -> None:
        self._seek(self.duration)

    def action_zoom(self, factor: float) -> None:
        self.timeline.set_zoom(self.timeline.cps * factor)
        self._update_status()

    def action_zoom_fit(self) -> None:
        self.timeline.fit()
        self._update_status()

    def action_track(self, step: int) -> None:
        tl = self.timeline
        n = len(self.show.tracks)
        if not n:
            return
        tl.track_index = min(max(tl.track_index + step, 0), n - 1)
        tl.key_index = None
        tl.ensure_track_visible()
        self._after_change()

    def action_key(self, step: int) -> None:
        tl = self.timeline
        if not self.show.tracks:
            return
        tr = self.show.tracks[tl.track_index]
        if not tr.keys:
            self.notify(f"track {tr.name!r} has no keyframes", severity="information")
            return
        times = np.array([k.t for k in tr.keys])
        if tl.key_index is not None and abs(times[tl.key_index] - tl.playhead) < 1e-9:
            ki = tl.key_index + step
        elif step > 0:
            ki = int(np.searchsorted(times, tl.playhead + 1e-9, side="left"))
        else:
            ki = int(np.searchsorted(times, tl.playhead - 1e-9, side="left")) - 1
        ki = min(max(ki, 0), len(times) - 1)
        tl.key_index = ki
        self._seek(float(times[ki]))
        self._after_change()

    def action_mark_in(self) -> None:
        tl = self.timeline
        tl.mark_in = None if tl.mark_in == tl.playhead else tl.playhead
        tl.refresh()
        self._update_status()

    def action_mark_out(self) -> None:
        tl = self.timeline
        tl.mark_out = None if tl.mark_out == tl.playhead else tl.playhead
        tl.refresh()
        self._update_status()

    def action_inspect(self) -> None:
        tl = self.timeline
        target = "#key-v" if tl.key_index is not None else "#track-gain"
        if self.screen is self.screen_stack[0]:
            self.inspector.query_one(target, Input).focus()

    def action_focus_timeline(self) -> None:
        self.timeline.focus()

    def action_help(self) -> None:
        rows = [(keys, desc) for keys, _, desc in self.action_table()]
        rows.append(("ctrl+p", "Command palette: search every command"))
        self.push_screen(HelpScreen(rows))

    def action_table(self) -> list[tuple[str, str, str]]:
        """``(keys, action, description)`` of every binding, for help and the palette."""
        out = []
        for b in self.BINDINGS:
            assert isinstance(b, Binding)
            keys = " ".join(self.get_key_display(Binding(k.strip(), b.action)) for k in b.key.split(","))
            out.append((keys, b.action, b.tooltip or b.description))
        return out

    # -- actions: editing ------------------------------------------------------------------------------

    def action_add_key(self) -> None:
        ti, _ = self._sel()
        if not self.show.tracks:
            self.notify("no track: add one with a", severity="warning")
            return
        ki = self._edit(self.editor.add_key, ti, self.timeline.playhead)
        if ki is not None:
            self.timeline.key_index = ki
            self._after_change()

    def action_delete_key(self) -> None:
        ti, ki = self._sel()
        if self._edit(self.editor.delete_key, ti, ki) is not None:
            n = len(self.show.tracks[ti].keys)
            self.timeline.key_index = min(ki, n - 1) if ki is not None and n else None
            self._after_change()

    def action_move_key(self, cells: int) -> None:
        ti, ki = self._sel()
        new = self._edit(self.editor.nudge_key, ti, ki, dt=cells * max(self._cell(), 0.001))
        if new is not None:
            self._seek(self.show.tracks[ti].keys[new].t)

    def action_nudge(self, percent: float) -> None:
        ti, ki = self._sel()
        if not self.show.tracks:
            return
        lo, hi = display_range(self.show.tracks[ti], self.editor.rig)
        self._edit(self.editor.nudge_key, ti, ki, dv=(hi - lo) * percent / 100.0)

    def action_cycle_ease(self) -> None:
        ti, ki = self._sel()
        ease = self._edit(self.editor.cycle_ease, ti, ki)
        if ease:
            self.notify(f"easing: {ease}", timeout=1.5)

    def action_mute(self) -> None:
        ti, _ = self._sel()
        self._edit(self.editor.toggle_mute, ti)

    def action_solo(self) -> None:
        tl = self.timeline
        if not self.show.tracks:
            return
        name = self.show.tracks[tl.track_index].name
        tl.solo ^= {name}
        self._after_change()

    def action_add_track(self) -> None:
        def done(result: tuple[str, str, str] | None) -> None:
            if result is None:
                return
            name, kind, target = result
            kw = {"control": target} if kind == "control" else {"string": target}
            ti = self.timeline.track_index + 1 if self.show.tracks else 0
            idx = self._edit(self.editor.add_track, name, index=ti, **kw)
            if idx is not None:
                self.timeline.track_index, self.timeline.key_index = idx, None
                self.timeline.ensure_track_visible()
                self._after_change()

        self.push_screen(AddTrackScreen(self.editor.rig, self.editor.unique_name), done)

    def action_remove_track(self) -> None:
        ti, _ = self._sel()
        tr = self._edit(self.editor.remove_track, ti)
        if tr is not None:
            self.timeline.key_index = None
            self._after_change()
            self.notify(f"removed track {tr.name!r} (ctrl+z brings it back)")

    def action_insert_gesture(self) -> None:
        if not self.gestures:
            self.notify(f"no gestures for rig {self.editor.rig.name!r}", severity="warning")
            return
        self.push_screen(GestureScreen(self.gestures, f"{self.timeline.playhead:.3f} s"), self._insert_gesture)

    def action_insert_named_gesture(self, name: str) -> None:
        g = next((g for g in self.gestures if g.name == name), None)
        if g is None:
            self.notify(f"no gesture named {name!r}", severity="warning")
            return
        self._insert_gesture(g)

    def _insert_gesture(self, g: Gesture | None) -> None:
        if g is None:
            return
        touched = self._edit(self.editor.insert_gesture, g, self.timeline.playhead, prefer=self.timeline.track_index)
        if touched:
            self.timeline.track_index, self.timeline.key_index = touched[0], None
            self.timeline.ensure_track_visible()
            self._after_change()
            names = ", ".join(repr(self.show.tracks[i].name) for i in touched)
            self.notify(f"gesture {g.name!r} on {names} (ctrl+z undoes)")

    def action_save_gesture(self) -> None:
        tl = self.timeline
        if tl.mark_in is None or tl.mark_out is None or tl.mark_out <= tl.mark_in:
            self.notify("mark a span first: i at its start, o at its end", severity="warning")
            return
        a, b = tl.mark_in, tl.mark_out

        def done(name: str | None) -> None:
            if not name:
                return
            try:
                g = capture_gesture(self.show, self.editor.rig, a, b, name)
                path = save_gesture(g, self.gesture_folder)
            except UserError as exc:
                self.notify(str(exc), severity="error")
                return
            self._load_gestures()
            self.notify(f"gesture {name!r} saved to {path} ({', '.join(g.parts)}, {g.duration:.2f} s)")

        self.push_screen(NameScreen(f"Save {a:.3f}–{b:.3f} s as a gesture", "name of the gesture:"), done)

    def action_undo(self) -> None:
        label = self._edit(self.editor.undo)
        if label:
            self.notify(f"undone: {label}", timeout=2)

    def action_redo(self) -> None:
        label = self._edit(self.editor.redo)
        if label:
            self.notify(f"redone: {label}", timeout=2)

    def action_save(self) -> bool:
        try:
            save_show(self.show, self.path)
        except (OSError, ValueError) as exc:
            self.notify(f"not saved: {exc}", severity="error")
            return False
        self.editor.mark_saved()
        self._drop_recovery()
        self._after_change()
        self.notify(f"saved {self.path}", timeout=2)
        return True

    async def action_quit(self) -> None:
        if not self.editor.dirty:
            self._drop_recovery()  # a clean quit (files of other sessions stay)
            self.exit()
            return

        def done(choice: str | None) -> None:
            if choice == "save":
                if self.action_save():
                    self.exit()
            elif choice == "discard":
                self._drop_recovery()
                self.exit()

        self.push_screen(QuitScreen(self.path.name), done)

    # -- messages from the widgets ---------------------------------------------------------------------

    @on(Timeline.Seek)
    def _on_seek(self, msg: Timeline.Seek) -> None:
        self._seek(msg.t)

    @on(Timeline.Select)
    def _on_select(self, msg: Timeline.Select) -> None:
        tl = self.timeline
        tl.track_index, tl.key_index = msg.track, msg.key
        if msg.key is not None:
            self._seek(self.show.tracks[msg.track].keys[msg.key].t)
        self._after_change()

    @on(Timeline.KeyDrag)
    def _on_drag(self, msg: Timeline.KeyDrag) -> None:
        ki = self._edit(self.editor.move_key, msg.track, msg.key, t=msg.t, v=msg.v, coalesce=("drag", msg.drag))
        if ki is not None:
            self.timeline.set_playhead(self.show.tracks[msg.track].keys[ki].t)
            self.transport.seek(self.timeline.playhead)

    @on(Timeline.DragEnd)
    def _on_drag_end(self) -> None:
        self.editor.end_coalescing()

    @on(Inspector.Changed)
    def _on_inspector(self, msg: Inspector.Changed) -> None:
        ti, ki = self._sel()
        ed = self.editor
        try:
            f, v = msg.field, msg.value
            if f == "track.name":
                self._edit(ed.rename_track, ti, v)
            elif f == "track.gain":
                self._edit(ed.set_gain, ti, parse_number(v, "gain"))
            elif f == "key.t":
                self._edit(ed.move_key, ti, ki, t=parse_number(v, "time"))
            elif f == "key.v":
                self._edit(ed.move_key, ti, ki, v=parse_number(v, "value"))
            elif f == "key.ease":
                self._edit(ed.set_ease, ti, ki, v)
            elif f.startswith("gen."):
                self._edit(ed.set_generator_param, ti, f[4:], parse_value(v) if v.strip() else None)
            elif f == "gen+":
                name, eq, text = v.partition("=")
                if not eq or not name.strip():
                    raise ValueError("write the new parameter as name = value")
                self._edit(ed.set_generator_param, ti, name.strip(), parse_value(text))
        except ValueError as exc:
            self.notify(str(exc), severity="error")
            return
        if f in ("key.v",) and self.show.tracks and ki is not None:
            tr = self.show.tracks[ti]
            lo, hi = value_range(tr, ed.rig)
            val = parse_number(msg.value, "value")
            if not lo <= val <= hi:
                self.notify(f"value {val:g} is outside {lo:g}..{hi:g}: clamped", severity="warning")
