"""The one way from a show to frames: duration, generated tracks, render.

Commands (``render``, ``check``, ``info``, ``play``, the editor, ``simulate``) call
:func:`render_show` instead of wiring the stages themselves, so every one of them sees the
same frames.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from animatronic.errors import ShowWarning, UserError
from animatronic.rig import Rig
from animatronic.render import Frames, frame_times, render
from animatronic.show.model import Show

__all__ = ["show_duration", "audio_warnings", "generated_values", "render_show", "RenderResult"]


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
    if path is None or not show.audio_sha256 or not path.exists():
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


def generated_values(show: Show, rig: Rig, t: np.ndarray) -> dict[str, np.ndarray]:
    """Generator output of every generated, unmuted track on the time grid ``t``."""
    tracks = [tr for tr in show.tracks if tr.generator is not None and not tr.mute]
    if not tracks:
        return {}
    # Imported here: librosa and numba take a second to import, and most commands never need them.
    from animatronic.audio.generators import generate_tracks

    return generate_tracks(show, rig, t)


@dataclass
class RenderResult:
    frames: Frames
    duration: float
    warnings: list[ShowWarning] = field(default_factory=list)


def render_show(show: Show, rig: Rig, *, rate: float | None = None, check_hash: bool = True) -> RenderResult:
    """Render a loaded show: duration → generators → frames.

    Returns
    -------
    RenderResult
        The frames and every warning (audio hash, limits).
    """
    duration = show_duration(show)
    rate = float(rate or show.rate)
    check_frames(show, duration, rate)
    t = frame_times(duration, rate)
    gen = generated_values(show, rig, t)
    frames = render(show, rig, duration=duration, rate=rate, generated=gen)
    late = [
        ShowWarning(f"track {tr.name!r} has keys after the end of the show ({tr.last_key_time():.2f} s > {duration:.2f} s); "
                    "they are not rendered", kind="keys")
        for tr in show.tracks if tr.last_key_time() > duration + 1e-9
    ]
    warnings = (audio_warnings(show) if check_hash else []) + late + frames.warnings
    return RenderResult(frames=frames, duration=duration, warnings=warnings)
