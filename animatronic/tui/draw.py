"""Drawing curves and waveforms in character cells, as whole-array numpy.

Every cell holds a braille character: 2 dot columns × 4 dot rows, so a row of ``h`` lines
and ``w`` cells is a ``4h × 2w`` dot raster. A curve is drawn as its min/max *envelope*
per dot column: exact at any zoom (a 1-hour show seen whole still shows every peak),
because the envelope of a keyframe curve over a span is reached at the span's ends, at
keys inside it (the preset easings never overshoot their keys) or where a bezier segment
turns (those points are worked out per curve).
"""

from __future__ import annotations

import math

import numpy as np

from animatronic.curves import EASE_CODE, bezier_extrema, bezier_parameter, segment_coefficients
from animatronic.show.model import Track

__all__ = ["KeyCurve", "span_envelope", "key_envelope", "grid_envelope", "braille_rows", "ruler_step", "format_time", "ruler_text"]

_BEZIER = EASE_CODE["bezier"]

# Dot bit of braille cell (row 0..3, column 0..1): U+2800 + sum of bits.
_BITS = np.array([[0x01, 0x08], [0x02, 0x10], [0x04, 0x20], [0x40, 0x80]], dtype=np.uint32)


def span_envelope(
    edges: np.ndarray, s_edges: np.ndarray, pt: np.ndarray, pv: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Min/max of a signal over consecutive spans.

    Parameters
    ----------
    edges : np.ndarray, shape=(n + 1,)
        Span boundaries (increasing).
    s_edges : np.ndarray, shape=(n + 1,)
        The signal at the boundaries.
    pt, pv : np.ndarray, shape=(m,)
        Sorted times and values of the signal's other extremes candidates (keys, samples).

    Returns
    -------
    lo, hi : np.ndarray, shape=(n,)
    """
    lo = np.minimum(s_edges[:-1], s_edges[1:])
    hi = np.maximum(s_edges[:-1], s_edges[1:])
    if len(pt):
        # Span j holds the points idx[j] .. idx[j+1]: one lookup per edge, not per point.
        idx = np.searchsorted(pt, edges, side="left")
        a, b = int(idx[0]), int(idx[-1])
        if b > a:
            full = idx[1:] > idx[:-1]
            # Empty spans start where the next one does, so reduceat over the starts of the
            # non-empty spans covers each of them exactly.
            starts = idx[:-1][full] - a
            sub = pv[a:b]
            lo[full] = np.minimum(lo[full], np.minimum.reduceat(sub, starts))
            hi[full] = np.maximum(hi[full], np.maximum.reduceat(sub, starts))
    return lo, hi


class KeyCurve:
    """A keyframe curve prepared once (per edit) for sampling anywhere, fast.

    :func:`animatronic.curves.sample_keys` works out every segment's cubic on each call;
    a view samples a few hundred points of a curve that may have 10^4 keys, so the
    coefficients are kept here and only the segments under the points are evaluated.
    ``pt``/``pv`` are the points where the curve can turn (its keys, and the extremes
    inside bezier segments), for drawing its exact envelope.
    """

    def __init__(self, tk: np.ndarray, vk: np.ndarray, ek: np.ndarray, handles: np.ndarray | None = None) -> None:
        self.t = np.asarray(tk, float)
        self.v = np.asarray(vk, float)
        ek = np.asarray(ek)
        n = len(self.t)
        self.bezier: np.ndarray | None = None
        self.pt, self.pv = self.t, self.v
        if n == 0:
            self.c = np.zeros((4, 1))
            self.t0 = np.zeros(1)
            self.inv = np.zeros(1)
            return
        self.c = segment_coefficients(self.t, self.v, ek, handles)
        self.t0 = np.concatenate(([0.0], self.t))
        self.inv = np.zeros(n + 1)
        if n > 1:
            self.inv[1:n] = 1.0 / np.diff(self.t)
        if handles is not None and n > 1 and (ek[:-1] == _BEZIER).any():
            # Per segment: x1, x2 of a bezier one (NaN for the others).
            self.bezier = np.full((2, n + 1), np.nan)
            sel = np.flatnonzero(ek[:-1] == _BEZIER)
            self.bezier[:, sel + 1] = handles[sel][:, [0, 2]].T
            et, ev = bezier_extrema(self.t, self.v, ek, handles)
            if len(et):
                order = np.argsort(np.concatenate((self.t, et)), kind="stable")
                self.pt = np.concatenate((self.t, et))[order]
                self.pv = np.concatenate((self.v, ev))[order]

    @classmethod
    def of(cls, track: Track) -> KeyCurve:
        """The keyframe curve of a track."""
        return cls(*track.key_arrays(), track.key_handles())

    def __len__(self) -> int:
        return len(self.t)

    def at(self, t: np.ndarray) -> np.ndarray:
        """The curve at times ``t`` (same values as ``sample_keys``)."""
        idx = np.searchsorted(self.t, t, side="right")
        u = (t - self.t0[idx]) * self.inv[idx]
        if self.bezier is not None:
            x1, x2 = self.bezier[0, idx], self.bezier[1, idx]
            bez = ~np.isnan(x1)
            if bez.any():
                u = u.copy()
                u[bez] = bezier_parameter(u[bez], x1[bez], x2[bez])
        c = self.c[:, idx]
        v: np.ndarray = ((c[3] * u + c[2]) * u + c[1]) * u + c[0]
        return v


def key_envelope(curve: KeyCurve, edges: np.ndarray, *, gain: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Envelope of a keyframe curve over spans ``edges``.

    Parameters
    ----------
    curve : KeyCurve
    edges : np.ndarray, shape=(n + 1,)

    Returns
    -------
    lo, hi : np.ndarray, shape=(n,)
    """
    if len(curve) == 0:
        z = np.zeros(len(edges) - 1)
        return z, z.copy()
    s = curve.at(edges) * gain
    return span_envelope(edges, s, curve.pt, curve.pv * gain)


def grid_envelope(t0: float, rate: float, values: np.ndarray, edges: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Envelope of a signal sampled at ``t0 + i / rate`` (a rendered or generated track)."""
    n = len(values)
    if n == 0:
        z = np.zeros(len(edges) - 1)
        return z, z.copy()
    grid_t = t0 + np.arange(n) / rate
    a = max(int(np.floor((edges[0] - t0) * rate)), 0)
    b = min(int(np.ceil((edges[-1] - t0) * rate)) + 1, n)
    s = np.interp(edges, grid_t, values)
    return span_envelope(edges, s, grid_t[a:b], values[a:b])


def braille_rows(lo: np.ndarray, hi: np.ndarray, vmin: float, vmax: float, lines: int) -> list[str]:
    """Draw an envelope (one entry per dot column) as ``lines`` rows of braille text.

    Values outside ``vmin..vmax`` are clipped to the edge rows; NaN columns stay blank.
    Empty cells are spaces.

    Parameters
    ----------
    lo, hi : np.ndarray, shape=(2 w,)

    Returns
    -------
    list of str, each of length w
    """
    dots = 4 * lines
    n = len(lo) - len(lo) % 2
    lo, hi = lo[:n], hi[:n]
    span = vmax - vmin if vmax > vmin else 1.0
    with np.errstate(invalid="ignore"):
        top = np.rint((1.0 - (hi - vmin) / span) * (dots - 1))
        bot = np.rint((1.0 - (lo - vmin) / span) * (dots - 1))
    ok = ~(np.isnan(top) | np.isnan(bot))
    top = np.clip(np.where(ok, top, dots), 0, dots).astype(np.int32)
    bot = np.clip(np.where(ok, bot, -1), -1, dots - 1).astype(np.int32)
    r = np.arange(dots)[:, None]
    mask = (r >= top[None, :]) & (r <= bot[None, :])  # (dots, n)
    cells = mask.reshape(lines, 4, n // 2, 2)
    codes = np.einsum("lrwc,rc->lw", cells.astype(np.uint32), _BITS)
    chars = np.where(codes == 0, 0x20, 0x2800 + codes).astype("<u4")
    return [row.tobytes().decode("utf-32-le") for row in chars]


def dot_lines(v: np.ndarray, vmin: float, vmax: float, lines: int) -> np.ndarray:
    """The text line (0 = top) where each value is drawn in a row of ``lines`` lines."""
    dots = 4 * lines
    span = vmax - vmin if vmax > vmin else 1.0
    d = np.rint((1.0 - (np.clip(v, vmin, vmax) - vmin) / span) * (dots - 1)).astype(int)
    line: np.ndarray = np.clip(d // 4, 0, lines - 1)
    return line


_STEPS = [0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1, 2, 5, 10, 15, 30, 60, 120, 300, 600, 900, 1800, 3600, 7200]


def ruler_step(cps: float, *, min_cells: int = 10) -> float:
    """The smallest nice tick interval (s) that is at least ``min_cells`` cells wide."""
    for s in _STEPS:
        if s * cps >= min_cells:
            return s
    return _STEPS[-1]


def format_time(t: float, *, step: float = 0.001, clock: bool = False) -> str:
    """A time for labels: ``"12.25"`` (seconds), or with ``clock`` ``"1:05.5"``, ``"1:02:03"``.

    The decimals follow ``step`` (the precision the label must show).
    """
    dec = 0 if step >= 1 else min(3, max(1, int(math.ceil(-math.log10(step) - 1e-9))))
    t = round(t, dec)
    if not clock:
        return f"{t:.{dec}f}"
    whole = int(math.floor(t + 1e-9))
    frac = f"{t - whole:.{dec}f}"[1:] if dec else ""
    h, rem = divmod(whole, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}:{m:02d}:{sec:02d}{frac}" if h else f"{m}:{sec:02d}{frac}"


def ruler_text(x0: int, width: int, cps: float, duration: float) -> tuple[str, list[int]]:
    """Ruler text for cells ``x0 .. x0 + width`` (cell ``c`` is time ``c / cps``).

    Returns the text and the cells of its major ticks.
    """
    step = ruler_step(cps)
    chars = [" "] * width
    t_first = math.ceil(x0 / cps / step - 1e-9) * step
    minor = step / 5 if step * cps >= 20 else step / 2
    ticks = []
    if minor * cps >= 2:
        k0 = math.ceil(x0 / cps / minor - 1e-9)
        k1 = math.floor((x0 + width - 1) / cps / minor + 1e-9)
        for k in range(k0, k1 + 1):
            t = k * minor
            c = int(math.floor(t * cps + 1e-9)) - x0
            if 0 <= c < width and t <= duration + 1e-9:
                chars[c] = "·"
    t = t_first
    while True:
        c = int(math.floor(t * cps + 1e-9)) - x0
        if c >= width or t > duration + 1e-9:
            break
        if c >= 0:
            ticks.append(c)
            label = "|" + format_time(t, step=step, clock=duration >= 60)
            for i, ch in enumerate(label):
                if c + i < width:
                    chars[c + i] = ch
        t = round(t + step, 6)
    return "".join(chars), ticks
