"""The audio strip's data: a min/max envelope of the show's audio at any zoom.

The file is read once in blocks (bounded memory, so a 1-hour recording is fine), mixed to
mono and reduced to the minimum and maximum of every :data:`BIN` samples; coarser levels
are built from that by factors of 8. A view asks for the min/max of each of its columns
and gets them from the coarsest level that still has several bins per column.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from animatronic.errors import UserError

__all__ = ["Envelope", "read_envelope", "BIN"]

#: Samples per bin of the finest level.
BIN = 64
_FACTOR = 8


@dataclass
class Envelope:
    """Min/max pyramid of a mono signal.

    Attributes
    ----------
    samplerate : int
    duration : float
        Seconds.
    levels : list of (np.ndarray, np.ndarray)
        ``(lo, hi)`` per level, float32; level ``i`` has ``BIN × 8**i`` samples per bin.
    peak : float
        Largest absolute sample, for scaling the strip.
    """

    samplerate: int
    duration: float
    levels: list[tuple[np.ndarray, np.ndarray]]
    peak: float

    def columns(self, t0: float, dt: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Min and max of the signal in each of ``n`` columns ``[t0 + i dt, t0 + (i+1) dt)``.

        Returns
        -------
        lo, hi : np.ndarray, shape=(n,)
            NaN for columns outside the audio.
        """
        spb = dt * self.samplerate  # samples per column
        lvl = 0
        while lvl + 1 < len(self.levels) and BIN * _FACTOR ** (lvl + 1) * 2 <= spb:
            lvl += 1
        lo_a, hi_a = self.levels[lvl]
        bins = BIN * _FACTOR**lvl
        nb = len(lo_a)
        edges = np.floor((t0 + np.arange(n + 1) * dt) * self.samplerate / bins).astype(np.int64)
        start = edges[:-1]
        stop = np.maximum(edges[1:], start + 1)
        valid = (start >= 0) & (start < nb)
        lo = np.full(n, np.nan, np.float32)
        hi = np.full(n, np.nan, np.float32)
        if valid.any():
            s = np.clip(start[valid], 0, nb - 1)
            e = np.clip(stop[valid], 1, nb)
            # reduceat over [s_i, s_{i+1}) of the visible slice only; the columns are
            # contiguous, so the slice's end closes the last one.
            a, b = int(s[0]), int(e[-1])
            rlo = np.minimum.reduceat(lo_a[a:b], s - a)
            rhi = np.maximum.reduceat(hi_a[a:b], s - a)
            # Columns narrower than a bin repeat the bin they are in.
            same = e - s <= 1
            rlo[same] = lo_a[s[same]]
            rhi[same] = hi_a[s[same]]
            lo[valid] = rlo
            hi[valid] = rhi
        return lo, hi


def read_envelope(path: str | os.PathLike[str], *, block_seconds: float = 10.0) -> Envelope:
    """Read an audio file into an :class:`Envelope`.

    Raises
    ------
    UserError
        Missing or unreadable file.
    """
    import soundfile as sf

    p = Path(path)
    try:
        info = sf.info(str(p))
    except (sf.LibsndfileError, RuntimeError, OSError) as exc:
        raise UserError(f"cannot read audio ({exc})", file=p) from None
    sr = int(info.samplerate)
    block = max(BIN, int(block_seconds * sr) // BIN * BIN)
    los: list[np.ndarray] = []
    his: list[np.ndarray] = []
    from animatronic.audio.load import Downmix

    downmix = Downmix()  # as the analysis mixes: an inverted channel does not flatten it
    try:
        for chunk in sf.blocks(str(p), blocksize=block, dtype="float32", always_2d=True):
            mono = downmix.mix(chunk)
            pad = (-len(mono)) % BIN
            if pad:
                mono = np.concatenate([mono, np.full(pad, mono[-1], np.float32)])
            m = mono.reshape(-1, BIN)
            los.append(m.min(axis=1))
            his.append(m.max(axis=1))
    except (sf.LibsndfileError, RuntimeError) as exc:
        raise UserError(f"cannot read audio ({exc})", file=p) from None
    lo = np.concatenate(los) if los else np.zeros(1, np.float32)
    hi = np.concatenate(his) if his else np.zeros(1, np.float32)
    levels = [(lo, hi)]
    while len(levels[-1][0]) > 4 * _FACTOR:
        a, b = levels[-1]
        pad = (-len(a)) % _FACTOR
        if pad:
            a = np.concatenate([a, np.full(pad, a[-1], np.float32)])
            b = np.concatenate([b, np.full(pad, b[-1], np.float32)])
        levels.append((a.reshape(-1, _FACTOR).min(axis=1), b.reshape(-1, _FACTOR).max(axis=1)))
    peak = float(max(np.abs(lo).max(), np.abs(hi).max(), 1e-6))
    return Envelope(samplerate=sr, duration=info.frames / sr, levels=levels, peak=peak)
