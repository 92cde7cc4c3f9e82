"""Show edits with many levels of undo/redo, independent of any widget.

Every change to a show goes through :class:`ShowEditor`. An edit never mutates a track in
place: it copies the tracks it changes (copy-on-write) and installs a new track list, so
the lists recorded in the history stay exactly as they were. Undo puts back the list from
before the edit, redo the one after it: both restore the show exactly, and tracks that an
edit did not touch are shared between the states (a 1-hour show costs one track copy per
edit, not a copy of the whole show).

Times are rounded to 1 ms and values to 1e-4 so that a saved show stays readable.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from animatronic.curves import DEFAULT_HANDLES, bezier_parameter, sample_keys
from animatronic.rig import Rig
from animatronic.show.model import EASINGS, Generator, Handles, Key, Show, Track, is_easing
from animatronic.show.schema import key_range, output_range

if TYPE_CHECKING:
    from animatronic.tui.gestures import Gesture

#: Handle shapes that ``h`` steps through, ``(name, (x1, y1, x2, y2))`` as CSS
#: cubic-bezier: the default ease-in-out first, then the animator's anticipation and
#: overshoot (the curve goes back before it goes, or past the key and back: the handles
#: are kept inside the track's range, so near a limit the overshoot is smaller), a snap.
HANDLE_SHAPES: tuple[tuple[str, Handles], ...] = (
    ("ease-in-out", DEFAULT_HANDLES),
    ("anticipate", (0.36, -0.3, 0.66, 1.0)),
    ("overshoot", (0.34, 0.0, 0.64, 1.3)),
    ("anticipate and overshoot", (0.5, -0.3, 0.5, 1.3)),
    ("snap", (0.16, 1.0, 0.3, 1.0)),
)

__all__ = [
    "EditError",
    "Edit",
    "ShowEditor",
    "Transaction",
    "round_t",
    "round_v",
    "value_range",
    "display_range",
    "clone_track",
    "MIN_KEY_GAP",
    "span_base",
    "copy_keys",
]

#: Keys are kept at least this far apart (s): the saved time resolution.
MIN_KEY_GAP = 0.001


class EditError(ValueError):
    """An edit that cannot be made (bad name, no key selected, ...); the show is unchanged."""


def round_t(t: float) -> float:
    """A time rounded to 1 ms, never negative."""
    return max(0.0, round(float(t), 3))


def round_v(v: float) -> float:
    """A value rounded to 1e-4 (``-0.0`` becomes ``0.0``)."""
    return round(float(v), 4) + 0.0


# The loader's limits, from the schema (one definition for the file and the editor).
value_range = key_range
display_range = output_range


def clone_track(track: Track) -> Track:
    """A deep copy of a track (keys and generator parameters are new objects)."""
    import copy

    return replace(
        track,
        keys=[Key(k.t, k.v, k.ease, k.handles) for k in track.keys],
        generator=None if track.generator is None else Generator(track.generator.kind, copy.deepcopy(track.generator.params)),
    )


@dataclass
class Edit:
    """One step of the history: the track lists before and after, and a label for the UI."""

    label: str
    before: list[Track]
    after: list[Track]
    serial: int
    coalesce: Any = None


class Transaction:
    """Changes collected for one edit.

    :meth:`track` hands out a private copy of a track the first time it is asked for, so
    the caller may change it freely; the copies replace the originals when the
    transaction commits.
    """

    def __init__(self, tracks: Sequence[Track]) -> None:
        self.tracks: list[Track] = list(tracks)
        self._fresh: set[int] = set()

    def track(self, index: int) -> Track:
        tr = self.tracks[index]
        if id(tr) not in self._fresh:
            tr = clone_track(tr)
            self.tracks[index] = tr
            self._fresh.add(id(tr))
        return tr

    def add(self, track: Track, index: int | None = None) -> int:
        i = len(self.tracks) if index is None else index
        self.tracks.insert(i, track)
        self._fresh.add(id(track))
        return i

    def remove(self, index: int) -> Track:
        return self.tracks.pop(index)


class ShowEditor:
    """Edits a show and keeps its undo/redo history.

    Parameters
    ----------
    show : Show
        Edited in place: ``show.tracks`` is replaced by every edit, undo and redo.
    rig : Rig
    limit : int
        Most undo steps kept.

    Attributes
    ----------
    version : int
        Grows by one with every change (edit, undo, redo); views use it to know when to redraw.
    """

    def __init__(self, show: Show, rig: Rig, *, limit: int = 1000) -> None:
        self.show = show
        self.rig = rig
        self.limit = limit
        self._undo: list[Edit] = []
        self._redo: list[Edit] = []
        self._serials = itertools.count(1)
        self._saved_serial = 0
        self.version = 0

    # -- history ----------------------------------------------------------------------

    @property
    def serial(self) -> int:
        """Identity of the current state: the serial of the last edit applied (0 = as loaded)."""
        return self._undo[-1].serial if self._undo else 0

    @property
    def dirty(self) -> bool:
        """True when the show differs from what was last loaded or saved."""
        return self.serial != self._saved_serial

    def mark_saved(self) -> None:
        self._saved_serial = self.serial

    def mark_dirty(self) -> None:
        """Call when the show on disk no longer matches (e.g. after restoring a recovery file)."""
        self._saved_serial = -1

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    @property
    def undo_label(self) -> str | None:
        return self._undo[-1].label if self._undo else None

    def undo(self) -> str:
        """Undo the last edit; returns its label."""
        if not self._undo:
            raise EditError("nothing to undo")
        e = self._undo.pop()
        self.show.tracks = e.before
        self._redo.append(e)
        self.version += 1
        return e.label

    def redo(self) -> str:
        """Redo the last undone edit; returns its label."""
        if not self._redo:
            raise EditError("nothing to redo")
        e = self._redo.pop()
        self.show.tracks = e.after
        self._undo.append(e)
        self.version += 1
        return e.label

    @contextmanager
    def transaction(self, label: str, *, coalesce: Any = None) -> Iterator[Transaction]:
        """Collect changes as one undoable edit.

        Nothing changes if the block raises, or if it leaves the tracks as they were.
        Consecutive edits with the same non-None ``coalesce`` tag (a mouse drag) merge into
        one history step.
        """
        before = self.show.tracks
        tx = Transaction(before)
        yield tx
        for tr in tx.tracks:
            if id(tr) in tx._fresh:
                _fit_handles(tr, self.rig)
        after = tx.tracks
        if after == before:
            return
        self.show.tracks = after
        self.version += 1
        self._redo.clear()
        last = self._undo[-1] if self._undo else None
        if coalesce is not None and last is not None and last.coalesce == coalesce and last.serial != self._saved_serial:
            last.after = after
            if last.after == last.before:  # dragged back to where it started
                self._undo.pop()
            return
        self._undo.append(Edit(label, before, after, next(self._serials), coalesce))
        del self._undo[: -self.limit]

    def end_coalescing(self) -> None:
        """Stop merging into the last edit (the drag ended)."""
        if self._undo:
            self._undo[-1].coalesce = None

    # -- helpers ------------------------------------------------------------------------

    def _track_index(self, ti: int) -> int:
        if not 0 <= ti < len(self.show.tracks):
            raise EditError("no track selected")
        return ti

    def _key_index(self, tr: Track, ki: int | None) -> int:
        if ki is None or not 0 <= ki < len(tr.keys):
            raise EditError(f"no keyframe selected on track {tr.name!r}")
        return ki

    def key_value_at(self, ti: int, t: float) -> float:
        """Value of a track's keyframe layer at time ``t`` (0 with no keys)."""
        tr = self.show.tracks[self._track_index(ti)]
        tk, vk, ek = tr.key_arrays()
        return float(sample_keys(tk, vk, ek, np.array([t]), tr.key_handles())[0])

    def _clamp_v(self, tr: Track, v: float) -> float:
        lo, hi = value_range(tr, self.rig)
        return round_v(min(max(v, lo), hi))

    # -- keyframes ------------------------------------------------------------------------

    def add_key(self, ti: int, t: float, v: float | None = None, ease: str | None = None) -> int:
        """Add a keyframe at ``t`` (rounded to 1 ms); returns its index.

        Without ``v`` the key takes the curve's current value there, so adding it changes
        nothing until it is moved. A key already at that time gets the new value instead.
        The new key's easing is the easing of the segment it splits.
        """
        ti = self._track_index(ti)
        t = round_t(t)
        tr0 = self.show.tracks[ti]
        if v is None:
            v = self.key_value_at(ti, t)
        times = [k.t for k in tr0.keys]
        i = int(np.searchsorted(times, t - MIN_KEY_GAP / 2))
        if ease is None:
            ease = tr0.keys[i - 1].ease if i > 0 else (tr0.keys[0].ease if tr0.keys else "smooth")
        if not is_easing(ease):
            raise EditError(f"unknown easing {ease!r}; expected one of {', '.join(EASINGS)}")
        with self.transaction(f"add key at {t:.3f} s on {tr0.name!r}") as tx:
            tr = tx.track(ti)
            vv = self._clamp_v(tr, v)
            if i < len(tr.keys) and abs(tr.keys[i].t - t) < MIN_KEY_GAP / 2:
                tr.keys[i].v = vv
            else:
                new = Key(t, vv, ease)
                prev = tr.keys[i - 1] if i > 0 else None
                if prev is not None and prev.handles is not None and i < len(tr.keys):
                    # Splitting a bezier segment: the two halves are the same curve.
                    u = (t - prev.t) / (tr.keys[i].t - prev.t)
                    prev.handles, new.handles = split_handles(prev.handles, u)
                elif ease == "bezier":
                    new.handles = DEFAULT_HANDLES
                tr.keys.insert(i, new)
        return i

    def delete_key(self, ti: int, ki: int | None) -> Key:
        """Delete a keyframe; returns it."""
        ti = self._track_index(ti)
        tr0 = self.show.tracks[ti]
        ki = self._key_index(tr0, ki)
        with self.transaction(f"delete key at {tr0.keys[ki].t:.3f} s on {tr0.name!r}") as tx:
            return tx.track(ti).keys.pop(ki)

    def move_key(
        self, ti: int, ki: int | None, *, t: float | None = None, v: float | None = None, coalesce: Any = None
    ) -> int:
        """Set a key's time and/or value.

        The time is kept between its neighbours (keys never swap order) and the value within
        the track's range. Returns the key's index (unchanged).
        """
        ti = self._track_index(ti)
        tr0 = self.show.tracks[ti]
        ki = self._key_index(tr0, ki)
        with self.transaction(f"move key on {tr0.name!r}", coalesce=coalesce) as tx:
            tr = tx.track(ti)
            k = tr.keys[ki]
            if t is not None:
                lo = tr.keys[ki - 1].t + MIN_KEY_GAP if ki > 0 else 0.0
                hi = tr.keys[ki + 1].t - MIN_KEY_GAP if ki + 1 < len(tr.keys) else float("inf")
                k.t = round_t(min(max(t, lo), hi))
            if v is not None:
                k.v = self._clamp_v(tr, v)
        return ki

    def nudge_key(self, ti: int, ki: int | None, *, dt: float = 0.0, dv: float = 0.0) -> int:
        """Move a key by ``dt`` seconds and ``dv`` units."""
        ti = self._track_index(ti)
        tr = self.show.tracks[ti]
        ki = self._key_index(tr, ki)
        k = tr.keys[ki]
        return self.move_key(ti, ki, t=k.t + dt if dt else None, v=k.v + dv if dv else None)

    def set_ease(self, ti: int, ki: int | None, ease: str) -> None:
        ti = self._track_index(ti)
        self.set_ease_keys(ti, [self._key_index(self.show.tracks[ti], ki)], ease)

    def cycle_ease(self, ti: int, ki: int | None) -> str:
        """Give a key the next easing in :data:`EASINGS`; returns it."""
        ti = self._track_index(ti)
        ki = self._key_index(self.show.tracks[ti], ki)
        return self.cycle_ease_keys(ti, [ki], ki)

    # -- several keys at once -------------------------------------------------------------

    def _key_indices(self, tr: Track, kis: Sequence[int]) -> list[int]:
        out = sorted({int(i) for i in kis})
        if not out or out[0] < 0 or out[-1] >= len(tr.keys):
            raise EditError(f"no keyframe selected on track {tr.name!r}")
        return out

    def delete_keys(self, ti: int, kis: Sequence[int]) -> list[Key]:
        """Delete several keyframes of a track (one undo step); returns them."""
        ti = self._track_index(ti)
        tr0 = self.show.tracks[ti]
        idx = self._key_indices(tr0, kis)
        if len(idx) == 1:
            return [self.delete_key(ti, idx[0])]
        gone = set(idx)
        with self.transaction(f"delete {len(idx)} keys on {tr0.name!r}") as tx:
            tr = tx.track(ti)
            out = [k for i, k in enumerate(tr.keys) if i in gone]
            tr.keys = [k for i, k in enumerate(tr.keys) if i not in gone]
        return out

    def shift_keys(self, ti: int, kis: Sequence[int], *, dt: float = 0.0, dv: float = 0.0, coalesce: Any = None) -> float:
        """Move several keys together by ``dt`` seconds and ``dv`` units (one undo step).

        The time shift is cut short so that no key passes a key that is not moved (or goes
        below 0 s): the keys keep their order and their indices. Each value is kept in the
        track's range. Returns the time shift made.
        """
        ti = self._track_index(ti)
        tr0 = self.show.tracks[ti]
        idx = self._key_indices(tr0, kis)
        moving = set(idx)
        times = [k.t for k in tr0.keys]
        lo, hi = -times[idx[0]], float("inf")
        for i in idx:
            if i > 0 and i - 1 not in moving:
                lo = max(lo, times[i - 1] + MIN_KEY_GAP - times[i])
            if i + 1 < len(times) and i + 1 not in moving:
                hi = min(hi, times[i + 1] - MIN_KEY_GAP - times[i])
        dt = min(max(dt, lo), hi) if lo <= hi else 0.0
        what = "key" if len(idx) == 1 else f"{len(idx)} keys"
        with self.transaction(f"move {what} on {tr0.name!r}", coalesce=coalesce) as tx:
            tr = tx.track(ti)
            for i in idx:
                k = tr.keys[i]
                if dt:
                    k.t = round_t(k.t + dt)
                if dv:
                    k.v = self._clamp_v(tr, k.v + dv)
        return dt

    def set_ease_keys(self, ti: int, kis: Sequence[int], ease: str) -> None:
        """Give several keys one easing (one undo step)."""
        if not is_easing(ease):
            raise EditError(f"unknown easing {ease!r}; expected one of {', '.join(EASINGS)}")
        ti = self._track_index(ti)
        tr0 = self.show.tracks[ti]
        idx = self._key_indices(tr0, kis)
        with self.transaction(f"easing {ease} on {tr0.name!r}") as tx:
            tr = tx.track(ti)
            for i in idx:
                k = tr.keys[i]
                k.ease = ease
                k.handles = (k.handles or DEFAULT_HANDLES) if ease == "bezier" else None

    def set_handles(self, ti: int, ki: int | None, handles: Sequence[float]) -> Handles:
        """Give a key the bezier easing with these handles ``(x1, y1, x2, y2)``.

        x is kept within 0..1 (time never runs backwards); y so that the curve stays in
        the track's range (its control points inside it). Returns the handles set.
        """
        ti = self._track_index(ti)
        tr0 = self.show.tracks[ti]
        ki = self._key_index(tr0, ki)
        if len(handles) != 4 or not all(np.isfinite(h) for h in handles):
            raise EditError("bezier handles are four numbers: x1 y1 x2 y2 (x within 0..1)")
        x1, y1, x2, y2 = (round(float(h), 4) + 0.0 for h in handles)
        with self.transaction(f"bezier handles on {tr0.name!r}") as tx:
            k = tx.track(ti).keys[ki]
            k.ease = "bezier"
            k.handles = (min(max(x1, 0.0), 1.0), y1, min(max(x2, 0.0), 1.0), y2)
        fitted = self.show.tracks[ti].keys[ki].handles
        assert fitted is not None  # a bezier key keeps its handles (the transaction fits their y)
        return fitted

    def cycle_handle_shape(self, ti: int, kis: Sequence[int], current: int) -> tuple[str, Handles]:
        """The handle shape after the one key ``current`` has (the nearest of
        :data:`HANDLE_SHAPES`), for all of ``kis``: they become bezier keys with it, kept
        inside the track's range. Returns the shape's name and ``current``'s handles."""
        ti = self._track_index(ti)
        tr0 = self.show.tracks[ti]
        ki = self._key_index(tr0, current)
        idx = self._key_indices(tr0, kis or [ki])
        h = tr0.keys[ki].handles if tr0.keys[ki].ease == "bezier" else None
        if h is None:
            name, shape = HANDLE_SHAPES[0]
        else:
            near = min(range(len(HANDLE_SHAPES)), key=lambda i: sum((a - b) ** 2 for a, b in zip(HANDLE_SHAPES[i][1], h)))
            name, shape = HANDLE_SHAPES[(near + 1) % len(HANDLE_SHAPES)]
        with self.transaction(f"handles {name} on {tr0.name!r}") as tx:
            tr = tx.track(ti)
            for i in idx:
                tr.keys[i].ease, tr.keys[i].handles = "bezier", shape
        fitted = self.show.tracks[ti].keys[ki].handles
        assert fitted is not None
        return name, fitted

    def cycle_ease_keys(self, ti: int, kis: Sequence[int], current: int) -> str:
        """The easing after key ``current``'s, for all of ``kis``; returns it."""
        ti = self._track_index(ti)
        tr = self.show.tracks[ti]
        ki = self._key_index(tr, current)
        ease = EASINGS[(EASINGS.index(tr.keys[ki].ease) + 1) % len(EASINGS)]
        self.set_ease_keys(ti, kis or [ki], ease)
        return ease

    def paste_keys(self, ti: int, t0: float, keys: Sequence[Key], *, label: str = "paste") -> list[int]:
        """Put ``keys`` (times from 0) on a track from ``t0`` on, replacing the keys in their
        span; values are kept in the track's range. Returns the indices of the pasted keys."""
        ti = self._track_index(ti)
        if not keys:
            raise EditError("nothing to paste: copy keys first (ctrl+c)")
        t0 = round_t(t0)
        placed = [Key(round_t(t0 + k.t), k.v, k.ease, k.handles) for k in keys]
        with self.transaction(f"{label} {len(keys)} key{'s' * (len(keys) != 1)} at {t0:.3f} s on {self.show.tracks[ti].name!r}") as tx:
            tr = tx.track(ti)
            _replace_span(tr, placed[0].t, placed[-1].t, placed, self)
            times = [round_t(k.t) for k in placed]
        return [i for i, k in enumerate(self.show.tracks[ti].keys) if k.t in times]

    # -- tracks ---------------------------------------------------------------------------

    def set_mute(self, ti: int, mute: bool) -> None:
        ti = self._track_index(ti)
        name = self.show.tracks[ti].name
        with self.transaction(f"{'mute' if mute else 'unmute'} {name!r}") as tx:
            tx.track(ti).mute = bool(mute)

    def toggle_mute(self, ti: int) -> bool:
        ti = self._track_index(ti)
        m = not self.show.tracks[ti].mute
        self.set_mute(ti, m)
        return m

    def set_gain(self, ti: int, gain: float) -> None:
        ti = self._track_index(ti)
        if not np.isfinite(gain):
            raise EditError(f"gain must be a number, got {gain!r}")
        with self.transaction(f"gain of {self.show.tracks[ti].name!r}") as tx:
            tx.track(ti).gain = round_v(gain)

    def rename_track(self, ti: int, name: str) -> None:
        ti = self._track_index(ti)
        name = name.strip()
        self._check_name(name, ignore=ti)
        with self.transaction(f"rename {self.show.tracks[ti].name!r} to {name!r}") as tx:
            tx.track(ti).name = name

    def _check_name(self, name: str, ignore: int | None = None) -> None:
        if not name:
            raise EditError("track name is empty")
        for i, tr in enumerate(self.show.tracks):
            if i != ignore and tr.name == name:
                raise EditError(f"there is already a track named {name!r}")

    def unique_name(self, base: str) -> str:
        names = {t.name for t in self.show.tracks}
        if base not in names:
            return base
        return next(f"{base} {i}" for i in itertools.count(2) if f"{base} {i}" not in names)

    def add_track(
        self, name: str, *, control: str | None = None, string: str | None = None, index: int | None = None
    ) -> int:
        """Add an empty keyframe track on a control or a raw string; returns its index."""
        name = name.strip()
        self._check_name(name)
        if (control is None) == (string is None):
            raise EditError("a track drives exactly one control or one string")
        if control is not None and control not in self.rig.controls:
            raise EditError(f"rig {self.rig.name!r} has no control {control!r} (controls: {', '.join(self.rig.controls)})")
        if string is not None and string not in self.rig.strings:
            raise EditError(f"rig {self.rig.name!r} has no string {string!r} (strings: {', '.join(self.rig.strings)})")
        with self.transaction(f"add track {name!r}") as tx:
            return tx.add(Track(name=name, control=control, string=string), index)

    def remove_track(self, ti: int) -> Track:
        ti = self._track_index(ti)
        tr = self.show.tracks[ti]
        with self.transaction(f"remove track {tr.name!r}") as tx:
            tx.remove(ti)
        return tr

    # -- generators -----------------------------------------------------------------------

    def set_generator_param(self, ti: int, name: str, value: Any) -> None:
        """Set one parameter of a generated track (``None`` removes it, back to the default)."""
        ti = self._track_index(ti)
        tr0 = self.show.tracks[ti]
        gen0 = tr0.generator
        if gen0 is None:
            raise EditError(f"track {tr0.name!r} has no generator")
        if value is not None and not _plain(value):
            raise EditError(f"parameter {name!r}: numbers, text, true/false, arrays and tables only")
        if value is not None:
            # The loader's check, now: a bad value is refused at once, and a number comes
            # back as the parameter's own type (150 for a float parameter is 150.0).
            from animatronic.show.generators import check_params

            def fail(path: tuple[str | int, ...], msg: str) -> EditError:
                return EditError(f"{gen0.kind}.{'.'.join(map(str, path))}: {msg}")

            value = check_params(gen0.kind, {**gen0.params, name: value}, fail=fail, folder=self.show.folder)[name]
        with self.transaction(f"{gen0.kind}.{name} on {tr0.name!r}") as tx:
            gen = tx.track(ti).generator
            assert gen is not None  # the copy of tr0, which has one
            params = gen.params
            if value is None:
                params.pop(name, None)
            else:
                params[name] = value

    # -- keys in a span; gestures --------------------------------------------------------------

    def insert_gesture(self, gesture: Gesture, t0: float, *, prefer: int | None = None) -> list[int]:
        """Insert a gesture at ``t0`` as keyframes on the controls (or strings) it moves.

        Each part goes on a keyframe track (no generator) driving its target — the track
        ``prefer`` if it drives it, else the first one — or on a new track. Keys already in
        the gesture's span are replaced. The gesture's values are offsets from the straight
        line joining the old curve's values at the span's start and end, so the motion
        before and after joins smoothly. One undo step.

        Returns
        -------
        list of int
            Indices of the tracks that received keys.
        """
        t0 = round_t(t0)
        t1 = t0 + gesture.duration
        missing = [tg for tg in gesture.parts if not self._target_exists(tg)]
        if missing:
            raise EditError(f"gesture {gesture.name!r} moves {', '.join(missing)}, which rig {self.rig.name!r} does not have")
        touched: list[int] = []
        with self.transaction(f"gesture {gesture.name!r} at {t0:.3f} s") as tx:
            for target, gkeys in gesture.parts.items():
                idx = _find_target_track(tx.tracks, target, prefer)
                if idx is None:
                    control, string = _split_target(target)
                    name = self.unique_name(f"{target.replace('string ', '')} gestures")
                    idx = tx.add(Track(name=name, control=control, string=string))
                tr = tx.track(idx)
                tk, vk, ek = tr.key_arrays()
                gt = np.array([t0 + k.t for k in gkeys])
                base = np.zeros(len(gt)) if gesture.absolute else span_base(tk, vk, ek, t0, t1, gt, tr.key_handles())
                new = [Key(round_t(t), self._clamp_v(tr, b + k.v), k.ease, k.handles) for t, b, k in zip(gt, base, gkeys)]
                _replace_span(tr, t0, t1, new, self)
                touched.append(idx)
        return touched

    def _target_exists(self, target: str) -> bool:
        control, string = _split_target(target)
        return control in self.rig.controls if control is not None else string in self.rig.strings

    # -- whole show -------------------------------------------------------------------------

    def replace_tracks(self, tracks: Sequence[Track], label: str) -> None:
        """Install another track list (e.g. from a recovery file) as one undoable edit."""
        with self.transaction(label) as tx:
            tx.tracks[:] = [clone_track(t) for t in tracks]


def _replace_span(tr: Track, t0: float, t1: float, keys: Sequence[Key], ed: ShowEditor) -> None:
    kept = [k for k in tr.keys if not (t0 - 1e-9 <= k.t <= t1 + 1e-9)]
    merged = sorted([*kept, *(Key(round_t(k.t), ed._clamp_v(tr, k.v), k.ease, k.handles) for k in keys)], key=lambda k: k.t)
    # Keys closer than the saved resolution: the later one wins.
    out: list[Key] = []
    for k in merged:
        if out and k.t - out[-1].t < MIN_KEY_GAP - 1e-9:
            out[-1] = k
        else:
            out.append(k)
    tr.keys = out


def copy_keys(track: Track, kis: Sequence[int]) -> list[Key]:
    """Copies of some keys of a track, with times from the first one (for the clipboard)."""
    idx = sorted(kis)
    if not idx:
        return []
    t0 = track.keys[idx[0]].t
    return [Key(round_t(track.keys[i].t - t0), track.keys[i].v, track.keys[i].ease, track.keys[i].handles) for i in idx]


def span_base(
    tk: np.ndarray, vk: np.ndarray, ek: np.ndarray, t0: float, t1: float, t: np.ndarray, handles: np.ndarray | None = None
) -> np.ndarray:
    """The straight line from a curve's value at ``t0`` to its value at ``t1``, at times ``t``."""
    b0, b1 = sample_keys(tk, vk, ek, np.array([t0, t1]), handles)
    if t1 <= t0:
        return np.full(len(t), b0)
    line: np.ndarray = b0 + (b1 - b0) * (np.asarray(t) - t0) / (t1 - t0)
    return line


def split_handles(h: Handles, u: float) -> tuple[Handles, Handles]:
    """Handles of the two halves of a bezier segment cut at its local time ``u``: together
    they draw the same curve (de Casteljau), each normalised to its own span."""
    x1, y1, x2, y2 = h
    s = float(bezier_parameter(np.array([u]), np.array([x1]), np.array([x2]))[0])

    def lerp(a: tuple[float, float], b: tuple[float, float]) -> tuple[float, float]:
        return a[0] + (b[0] - a[0]) * s, a[1] + (b[1] - a[1]) * s

    p0, p1, p2, p3 = (0.0, 0.0), (x1, y1), (x2, y2), (1.0, 1.0)
    q0, q1, q2 = lerp(p0, p1), lerp(p1, p2), lerp(p2, p3)
    r0, r1 = lerp(q0, q1), lerp(q1, q2)
    m = lerp(r0, r1)

    def norm(a: float, lo: float, span: float) -> float:
        return round((a - lo) / span, 4) + 0.0 if abs(span) > 1e-9 else 0.0

    def clip(hh: Handles) -> Handles:
        return min(max(hh[0], 0.0), 1.0), hh[1], min(max(hh[2], 0.0), 1.0), hh[3]

    left = (norm(q0[0], 0, m[0]), norm(q0[1], 0, m[1]), norm(r0[0], 0, m[0]), norm(r0[1], 0, m[1]))
    right = (norm(r1[0], m[0], 1 - m[0]), norm(r1[1], m[1], 1 - m[1]), norm(q2[0], m[0], 1 - m[0]), norm(q2[1], m[1], 1 - m[1]))
    return clip(left), clip(right)


def _fit_handles(tr: Track, rig: Rig) -> None:
    """Keep every bezier segment of a track inside its range: the curve lies within its
    control points, so each control value ``v0 + y (v1 − v0)`` is kept in the range."""
    if not any(k.handles is not None for k in tr.keys):
        return
    lo, hi = value_range(tr, rig)
    for a, b in zip(tr.keys[:-1], tr.keys[1:]):
        if a.handles is None:
            continue
        dv = b.v - a.v
        if abs(dv) < 1e-12:
            continue
        ya, yb = sorted(((lo - a.v) / dv, (hi - a.v) / dv))
        # To 1e-4 as every edited value, rounded inward so the curve stays in the range.
        ya, yb = math.ceil(ya * 1e4 - 1e-6) / 1e4, math.floor(yb * 1e4 + 1e-6) / 1e4
        x1, y1, x2, y2 = a.handles
        fitted = (x1, min(max(y1, ya), yb), x2, min(max(y2, ya), yb))
        if fitted != a.handles:
            a.handles = fitted
    if tr.keys and tr.keys[-1].handles is not None and tr.keys[-1].ease != "bezier":
        tr.keys[-1].handles = None


def _split_target(target: str) -> tuple[str | None, str | None]:
    if target.startswith("string "):
        return None, target[len("string "):]
    return target, None


def _find_target_track(tracks: Sequence[Track], target: str, prefer: int | None) -> int | None:
    ok = [i for i, t in enumerate(tracks) if t.target == target and t.generator is None]
    if prefer is not None and prefer in ok:
        return prefer
    unmuted = [i for i in ok if not tracks[i].mute]
    return (unmuted or ok)[0] if ok else None


def _plain(v: Any) -> bool:
    if isinstance(v, (bool, int, str)):
        return True
    if isinstance(v, float):
        return bool(np.isfinite(v))
    if isinstance(v, list):
        return all(_plain(x) for x in v)
    if isinstance(v, dict):
        return all(isinstance(k, str) and _plain(x) for k, x in v.items())
    return False
