"""``animatronic regions VIDEO -o frame.png``: a frame with a pixel grid and the regions."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from animatronic.commands.common import number

HELP = "draw a video frame with a pixel grid and the regions, to place region boxes"

DESCRIPTION = """\
Write one frame of VIDEO as a PNG with a labelled pixel grid and, with --regions, every
region box (and the background box) drawn on it with its name. There is no GUI: open the
picture, read the coordinates off the grid, and write them into the regions file as
box = [x, y, width, height] (x to the right, y down, from the top-left corner).
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("regions", help=HELP, description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("video", metavar="VIDEO", help="the video")
    p.add_argument("--frame", type=number(0, 10**9, integer=True), default=0, metavar="N", help="frame number, from 0 (default: 0)")
    p.add_argument("--regions", metavar="R.toml", help="regions file to draw")
    p.add_argument("--grid", type=number(4, 10_000, integer=True), default=None, metavar="PX",
                   help="grid spacing in pixels (default: about 16 lines across)")
    p.add_argument("-o", "--output", required=True, metavar="frame.png", help="PNG file to write")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from animatronic.analysis.drawing import draw_regions
    from animatronic.analysis.regions import load_regions
    from animatronic.analysis.video import open_video, read_frame
    from animatronic.errors import UserError
    from animatronic.fileio import atomic_write_bytes, check_output_path

    out = check_output_path(args.output, protect=(Path(args.video),))
    if out.suffix.lower() != ".png":
        raise UserError("expected a .png file name", file=out)
    if args.frame < 0:
        raise UserError(f"--frame {args.frame}: frames count from 0")
    info = open_video(args.video)
    regions = note = None
    if args.regions:
        regions, note = load_regions(args.regions).fit_to(info.width, info.height)
    frame = read_frame(info, args.frame)
    png = draw_regions(frame, regions, grid=args.grid or None, title=f"{info.path.name} frame {args.frame}")
    atomic_write_bytes(out, png)
    if note:
        print(f"note: {note}", file=sys.stderr)
    n = len(regions) if regions else 0
    print(f"wrote {out}: frame {args.frame} of {info.path.name} ({info.width}x{info.height})"
          + (f" with {n} regions" if n else ""), file=sys.stderr)
    return 0
