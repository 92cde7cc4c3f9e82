"""The one way from a show to frames in any unit: duration, generated tracks, render,
unit conversion.

Commands (``render``, ``check``, ``info``, ``play``, the editor, ``simulate``) call
:func:`render_show` (and :meth:`RenderResult.in_units`) instead of wiring the stages
themselves, so every one of them sees the same frames.

Layers: the pipeline sits above the core (show, rig, curves, render) and the audio
layer: it is what joins a show to the audio's features and the generators (pure
functions of features and parameters). Long analyses report progress through the
``progress`` callback; drawing it is the command's business.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from animatronic.errors import ShowWarning, UserError
from animatronic.render import Frames, Units, channels_for, frame_times, render, to_units
from animatronic.rig import Rig
from animatronic.show.file import generator_params, located_error
from animatronic.show.model import Channel, Show

__all__ = ["show_duration", "audio_warnings", "generated_values", "render_show", "check_show", "RenderResult", "channels_for",
           "Progress", "apply_leads"]

#: ``progress(seconds_done, seconds_total)`` while the audio is analysed.
Progress = Callable[[float, float], None]


def show_duration(show: Show) -> float:
    """Length of a show in seconds: its explicit ``duration``, else the audio's length,
    else the last keyframe.

    Raises
    ------
    UserError
        The audio file is missing or unreadable, or there is nothing to time the show by.
    """
    if show.duration is not None:
        return _within_limit(show, show.duration, "duration", "the show's duration")
    path = show.audio_path()
    if path is not None:
        from animatronic.audio.info import audio_info

        try:
            d = audio_info(path).duration
        except UserError as exc:
            raise UserError(f"{exc.message}: {exc.file}", file=show.path, where="audio.path") from None
        return _within_limit(show, d, "audio.path", f"the audio ({path.name})")
    last = show.last_key_time()
    if last <= 0:
        raise UserError("the show has no audio, no duration and no keyframes: nothing to render", file=show.path)
    i, tr = max(enumerate(show.tracks), key=lambda it: it[1].last_key_time())
    return _within_limit(show, last, f"tracks[{i}].keys[{len(tr.keys) - 1}]", f"the last keyframe (track {tr.name!r})")


def _within_limit(show: Show, seconds: float, where: str, what: str) -> float:
    from animatronic.limits import MAX_DURATION_S

    if seconds > MAX_DURATION_S:
        raise UserError(f"{what} is at {seconds:g} s; the longest show is {MAX_DURATION_S:g} s ({MAX_DURATION_S / 3600:g} hours)",
                        file=show.path, where=where)
    return seconds


def check_frames(show: Show, duration: float, rate: float) -> None:
    """Refuse a render that would hold more than :data:`~animatronic.limits.MAX_FRAMES`
    frames (a long show at a high rate), before anything is allocated."""
    from animatronic.limits import MAX_FRAMES

    n = int(duration * rate) + 1
    if n > MAX_FRAMES:
        raise UserError(
            f"{duration:g} s at {rate:g} Hz is {n} frames; the limit is {MAX_FRAMES - 1} "
            f"(a lower --rate, or a shorter show)", file=show.path,
        )


def audio_warnings(show: Show) -> list[ShowWarning]:
    """A warning when the audio's content no longer matches the hash in the show."""
    path = show.audio_path()
    if path is None or not show.audio_sha256 or not os.path.exists(path):  # no OSError for a long name
        return []
    from animatronic.fileio import file_sha256

    actual = file_sha256(path)
    if actual != show.audio_sha256:
        return [ShowWarning(
            f"audio {show.audio!r} has changed since the show was made (sha256 {actual[:12]}…, "
            f"show says {show.audio_sha256[:12]}…); generated tracks follow the new audio",
            kind="hash",
        )]
    return []


def generated_values(show: Show, rig: Rig, t: np.ndarray, *, progress: Progress | None = None) -> dict[str, np.ndarray]:
    """Generator output of every generated, unmuted track of ``show`` on the frame grid ``t``.

    Parameters
    ----------
    show : Show
    rig : Rig
    t : np.ndarray, shape=(n,)
        Frame times in seconds (``i / rate``).
    progress : callable, optional
        ``progress(seconds_done, seconds_total)`` while the audio is analysed (cache miss).

    Returns
    -------
    dict of str to np.ndarray, shape=(n,)
        Track name → values in the track's control units (a raw-string track gets
        millimetres: the 0..1 gesture times the string's travel).

    Raises
    ------
    UserError
        A bad generator kind or parameter (naming ``tracks[i].generator.<param>``), or
        missing / unreadable audio.
    """
    jobs = [(i, tr, generator_params(show, i)) for i, tr in enumerate(show.tracks) if tr.generator is not None and not tr.mute]
    if not jobs:
        return {}
    path = show.audio_path()
    if path is None:
        raise located_error(show, ("tracks", jobs[0][0], "generator"), f"track {jobs[0][1].name!r} is generated from audio, but the show has no [audio] path")
    # Imported here: librosa and numba take a second to import, and most commands never need them.
    from animatronic.audio.cache import cached_features
    from animatronic.audio.generators import GENERATORS, mouth_classes, on_grid

    try:
        features = cached_features(path, progress=progress)
    except UserError as exc:
        raise UserError(exc.message, file=exc.file or path, where=exc.where or f"audio.path = {show.audio!r}", line=exc.line) from None

    classes: dict[str, np.ndarray] = {}
    out: dict[str, np.ndarray] = {}
    for i, tr, params in jobs:
        assert tr.generator is not None
        source = str(params.get("phonemes", "features"))
        if source not in classes:
            try:
                classes[source] = mouth_classes(features, source, folder=show.folder, audio=path, transcript=show.transcript_path(), progress=progress)
            except UserError as exc:
                raise UserError(exc.message, file=exc.file or show.path, where=exc.where or f"tracks[{i}].generator.phonemes", line=exc.line) from None
        values = GENERATORS[tr.generator.kind](features, params, classes[source])
        v = on_grid(values, features, t, params["lead_ms"])
        if tr.string is not None:
            v = np.clip(v, 0.0, None) * rig.strings[tr.string].travel_mm
        out[tr.name] = v
    return out


@dataclass
class RenderResult:
    """A rendered show.

    Attributes
    ----------
    frames : Frames
        Pulls in mm per string.
    duration : float
    warnings : list of ShowWarning
        Audio hash, keys past the end, travel/speed/force limits.
    channels : list of Channel
        One per rig string, in rig order (the show's, or a default one).
    """

    frames: Frames
    duration: float
    warnings: list[ShowWarning] = field(default_factory=list)
    channels: list[Channel] = field(default_factory=list)

    def in_units(self, units: Units, *, start: float | None = None, end: float | None = None) -> tuple[Frames, np.ndarray, list[ShowWarning]]:
        """The frames from ``start`` to ``end`` (s) in a servo unit.

        Returns
        -------
        frames : Frames
            The span's frames (mm).
        values : np.ndarray, shape=(n, n_strings)
            In ``units`` (see :func:`animatronic.render.to_units`).
        warnings : list of ShowWarning
            Positions clamped to a channel's limits.
        """
        frames = self.frames.slice(start, end) if start is not None or end is not None else self.frames
        values, warnings = to_units(frames, self.channels, units)
        return frames, values, warnings


def render_show(
    show: Show, rig: Rig, *, rate: float | None = None, check_hash: bool = True, progress: Progress | None = None,
    generated: Mapping[str, np.ndarray] | None = None, duration: float | None = None, leads: bool = False,
) -> RenderResult:
    """Render a loaded show: duration → generators → frames.

    Parameters
    ----------
    leads : bool
        Apply each channel's ``lead_ms`` (:func:`apply_leads`): what the servos are sent
        (``render``, ``play``, ``simulate``). Without it the frames are the show's timing
        as the audio asks for it (``check``, ``info``, the editor's picture, and the
        reference ``analyse`` measures the motion's lag against).
    progress : callable, optional
        ``progress(seconds_done, seconds_total)`` while the audio is analysed.
    generated : mapping of track name to np.ndarray, optional
        Generator output already computed on the show's frame grid (the editor keeps it
        while you edit); without it the generators run.
    duration : float, optional
        The show's length, when already known.

    Returns
    -------
    RenderResult
        The frames, every warning (audio hash, limits) and the channels.
    """
    duration = show_duration(show) if duration is None else duration
    rate = float(rate or show.rate)
    check_frames(show, duration, rate)
    t = frame_times(duration, rate)
    gen = generated_values(show, rig, t, progress=progress) if generated is None else generated
    frames = render(show, rig, duration=duration, rate=rate, generated=gen)
    late = [
        ShowWarning(f"track {tr.name!r} has keys after the end of the show ({tr.last_key_time():.2f} s > {duration:.2f} s); "
                    "they are not rendered", kind="keys", start=duration, end=tr.last_key_time())
        for tr in show.tracks if tr.last_key_time() > duration + 1e-9
    ]
    warnings = (audio_warnings(show) if check_hash else []) + late + frames.warnings
    channels = channels_for(show, rig)
    if leads:
        frames = apply_leads(frames, channels)
    return RenderResult(frames=frames, duration=duration, warnings=warnings, channels=channels)


def apply_leads(frames: Frames, channels: list[Channel]) -> Frames:
    """The frames with each string moved ``lead_ms`` earlier (a negative lead: later).

    Frame ``i`` of string ``s`` gets the pull the show has at ``t[i] + lead_s``, linearly
    interpolated between frames (a lead need not be a whole number of frames); before
    the first frame and after the last the pull holds. This comes on top of the bus's
    lead, which ``play`` applies to all strings by sending every frame early.

    Parameters
    ----------
    frames : Frames
    channels : list of Channel
        The channel of each string (:func:`channels_for`); strings without one keep their
        timing.

    Returns
    -------
    Frames
        A new object (the input is not changed) when any lead is non-zero, else ``frames``.
    """
    lead = {ch.string: ch.lead_ms / 1000.0 for ch in channels if ch.lead_ms}
    if not lead or len(frames) == 0:
        return frames
    pulls = frames.pulls.copy()
    for j, sid in enumerate(frames.strings):
        if sid in lead:
            pulls[:, j] = np.interp(frames.t + lead[sid], frames.t, frames.pulls[:, j])
    return replace(frames, pulls=pulls)


def check_show(
    show: Show, rig: Rig, *, generated: Mapping[str, np.ndarray] | None = None, duration: float | None = None,
    check_hash: bool = True, progress: Progress | None = None,
) -> RenderResult:
    """What ``animatronic check`` reports: the render's warnings (keys past the end, control
    sums clamped, travel, speed, force) and the channels' limits in servo ticks.

    The editor's live warnings call this with its generated tracks, so they are the very
    warnings ``check`` prints.
    """
    result = render_show(show, rig, generated=generated, duration=duration, check_hash=check_hash, progress=progress)
    _, _, unit_warnings = result.in_units("ticks")
    result.warnings = result.warnings + unit_warnings
    return result
