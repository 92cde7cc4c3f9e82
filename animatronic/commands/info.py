"""``animatronic info SHOW``: what a show holds and what it asks of each string."""

from __future__ import annotations

import argparse

from animatronic.commands.common import add_show_argument, print_warnings

HELP = "describe a show: duration, tracks, strings, channels, per-string summary"

DESCRIPTION = """\
Print the show's audio, rig and duration; its tracks (target, keys, generator, gain,
mute); and for every string its servo channel and what the rendered show asks of it:
largest and mean pull, peak speed and peak tension (the paper's K Z = dF), and the
servo position range in ticks.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("info", help=HELP, description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    add_show_argument(p)
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np
    from rich.console import Console
    from rich.table import Table

    from animatronic.commands.progress import render_with_progress
    from animatronic.show import load_show

    show, rig = load_show(args.show)
    result = render_with_progress(show, rig)
    frames, ticks, unit_warnings = result.in_units("ticks")
    channels = result.channels
    from rich.text import Text

    from animatronic.errors import one_line

    # Titles, names and paths are the user's text: never rich markup ("[/]" would raise).
    console = Console(highlight=False, markup=False)
    if not console.is_terminal:
        console.width = max(console.width, 120)

    console.print(Text(one_line(str(args.show)), style="bold") + (f" — {one_line(show.title)}" if show.title else ""))
    audio = "none"
    audio_path = show.audio_path()
    if audio_path is not None:
        from animatronic.audio.info import audio_info

        ai = audio_info(audio_path)
        audio = f"{show.audio} ({ai.samplerate} Hz, {ai.channels} ch, {ai.duration:.2f} s)"
    console.print(f"audio:    {audio}")
    console.print(f"rig:      {rig.name} ({len(rig.strings)} strings, controls: {', '.join(rig.controls)})")
    console.print(f"duration: {result.duration:.2f} s, {len(frames)} frames at {frames.rate:g} Hz")
    console.print(f"bus:      {show.bus.port} at {show.bus.baud} baud, lead {show.bus.lead_ms:g} ms")

    tt = Table(title="tracks", title_justify="left")
    for col in ("track", "drives", "keys", "generator", "gain", "mute"):
        tt.add_column(col)
    for tr in show.tracks:
        tt.add_row(
            tr.name, tr.target, str(len(tr.keys)), tr.generator.kind if tr.generator else "",
            f"{tr.gain:g}", "muted" if tr.mute else "",
        )
    console.print(tt)

    st = Table(title="strings", title_justify="left")
    leads = any(ch.lead_ms for ch in channels)  # the column only where a string has its own lead
    cols = ("string", "id", "zero", "dir", "r mm", "travel mm", "max mm", "mean mm", "peak mm/s", "peak N", "ticks")
    for col in cols + (("lead ms",) if leads else ()):
        st.add_column(col, justify="right" if col not in ("string",) else "left")
    speed = np.abs(np.diff(frames.pulls, axis=0)) * frames.rate if len(frames) > 1 else np.zeros((1, len(rig.strings)))
    force = rig.tension(frames.pulls)
    for j, sid in enumerate(frames.strings):
        ch = channels[j]
        s = rig.strings[sid]
        configured = "" if sid in show.channels else "*"
        st.add_row(
            sid, f"{ch.id}{configured}", f"{ch.zero:g}", f"{ch.direction:+d}", f"{ch.spool_radius_mm:g}",
            f"{s.travel_mm:g}", f"{frames.pulls[:, j].max():.2f}", f"{frames.pulls[:, j].mean():.2f}",
            f"{speed[:, j].max():.1f}", f"{force[:, j].max():.2f}", f"{ticks[:, j].min()}..{ticks[:, j].max()}",
            *((f"{ch.lead_ms:g}",) if leads else ()),
        )
    console.print(st)
    if any(sid not in show.channels for sid in rig.strings):
        console.print("* no channel in the show: default channel (id = position, zero 2048)")
    print_warnings(result.warnings + unit_warnings)
    return 0
