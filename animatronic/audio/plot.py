"""A picture of the generated tracks under the waveform (PNG, matplotlib)."""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from animatronic.audio.features import Features
from animatronic.audio.mouth import CLASSES

__all__ = ["plot_tracks"]

_CLASS_COLOURS = ["#f2f2f2", "#d62728", "#9467bd", "#8fd18f", "#2ca02c", "#ff7f0e", "#1f77b4"]


def _waveform(path: Path, width: int) -> tuple[np.ndarray, np.ndarray, float]:
    """Min/max envelope of the audio in ``width`` columns (streamed: any length)."""
    from animatronic.audio.load import ANALYSIS_SR, check_audio, stream_audio

    info = check_audio(path)
    total = max(1, int(info.duration * ANALYSIS_SR))
    per = max(1, total // width)
    lo, hi = [], []
    carry = np.zeros(0, np.float32)
    for block in stream_audio(path):
        x = np.concatenate((carry, block))
        k = len(x) // per
        if k:
            cols = x[: k * per].reshape(k, per)
            lo.append(cols.min(axis=1))
            hi.append(cols.max(axis=1))
        carry = x[k * per :]
    lo_a = np.concatenate(lo) if lo else np.zeros(1)
    hi_a = np.concatenate(hi) if hi else np.zeros(1)
    return lo_a, hi_a, per / ANALYSIS_SR


def plot_tracks(
    out: str | os.PathLike[str],
    *,
    audio: str | os.PathLike[str],
    features: Features,
    t: np.ndarray,
    tracks: Mapping[str, np.ndarray],
    classes: np.ndarray | None = None,
    title: str = "",
    zoom: tuple[float, float] | None = None,
) -> Path:
    """Write a PNG: waveform, mouth classes and every track, over the whole audio and,
    if ``zoom`` is given, over that span (seconds) as well, where syllables can be seen.

    Parameters
    ----------
    out : path-like
        PNG to write (atomically).
    audio : path-like
        The audio file (for the waveform).
    features : Features
    t : np.ndarray, shape=(n,)
        Frame times of the tracks.
    tracks : mapping of str to np.ndarray, shape=(n,)
        Track name → values (control units).
    classes : np.ndarray, shape=(len(features),), optional
        Mouth classes to draw as a coloured strip.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from animatronic.fileio import atomic_write

    spans = [(0.0, features.duration)] + ([zoom] if zoom else [])
    rows = 2 + len(tracks)
    fig, axes = plt.subplots(
        rows, len(spans), figsize=(9 * len(spans), 1.3 * rows + 0.8), sharex="col", squeeze=False,
        gridspec_kw={"height_ratios": [1.4, 0.35] + [1.0] * len(tracks)},
    )
    lo, hi, step = _waveform(Path(audio), 6000)
    wt = np.arange(len(lo)) * step
    ft = features.t
    for col, (a, b) in enumerate(spans):
        ax = axes[0, col]
        sel = (wt >= a) & (wt <= b)
        if zoom and col == 1:
            # Zoomed: a finer waveform of just this span.
            import soundfile as sf

            sr = sf.info(str(audio)).samplerate
            seg, _ = sf.read(str(audio), start=int(a * sr), stop=int(b * sr), dtype="float32", always_2d=True)
            from animatronic.audio.load import Downmix

            seg = Downmix().mix(seg)
            ax.plot(a + np.arange(len(seg)) / sr, seg, lw=0.3, color="#444")
        else:
            ax.fill_between(wt[sel], lo[sel], hi[sel], color="#444", lw=0)
        ax.set_ylabel("audio")
        ax.set_yticks([])
        ax.set_title(title + (f"  ({a:.1f}–{b:.1f} s)" if col else ""), fontsize=10, loc="left")
        ax = axes[1, col]
        if classes is not None and len(classes):
            sel = (ft >= a) & (ft <= b)
            ax.imshow(
                classes[sel][None, :], aspect="auto", interpolation="nearest", extent=(ft[sel][0], ft[sel][-1], 0, 1),
                cmap=matplotlib.colors.ListedColormap(_CLASS_COLOURS), vmin=-0.5, vmax=len(CLASSES) - 0.5,
            )
        ax.set_yticks([])
        ax.set_ylabel("mouth", rotation=0, ha="right", va="center")
        for r, (name, v) in enumerate(tracks.items(), start=2):
            ax = axes[r, col]
            sel = (t >= a) & (t <= b)
            ax.plot(t[sel], v[sel], lw=0.8 if col == 0 else 1.2, color="#1f77b4" if name != "jaw" else "#d62728")
            if zoom and col == 1 and name == "jaw" and "envelope" in features.columns:
                fs = (ft >= a) & (ft <= b)
                ax.plot(ft[fs], features["envelope"][fs], lw=0.6, color="#999", label="loudness")
                ax.legend(loc="upper right", fontsize=7, frameon=False)
            ax.set_ylabel(name, rotation=0, ha="right", va="center")
            ax.grid(alpha=0.3)
        axes[-1, col].set_xlabel("time (s)")
        axes[0, col].set_xlim(a, b)
    fig.legend(
        handles=[Patch(color=c, label=n) for c, n in zip(_CLASS_COLOURS, CLASSES)], loc="lower center",
        ncol=len(CLASSES), fontsize=8, frameon=False,
    )
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    target = Path(out)
    with atomic_write(target, "wb") as fh:
        fig.savefig(fh, format="png", dpi=110)
    plt.close(fig)
    return target
