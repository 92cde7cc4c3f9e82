"""Correlation tables between regions and the lag of motion behind the commanded pulls.

Both work on velocities: optical flow measures how far a region moved between two frames,
so the commanded side is differentiated the same way (pull at frame k minus pull at frame
k − 1) before the two are compared — like quantities, as a cross-correlation needs.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["correlation_matrix", "LagEstimate", "estimate_lag", "frame_velocity"]


def correlation_matrix(x: np.ndarray) -> np.ndarray:
    """Pearson correlation between the columns of ``x``.

    Parameters
    ----------
    x : np.ndarray, shape=(m, k)

    Returns
    -------
    np.ndarray, shape=(k, k)
        ``NaN`` in the rows and columns of a column that does not vary (a region that
        never moves has no defined correlation); 1 on the diagonal otherwise.
    """
    x = np.asarray(x, dtype=float)
    d = x - x.mean(axis=0, keepdims=True)
    norm = np.sqrt((d * d).sum(axis=0))
    # Relative threshold: a column of float noise around a constant is "still".
    scale = np.abs(x).max(axis=0) if len(x) else np.zeros(x.shape[1])
    still = (norm <= 1e-9 * np.maximum(scale, 1.0) * np.sqrt(max(len(x), 1))) | (len(x) < 2)
    safe = np.where(still, 1.0, norm)
    z = d / safe
    c = z.T @ z
    c[still, :] = np.nan
    c[:, still] = np.nan
    return np.clip(c, -1.0, 1.0)


def frame_velocity(values: np.ndarray, fps: float) -> np.ndarray:
    """Per-frame velocity of a sampled quantity, on the same rows as optical flow.

    Parameters
    ----------
    values : np.ndarray, shape=(n,) or (n, k)
        The quantity at frames 0 .. n−1.
    fps : float

    Returns
    -------
    np.ndarray, shape=(n − 1,) or (n − 1, k)
        ``(values[k] − values[k − 1]) × fps``: the velocity at the midpoint of each pair.
    """
    return np.diff(values, axis=0) * fps


@dataclass(frozen=True)
class LagEstimate:
    """How long the motion of a region trails its command.

    Attributes
    ----------
    lag_ms : float
        Positive: the motion comes after the command; to a fraction of a frame.
    r : float
        Correlation at the peak (negative when the region moves against the pull's sign).
    lags_ms : np.ndarray, shape=(2K+1,)
    curve : np.ndarray, shape=(2K+1,)
        Correlation at every whole-frame lag tried.
    at_limit : bool
        The peak is at the largest lag tried: the true lag may be larger.
    """

    lag_ms: float
    r: float
    lags_ms: np.ndarray
    curve: np.ndarray
    at_limit: bool


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    a = a - a.mean()
    b = b - b.mean()
    den = np.sqrt((a * a).sum() * (b * b).sum())
    return float((a * b).sum() / den) if den > 0 else float("nan")


def _shifted(x: np.ndarray, delta: np.ndarray) -> np.ndarray:
    """``x(k + delta)`` for every ``delta`` by band-limited (Fourier) interpolation.

    Returns
    -------
    np.ndarray, shape=(len(delta), len(x))
        Mean-padded to twice the length first, so the wrap-around only touches the ends.
    """
    n = len(x)
    size = 1 << int(np.ceil(np.log2(2 * n)))
    pad = np.full(size, x.mean())
    pad[:n] = x
    spec = np.fft.rfft(pad)
    f = np.fft.rfftfreq(size)
    return np.fft.irfft(spec[None, :] * np.exp(2j * np.pi * f[None, :] * delta[:, None]), n=size)[:, :n]


def _refine(c: np.ndarray, o: np.ndarray, lag: int, sign: float) -> tuple[float, float]:
    """Sub-frame peak of ``corr(c[k], o[k + L])`` near the whole-frame peak ``lag``.

    The observed signal is shifted by fractions of a frame with band-limited interpolation
    and correlated on a 1/20-frame grid; a parabola through the best three points gives the
    last digits. (A parabola through whole-frame values alone is biased by up to a third of
    a frame when the peak is sharp, as velocity peaks of quick mouth motion are.)
    """
    m = len(c)
    deltas = np.linspace(-1.0, 1.0, 41)
    shifted = _shifted(o, deltas)  # shifted[j][k] = o(k + delta_j)
    edge = min(8, m // 8)  # the interpolation's wrap-around reaches the ends only
    lo, hi = max(0, -lag) + edge, min(m, m - lag) - edge
    if hi - lo < 8:
        return float(lag), float("nan")
    a = c[lo:hi] - c[lo:hi].mean()
    b = shifted[:, lo + lag:hi + lag]
    b = b - b.mean(axis=1, keepdims=True)
    den = np.sqrt((a * a).sum() * (b * b).sum(axis=1))
    r = np.where(den > 0, (b @ a) / np.where(den > 0, den, 1.0), np.nan)
    j = int(np.nanargmax(sign * r))
    frac = deltas[j]
    if 0 < j < len(deltas) - 1:
        y0, y1, y2 = sign * r[j - 1], sign * r[j], sign * r[j + 1]
        den2 = y0 - 2 * y1 + y2
        if den2 < 0:
            frac += float(np.clip(0.5 * (y0 - y2) / den2, -0.5, 0.5)) * (deltas[1] - deltas[0])
    return lag + frac, float(r[j])


def estimate_lag(command: np.ndarray, motion: np.ndarray, *, fps: float, max_lag_ms: float = 1000.0) -> LagEstimate | None:
    """Lag of ``motion`` behind ``command`` by normalised cross-correlation.

    For every whole-frame lag L in ±``max_lag_ms``, the Pearson correlation of
    ``command[k]`` with ``motion[k + L]`` over the rows where both exist; the peak of
    ``|r|`` is refined to a fraction of a frame by band-limited interpolation of the
    observed signal (see :func:`_refine`).

    Parameters
    ----------
    command, motion : np.ndarray, shape=(m,)
        Commanded and observed velocity on the same rows.
    fps : float
    max_lag_ms : float

    Returns
    -------
    LagEstimate or None
        None when either signal is constant (nothing to line up).
    """
    c = np.asarray(command, dtype=float)
    o = np.asarray(motion, dtype=float)
    m = len(c)
    if m < 8 or np.ptp(c) <= 0 or np.ptp(o) <= 0:
        return None
    k_max = int(min(np.ceil(max_lag_ms / 1000.0 * fps), m // 2))
    lags = np.arange(-k_max, k_max + 1)
    curve = np.array([
        _pearson(c[: m - L], o[L:]) if L >= 0 else _pearson(c[-L:], o[: m + L]) for L in lags
    ])
    if not np.isfinite(curve).any():
        return None
    mag = np.where(np.isfinite(curve), np.abs(curve), -1.0)
    i = int(np.argmax(mag))
    sign = 1.0 if curve[i] >= 0 else -1.0
    lag_frames, r_peak = float(lags[i]), float(curve[i])
    if 0 < i < len(lags) - 1:
        lag_frames, r_peak = _refine(c, o, int(lags[i]), sign)
    return LagEstimate(
        lag_ms=1000.0 * lag_frames / fps,
        r=r_peak,
        lags_ms=1000.0 * lags / fps,
        curve=curve,
        at_limit=bool(i in (0, len(lags) - 1)) and k_max > 0,
    )
