"""``animatronic edit SHOW``: the terminal timeline editor (Textual).

The app holds what lasts the whole session — the show and its undo history
(:mod:`.edits`), the transport (audio clock and live servos), the recovery file, the
gesture library — and routes: keys of the main screen go to its actions
(:mod:`.main_screen`), whose state (:mod:`.state`) the widgets watch. The app's own
actions are the session's: save, quit, help. Every key binding is an ``action_*``
method, so the help screen and the command palette list the same actions as the keys.
"""

from __future__ import annotations

import asyncio
import functools
import gc
import os
import threading
from pathlib import Path
from typing import TYPE_CHECKING

from textual.app import App
from textual.binding import Binding
from textual.command import CommandPalette
from textual.driver import Driver
from textual.notifications import SeverityLevel
from textual.timer import Timer

from animatronic.errors import UserError
from animatronic.rig import Rig
from animatronic.show import Show, save_show
from animatronic.tui import live
from animatronic.tui.commands import EditorCommands, EditorPalette
from animatronic.tui.edits import ShowEditor
from animatronic.tui.gestures import Gesture, gesture_library
from animatronic.tui.main_screen import MainScreen
from animatronic.tui.recovery import RecoveryKeeper, read_recovery, recovery_files, recovery_problem
from animatronic.tui.screens import HelpScreen, QuitScreen, RecoveryScreen
from animatronic.tui.terminal import sturdy_driver
from animatronic.tui.timeline import Timeline
from animatronic.tui.transport import ClockTransport, Transport

if TYPE_CHECKING:  # the playback and servo packages are imported when first used
    from animatronic.playback.player import BusFrames
    from animatronic.servo import ServoBus

__all__ = ["EditorApp"]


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
        Where user gestures (and the clipboard) are read and saved (default:
        :func:`~.gestures.gesture_dir`).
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

    BINDINGS = [
        Binding("ctrl+s", "save", "Save", tooltip="Save the show (atomic)"),
        Binding("ctrl+q,q", "quit", "Quit", tooltip="Quit (asks about unsaved changes)"),
        Binding("question_mark,f1", "help", "Help", key_display="?", tooltip="Help: every key"),
    ]

    def get_driver_class(self) -> type[Driver]:
        # Survives the terminal hanging up (animatronic.tui.terminal).
        return sturdy_driver(super().get_driver_class())

    def __init__(
        self,
        show: Show,
        rig: Rig,
        *,
        duration: float,
        audio_device: str | None = "default",
        gesture_folder: Path | None = None,
        recovery_delay: float = 0.5,
        bus: ServoBus | None = None,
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
        #: One analysis of the audio at a time (mouth classes, generators).
        self.analysis_lock = threading.Lock()
        self.recovery: RecoveryKeeper | None = None
        self._recovery_timer: Timer | None = None
        # True while this session's recovery file holds edits restored from an earlier
        # session: it is kept even when the show is back as saved (undo), until a save,
        # a discard or a clean quit.
        self._adopted = False
        self._was_playing = False
        self.playhead_updates = 0
        self._notes = list(notes or [])
        self.state = MainScreen(self)

    def notify(self, message: str, *, title: str = "", severity: SeverityLevel = "information",
               timeout: float | None = None, markup: bool = True) -> None:
        """Show a toast; never as markup: messages carry names from the user's files (a track
        called ``[/]`` raised MarkupError) and error texts."""
        super().notify(message, title=title, severity=severity, timeout=timeout, markup=False)

    def get_default_screen(self) -> MainScreen:
        return self.state

    # -- the session -----------------------------------------------------------------------------

    @property
    def show(self) -> Show:
        return self.editor.show

    @property
    def path(self) -> Path:
        assert self.show.path is not None
        return self.show.path

    @property
    def timeline(self) -> Timeline:
        return self.state.timeline

    def on_mount(self) -> None:
        note = self._transport_note
        for n in ([note] if note else []) + self._notes:
            self.notify(n, severity="warning")
        self.load_gestures()
        # Recovery files left by earlier sessions, listed before this one can write its own.
        self._found_recovery = recovery_files(self.path)
        loop = asyncio.get_running_loop()

        def recovery_error(msg: str) -> None:  # on the keeper's thread; never wait for the UI
            if not loop.is_closed():
                loop.call_soon_threadsafe(functools.partial(self.notify, msg, severity="error"))

        self.recovery = RecoveryKeeper(self.path, on_error=recovery_error)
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
        try:
            tr = live.PlaybackTransport(self.show, self.duration, device=self.audio_device, bus=self.bus,
                                        frames=self._bus_frames, lead=self.show.bus.lead_ms / 1000.0)
        except (UserError, OSError, RuntimeError) as exc:
            return ClockTransport(self.duration, description="audio unavailable: clock"), f"cannot play the audio: {exc}"
        return tr, "; ".join(tr.warnings) or None

    def _bus_frames(self) -> BusFrames:
        from animatronic.pipeline import render_show
        from animatronic.playback.player import bus_frames

        assert self.bus is not None  # the transport asks for frames only to play on a bus
        show = self.state.playback_show()
        frames = render_show(show, self.editor.rig, leads=True).frames
        return bus_frames(show, self.editor.rig, frames, self.bus.units)

    def on_unmount(self) -> None:
        self.transport.close()
        if self.recovery is not None:
            if self._recovery_timer is not None:  # an edit of the last moment: keep it
                self._recovery_timer.stop()
                self._write_recovery()
            self.recovery.close()

    def load_gestures(self) -> None:
        self.gestures, errors = gesture_library(self.editor.rig, self.gesture_folder)
        for e in errors:
            self.notify(f"gesture file skipped: {e}", severity="warning")

    # -- the clock ---------------------------------------------------------------------------------

    def _tick(self) -> None:
        tr = self.transport
        playing = tr.playing
        if not playing and not self._was_playing:
            return
        self._was_playing = playing
        pos = tr.position()
        if pos != self.state.playhead:
            self.state.playhead = pos
            self.playhead_updates += 1
        elif not playing:
            self.state.status.update_status()

    def play_pause(self) -> None:
        tr = self.transport
        s = self.state
        if tr.playing:
            tr.pause()
            s.playhead = tr.position()
        else:
            if abs(tr.position() - s.playhead) > 1e-6 or s.playhead >= self.duration:
                tr.seek(0.0 if s.playhead >= self.duration else s.playhead)
            tr.play()
            self._was_playing = True
        s.status.update_status()

    # -- recovery ---------------------------------------------------------------------------------

    def schedule_recovery(self) -> None:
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
            import dataclasses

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
                if os.path.exists(path):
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
                self.state.edit(self.editor.replace_tracks, rec.show.tracks, "restore recovered edits")
                self.recovery.adopt(path)
                self._adopted = True
                self.notify("recovered edits restored (ctrl+z undoes; ctrl+s saves)")
            elif choice == "discard":
                self.recovery.discard(path)
                self.notify(f"recovery file {path.name} discarded")
                self.call_after_refresh(self._check_recovery)
            else:
                self.notify(f"kept {path.name} for later: the next 'animatronic edit' offers it again", timeout=4)

        self.push_screen(RecoveryScreen(self.path.name, rec.modified.strftime("%Y-%m-%d %H:%M:%S"), note), done)

    # -- the session's actions ------------------------------------------------------------------------

    def action_command_palette(self) -> None:
        """Textual's palette, as :class:`EditorPalette` (closing it mid-search is safe)."""
        if self.use_command_palette and not isinstance(self.screen, CommandPalette):
            self.push_screen(EditorPalette(id="--command-palette"))

    def action_help(self) -> None:
        rows = [(keys, desc) for keys, _, desc in self.action_table()]
        rows.append(("ctrl+p", "Command palette: search every command"))
        self.push_screen(HelpScreen(rows))

    def action_table(self) -> list[tuple[str, str, str]]:
        """``(keys, action, description)`` of every binding (main screen, then the app's),
        for help and the palette."""
        out = []
        for b in [*MainScreen.BINDINGS, *self.BINDINGS]:
            assert isinstance(b, Binding)
            keys = " ".join(self.get_key_display(Binding(k.strip(), b.action)) for k in b.key.split(","))
            out.append((keys, b.action, b.tooltip or b.description))
        return out

    async def run_editor_action(self, action: str) -> None:
        """Run an action by name, whether it is the main screen's or the app's (the palette)."""
        name = action.partition("(")[0]
        target = self.state if hasattr(self.state, f"action_{name}") else self
        await self.run_action(action, target)

    def action_save(self) -> bool:
        try:
            save_show(self.show, self.path)
        except (OSError, ValueError, UserError) as exc:
            self.notify(f"not saved: {exc}", severity="error")
            return False
        self.editor.mark_saved()
        self._drop_recovery()
        self.state._title()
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
