"""From tracks to frames: control values → string pulls (mm) → servo units.

The whole show is computed as arrays on its frame grid (``t = i / rate``):

1. every unmuted track is sampled (generator values + keyframe layer, times gain);
2. tracks on the same control add up, on top of the control's rest value, and the sum is
   clamped to the control's range; raw-string tracks add millimetres directly;
3. the mixing tables turn control values into pulls, summed per string and clamped to
   the string's travel (strings cannot push: never below 0 mm);
4. each string's speed is limited to the rig's (and channel's) maximum;
5. :func:`to_units` maps pulls to ticks, microseconds or degrees, clamped to each channel.

Whatever had to be clamped or slowed is reported as a :class:`ShowWarning` naming the
track(s), the string and the time span.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from animatronic.curves import sample_keys
from animatronic.errors import ShowWarning
from animatronic.rig import Rig
from animatronic.show.model import Channel, Show, Track
from animatronic.signal import limit_in_place, runs
from animatronic.spans import describe_spans

__all__ = ["Frames", "Units", "UNITS", "frame_times", "track_values", "render", "to_units", "channels_for"]

Units = Literal["mm", "ticks", "us", "deg"]
UNITS: tuple[str, ...] = ("mm", "ticks", "us", "deg")


@dataclass
class Frames:
    """Rendered string pulls.

    Attributes
    ----------
    t : np.ndarray, shape=(n,)
        Frame times in seconds.
    pulls : np.ndarray, shape=(n, n_strings)
        Millimetres of pull per string, after clamping and speed limiting.
    strings : list of str
        String ids, the columns of ``pulls``.
    rate : float
        Frames per second.
    controls : dict of str to np.ndarray, shape=(n,)
        Clamped value of every control of the rig.
    warnings : list of ShowWarning
    """

    t: np.ndarray
    pulls: np.ndarray
    strings: list[str]
    rate: float
    controls: dict[str, np.ndarray] = field(default_factory=dict)
    warnings: list[ShowWarning] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.t)

    def slice(self, start: float | None = None, end: float | None = None) -> "Frames":
        """Frames with ``start <= t <= end`` (times stay absolute)."""
        lo = 0 if start is None else int(np.searchsorted(self.t, start - 1e-9, side="left"))
        hi = len(self.t) if end is None else int(np.searchsorted(self.t, end + 1e-9, side="right"))
        return Frames(
            t=self.t[lo:hi], pulls=self.pulls[lo:hi], strings=self.strings, rate=self.rate,
            controls={k: v[lo:hi] for k, v in self.controls.items()}, warnings=self.warnings,
        )


def frame_times(duration: float, rate: float) -> np.ndarray:
    """Frame times ``i / rate`` from 0 through ``duration`` inclusive.

    Returns
    -------
    np.ndarray, shape=(floor(duration × rate) + 1,)
    """
    n = int(np.floor(duration * rate + 1e-9)) + 1
    return np.arange(n) / rate


def track_values(track: Track, t: np.ndarray, generated: np.ndarray | None = None) -> np.ndarray:
    """A track's value at times ``t``: ``gain × (generated + keyframes)``.

    Parameters
    ----------
    track : Track
    t : np.ndarray, shape=(n,)
    generated : np.ndarray, shape=(n,), optional
        The generator's output on the same grid (ignored for tracks without one).
    """
    tk, vk, ek = track.key_arrays()
    v: np.ndarray = sample_keys(tk, vk, ek, t, track.key_handles())
    if track.generator is not None and generated is not None:
        v = v + generated
    out: np.ndarray = track.gain * v
    return out


def channels_for(show: Show, rig: Rig) -> list[Channel]:
    """One channel per rig string, in rig order; strings without one get bus id = position."""
    out = []
    for i, sid in enumerate(rig.strings):
        out.append(show.channels.get(sid) or Channel(string=sid, id=i + 1))
    return out


def render(
    show: Show,
    rig: Rig,
    *,
    duration: float,
    rate: float | None = None,
    generated: Mapping[str, np.ndarray] | None = None,
) -> Frames:
    """Render a show to string pulls on its frame grid.

    Parameters
    ----------
    show : Show
    rig : Rig
    duration : float
        Seconds to render (from t = 0).
    rate : float, optional
        Frame rate; the show's own by default.
    generated : mapping of track name to np.ndarray, shape=(n,), optional
        Generator output of the generated tracks, on the same grid.

    Returns
    -------
    Frames
    """
    rate = float(rate or show.rate)
    t = frame_times(duration, rate)
    n = len(t)
    generated = generated or {}
    ids = rig.string_ids
    col = {s: j for j, s in enumerate(ids)}
    warnings: list[ShowWarning] = []
    # Arrays are (channel, frame): every per-string or per-control operation is contiguous.

    # 1–2: control sums.
    ctrl = {name: np.full(n, c.rest) for name, c in rig.controls.items()}
    demand = np.zeros((len(ids), n))
    contributors: dict[str, list[tuple[Track, np.ndarray]]] = {}
    for tr in show.tracks:
        if tr.mute:
            continue
        v = track_values(tr, t, generated.get(tr.name))
        if tr.control is not None:
            ctrl[tr.control] += v
        else:
            assert tr.string is not None
            demand[col[tr.string]] += v
        contributors.setdefault(tr.target, []).append((tr, v))

    for name, c in rig.controls.items():
        cv = ctrl[name]
        if name not in contributors:
            continue
        over = (cv > c.hi + 1e-9) | (cv < c.lo - 1e-9)
        if over.any():
            names = ", ".join(tr.name for tr, _ in contributors.get(name, []))
            warnings.append(_span_warning(
                t, over, f"control {name!r}: tracks {names} add up to {cv[over].min():.2f}..{cv[over].max():.2f}, "
                f"outside {c.lo:g}..{c.hi:g}", "; clamped", kind="control",
            ))
        np.clip(cv, c.lo, c.hi, out=cv)

    # 3: mix to pulls (each control touches a few strings: sparse adds, no matrix product).
    for name, c in rig.controls.items():
        cv = ctrl[name]
        if c.positive and cv.max() > 0:
            pos = np.maximum(cv, 0.0)
            for sid, k in c.positive.items():
                demand[col[sid]] += k * pos
        if c.negative and cv.min() < 0:
            neg = np.maximum(-cv, 0.0)
            for sid, k in c.negative.items():
                demand[col[sid]] += k * neg
    travel = rig.travel()
    pulls = np.clip(demand, 0.0, travel[:, None])
    for j, sid in enumerate(ids):
        over = demand[j] > travel[j] + 1e-9
        if not over.any():
            continue
        names = _tracks_on_string(rig, contributors, sid, over)
        warnings.append(_span_warning(
            t, over, f"string {sid}: {names} ask up to {demand[j].max():.2f} mm, more than its travel {travel[j]:g} mm",
            "; clamped", kind="travel", string=sid,
        ))

    # 4: speed.
    for j, sid in enumerate(ids):
        limit = rig.strings[sid].max_speed_mm_s
        own = show.channels[sid].max_speed_mm_s if sid in show.channels else None
        if own:
            limit = min(limit, own)
        if n < 2:
            break
        speed = np.abs(np.diff(pulls[j])) * rate
        fast = speed > limit * (1 + 1e-9)
        if not fast.any():
            continue
        names = _tracks_on_string(rig, contributors, sid, np.concatenate(([False], fast)))
        # Speeds are between frames: frame i+1's speed is reached from frame i.
        warnings.append(_span_warning(
            t[1:], fast, f"string {sid}: {names} ask up to {speed.max():.0f} mm/s, faster than its limit {limit:g} mm/s",
            "; slowed down", kind="speed", string=sid, starts=t,
        ))
        limit_in_place(pulls[j], limit / rate)

    # Force: the paper's spring model on what is actually pulled.
    forces = rig.tension(pulls.T).T
    for j, sid in enumerate(ids):
        spec = rig.strings[sid]
        force = forces[j]
        strong = force > spec.max_force_n + 1e-9
        if not strong.any():
            continue
        names = _tracks_on_string(rig, contributors, sid, strong)
        warnings.append(_span_warning(
            t, strong, f"string {sid}: {names} pull with up to {force.max():.2f} N "
            f"(k = {spec.stiffness_n_per_mm:g} N/mm), more than its limit {spec.max_force_n:g} N", "", kind="force", string=sid,
        ))

    return Frames(t=t, pulls=pulls.T, strings=ids, rate=rate, controls=ctrl, warnings=warnings)


def _span_warning(
    t: np.ndarray, mask: np.ndarray, what: str, then: str, *, kind: str, string: str | None = None,
    starts: np.ndarray | None = None,
) -> ShowWarning:
    """``"<what>, at 1.20–1.45 s, ...<then>"`` for the runs of ``mask`` on the times ``t``
    (``starts``: the times the first span starts from, if not ``t``)."""
    spans = runs(mask)
    return ShowWarning(
        f"{what}, at {describe_spans(t, spans)}{then}",
        kind=kind, string=string, start=float((t if starts is None else starts)[spans[0, 0]]), end=float(t[spans[-1, 1] - 1]),
    )


def _tracks_on_string(
    rig: Rig, contributors: Mapping[str, list[tuple[Track, np.ndarray]]], sid: str, mask: np.ndarray
) -> str:
    """Names of the tracks that pull string ``sid`` somewhere in ``mask``."""
    names = []
    for target, items in contributors.items():
        if target == f"string {sid}":
            names += [tr.name for tr, v in items if np.any(v[mask] != 0)]
            continue
        c = rig.controls.get(target)
        if c is None:
            continue
        for tr, v in items:
            vm = v[mask]
            if (sid in c.positive and np.any(vm > 0)) or (sid in c.negative and np.any(vm < 0)):
                names.append(tr.name)
    if not names:
        return "the control rest values"
    return ("track " if len(names) == 1 else "tracks ") + ", ".join(repr(x) for x in names)


def to_units(frames: Frames, channels: list[Channel], units: Units) -> tuple[np.ndarray, list[ShowWarning]]:
    """Convert pulls to servo units, clamped to each channel's limits.

    ``ticks = zero + direction × pull × 4096 / (2π r)`` (integers), ``us = zero_us +
    direction × pull × us_per_mm``, ``deg = direction × pull / r`` in degrees from the
    channel's zero; ``mm`` returns the pulls unchanged.

    Parameters
    ----------
    frames : Frames
    channels : list of Channel, one per column of ``frames.pulls``
    units : {"mm", "ticks", "us", "deg"}

    Returns
    -------
    values : np.ndarray, shape=(n, n_strings)
        int64 for ticks, float otherwise.
    warnings : list of ShowWarning
        One per channel whose limits had to clamp the values.
    """
    p = frames.pulls
    if units == "mm":
        return p, []
    d = np.array([c.direction for c in channels], dtype=float)
    if units == "deg":
        return p * d * np.array([c.deg_per_mm() for c in channels]), []
    if units == "ticks":
        raw = np.rint(np.array([c.zero for c in channels]) + d * p * np.array([c.ticks_per_mm_eff() for c in channels]))
        lo = np.array([c.min for c in channels])
        hi = np.array([c.max for c in channels])
        unit = "ticks"
    elif units == "us":
        raw = np.array([c.zero_us for c in channels]) + d * p * np.array([c.us_per_mm_eff() for c in channels])
        lo = np.array([c.min_us for c in channels])
        hi = np.array([c.max_us for c in channels])
        unit = "µs"
    else:
        raise ValueError(f"unknown units {units!r}; expected one of {', '.join(UNITS)}")
    bad = (raw < lo) | (raw > hi)
    warnings = []
    for j in np.flatnonzero(bad.any(axis=0)):
        c = channels[j]
        spans = runs(bad[:, j])
        warnings.append(ShowWarning(
            f"channel {c.string} (id {c.id}): positions {raw[:, j].min():g}..{raw[:, j].max():g} {unit} "
            f"leave its limits {lo[j]:g}..{hi[j]:g} at {describe_spans(frames.t, spans)}; clamped",
            kind="channel", string=c.string,
        ))
    out = np.clip(raw, lo, hi)
    return (out.astype(np.int64) if units == "ticks" else out), warnings
