"""``animatronic check SHOW``: validate a show and list its warnings."""

from __future__ import annotations

import argparse

from animatronic.commands.common import add_show_argument, print_warnings

HELP = "validate a show and print its warnings (exit 0 if usable, 2 if not)"

DESCRIPTION = """\
Load SHOW, validate every key against the format and the rig, render it, and print
every warning: strings asked for more travel, speed or force than the rig allows (with
the track, string and time span), channel limits, and an audio file whose content no
longer matches the hash in the show. Exit status 0 when the show is usable (even with
warnings), 2 when it is not.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("check", help=HELP, description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_show_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from animatronic.commands.progress import render_progress
    from animatronic.pipeline import check_show
    from animatronic.show import load_show

    show, rig = load_show(args.show)
    with render_progress(show) as bar:
        result = check_show(show, rig, progress=bar)  # the same checker as the editor's live warnings
    n = print_warnings(result.warnings, file=None)
    tracks = len(show.tracks)
    print(
        f"{args.show}: ok — {result.duration:.2f} s, {tracks} track{'s' * (tracks != 1)}, "
        f"rig {rig.name!r} ({len(rig.strings)} strings), {n} warning{'s' * (n != 1)}"
    )
    return 0
