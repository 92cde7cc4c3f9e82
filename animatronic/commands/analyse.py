"""``animatronic analyse VIDEO --regions R.toml -o OUTDIR``: optical-flow tables and lag."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from animatronic.commands.common import number, show_time, video_fps
from animatronic.errors import UserError
from animatronic.limits import MAX_DURATION_S

HELP = "measure region motion in a video by optical flow: correlation tables, lag against a show"

DESCRIPTION = """\
Dense optical flow between every pair of frames (OpenCV DIS by default, Farneback with
--method farneback); for each region of the regions file, the median flow in its box,
minus the camera's motion: a similarity (shift, zoom, roll) fitted by RANSAC to the flow
over the [background] box, or over the frame outside the regions (--camera-model
translation: the median shift; --keep-camera-motion leaves it in); the boxes are carried
with the camera's motion. Each frame is scaled to the mean brightness of the one before it
(LED flicker, auto-exposure; --no-brightness-match turns it off). Frame times are the
container's timestamps (variable frame rate, dropped frames). With --track-regions, each
box follows its patch (median flow inside it, re-anchored by template matching every
--track-every frames) for shows with large turns and nods; the report says how far each
box travelled. Frames are streamed: any length and size of video, 1080p included, in
bounded memory.

Prints the correlation table between regions over the analysed span, and one per
--window, in the layout of the paper's tables 2 and 3, for --component (default vy: the
strings pull vertically; vx, or magnitude for speed). With --show, it also measures for
each region that names a string how long its motion trails the commanded pull: the peak
of the cross-correlation of the two velocities, refined to a fraction of a frame
(positive: motion after the command; the video's first frame is show time --show-offset).

Writes into OUTDIR (created if needed):
  correlation.csv   the table for --component; header row and first column are region names
  report.json       regions, correlation per component (vy, vx, magnitude), windows,
                    frames, fps and, with --show, lag_ms per region
  signals.csv       per frame pair: every region's vx, vy (px/s), the camera's, the pulls
  correlation.png   heat-map with values (one panel per window)
  signals.png       region motion over time, commanded pulls beside it
"""


def _window(text: str) -> tuple[float, float]:
    try:
        a, b = (float(v) for v in text.split(":"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected START:END in seconds such as 2.0:3.5, got {text!r}") from None
    if not (0 <= a < b <= MAX_DURATION_S):
        raise argparse.ArgumentTypeError(f"window {text!r}: need 0 <= START < END <= {MAX_DURATION_S:g} s")
    return a, b


#: Smallest frame side that optical flow is computed on (after --scale).
MIN_FLOW_SIDE = 16


def _scale(text: str) -> float:
    try:
        return number(0.01, 1.0)(text)
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"--scale shrinks frames: expected 0.01 <= F <= 1, got {text!r}") from None


def register(sub: argparse._SubParsersAction) -> None:
    from animatronic.analysis.regions import COMPONENTS

    p = sub.add_parser("analyse", aliases=["analyze"], help=HELP, description=DESCRIPTION,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("video", metavar="VIDEO", help="the video (anything OpenCV's FFmpeg reads: mp4, avi, mkv, mov)")
    p.add_argument("--regions", required=True, metavar="R.toml", help="regions file ([regions.NAME] box = [x, y, w, h])")
    p.add_argument("--show", metavar="SHOW", help="the show the robot played, for the lag of each region's string")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="folder for the report files")
    p.add_argument("--method", choices=["dis", "farneback"], default="dis", help="optical flow (default: dis)")
    p.add_argument("--preset", choices=["auto", "crops", "fine", "noisy", "ultrafast", "fast", "medium"], default="auto",
                   help="DIS settings: auto (default: crops for lossless and MPEG-4 video, ultrafast for H.264/HEVC/VP9/AV1), "
                        "crops (flow on crops around the regions, with variational refinement), fine (whole frame, "
                        "tuned for small boxes), noisy (whole frame, big patches at half resolution: for a noisy "
                        "picture, low light or a high ISO; about 2.5x slower), or OpenCV's ultrafast, fast, medium "
                        "(whole frame)")
    p.add_argument("--component", choices=list(COMPONENTS), default="vy",
                   help="component printed and written to correlation.csv (default: vy)")
    p.add_argument("--window", type=_window, action="append", default=[], metavar="START:END",
                   help="also a table over this span in seconds (repeat for several)")
    p.add_argument("--start", type=show_time, metavar="S", help="analyse from this time (seconds)")
    p.add_argument("--end", type=show_time, metavar="S", help="analyse up to this time (seconds)")
    p.add_argument("--show-offset", type=number(-MAX_DURATION_S, MAX_DURATION_S, unit="s"), default=0.0, metavar="S",
                   help="show time at the video's first frame (default: 0)")
    p.add_argument("--max-lag-ms", type=number(1, 60_000, unit="ms"), default=1000.0, metavar="MS",
                   help="largest lag searched either way (default: 1000)")
    p.add_argument("--fps", type=video_fps, help="frame rate, if the video's header lacks it or is wrong")
    p.add_argument("--scale", type=_scale, default=1.0, metavar="F",
                   help="compute flow on frames shrunk by F (0 < F <= 1), faster for big videos")
    p.add_argument("--keep-camera-motion", action="store_true", help="do not subtract the background's motion")
    p.add_argument("--camera-model", choices=["similarity", "translation"], default="similarity",
                   help="the camera's motion on the background: shift+zoom+roll (default) or shift only")
    p.add_argument("--no-deinterlace", action="store_true",
                   help="measure an interlaced video's frames as they are (woven), not its two fields blended")
    p.add_argument("--no-brightness-match", action="store_true",
                   help="do not scale each frame to the brightness of the one before it")
    p.add_argument("--track-regions", action="store_true",
                   help="boxes follow their patch across the video (large turns and nods)")
    p.add_argument("--track-every", type=lambda t: int(number(1, 10_000, integer=True)(t)), default=15, metavar="N",
                   help="with --track-regions: re-anchor the boxes by template matching every N frames (default: 15)")
    p.add_argument("--no-plots", action="store_true", help="skip correlation.png and signals.png")
    p.add_argument("--tune", action="store_true",
                   help="with --show: then print what 'animatronic tune SHOW --from OUTDIR' would set (nothing written)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar, no printed report")
    p.set_defaults(func=run)


def _outdir(text: str) -> Path:
    from animatronic.fileio import check_output_folder

    return check_output_folder(text)


def run(args: argparse.Namespace) -> int:
    from animatronic.analysis.analyse import analyse, frame_span
    from animatronic.analysis.progress import progress_bar
    from animatronic.analysis.regions import load_regions
    from animatronic.analysis.report import format_report, write_outputs
    from animatronic.analysis.video import open_video

    out = _outdir(args.output)
    if args.tune and not args.show:
        raise UserError("--tune needs --show SHOW: the lags it turns into leads are measured against the show", where="--tune")
    info = open_video(args.video, fps=args.fps)
    if min(info.width, info.height) * args.scale < MIN_FLOW_SIDE:
        raise UserError(f"--scale {args.scale:g} shrinks the {info.width}x{info.height} frames below "
                        f"{MIN_FLOW_SIDE} pixels; use at least {MIN_FLOW_SIDE / min(info.width, info.height):.2f}")
    regions, note = load_regions(args.regions).fit_to(info.width, info.height)
    for ws, we in args.window:
        if args.start is not None and we < args.start or args.end is not None and ws > args.end:
            raise UserError(f"--window {ws:g}:{we:g} is outside the analysed span")

    frames = duration = None
    extra = None
    if args.show:
        from animatronic.commands.common import print_warnings
        from animatronic.show import load_show

        show, rig = load_show(args.show)
        from animatronic.commands.progress import render_with_progress

        result = render_with_progress(show, rig)
        print_warnings(w for w in result.warnings if w.kind == "hash")
        frames, duration = result.frames, result.duration
        # The leads the show had (the video was presumably made with them): 'tune' adds the
        # measured lag to these, so tuning twice from one report does not add it twice.
        extra = {"leads_ms": {"bus": show.bus.lead_ms, **{ch.string: ch.lead_ms for ch in result.channels}}}

    first, last = frame_span(info, args.start, args.end)
    last = info.frame_count - 1 if last is None else min(last, info.frame_count - 1)
    with progress_bar(f"optical flow ({args.method})", total=max(last - first + 1, 1), quiet=args.quiet) as advance:
        a = analyse(
            info, regions, method=args.method, preset=args.preset, start=args.start, end=args.end,
            windows=args.window, frames=frames, show_duration=duration, show_name=args.show or "<show>",
            show_offset=args.show_offset, component=args.component, max_lag_ms=args.max_lag_ms,
            scale=args.scale, remove_camera=not args.keep_camera_motion, camera=args.camera_model,
            normalise=not args.no_brightness_match, deinterlace=not args.no_deinterlace, track=args.track_regions,
            track_every=args.track_every,
            on_frame=lambda i: advance(1),
        )
    if note:
        a.notes.append(note)
    if args.scale != 1.0:
        a.notes.append(f"flow computed on frames scaled by {args.scale:g}")
    made = not os.path.exists(out)
    out.mkdir(exist_ok=True)
    try:
        from animatronic.fileio import all_or_nothing

        with all_or_nothing(own=True):  # renamed here: --tune reads report.json back
            written = write_outputs(a, out, component=args.component, show=args.show, plots=not args.no_plots, extra=extra)
    except BaseException:
        if made:
            try:
                out.rmdir()  # a folder we made, left empty by a failed write: gone too
            except OSError:
                pass
        raise
    if not args.quiet:
        print(format_report(a, component=args.component))
        print(f"wrote {', '.join(str(p) for p in written)}", file=sys.stderr)
    if args.tune and not args.quiet:
        from animatronic.commands.tune import format_plan
        from animatronic.tune import load_report, plan_tune

        if not any(lag.estimate is not None for lag in a.lags):
            print("--tune: no region with a string moved with its command: nothing to tune", file=sys.stderr)
            return 0
        report, data = load_report(out)
        plan = plan_tune(show, rig, report, data)
        print()
        print(format_plan(plan, args.show))
        if plan.changes():
            print(f"to set these leads: animatronic tune {args.show} --from {out} --write", file=sys.stderr)
    return 0
