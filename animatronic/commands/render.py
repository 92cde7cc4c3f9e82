"""``animatronic render SHOW -o OUT.csv``: offline render to servo CSV."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from animatronic.commands.common import add_show_argument, check_span, nonneg_float, positive_float, print_warnings

HELP = "render a show offline to a servo CSV (one column per string)"

DESCRIPTION = """\
Render every track of SHOW on the frame grid and write one CSV row per frame:
a header row 'time_s,<string>,...' (a..i for the head rig), then t = 0 .. end of the
audio (or of the last keyframe). Tracks are mixed through the rig, clamped to each
string's travel and speed, then converted to the units asked for:

  mm     string pull in millimetres (0 = slack rest pose)
  ticks  Dynamixel position, zero + direction x pull / (2 pi r) x 4096, clamped to min..max
  us     servo pulse width, zero_us + direction x pull x us_per_mm, clamped to min_us..max_us
  deg    servo horn angle from the channel's zero, direction x pull / r

Warnings (clamped travel, speed or force, audio changed) go to stderr.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("render", help=HELP, description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_show_argument(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT.csv", help="CSV file to write ('-' for stdout)")
    p.add_argument("--units", choices=["mm", "ticks", "us", "deg"], default="mm", help="column units (default: mm)")
    p.add_argument("--rate", type=positive_float, metavar="HZ", help="frame rate (default: the show's, usually 100 Hz)")
    p.add_argument("--start", type=nonneg_float, metavar="S", help="first time to write, in seconds")
    p.add_argument("--end", type=nonneg_float, metavar="S", help="last time to write, in seconds")
    p.add_argument("-q", "--quiet", action="store_true", help="no summary line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from animatronic.csvout import save_csv, time_decimals
    from animatronic.fileio import check_output_path
    from animatronic.commands.progress import render_progress
    from animatronic.pipeline import render_show
    from animatronic.show import load_show

    show, rig = load_show(args.show)
    to_stdout = args.output == "-"
    if not to_stdout:
        protect = tuple(p for p in (Path(args.show), show.audio_path()) if p is not None)
        out = check_output_path(args.output, protect=protect)
    with render_progress(show) as bar:
        result = render_show(show, rig, rate=args.rate, progress=bar)
    check_span(args.start, args.end, result.duration, file=args.show)
    frames, values, unit_warnings = result.in_units(args.units, start=args.start, end=args.end)
    print_warnings(result.warnings + unit_warnings)

    decimals = {"mm": 4, "ticks": 0, "us": 2, "deg": 3}[args.units]
    header = ["time_s", *frames.strings]
    columns = [frames.t, *values.T]
    decs = [time_decimals(frames.rate)] + [decimals] * len(frames.strings)
    save_csv("-" if to_stdout else out, header, columns, decs)
    if not args.quiet:
        span = f"{frames.t[0]:.2f}–{frames.t[-1]:.2f} s" if len(frames) else "empty"
        dest = "stdout" if to_stdout else str(args.output)
        print(
            f"wrote {dest}: {len(frames)} frames × {len(frames.strings)} strings at {frames.rate:g} Hz ({span}), units {args.units}",
            file=sys.stderr,
        )
    return 0
