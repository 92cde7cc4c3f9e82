"""``animatronic simulate SHOW -o preview.mp4``: a synthetic video of the head moving."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from animatronic.commands.common import add_show_argument, number, print_warnings, seed, video_fps
from animatronic.errors import UserError
from animatronic.limits import MAX_DELAY_MS, MAX_VIDEO_PIXEL_FRAMES, MAX_VIDEO_SIZE

HELP = "render a synthetic front view of the head moving as the show commands"

DESCRIPTION = """\
Draw the head from the front — a stack of 50 slices as a layered outline, with eyes,
brows, nose and mouth — moving as SHOW commands: the mouth opens with string e, the
forehead comes down with a+b, nods (b−a), tilts (d−c) and turns (f+i−g−h). A fine speckle
on the slices and a textured backdrop give optical flow something to hold, so the video
is both a preview without a robot and a test video with a known answer for 'analyse'.

Beside the video it writes OUT.regions.toml (or --regions-out) with the six face regions
of the paper's Fig. 16 (F, LE, RE, N, M, C), the strings that drive them, and a
background box. Left and right are the robot's: LE is on the right of the picture.

--delay-ms makes the motion trail the show (frame k shows the pose at k/fps − delay),
as a slow servo or a stretchy string would; 'analyse --show' should measure it back.
One delay for all strings (--delay-ms 120), one per string (--delay-ms e=150,b=80:
the others 0), or both (--delay-ms 100,e=150: e 150 ms, the others 100). The simulated
robot is played as 'play' plays it: the show's bus.lead_ms and each channel's lead_ms
move its frames earlier, so a show tuned by 'animatronic tune' moves on time.
--audio muxes the show's audio in, which needs an ffmpeg program (the one on PATH, or
the one the imageio-ffmpeg package bundles); without one the video is written silent.

--folded couples the slices as the paper's folded head does: brow, jaw and the ears'
pulls spread along the stack (the forehead moves a little when the chin is pulled),
and an ear string squashes its side. Without it each gesture moves only its own part.

Containers: .mp4 (MPEG-4 part 2, 'mp4v'), .avi (MJPG), .mkv (FFV1, lossless).
"""


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT such as 640x480, got {text!r}") from None
    mw, mh = MAX_VIDEO_SIZE
    if w < 64 or h < 64 or w > mw or h > mh:
        raise argparse.ArgumentTypeError(f"frame size {text!r} is outside 64x64 .. {mw}x{mh}")
    if w % 2 or h % 2:
        raise argparse.ArgumentTypeError(f"frame size {text!r}: width and height must be even (video codecs need it)")
    return w, h


def _duration(seconds: float) -> str:
    return f"{seconds:.0f} s" if seconds < 120 else f"{seconds / 60:.0f} min"


_delay = number(-MAX_DELAY_MS, MAX_DELAY_MS, unit="ms")


def delays(text: str) -> float | dict[str, float]:
    """``--delay-ms``: ``120`` (every string), ``e=150,b=80`` (those strings; the others
    0) or ``100,e=150`` (a default, then strings); a dict has the default under ``"*"``."""
    from animatronic.simulate import HEAD_STRINGS

    parts = [p.strip() for p in text.split(",")]
    if len(parts) == 1 and "=" not in parts[0]:
        return _delay(parts[0])
    out: dict[str, float] = {}
    for i, part in enumerate(parts):
        name, eq, value = part.partition("=")
        name = name.strip()
        if not eq:
            if i != 0:
                raise argparse.ArgumentTypeError(f"{text!r}: a delay for all strings comes first (such as 100,e=150), got {part!r}")
            name, value = "*", part
        elif name not in HEAD_STRINGS:
            raise argparse.ArgumentTypeError(f"{text!r}: {name!r} is not a string of the head rig (a–i); "
                                             "expected STRING=MS such as e=150,b=80")
        if name in out:
            raise argparse.ArgumentTypeError(f"{text!r}: string {name!r} is given twice")
        try:
            out[name] = _delay(value.strip())
        except argparse.ArgumentTypeError as exc:
            raise argparse.ArgumentTypeError(f"{name if name != '*' else 'delay'}: {exc}") from None
    return out


def describe_delays(d: float | dict[str, float]) -> str:
    """``100 ms`` or ``e 150, b 80 ms`` (for messages and the regions file)."""
    if not isinstance(d, dict):
        return f"{d:g} ms"
    parts = [f"{d['*']:g}"] if "*" in d else []
    parts += [f"{k} {v:g}" for k, v in d.items() if k != "*"]
    return ", ".join(parts) + " ms"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("simulate", help=HELP, description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_show_argument(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT.mp4", help="video file to write (.mp4, .avi, .mkv)")
    p.add_argument("--fps", type=video_fps, default=30.0, help="frames per second (default: 30)")
    p.add_argument("--size", type=_size, default=(640, 480), metavar="WxH", help="frame size (default: 640x480)")
    p.add_argument("--delay-ms", type=delays, default=0.0, metavar="MS|S=MS,...",
                   help="motion trails the show by this many milliseconds: one for all strings, or per string "
                        "such as e=150,b=80 (default: 0)")
    p.add_argument("--gain", type=number(0, 100, lo_open=True), default=1.0,
                   help="exaggerate the motion (default: 1, true scale for a 150 mm head)")
    p.add_argument("--shake", type=number(0, 100, unit="px"), default=0.0, metavar="PX",
                   help="camera shake: jitter the whole picture by this many pixels (standard deviation)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the textures and the shake (default: 0)")
    p.add_argument("--folded", action="store_true",
                   help="couple the slices as the folded head does: a pull spreads along the stack "
                        "(fitted to the paper's table 3 on the Life of Pi show)")
    p.add_argument("--audio", action="store_true", help="mux the show's audio into the video (needs ffmpeg)")
    p.add_argument("--regions-out", metavar="R.toml", help="where to write the regions (default: OUT.regions.toml)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar or summary")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from animatronic.analysis.regions import dumps_regions
    from animatronic.analysis.video import check_disk_space, estimated_video_bytes, find_ffmpeg, fourcc_for
    from animatronic.pipeline import show_duration
    from animatronic.analysis.progress import progress_bar
    from animatronic.fileio import atomic_write_text, check_output_path
    from animatronic.show import load_show
    from animatronic.simulate import simulate_video

    from animatronic.simulate import HEAD_STRINGS

    show, rig = load_show(args.show)
    if sorted(rig.strings) != list(HEAD_STRINGS):
        raise UserError(
            f"simulate draws the head rig only (strings a–i, as in the paper); rig {rig.name!r} has strings "
            f"{', '.join(rig.strings)}", file=args.show, where="rig",
        )
    protect = tuple(p for p in (Path(args.show), show.audio_path()) if p is not None)
    out = check_output_path(args.output, protect=protect)
    fourcc_for(out)
    regions_path = Path(args.regions_out) if args.regions_out else out.with_name(out.stem + ".regions.toml")
    check_output_path(regions_path, protect=protect + (out,))
    # The size of the job, before any work: pixels × frames, and the disk it needs.
    w, h = args.size
    n = int(show_duration(show) * args.fps + 1e-9) + 1
    if w * h * n > MAX_VIDEO_PIXEL_FRAMES:
        longest = MAX_VIDEO_PIXEL_FRAMES / (w * h * args.fps)
        raise UserError(
            f"{n} frames of {w}x{h} is {w * h * n:.3g} pixels, more than the limit of {MAX_VIDEO_PIXEL_FRAMES:.3g} "
            f"(an hour at 640x480 and 30 fps); at --size {w}x{h} --fps {args.fps:g} the show may last "
            f"{_duration(longest)}: lower --size or --fps", file=args.show)
    check_disk_space(out, estimated_video_bytes(out, size=args.size, frames=n) * (2 if args.audio else 1))

    audio = ffmpeg = None
    if args.audio:
        audio = show.audio_path()
        if audio is None:
            raise UserError("--audio: the show has no audio file", file=args.show)
        if not os.path.exists(audio):
            raise UserError(f"--audio: audio file {str(audio)!r} not found", file=args.show, where="audio.path")
        ffmpeg = find_ffmpeg()
        if ffmpeg is None:
            print("warning: --audio: no ffmpeg program found (install the imageio-ffmpeg package or "
                  "Debian's ffmpeg); writing the video without sound", file=sys.stderr)

    from animatronic.commands.progress import render_with_progress

    # The robot gets what play sends: each string's lead in the frames, the bus's as a time shift.
    result = render_with_progress(show, rig, leads=True)
    print_warnings(result.warnings)
    n = int(result.duration * args.fps + 1e-9) + 1
    with progress_bar(f"simulate {out.name}", total=n, quiet=args.quiet) as advance:
        res = simulate_video(
            result.frames, out, duration=result.duration, fps=args.fps, size=args.size, delay_ms=args.delay_ms,
            lead_ms=show.bus.lead_ms, gain=args.gain, shake_px=args.shake, seed=args.seed, folded=args.folded, audio=audio if ffmpeg else None, ffmpeg=ffmpeg,
            on_frame=lambda k, total: advance(1),
        )
    header = (
        f"Face regions of {out.name}, rendered by 'animatronic simulate' from {Path(args.show).name}\n"
        f"({args.size[0]}x{args.size[1]}, {args.fps:g} fps, delay {describe_delays(args.delay_ms)}). The paper's Fig. 16:\n"
        "F forehead, LE / RE the robot's left / right eye (LE is on the picture's right),\n"
        "N nose, M mouth (below the lips), C cheek. box = [x, y, width, height] in pixels.\n"
        f"Scale: {res.px_per_mm:.3f} px per mm of the 150 mm head (animatronic tune --px-per-mm)."
    )
    atomic_write_text(regions_path, dumps_regions(res.regions, header=header))
    if not args.quiet:
        sound = ", with audio" if res.audio else ""
        print(f"wrote {out}: {res.frames} frames, {res.size[0]}x{res.size[1]} at {res.fps:g} fps "
              f"({result.duration:.2f} s{sound}, {res.px_per_mm:.2f} px/mm); regions in {regions_path}", file=sys.stderr)
    return 0
