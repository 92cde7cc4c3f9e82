"""Pictures of an analysis: ``correlation.png`` and ``signals.png`` (matplotlib, no display)."""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from animatronic.analysis.analyse import Analysis
from animatronic.fileio import atomic_write_bytes

__all__ = ["plot_correlation", "plot_signals"]

_UNITS = {"vy": "vy (px/s, down +)", "vx": "vx (px/s, right +)", "magnitude": "speed (px/s)"}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)  # no display here, and never a window
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: Path) -> Path:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    atomic_write_bytes(path, buf.getvalue())
    return path


def plot_correlation(a: Analysis, path: Path, *, component: str = "vy") -> Path:
    """Heat-maps with values: the whole span, then one per window (like table 2 (b)–(g))."""
    plt = _pyplot()
    names = a.signals.names
    panels = [(f"total: {a.signals.frames} frames", a.tables[component])]
    panels += [(f"({chr(ord('b') + k)}) {w.start:g}–{w.end:g} s", w.tables[component]) for k, w in enumerate(a.windows[:24])]
    ncol = min(len(panels), 3)
    nrow = (len(panels) + ncol - 1) // ncol
    cell = 0.55 + 0.05 * max(len(n) for n in names)
    side = max(3.2, cell * len(names) + 1.2)
    fw, fh = side * ncol + 1.0, side * nrow + 0.8
    fig, axes = plt.subplots(nrow, ncol, figsize=(fw, fh), squeeze=False)
    # Fixed margins (inches): matplotlib's automatic layouts cost more than the drawing here.
    fig.subplots_adjust(left=0.6 / fw, right=1 - 1.1 / fw, bottom=0.45 / fh, top=1 - 0.8 / fh, wspace=0.3, hspace=0.35)
    cmap = plt.get_cmap("RdBu_r").with_extremes(bad="#bbbbbb")
    im = None
    for ax, (title, m) in zip(axes.flat, panels):
        im = ax.imshow(np.ma.masked_invalid(m), vmin=-1, vmax=1, cmap=cmap)
        ax.set_xticks(range(len(names)), names)
        ax.set_yticks(range(len(names)), names)
        ax.set_title(title, fontsize=10)
        for i in range(len(names)):
            for j in range(len(names)):
                v = m[i, j]
                text = "—" if not np.isfinite(v) else f"{v:.2f}"
                dark = np.isfinite(v) and abs(v) > 0.6
                ax.text(j, i, text, ha="center", va="center", fontsize=8, color="white" if dark else "black")
    for ax in list(axes.flat)[len(panels):]:
        ax.axis("off")
    fig.suptitle(f"{a.video.path.name}: correlation of {component}", fontsize=11)
    if im is not None:
        cax = fig.add_axes((1 - 0.9 / fw, 0.15, 0.12 / fw, 0.7))
        fig.colorbar(im, cax=cax)
    try:
        return _save(fig, path)
    finally:
        plt.close(fig)


def plot_signals(a: Analysis, path: Path, *, component: str = "vy") -> Path:
    """One row per region: its motion over time, and the commanded pull of its string beside it."""
    plt = _pyplot()
    s = a.signals
    values = s.component(component)
    n = len(s.names)
    fig, axes = plt.subplots(n, 1, figsize=(10, 1.5 * n + 0.9), sharex=True, squeeze=False)
    strings = {r.name: r.string for r in a.regions.regions}
    lag = {x.region: x for x in a.lags}
    ft = s.frame_times
    for j, (ax, name) in enumerate(zip(axes[:, 0], s.names)):
        ax.plot(s.t, values[:, j], lw=0.8, color="tab:blue")
        ax.set_ylabel(name, rotation=0, ha="right", va="center")
        ax.grid(alpha=0.3)
        sid = strings.get(name)
        if sid and sid in a.pulls:
            ax2 = ax.twinx()
            ax2.plot(ft, a.pulls[sid], lw=0.8, color="tab:orange")
            ax2.set_ylabel(f"pull {sid} (mm)", color="tab:orange", fontsize=8)
            ax2.tick_params(axis="y", labelsize=7, colors="tab:orange")
            est = lag[name].estimate if name in lag else None
            if est is not None:
                ax.set_title(f"string {sid}: motion {est.lag_ms:+.0f} ms after command (r = {est.r:.2f})",
                             fontsize=8, loc="right")
        ax.tick_params(axis="y", labelsize=7)
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(f"{a.video.path.name}: {_UNITS.get(component, component)} per region"
                 + (", commanded pulls in orange" if a.pulls else ""), fontsize=10)
    fig.subplots_adjust(left=0.07, right=0.92, top=1 - 0.55 / (1.5 * n + 0.9), bottom=0.5 / (1.5 * n + 0.9), hspace=0.45)
    try:
        return _save(fig, path)
    finally:
        plt.close(fig)
