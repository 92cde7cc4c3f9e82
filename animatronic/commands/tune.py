"""``animatronic tune SHOW --from REPORT_DIR [--write]``: per-string leads from a video's lags."""

from __future__ import annotations

import argparse
import sys
from typing import Any

from animatronic.commands.common import number

HELP = "set each string's lead from the lags 'analyse --show' measured on a video of the robot"

DESCRIPTION = """\
Close the loop: 'animatronic analyse VIDEO --regions R.toml --show SHOW -o DIR' measures
how long each region's motion trails the string that drives it. 'tune SHOW --from DIR'
turns that into a lead per string, [channels.X] lead_ms (render, play and simulate send
that string's frames this much earlier, on top of bus.lead_ms), and prints a table per
string: measured lag, r, the lead now and the new one, and the region's travel per mm of
commanded pull (fitted on the velocities at the lag).

Nothing is written without --write; then the show is saved atomically and its comments,
layout and number style are kept. A string whose lag is not trusted (|r| < 0.8: other
motion mixes in; at the search limit; no motion) is left alone, and the table says why;
a lead within half a frame of the new one is kept (one video cannot tell better).
The new lead is the lead the video was made with (the report records it) plus the lag,
so running tune twice on one report does not add the lag twice; after a re-recording,
tune again from the new report to check the residual.

With --px-per-mm (the camera's scale at the face: a ruler in the picture, or the head's
height in pixels over its height in mm; 'simulate' prints its own) it also suggests a
gain per string: the gain that would make the face travel what the show commands. Gains
are a suggestion only (a string's pull mixes several tracks): set them on the tracks.
"""

EPILOG = """\
example:
  animatronic simulate talk.show -o v.mp4 --delay-ms e=150,b=80
  animatronic analyse v.mp4 --regions v.regions.toml --show talk.show -o rep
  animatronic tune talk.show --from rep            # the table, nothing written
  animatronic tune talk.show --from rep --write    # set the leads
"""


def _likes(text: str) -> dict[str, str]:
    out: dict[str, str] = {}
    for part in text.split(","):
        a, eq, b = (x.strip() for x in part.partition("="))
        if not eq or not a or not b:
            raise argparse.ArgumentTypeError(f"expected A=B such as a=b (string a trails like b), got {part.strip()!r}")
        if a == b or a in out:
            raise argparse.ArgumentTypeError(f"{part.strip()!r}: " + ("a string cannot be like itself" if a == b else f"{a!r} given twice"))
        out[a] = b
    for a, b in out.items():
        if b in out:
            raise argparse.ArgumentTypeError(f"{a}={b}: {b!r} is itself like {out[b]!r}; name the measured string")
    return out


def register(sub: argparse._SubParsersAction) -> None:
    from animatronic.commands.common import add_show_argument

    p = sub.add_parser("tune", help=HELP, description=DESCRIPTION, epilog=EPILOG,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    add_show_argument(p)
    p.add_argument("--from", dest="report", required=True, metavar="REPORT_DIR",
                   help="the -o folder of 'analyse ... --show' (or its report.json)")
    p.add_argument("--write", action="store_true", help="save the new leads into SHOW (default: only print the table)")
    p.add_argument("--px-per-mm", type=number(1e-3, 1e4, lo_open=True, unit="px/mm"), metavar="N",
                   help="camera scale at the face, for a gain suggestion per string")
    p.add_argument("--like", type=_likes, default={}, metavar="A=B[,C=D]",
                   help="string A trails like B (same servo and string): A gets B's lag, e.g. a=b for the "
                        "top layers, which only the forehead's region (b) measures")
    p.add_argument("-q", "--quiet", action="store_true", help="print nothing but errors")
    p.set_defaults(func=run)


def format_plan(plan: Any, show_name: str) -> str:
    """The before → after table of a :class:`~animatronic.tune.TunePlan`."""
    from animatronic.tune import MIN_R

    frame_ms = 1000.0 / plan.fps
    lines = [f"Tuning {show_name} from {plan.report} ({plan.video or 'video'}, {plan.fps:g} fps: "
             f"one frame {frame_ms:.1f} ms)"]
    lines += [f"note: {n}" for n in plan.notes]
    gain_col = plan.px_per_mm is not None
    head = f"{'string':<8}{'region':<8}{'lag ms':>8}{'frames':>8}{'r':>7}   {'lead ms: now → new':<20}{'travel px/mm':>14}"
    if gain_col:
        head += f"{'gain':>7}"
    lines.append(head)
    for st in plan.strings:
        lag = f"{st.lag_ms:+8.1f}{st.lag_ms / frame_ms:+8.2f}" if st.lag_ms is not None else f"{'—':>8}{'—':>8}"
        r = f"{st.r:7.2f}" if st.r is not None else f"{'—':>7}"
        if st.new_lead_ms is None:
            lead = f"{st.lead_ms:g} (kept)"
        elif st.new_lead_ms == st.lead_ms:
            lead = f"{st.lead_ms:g} (unchanged)"
        else:
            lead = f"{st.lead_ms:g} → {st.new_lead_ms:g}"
        travel = f"{st.response:+.2f}" if st.response is not None else "—"
        if st.response_r is not None and abs(st.response_r) < MIN_R:
            travel += "?"
        region = f"like {st.like}" if st.like else (st.region or "—")
        row = f"{st.string:<8}{region:<8}{lag}{r}   {lead:<20}{travel:>14}"
        if gain_col:
            row += f"{st.gain:>7.2f}" if st.gain is not None else f"{'—':>7}"
        if st.reason:
            row += f"  left alone: {st.reason}"
        elif gain_col and st.gain is None and st.gain_note:
            row += f"  no gain: {st.gain_note}"
        lines.append(row)
    if any(st.response_r is not None and abs(st.response_r) < MIN_R for st in plan.strings):
        lines.append(f"(travel marked ?: the lag-aligned fit has |r| < {MIN_R}, a rough figure)")
    if gain_col:
        lines.append(f"gain: on the tracks that pull the string, so the face travels what the show commands "
                     f"(at {plan.px_per_mm:g} px/mm); a suggestion, not written")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from animatronic.show import load_show, save_show
    from animatronic.tune import apply_tune, load_report, plan_tune

    show, rig = load_show(args.show)
    report, data = load_report(args.report)
    plan = plan_tune(show, rig, report, data, px_per_mm=args.px_per_mm, like=args.like)
    if not args.quiet:
        print(format_plan(plan, args.show))
    changes = plan.changes()
    if not changes:
        if not args.quiet:
            print("nothing to change", file=sys.stderr)
        return 0
    what = ", ".join(f"{s.string} {s.new_lead_ms:g} ms" for s in changes)
    if not args.write:
        if not args.quiet:
            print(f"dry run, nothing written: --write sets lead_ms of {what}", file=sys.stderr)
        return 0
    apply_tune(show, rig, plan)
    try:
        save_show(show, args.show)
    except OSError as exc:
        from animatronic.errors import UserError

        raise UserError(f"cannot write the show: {exc.strerror or exc}", file=args.show) from None
    if not args.quiet:
        print(f"wrote {args.show}: lead_ms of {what}", file=sys.stderr)
    return 0
