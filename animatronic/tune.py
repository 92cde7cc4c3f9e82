"""Close the loop: from an ``analyse`` report back to the show's per-string leads.

``analyse VIDEO --show SHOW -o DIR`` measures, per region that names a string, how long
the motion trails the commanded pull (``report.json``: ``lag``) and writes every region's
velocity beside the commanded pulls (``signals.csv``). From those, :func:`plan_tune`
gives each string

- a new lead: the lead that was in effect when the video was made (bus + channel, as the
  report records them in ``leads_ms``) plus the measured lag, minus the show's bus lead
  now, so running ``tune`` twice on one report gives the same lead (it never adds the lag
  twice); only where the measurement holds (|r| ≥ :data:`MIN_R`, not at the search limit),
  and only by more than half a frame (a finer change is below what one video can tell);
- where a scale is known (pixels per millimetre at the face), a gain suggestion: the
  region's travel per millimetre of commanded pull, fitted on the velocities at the
  measured lag, and the gain that would make the face travel what the show commands.

:func:`apply_tune` puts the new leads in the show's channels; saving is the show file
layer's (:func:`animatronic.show.save_show`: tomlkit, atomic, comments kept).
"""

from __future__ import annotations

import csv
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from animatronic.errors import UserError
from animatronic.limits import MAX_LEAD_MS
from animatronic.rig import Rig
from animatronic.show.model import Channel, Show

__all__ = ["MIN_R", "StringTune", "TunePlan", "load_report", "plan_tune", "apply_tune", "REPORT_FORMAT"]

#: The report format ``tune`` reads (:data:`animatronic.analysis.report.REPORT_FORMAT`).
REPORT_FORMAT = "animatronic-video-report/1"
#: A lag is trusted where the command explains the motion this well.
MIN_R = 0.8


@dataclass
class StringTune:
    """What ``tune`` does to one string.

    Attributes
    ----------
    string : str
    region : str or None
        The region whose lag is used (the best |r| of those naming the string).
    component : str
    lag_ms, r : float or None
        As measured (None: no motion or no command).
    lead_ms : float
        The channel's lead in the show now.
    new_lead_ms : float or None
        The lead ``--write`` sets; None where the string is left alone.
    reason : str
        Why it is left alone (empty when it is tuned).
    response : float or None
        The region's travel per mm of commanded pull, in px/mm (sign: the region moves
        with the pull when positive), fitted at the measured lag.
    response_r : float or None
        How well that fit holds (Pearson r of the lag-aligned velocities).
    gain : float or None
        Suggested gain on the tracks that pull the string (needs a scale; see
        :func:`plan_tune`).
    """

    string: str
    region: str | None
    component: str
    lag_ms: float | None
    r: float | None
    lead_ms: float
    new_lead_ms: float | None = None
    reason: str = ""
    response: float | None = None
    response_r: float | None = None
    gain: float | None = None
    gain_note: str = ""
    #: The string whose lag this one takes (``--like``), or None.
    like: str | None = None


@dataclass
class TunePlan:
    """Every string's tune, and what the report says about the video."""

    report: Path
    video: str
    fps: float
    strings: list[StringTune]
    px_per_mm: float | None = None
    notes: list[str] = field(default_factory=list)

    def changes(self) -> list[StringTune]:
        """The strings whose lead changes."""
        return [s for s in self.strings if s.new_lead_ms is not None and s.new_lead_ms != s.lead_ms]


def load_report(folder: str | Path) -> tuple[Path, dict[str, Any]]:
    """Read ``report.json`` of an ``analyse`` output folder (or the file itself).

    Raises
    ------
    UserError
        Not a folder or report, unreadable, not JSON, another format, or no lags (the
        video was analysed without ``--show``).
    """
    p = Path(folder)
    if p.is_dir():
        p = p / "report.json"
        if not p.is_file():
            raise UserError(f"no report.json in folder {str(folder)!r}: give the -o folder of 'animatronic analyse ... --show SHOW'",
                            where="--from")
    elif not p.exists():
        raise UserError(f"report folder {str(folder)!r} not found", where="--from")
    elif not p.is_file():
        raise UserError(f"{str(folder)!r} is not a folder or a report file", where="--from")
    try:
        size = p.stat().st_size
        if size > 64 * 2**20:
            raise UserError(f"{p}: {size} bytes is too big for a report (at most 64 MiB)", where="--from")
        data = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"cannot read {p}: {getattr(exc, 'strerror', None) or exc}", where="--from") from None
    except json.JSONDecodeError as exc:
        raise UserError(f"{p}:{exc.lineno}: not a JSON report ({exc.msg})", where="--from") from None
    except RecursionError:
        raise UserError(f"{p}: not a report (nested too deeply)", where="--from") from None
    if not isinstance(data, dict) or data.get("format") != REPORT_FORMAT:
        got = data.get("format") if isinstance(data, dict) else None
        raise UserError(f"{p}: not an 'animatronic analyse' report (format {got!r}, expected {REPORT_FORMAT!r})", where="--from")
    lag = data.get("lag")
    if not isinstance(lag, dict) or not lag:
        raise UserError(f"{p}: the report has no lags: the video was analysed without --show (or no region names a "
                        "string); run 'animatronic analyse VIDEO --regions R.toml --show SHOW -o DIR'", where="--from")
    fps = data.get("fps")
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not math.isfinite(fps) or fps <= 0 or fps > 1e4:
        raise UserError(f"{p}: 'fps' is {fps!r}, expected a positive number", where="--from")
    for name, e in lag.items():
        if not isinstance(e, dict) or not isinstance(e.get("string"), str):
            raise UserError(f"{p}: lag.{name}: expected a table with a 'string'", where="--from")
        for k in ("lag_ms", "r"):
            v = e.get(k)
            if v is not None and (isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)):
                raise UserError(f"{p}: lag.{name}.{k}: expected a number, got {v!r}", where="--from")
    leads = data.get("leads_ms")
    if leads is not None:
        if not isinstance(leads, dict):
            raise UserError(f"{p}: leads_ms: expected a table of leads per string, got {type(leads).__name__}", where="--from")
        for k, v in leads.items():
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or abs(v) > MAX_LEAD_MS:
                raise UserError(f"{p}: leads_ms.{k}: expected a number of ms within ±{MAX_LEAD_MS:g}, got {v!r}", where="--from")
    return p, data


def _read_signals(path: Path) -> dict[str, np.ndarray] | None:
    """``signals.csv`` as columns, or None when it is missing or unreadable."""
    try:
        with path.open(newline="", encoding="utf-8") as fh:
            rows = list(csv.reader(fh))
        header, body = rows[0], rows[1:]
        data = np.array([[float(v) if v else math.nan for v in row] for row in body], float)
    except (OSError, IndexError, ValueError, UnicodeDecodeError):
        return None
    if data.ndim != 2 or data.shape[0] < 8 or data.shape[1] != len(header):
        return None
    return {h: data[:, j] for j, h in enumerate(header)}


def _response(sig: dict[str, np.ndarray], region: str, component: str, string: str, lag_ms: float) -> tuple[float, float] | None:
    """Travel of ``region`` per mm of ``string``'s pull (px/mm) and the fit's r, on the
    velocities with the command moved by the lag."""
    col = f"{region}_{component}"
    pull = f"pull_{string}_mm"
    if component not in ("vx", "vy") or col not in sig or pull not in sig or "time_s" not in sig:
        return None
    t, v, p = sig["time_s"], sig[col], sig[pull]
    ok = np.isfinite(t) & np.isfinite(v) & np.isfinite(p)
    t, v, p = t[ok], v[ok], p[ok]
    if len(t) < 8 or not np.all(np.diff(t) > 0):
        return None
    c = np.interp(t - lag_ms / 1000.0, t, np.gradient(p, t))  # mm/s, where the motion is
    keep = (t - lag_ms / 1000.0 >= t[0]) & (t - lag_ms / 1000.0 <= t[-1])
    c, v = c[keep], v[keep]
    cc = float(c @ c)
    if len(c) < 8 or cc <= 0 or float(v @ v) <= 0:
        return None
    slope = float(v @ c) / cc
    r = float(np.corrcoef(c, v)[0, 1])
    return slope, r


def _set_new_lead(st: StringTune, lag: float, recorded: dict[str, Any] | None, bus_now: float, fps: float) -> None:
    """``st``'s new lead for a measured ``lag`` (or the reason it keeps its lead).

    The new lead is the lead the video was made with (the report's ``leads_ms``, else the
    show's now) plus the lag, less the bus lead now: tuning twice from one report adds the
    lag once.
    """
    lead = st.lead_ms
    if recorded is not None:
        was = float(recorded.get("bus", bus_now)) + float(recorded.get(st.string, lead))
    else:
        was = bus_now + lead
    new = round(was + lag - bus_now)
    if abs(new) > MAX_LEAD_MS:
        st.reason = f"the lead would be {float(new):+g} ms, beyond ±{MAX_LEAD_MS:g} ms"
    elif abs(new - lead) <= 500.0 / fps:
        # Within half a frame of the lead it has: the measurement cannot tell better
        # (and a region moved by strings without a region of their own leans a little).
        st.new_lead_ms = lead
    else:
        st.new_lead_ms = float(new)


def plan_tune(show: Show, rig: Rig, report: Path, data: dict[str, Any], *, px_per_mm: float | None = None,
              like: dict[str, str] | None = None) -> TunePlan:
    """What ``tune`` would change, string by string.

    Parameters
    ----------
    show, rig : the show to tune
    report : Path
        Its ``report.json`` (``signals.csv`` is read beside it, for the gain).
    data : dict
        The report (:func:`load_report`).
    px_per_mm : float, optional
        The camera's scale at the face; without it the report's ``px_per_mm``, if any.
        Without either no gain is suggested (the travel is given in px/mm).
    like : dict of str to str, optional
        ``{"a": "b"}``: string a (which no region measures, or measures badly) trails like
        b, so it gets b's lag: the user's word that the two have the same servo and string.

    Raises
    ------
    UserError
        The report measures a string the show's rig does not have (a report of another
        robot).
    """
    fps = float(data["fps"])
    notes: list[str] = []
    unknown = sorted({e["string"] for e in data["lag"].values()} - set(rig.strings))
    if unknown:
        raise UserError(
            f"{report}: the report measures string(s) {', '.join(unknown)}, which rig {rig.name!r} of the show does not have "
            f"(strings {', '.join(rig.strings)}): a report of another robot?", file=show.path, where="rig")
    named = Path(str(data.get("show", ""))).name
    if show.path is not None and named and named != show.path.name:
        notes.append(f"the video was analysed against {named}; the leads are the robot's, so they carry over to {show.path.name}")
    recorded = data.get("leads_ms")
    if not isinstance(recorded, dict):
        recorded = None
        notes.append("the report does not say which leads the video was made with (an older report): "
                     "taken to be the show's leads now")
    bus_now = show.bus.lead_ms
    if px_per_mm is None:
        rp = data.get("px_per_mm")
        px_per_mm = float(rp) if isinstance(rp, (int, float)) and math.isfinite(rp) and rp > 0 else None
    signals = _read_signals(report.parent / "signals.csv")
    if signals is None:
        notes.append(f"no readable {report.parent / 'signals.csv'}: no travel or gain figures")

    # The best-measured region of each string.
    best: dict[str, tuple[str, dict[str, Any]]] = {}
    for name, e in data["lag"].items():
        s = e["string"]
        score = abs(e["r"]) if e.get("r") is not None else -1.0
        if s not in best or score > (abs(best[s][1]["r"]) if best[s][1].get("r") is not None else -1.0):
            best[s] = (name, e)

    out: list[StringTune] = []
    for sid in rig.strings:
        if sid not in best:
            continue
        region, e = best[sid]
        ch = show.channels.get(sid)
        lead = ch.lead_ms if ch is not None else 0.0
        lag, r = e.get("lag_ms"), e.get("r")
        st = StringTune(sid, region, str(e.get("component", "vy")), lag, r, lead)
        if lag is None or r is None:
            st.reason = "no motion or no command to compare"
        elif e.get("at_limit"):
            st.reason = "the lag is at the search limit (analyse --max-lag-ms)"
        elif abs(r) < MIN_R:
            st.reason = f"|r| {abs(r):.2f} < {MIN_R}: other motion mixes in"
        else:
            _set_new_lead(st, lag, recorded, bus_now, fps)
        if signals is not None and lag is not None:
            fit = _response(signals, region, st.component, sid, lag)
            if fit is not None:
                st.response, st.response_r = fit
                if px_per_mm is not None:
                    travel = abs(st.response) / px_per_mm  # mm of face per mm of pull
                    if abs(st.response_r) < MIN_R:
                        st.gain_note = f"travel fit |r| {abs(st.response_r):.2f} < {MIN_R}"
                    elif travel < 1e-3:
                        st.gain_note = "the region hardly moves"
                    else:
                        st.gain = round(1.0 / travel, 2)
        out.append(st)
    for dst, src in (like or {}).items():
        for name, sid in ((dst, dst), (src, src)):
            if sid not in rig.strings:
                raise UserError(f"--like {dst}={src}: {sid!r} is not a string of rig {rig.name!r} "
                                f"(strings {', '.join(rig.strings)})", where="--like")
        base = next((x for x in out if x.string == src), None)
        ch = show.channels.get(dst)
        lead = ch.lead_ms if ch is not None else 0.0
        st = StringTune(dst, None, base.component if base else "vy", base.lag_ms if base else None,
                        base.r if base else None, lead, like=src)
        if base is None or base.new_lead_ms is None or base.lag_ms is None:
            st.reason = f"like {src}, which is not tuned"
        else:
            _set_new_lead(st, base.lag_ms, recorded, bus_now, fps)
        out = [x for x in out if x.string != dst] + [st]
    order = {sid: i for i, sid in enumerate(rig.strings)}
    out.sort(key=lambda x: order[x.string])
    if not out:
        notes.append("no region of the report names a string")
    return TunePlan(report=report, video=str(data.get("video", "")), fps=fps, strings=out, px_per_mm=px_per_mm, notes=notes)


def apply_tune(show: Show, rig: Rig, plan: TunePlan) -> list[str]:
    """Set the new leads in ``show``'s channels (a string without a channel gets the one
    ``play`` uses for it: bus id = its position in the rig). Returns the strings changed."""
    changed = []
    ids = list(rig.strings)
    for st in plan.changes():
        assert st.new_lead_ms is not None
        ch = show.channels.get(st.string)
        if ch is None:
            ch = show.channels[st.string] = Channel(string=st.string, id=ids.index(st.string) + 1)
        ch.lead_ms = st.new_lead_ms
        changed.append(st.string)
    return changed
