"""``animatronic rig [NAME|FILE]``: the strings and controls of a rig."""

from __future__ import annotations

import argparse

HELP = "show a rig's strings (travel, stiffness, limits) and controls (mixing table)"

DESCRIPTION = """\
Print a rig: every string with its travel (mm), stiffness k (N/mm), tension at full
travel by the paper's spring model K Z = dF, force and speed limits; every control with
its range and the mm of pull it gives each string per unit. Without an argument, list
the built-in rigs. A rig file is TOML (format = "animatronic-rig/1"); see
animatronic/rigs/head.rig and shows/bunny.rig.
"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("rig", help=HELP, description=DESCRIPTION, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("rig", nargs="?", metavar="NAME|FILE", help="built-in rig name (head) or path of a .rig file")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from animatronic.rig import builtin_rigs, load_rig

    from rich.text import Text

    # A rig file's names and descriptions are the user's text: never rich markup.
    console = Console(highlight=False, markup=False)
    if not console.is_terminal:
        console.width = max(console.width, 120)
    if args.rig is None:
        for name in builtin_rigs():
            r = load_rig(name)
            console.print(f"{name}: {r.description} — strings {', '.join(r.strings)}; controls {', '.join(r.controls)}")
        return 0
    rig = load_rig(args.rig)
    console.print(Text(rig.name, style="bold") + f" — {rig.description}")
    st = Table(title="strings", title_justify="left")
    for col in ("string", "travel mm", "k N/mm", "N at full travel", "max N", "max mm/s", "attached to"):
        st.add_column(col, justify="left" if col in ("string", "attached to") else "right")
    for s in rig.strings.values():
        full = s.preload_n + s.stiffness_n_per_mm * s.travel_mm
        flag = " (!)" if full > s.max_force_n else ""
        st.add_row(s.id, f"{s.travel_mm:g}", f"{s.stiffness_n_per_mm:g}", f"{full:.2f}{flag}", f"{s.max_force_n:g}", f"{s.max_speed_mm_s:g}", s.description)
    console.print(st)
    ct = Table(title="controls (mm of pull per unit)", title_justify="left")
    for col in ("control", "range", "rest", "+ side", "- side", "what"):
        ct.add_column(col)
    for c in rig.controls.values():
        ct.add_row(
            c.name, f"{c.lo:g}..{c.hi:g}", f"{c.rest:g}",
            ", ".join(f"{s} {k:g}" for s, k in c.positive.items()),
            ", ".join(f"{s} {k:g}" for s, k in c.negative.items()),
            c.description,
        )
    console.print(ct)
    if any(s.preload_n + s.stiffness_n_per_mm * s.travel_mm > s.max_force_n for s in rig.strings.values()):
        console.print("(!) full travel would pull harder than the string's force limit; check warns when a show gets there")
    return 0
