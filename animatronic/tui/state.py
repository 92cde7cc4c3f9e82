"""The editor's state: one owner for what the screen shows.

:class:`EditorState` is the main screen's base class. Its Textual reactives are the
selection (track, current key, selected keys), the playhead, the zoom, the i/o marks,
solo, the show's edit version, the generated-track cache, the audio strip's data, the
live warnings and which panels are shown. Validators keep every value consistent with the
show (a selection never points past the keys there are, the playhead never leaves the
show, the zoom never goes past "whole show"); the widgets *watch* these attributes and
redraw themselves; the actions of the screen (and of the app) only set them or edit the
show through :class:`~animatronic.tui.edits.ShowEditor` — the structure of Posting's
``MainScreen`` and toolong's ``LogLines``. They are ``var`` reactives: data, not looks
(setting one never repaints the whole screen; the widgets that show it repaint what
changed).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from textual.reactive import var
from textual.screen import Screen

from animatronic.errors import ShowWarning
from animatronic.show.model import Show, Track
from animatronic.tui.edits import ShowEditor

if TYPE_CHECKING:
    from animatronic.render import Frames
    from animatronic.tui.timeline import MouthBand
    from animatronic.tui.waveform import Envelope

__all__ = ["EditorState", "Generated", "MAX_CPS"]

#: Most cells per second (1 cell = 0.5 ms).
MAX_CPS = 2000.0


@dataclass(frozen=True)
class Generated:
    """A generated track's output as last computed.

    ``made_for`` is the track (with its generator parameters) the values were made for;
    ``values`` the generator's output on the show's frame grid (None while it failed);
    ``error`` why it failed.
    """

    made_for: Track
    values: np.ndarray | None
    error: str | None = None

    def fresh_for(self, track: Track) -> bool:
        return self.made_for.generator == track.generator


class EditorState(Screen[None]):
    """The editor's view state, on the main screen (subclassed by the main screen).

    Parameters
    ----------
    editor : ShowEditor
        The show and its history (the only way the show changes).
    duration : float
        Length of the show (s).
    """

    #: Selected track (index into the show's tracks).
    track: var[int] = var(0, init=False)
    #: The current keyframe of the selected track (what the inspector shows), or None.
    key: var[int | None] = var(None, init=False)
    #: Every selected keyframe of the selected track, sorted (holds ``key`` if there is one).
    keys: var[tuple[int, ...]] = var((), init=False)
    #: The playhead (s).
    playhead: var[float] = var(0.0, init=False)
    #: Zoom: cells per second.
    cps: var[float] = var(20.0, init=False)
    mark_in: var[float | None] = var(None, init=False)
    mark_out: var[float | None] = var(None, init=False)
    #: Names of the soloed tracks (not saved).
    solo: var[frozenset[str]] = var(frozenset(), init=False)
    #: The show's edit version (:attr:`ShowEditor.version` as last seen): every edit, undo and redo.
    version: var[int] = var(0, init=False)
    #: Generated tracks' output, per track name.
    generated: var[Mapping[str, Generated]] = var(dict, init=False, always_update=True)
    envelope: var[Envelope | None] = var(None, init=False)
    mouth: var[MouthBand | None] = var(None, init=False)
    #: One line about the audio strip ("reading…", "unreadable", "").
    audio_note: var[str] = var("", init=False)
    #: Long work in the background, for the status line ("analysing audio 40 %").
    busy: var[str] = var("", init=False)
    #: The checker's warnings for the show as it is now (as ``animatronic check`` gives them).
    warnings: var[tuple[ShowWarning, ...]] = var((), init=False, always_update=True)
    #: The show as last rendered by the checker (string pulls per frame), for the face preview.
    pose: var[Frames | None] = var(None, init=False, always_update=True)
    #: Panels: the inspector (None: by the terminal's width), the face preview, the warnings list.
    inspector_shown: var[bool | None] = var(None, init=False)
    preview_shown: var[bool] = var(False, init=False)
    warnings_shown: var[bool] = var(False, init=False)

    def __init__(self, editor: ShowEditor, duration: float, **kw: Any) -> None:
        super().__init__(**kw)
        self.editor = editor
        self.duration = max(float(duration), 0.01)
        self.set_reactive(EditorState.version, editor.version)
        self.set_reactive(EditorState.generated, {})

    @property
    def show(self) -> Show:
        return self.editor.show

    # -- validators: the state never points at what is not there ----------------------------

    def validate_track(self, value: int) -> int:
        n = len(self.show.tracks)
        return min(max(int(value), 0), max(n - 1, 0))

    def _n_keys(self) -> int:
        tracks = self.show.tracks
        return len(tracks[self.track].keys) if 0 <= self.track < len(tracks) else 0

    def validate_key(self, value: int | None) -> int | None:
        n = self._n_keys()
        if value is None or n == 0:
            return None
        return min(max(int(value), 0), n - 1)

    def validate_keys(self, value: tuple[int, ...]) -> tuple[int, ...]:
        n = self._n_keys()
        return tuple(sorted({int(i) for i in value if 0 <= i < n}))

    def validate_playhead(self, value: float) -> float:
        return min(max(float(value), 0.0), self.duration)

    def validate_cps(self, value: float) -> float:
        return min(max(float(value), self.fit_cps()), MAX_CPS)

    def validate_mark_in(self, value: float | None) -> float | None:
        return None if value is None else min(max(float(value), 0.0), self.duration)

    validate_mark_out = validate_mark_in

    def fit_cps(self) -> float:
        """The zoom at which the whole show fits the timeline (the most zoomed out)."""
        return max(self.time_cells() / self.duration, 0.01)

    def time_cells(self) -> int:
        """Cells of the timeline's time area (overridden by the screen that has one)."""
        return 100

    # -- selection ---------------------------------------------------------------------------

    def select(self, track: int | None = None, key: int | None = None, keys: tuple[int, ...] | None = None) -> None:
        """Select a track and a key on it (``keys``: the whole selection, default just ``key``)."""
        if track is not None:
            self.track = track
        self.key = key
        self.keys = keys if keys is not None else (() if self.key is None else (self.key,))
        if self.key is not None and self.key not in self.keys:
            self.keys = tuple(sorted({*self.keys, self.key}))

    def watch_track(self, old: int, new: int) -> None:
        if old != new:
            self.key = None
            self.keys = ()

    @property
    def selected_track(self) -> Track | None:
        tracks = self.show.tracks
        return tracks[self.track] if 0 <= self.track < len(tracks) else None

    def selection(self) -> tuple[int, ...]:
        """The keys an edit acts on: the selected ones, else the current one."""
        if self.keys:
            return self.keys
        return () if self.key is None else (self.key,)

    def effective_mute(self, tr: Track) -> bool:
        return tr.mute or (bool(self.solo) and tr.name not in self.solo)

    def playback_show(self) -> Show:
        """The show as it should sound and move now: solo mutes the other tracks."""
        if not self.solo:
            return self.show
        tracks = [replace(t, mute=t.mute or t.name not in self.solo) for t in self.show.tracks]
        return replace(self.show, tracks=tracks)

    # -- after an edit -------------------------------------------------------------------------

    def edited(self) -> None:
        """The show changed (an edit, undo or redo): revalidate the selection and tell the
        watchers of :attr:`version`."""
        self.track = self.track
        self.key = self.key
        self.keys = self.keys
        self.solo = self.solo & {t.name for t in self.show.tracks}
        self.version = self.editor.version

    def generated_for(self, tr: Track) -> np.ndarray | None:
        hit = self.generated.get(tr.name)
        return None if hit is None else hit.values

    def set_generated(self, tracks: list[Track], values: Mapping[str, np.ndarray], error: str | None) -> None:
        new = dict(self.generated)
        for tr in tracks:
            if tr.name in values:
                new[tr.name] = Generated(tr, np.asarray(values[tr.name], float))
            else:
                new[tr.name] = Generated(tr, None, error or "no output")
        self.generated = new

    def stale_generated(self) -> list[Track]:
        """Generated tracks whose output is missing or was made for other parameters (a
        computation that failed is not repeated for the same parameters)."""
        out = []
        for tr in self.show.tracks:
            if tr.generator is None:
                continue
            hit = self.generated.get(tr.name)
            if hit is None or not hit.fresh_for(tr):
                out.append(tr)
        return out

    # -- time ----------------------------------------------------------------------------------

    def snap(self, t: float) -> float:
        """A time on the 1 ms grid keys are saved on, inside the show."""
        return round(min(max(t, 0.0), self.duration), 3)

    def cell(self) -> float:
        """Seconds per cell at the current zoom (at least the 1 ms grid)."""
        return max(1.0 / self.cps, 0.001)
