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
    if nk == 1:
        return np.full_like(t, float(v_keys[0]))
    idx = np.clip(np.searchsorted(t_keys, t, side="right") - 1, 0, nk - 2)
    t0 = t_keys[idx]
    h = t_keys[idx + 1] - t0
    u = np.clip((t - t0) / h, 0.0, 1.0)
    v0 = v_keys[idx]
    dv = v_keys[idx + 1] - v0
    e = ease[idx]
    out = v0 + dv * u  # linear by default
    sel = e == _STEP
    if sel.any():
        out[sel] = np.where(u[sel] >= 1.0, v0[sel] + dv[sel], v0[sel])
    sel = e == _IN
    if sel.any():
        out[sel] = v0[sel] + dv[sel] * u[sel] ** 2
    sel = e == _OUT
    if sel.any():
        uu = 1.0 - u[sel]
        out[sel] = v0[sel] + dv[sel] * (1.0 - uu * uu)
    sel = e == _SMOOTH
    if sel.any():
        m = smooth_tangents(t_keys, v_keys)
        us, hs = u[sel], h[sel]
        u2 = us * us
        u3 = u2 * us
        h00 = 2 * u3 - 3 * u2 + 1
        h10 = u3 - 2 * u2 + us
        h01 = -2 * u3 + 3 * u2
        h11 = u3 - u2
        i = idx[sel]
        out[sel] = h00 * v_keys[i] + h10 * hs * m[i] + h01 * v_keys[i + 1] + h11 * hs * m[i + 1]
    return out
