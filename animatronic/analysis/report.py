"""What ``analyse`` prints and writes: tables in the paper's layout, CSV and JSON."""

from __future__ import annotations

import io
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from animatronic.analysis.analyse import Analysis
from animatronic.analysis.regions import COMPONENTS
from animatronic.csvout import write_csv
from animatronic.fileio import atomic_write_bytes, atomic_write_text

__all__ = ["format_table", "format_report", "report_dict", "write_outputs", "REPORT_FORMAT"]

REPORT_FORMAT = "animatronic-video-report/1"


def _cell(v: float) -> str:
    if not np.isfinite(v):
        return "—"
    return "1" if v > 0.99995 else f"{v:.2f}"


def format_table(names: list[str], table: np.ndarray, *, title: str = "") -> str:
    """A correlation table laid out like the paper's tables 2 and 3.

    A region that never moved has no correlation and shows "—".
    """
    w = max(6, max(len(n) for n in names) + 2)
    lines = [title] if title else []
    lines.append(" " * w + "".join(f"{n:>{w}}" for n in names))
    for i, n in enumerate(names):
        lines.append(f"{n:<{w}}" + "".join(f"{_cell(table[i, j]):>{w}}" for j in range(len(names))))
    return "\n".join(lines)


def _span(a: Analysis) -> tuple[float, float]:
    s = a.signals
    return float(s.frame_times[0]), float(s.frame_times[-1])


def format_report(a: Analysis, *, component: str = "vy") -> str:
    """The printed report: the whole-span table, one per window, and the lags."""
    names = a.signals.names
    t0, t1 = _span(a)
    parts = [
        f"{a.video.path.name}: {a.video.width}x{a.video.height}, {a.video.fps:g} fps; "
        f"{a.signals.frames} frames analysed ({t0:.2f}–{t1:.2f} s), {a.method}"
        + (f" ({a.preset})" if a.method == "dis" else "")
        + ("" if a.camera_removed else ", camera motion kept"),
    ]
    parts += a.notes
    parts.append("")
    parts.append(format_table(names, a.tables[component],
                              title=f"Correlation of {component} (total: {a.signals.frames} frames)"))
    for k, w in enumerate(a.windows):
        parts.append("")
        parts.append(format_table(names, w.tables[component],
                                  title=f"({chr(ord('b') + k) if k < 25 else k}) {w.start:g}–{w.end:g} s, {w.rows + 1} frames"))
    if a.lags:
        parts.append("")
        parts.append("Lag of the motion behind the show (velocity cross-correlation; + = motion after command)")
        parts.append(f"{'region':<8}{'string':<8}{'comp':<11}{'lag ms':>8}{'frames':>8}{'r':>7}")
        for lag in a.lags:
            e = lag.estimate
            if e is None:
                parts.append(f"{lag.region:<8}{lag.string:<8}{lag.component:<11}{'—':>8}{'—':>8}{'—':>7}  "
                             "(no motion or no command to compare)")
                continue
            if e.at_limit:
                note = "  at the search limit: raise --max-lag-ms"
            elif abs(e.r) < 0.8:
                note = "  (|r| < 0.8: other motion mixes in, a rough figure)"
            else:
                note = ""
            parts.append(f"{lag.region:<8}{lag.string:<8}{lag.component:<11}{e.lag_ms:>+8.1f}"
                         f"{e.lag_ms * a.video.fps / 1000:>+8.2f}{e.r:>7.2f}{note}")
    return "\n".join(parts)


def _matrix(m: np.ndarray) -> list[list[float | None]]:
    return [[None if not math.isfinite(v) else round(float(v), 6) for v in row] for row in m]


def report_dict(a: Analysis, *, component: str = "vy", show: str | None = None,
                extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """``report.json``: regions, correlation per component, windows, lags, frames, fps
    (and ``extra`` keys, such as the show's ``leads_ms`` that ``tune`` reads)."""
    t0, t1 = _span(a)
    d: dict[str, Any] = {
        "format": REPORT_FORMAT,
        "video": str(a.video.path),
        "size": [a.video.width, a.video.height],
        "fps": a.video.fps,
        "frames": a.signals.frames,
        "variable_frame_rate": not a.signals.regular,
        "start": t0,
        "end": t1,
        "method": a.method,
        "preset": a.preset if a.method == "dis" else None,
        "camera_removed": a.camera_removed,
        "component": component,
        "regions": {
            r.name: {k: v for k, v in (("box", r.box.as_list()), ("string", r.string), ("label", r.label or None),
                                       ("component", r.component)) if v is not None}
            for r in a.regions.regions
        },
        "names": a.signals.names,
        "correlation": {c: _matrix(a.tables[c]) for c in COMPONENTS},
        "windows": [
            {"start": w.start, "end": w.end, "frames": w.rows + 1,
             "correlation": {c: _matrix(w.tables[c]) for c in COMPONENTS}}
            for w in a.windows
        ],
    }
    if show is not None:
        d["show"] = show
        d["lag_ms"] = {lag.region: (round(lag.estimate.lag_ms, 3) if lag.estimate else None) for lag in a.lags}
        d["lag"] = {
            lag.region: {
                "string": lag.string, "component": lag.component,
                "lag_ms": round(lag.estimate.lag_ms, 3) if lag.estimate else None,
                "r": round(lag.estimate.r, 4) if lag.estimate else None,
                "at_limit": lag.estimate.at_limit if lag.estimate else None,
            }
            for lag in a.lags
        }
    if a.signals.travel:
        d["region_travel_px"] = {k: round(v, 2) for k, v in a.signals.travel.items()}
    if extra:
        d.update(extra)
    if a.notes:
        d["notes"] = a.notes
    return d


_FLAT_LIST = re.compile(r"\[\s+([-+\d.eE,\s]*?|[-+\d.eEnul,\s]*?)\s+\]")


def dumps_json(d: dict[str, Any]) -> str:
    """Indented JSON with every innermost list of numbers on one line (a box, a table row)."""
    text = json.dumps(d, indent=2)
    return _FLAT_LIST.sub(lambda m: "[" + " ".join(m.group(1).split()) + "]", text) + "\n"


def correlation_csv(names: list[str], table: np.ndarray) -> str:
    """A table as CSV: header row and first column are the region names; empty for "—"."""
    rows = ["," + ",".join(names)]
    for i, n in enumerate(names):
        rows.append(n + "," + ",".join("" if not np.isfinite(v) else f"{v:.4f}" for v in table[i]))
    return "\n".join(rows) + "\n"


def signals_csv(a: Analysis) -> bytes:
    """Per frame pair: time, every region's vx and vy (px/s), the camera's, commanded pulls."""
    s = a.signals
    header = ["time_s"]
    cols = [s.t]
    for j, n in enumerate(s.names):
        header += [f"{n}_vx", f"{n}_vy"]
        cols += [s.vx[:, j], s.vy[:, j]]
    header += ["camera_vx", "camera_vy"]
    cols += [s.camera[:, 0], s.camera[:, 1]]
    for sid, p in a.pulls.items():
        header.append(f"pull_{sid}_mm")
        cols.append(0.5 * (p[1:] + p[:-1]))  # at the rows' midpoints
    buf = io.BytesIO()
    write_csv(buf, header, cols, [5] + [3] * (len(cols) - 1))
    return buf.getvalue()


def write_outputs(a: Analysis, outdir: Path, *, component: str = "vy", show: str | None = None,
                  plots: bool = True, extra: dict[str, Any] | None = None) -> list[Path]:
    """Write correlation.csv, signals.csv, report.json (and the pictures) into ``outdir``."""
    written = []
    p = outdir / "correlation.csv"
    atomic_write_text(p, correlation_csv(a.signals.names, a.tables[component]))
    written.append(p)
    p = outdir / "signals.csv"
    atomic_write_bytes(p, signals_csv(a))
    written.append(p)
    p = outdir / "report.json"
    atomic_write_text(p, dumps_json(report_dict(a, component=component, show=show, extra=extra)))
    written.append(p)
    if plots:
        from animatronic.analysis.plots import plot_correlation, plot_signals

        written.append(plot_correlation(a, outdir / "correlation.png", component=component))
        written.append(plot_signals(a, outdir / "signals.png", component=component))
    return written
