"""The whole analysis of one video: motion per region → tables, windows, lag against a show."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from animatronic.analysis.correlate import LagEstimate, correlation_matrix, estimate_lag, frame_velocity
from animatronic.analysis.flow import CROP_PRESET, DEFAULT_PRESET, MotionSignals, auto_preset, crop_fraction, measure_motion
from animatronic.analysis.regions import COMPONENTS, Regions
from animatronic.analysis.video import VideoInfo
from animatronic.errors import UserError
from animatronic.render import Frames

__all__ = ["WindowTable", "RegionLag", "Analysis", "analyse", "frame_span", "commanded_pulls"]


@dataclass
class WindowTable:
    """Correlation tables over one time window (one of the paper's table 2 (b)–(g))."""

    start: float
    end: float
    rows: int
    tables: dict[str, np.ndarray]


@dataclass
class RegionLag:
    region: str
    string: str
    component: str
    estimate: LagEstimate | None


@dataclass
class Analysis:
    """Everything ``analyse`` measured.

    Attributes
    ----------
    video : VideoInfo
    regions : Regions
        As fitted to the video.
    signals : MotionSignals
    tables : dict of str to np.ndarray, shape=(n_regions, n_regions)
        Correlation over the whole span, per component (``vy``, ``vx``, ``magnitude``).
    windows : list of WindowTable
    lags : list of RegionLag
        One per region with a ``string``, when a show was given.
    pulls : dict of str to np.ndarray, shape=(m + 1,)
        Commanded pull (mm) of every string used, at the frames read.
    """

    video: VideoInfo
    regions: Regions
    signals: MotionSignals
    tables: dict[str, np.ndarray]
    windows: list[WindowTable] = field(default_factory=list)
    lags: list[RegionLag] = field(default_factory=list)
    pulls: dict[str, np.ndarray] = field(default_factory=dict)
    method: str = "dis"
    preset: str = DEFAULT_PRESET
    camera_removed: bool = True
    notes: list[str] = field(default_factory=list)


def frame_span(info: VideoInfo, start: float | None, end: float | None) -> tuple[int, int | None]:
    """First and last frame index for ``--start`` / ``--end`` seconds.

    Raises
    ------
    UserError
        ``start`` after the end of the video, or ``end`` not after ``start``.
    """
    first = 0 if start is None else int(np.ceil(start * info.fps - 1e-9))
    last = None if end is None else int(np.floor(end * info.fps + 1e-9))
    if start is not None and end is not None and end <= start:
        raise UserError(f"--end {end:g} s must be after --start {start:g} s")
    if first > info.frame_count - 2 and info.frame_count > 1:
        raise UserError(
            f"--start {start:g} s is at or after the end of the video ({info.duration:.2f} s, {info.frame_count} frames)",
            file=info.path,
        )
    return first, last


def commanded_pulls(frames: Frames, strings: Sequence[str], times: np.ndarray) -> dict[str, np.ndarray]:
    """Pull (mm) of each string at ``times`` (show clock), linearly interpolated."""
    col = {s: j for j, s in enumerate(frames.strings)}
    return {s: np.interp(times, frames.t, frames.pulls[:, col[s]]) for s in strings}


def _check_show(frames: Frames, duration: float, regions: Regions, info: VideoInfo, last_time: float,
                offset: float, show_name: str) -> None:
    for r in regions.regions:
        if r.string is not None and r.string not in frames.strings:
            raise UserError(
                f"string {r.string!r} is not in the show's rig (strings {', '.join(frames.strings)})",
                file=regions.path, where=f"regions.{r.name}.string",
            )
    if last_time + offset > duration + 0.5 / info.fps:
        raise UserError(
            f"the show lasts {duration:.2f} s but the video runs to {last_time:.2f} s"
            + (f" (show time {last_time + offset:.2f} s)" if offset else "")
            + "; analyse a shorter span with --end, or give the show that was filmed",
            file=show_name,
        )


#: A region whose motion between frames is below this (px, standard deviation) is what
#: lossy video keeps only in part.
SMALL_MOTION_PX = 0.3


def _small_motion_note(info: VideoInfo, sig: MotionSignals) -> list[str]:
    """Why the table of a lossy video can be off: its small motions (said with figures)."""
    if not info.modern_codec or len(sig) < 2:
        return []
    per_frame = np.hypot(sig.vx, sig.vy).std(axis=0) / sig.fps
    small = [f"{n} {v:.2f}" for n, v in zip(sig.names, per_frame) if v < SMALL_MOTION_PX]
    if not small:
        return []
    try:
        bpp = info.path.stat().st_size * 8 / max(info.duration * info.width * info.height * info.fps, 1.0)
        rate = f" at {bpp:.3f} bits per pixel"
    except OSError:
        rate = ""
    return [f"regions moving less than {SMALL_MOTION_PX} px between frames (std, px): {', '.join(small)}: "
            f"{info.codec or 'this'} video{rate} keeps only part of such motions from frame to frame (the "
            "encoder smears them over neighbouring frames), so their correlations with fast-moving regions can be "
            "off by 0.1-0.2 (the README's limits); record lossless or at a higher bitrate for tables within 0.05"]


def analyse(
    info: VideoInfo,
    regions: Regions,
    *,
    method: str = "dis",
    preset: str = "auto",
    start: float | None = None,
    end: float | None = None,
    windows: Sequence[tuple[float, float]] = (),
    frames: Frames | None = None,
    show_duration: float | None = None,
    show_name: str = "<show>",
    show_offset: float = 0.0,
    component: str = "vy",
    max_lag_ms: float = 1000.0,
    scale: float = 1.0,
    remove_camera: bool = True,
    camera: str = "similarity",
    normalise: bool = True,
    deinterlace: bool = True,
    track: bool = False,
    track_every: int = 15,
    on_frame: Callable[[int], None] | None = None,
) -> Analysis:
    """Measure region motion in a video and everything derived from it.

    Parameters
    ----------
    info : VideoInfo
    regions : Regions
        Already fitted to the video (:meth:`Regions.fit_to`).
    method, preset : str
        Optical flow (see :func:`animatronic.analysis.flow.make_flow`); ``preset="auto"``
        picks by the codec (:func:`animatronic.analysis.flow.auto_preset`).
    start, end : float, optional
        Span of the video to analyse, seconds.
    windows : sequence of (start, end)
        Extra tables over these spans (seconds of video).
    frames : Frames, optional
        The rendered show the robot was playing; enables the lag estimates.
    show_duration : float, optional
        The show's length (required with ``frames``).
    show_offset : float
        Show time at the video's first frame.
    component : {"vy", "vx", "magnitude"}
        Default component of the lag estimates (a region's own ``component`` wins).
    max_lag_ms : float
        Largest lag searched either way.
    track : bool
        Boxes follow their patch (``follow="track"`` of :func:`measure_motion`).
    scale, remove_camera, camera, normalise, deinterlace, track_every, on_frame
        See :func:`animatronic.analysis.flow.measure_motion`.
    """
    first, last = frame_span(info, start, end)
    if frames is not None:
        last_frame = info.frame_count - 1 if last is None else min(last, info.frame_count - 1)
        _check_show(frames, float(show_duration if show_duration is not None else frames.t[-1]), regions, info,
                    last_frame / info.fps, show_offset, show_name)
    chosen: str | None = None
    if preset == "auto":
        covered = crop_fraction(regions, info.width, info.height, scale=scale)
        preset = auto_preset(info.modern_codec, covered)
        if info.modern_codec and method == "dis":
            chosen = (f"lossy {info.codec or 'compressed'} video: DIS preset '{preset}' on the whole frame "
                      "(region crops read the encoder's artefacts as motion)")
        elif preset != CROP_PRESET and method == "dis":
            chosen = (f"DIS preset '{preset}' on the whole frame, not on crops round the regions: the crops would "
                      f"cover {covered:.1f}× the frame's pixels (many or big regions), slower than the whole frame")
    sig = measure_motion(info, regions, method=method, preset=preset, first=first, last=last, scale=scale,
                         remove_camera=remove_camera, camera=camera, normalise=normalise, deinterlace=deinterlace,
                         follow="track" if track else None, track_every=track_every, on_frame=on_frame)
    t0, t1 = float(sig.frame_times[0]), float(sig.frame_times[-1])
    if frames is not None:  # the header may have undercounted: check what was read
        _check_show(frames, float(show_duration if show_duration is not None else frames.t[-1]), regions, info,
                    t1, show_offset, show_name)

    tables = {c: correlation_matrix(sig.component(c)) for c in COMPONENTS}
    wins = []
    for ws, we in windows:
        mask = sig.window(ws, we)
        if mask.sum() < 3:
            raise UserError(
                f"--window {ws:g}:{we:g} holds {int(mask.sum())} frame pairs of the analysed span "
                f"{t0:.2f}–{t1:.2f} s; need at least 3"
            )
        wins.append(WindowTable(ws, we, int(mask.sum()), {c: correlation_matrix(sig.component(c)[mask]) for c in COMPONENTS}))

    out = Analysis(video=info, regions=regions, signals=sig, tables=tables, windows=wins, method=method,
                   preset=preset, camera_removed=remove_camera)
    out.notes.extend(([chosen] if chosen else []) + sig.notes + _small_motion_note(info, sig))
    if frames is not None:
        used = list(dict.fromkeys(r.string for r in regions.regions if r.string))
        out.pulls = commanded_pulls(frames, used, sig.frame_times + show_offset)
        # Cross-correlation needs evenly spaced rows: a video with a variable frame rate is
        # resampled to an even grid (motion and command alike), so that a dropped frame
        # does not shift everything after it by a frame.
        grid, vel, rate = sig.even()
        pulls = out.pulls if sig.regular else commanded_pulls(frames, used, grid + show_offset)
        for j, r in enumerate(regions.regions):
            if not r.string:
                continue
            comp = r.component or component
            cmd_v = frame_velocity(pulls[r.string], rate)
            cmd = np.abs(cmd_v) if comp == "magnitude" else cmd_v
            obs = {"vx": vel[:, j, 0], "vy": vel[:, j, 1]}.get(comp)
            if obs is None:
                obs = np.hypot(vel[:, j, 0], vel[:, j, 1])
            est = estimate_lag(cmd, obs, fps=rate, max_lag_ms=max_lag_ms)
            out.lags.append(RegionLag(r.name, r.string, comp, est))
    return out
