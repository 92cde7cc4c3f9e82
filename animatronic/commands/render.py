"""``animatronic render SHOW -o OUT.csv|OUT.fseq``: offline render to servo CSV or FSEQ."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from animatronic.commands.common import add_show_argument, check_span, frame_rate, number, print_warnings, show_time

HELP = "render a show offline to a servo CSV (one column per string) or an FSEQ sequence for FPP/xLights"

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

FSEQ (-o X.fseq, or --format fseq): a sequence file for Falcon Player (FPP) and xLights,
one FPP channel per string (--fseq-bits 8) or two (16, big-endian; the default), in rig
string order from --start-channel (1-based, default 1). Each value is the string's
position in --units ticks or us (default: us for a Maestro bus, else ticks) scaled from
the channel's min..max onto 1..255 or 1..65535; 0 is never written (FPP: "no data").
The step time is 1000/rate ms (the rate must give whole ms); the show's audio file name
goes into the 'mf' header. --fseq-version 2 (default; --compression zstd or none, a
sparse range when --start-channel > 1) or 1 for old players.
In FPP: a PCA9685 (or other servo) output per string, data type "Scaled", 8 or 16 bit,
its min/max pulse widths set to the channel's min_us/max_us.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("render", help=HELP, description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_show_argument(p)
    p.add_argument("-o", "--output", required=True, metavar="OUT", help="CSV or .fseq file to write ('-' for CSV on stdout)")
    p.add_argument("--format", choices=["csv", "fseq"], help="output format (default: from the suffix; .fseq is FSEQ, anything else CSV)")
    p.add_argument("--units", choices=["mm", "ticks", "us", "deg"], help="CSV column units (default: mm); FSEQ: ticks or us")
    fseq = p.add_argument_group("FSEQ")
    fseq.add_argument("--fseq-version", type=int, choices=[1, 2], default=2, help="FSEQ version (default 2; 1 for old players)")
    fseq.add_argument("--compression", choices=["zstd", "none"], default="zstd", help="v2 channel data compression (default zstd)")
    fseq.add_argument("--fseq-bits", type=int, choices=[8, 16], default=16, help="bits per string (default 16: two channels, big-endian)")
    fseq.add_argument("--start-channel", type=int, default=1, metavar="N",
                      help="FPP channel (1-based) of the first string (default 1; v2 writes a sparse range)")
    p.add_argument("--rate", type=frame_rate, metavar="HZ", help="frame rate (default: the show's, usually 100 Hz)")
    p.add_argument("--start", type=show_time, metavar="S", help="first time to write, in seconds")
    p.add_argument("--end", type=show_time, metavar="S", help="last time to write, in seconds")
    p.add_argument("-q", "--quiet", action="store_true", help="no summary line")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from animatronic.csvout import save_csv, time_decimals
    from animatronic.fileio import check_output_path
    from animatronic.commands.progress import render_with_progress
    from animatronic.show import load_show

    show, rig = load_show(args.show)
    to_stdout = args.output == "-"
    if not to_stdout:
        protect = tuple(p for p in (Path(args.show), show.audio_path()) if p is not None)
        out = check_output_path(args.output, protect=protect)
    fmt = args.format or ("fseq" if str(args.output).lower().endswith(".fseq") else "csv")
    if fmt == "fseq":
        return _run_fseq(args, show, rig, None if to_stdout else out)
    result = render_with_progress(show, rig, rate=args.rate, leads=True)
    check_span(args.start, args.end, result.duration, file=args.show)
    args.units = args.units or "mm"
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


def _run_fseq(args: argparse.Namespace, show, rig, out: Path | None) -> int:
    from animatronic.errors import UserError
    from animatronic.fseqout import channel_ranges, encode_channels, save_fseq, step_ms_for
    from animatronic.commands.progress import render_with_progress
    from animatronic.servo import parse_port

    if out is None:
        raise UserError("FSEQ is binary: give a file name, not '-'", where="--output")
    units = args.units or ("us" if parse_port(show.bus.port)[0] == "maestro" else "ticks")
    if units not in ("ticks", "us"):
        raise UserError(f"FSEQ holds servo positions: --units ticks or us, not {units}", where="--units")
    if not 1 <= args.start_channel <= 0xFFFFFF:
        raise UserError(f"--start-channel must be 1..16777215, got {args.start_channel}", where="--start-channel")
    rate = float(args.rate or show.rate)
    step = step_ms_for(rate)
    result = render_with_progress(show, rig, rate=rate, leads=True)
    check_span(args.start, args.end, result.duration, file=args.show)
    frames, values, unit_warnings = result.in_units(units, start=args.start, end=args.end)  # type: ignore[arg-type]  # checked above
    channels = result.channels
    print_warnings(result.warnings + unit_warnings)
    lo, hi = channel_ranges(channels, units)
    data = encode_channels(values, lo, hi, args.fseq_bits)
    audio = show.audio_path()
    size = save_fseq(
        out, data, step_ms=step, version=args.fseq_version, compression=args.compression,
        media=audio.name if audio is not None else None, start_channel=args.start_channel - 1,
    )
    if not args.quiet:
        per = args.fseq_bits // 8
        first = args.start_channel
        comp = "" if args.fseq_version == 1 else f", {args.compression}"
        print(
            f"wrote {args.output}: FSEQ v{args.fseq_version}{comp}, {len(frames)} frames × {data.shape[1]} channels "
            f"(channels {first}–{first + data.shape[1] - 1}: {len(channels)} strings × {args.fseq_bits} bit) at {step} ms, "
            f"units {units}, {size} bytes" + (f", media {audio.name}" if audio is not None else ""),
            file=sys.stderr,
        )
    return 0
