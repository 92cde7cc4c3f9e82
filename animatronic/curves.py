"""Keyframe curves, sampled on a whole time grid at once.

Each key's easing shapes the segment from that key to the next:

``step``
    hold the key's value until the next key.
``linear``
    straight line.
``smooth``
    cubic Hermite with monotone (Fritsch–Carlson) tangents and flat ends: C1 across
    smooth keys, never overshoots the key values (so it stays within a control's range).
``ease-in`` / ``ease-out``
    quadratic: slow start ``u²`` / slow end ``1 − (1 − u)²``.

Before the first key the curve holds the first value; after the last key, the last value.
"""

from __future__ import annotations

import numpy as np

from animatronic.show.model import EASINGS

__all__ = ["sample_keys", "smooth_tangents", "EASE_CODE"]

EASE_CODE = {name: i for i, name in enumerate(EASINGS)}
_STEP, _LINEAR, _SMOOTH, _IN, _OUT = (EASE_CODE[n] for n in ("step", "linear", "smooth", "ease-in", "ease-out"))


def smooth_tangents(t: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Monotone cubic tangents (value per second) at each key.

    Interior keys use the weighted harmonic mean of the neighbouring slopes (PCHIP), zero
    at local extrema; the first and last keys get a flat tangent.

    Parameters
    ----------
    t, v : np.ndarray, shape=(n,)
        Key times (strictly increasing) and values.

    Returns
    -------
    np.ndarray, shape=(n,)
    """
    n = len(t)
    m = np.zeros(n)
    if n < 3:
        return m
    h = np.diff(t)
    d = np.diff(v) / h
    h0, h1 = h[:-1], h[1:]
    d0, d1 = d[:-1], d[1:]
    w1 = 2 * h1 + h0
    w2 = h1 + 2 * h0
    same = (d0 * d1) > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        hm = (w1 + w2) / (w1 / d0 + w2 / d1)
    m[1:-1] = np.where(same, hm, 0.0)
    return m


def segment_coefficients(t_keys: np.ndarray, v_keys: np.ndarray, ease: np.ndarray) -> np.ndarray:
    """Cubic coefficients of every segment of a keyframe curve.

    Every easing is a cubic in the segment's local time ``u`` in [0, 1): step holds,
    linear is ``u``, ease-in ``u²``, ease-out ``2u − u²``, smooth is cubic Hermite.
    Segment 0 holds the first value before the first key, segment ``n`` the last after it.

    Returns
    -------
    np.ndarray, shape=(4, n_keys + 1)
        ``c0 + c1 u + c2 u² + c3 u³`` per segment.
    """
    nk = len(t_keys)
    c = np.zeros((4, nk + 1))
    c[0, 0] = v_keys[0]
    c[0, 1:] = v_keys
    if nk < 2:
        return c
    v0 = v_keys[:-1]
    dv = np.diff(v_keys)
    e = ease[:-1]
    seg = slice(1, nk)
    lin = e == _LINEAR
    c[1, seg][lin] = dv[lin]
    sel = e == _IN
    c[2, seg][sel] = dv[sel]
    sel = e == _OUT
    c[1, seg][sel] = 2 * dv[sel]
    c[2, seg][sel] = -dv[sel]
    sel = e == _SMOOTH
    if sel.any():
        m = smooth_tangents(t_keys, v_keys)
        h = np.diff(t_keys)
        hm0 = (h * m[:-1])[sel]
        hm1 = (h * m[1:])[sel]
        d = dv[sel]
        c[1, seg][sel] = hm0
        c[2, seg][sel] = 3 * d - 2 * hm0 - hm1
        c[3, seg][sel] = -2 * d + hm0 + hm1
    c[0, seg] = v0
    return c


def sample_keys(t_keys: np.ndarray, v_keys: np.ndarray, ease: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Sample a keyframe curve at times ``t``.

    Parameters
    ----------
    t_keys, v_keys : np.ndarray, shape=(n_keys,)
        Key times (s, strictly increasing) and values.
    ease : np.ndarray, shape=(n_keys,)
        Easing code of each key's outgoing segment (index into ``EASINGS``).
    t : np.ndarray, shape=(n,)
        Times to sample.

    Returns
    -------
    np.ndarray, shape=(n,)
        Curve values; zeros when there are no keys.
    """
    t = np.asarray(t, dtype=float)
    nk = len(t_keys)
    if nk == 0:
        return np.zeros_like(t)
    c = segment_coefficients(np.asarray(t_keys, float), np.asarray(v_keys, float), np.asarray(ease))
    # Segment start times and 1/length; the hold segments have u = 0.
    t0 = np.concatenate(([0.0], t_keys))
    inv = np.zeros(nk + 1)
    if nk > 1:
        inv[1:nk] = 1.0 / np.diff(t_keys)
    if len(t) > 1 and np.all(t[1:] >= t[:-1]):
        # Sorted times (a frame grid): each segment is one contiguous run of frames.
        counts = np.diff(np.concatenate(([0], np.searchsorted(t, t_keys, side="left"), [len(t)])))

        def take(a: np.ndarray) -> np.ndarray:
            return np.repeat(a, counts)
    else:
        idx = np.searchsorted(t_keys, t, side="right")

        def take(a: np.ndarray) -> np.ndarray:
            return a[idx]

    u = (t - take(t0)) * take(inv)
    # Horner on the gathered coefficients.
    out = take(c[3])
    out *= u
    out += take(c[2])
    out *= u
    out += take(c[1])
    out *= u
    out += take(c[0])
    return out
