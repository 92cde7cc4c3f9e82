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
``bezier``
    a cubic Bézier with handles ``[x1, y1, x2, y2]`` as in CSS ``cubic-bezier``: the
    segment's time and value change run from (0, 0) to (1, 1) through the control points
    (x1, y1) and (x2, y2), with 0 ≤ x ≤ 1 so that time never runs backwards. The value is
    the same cubic (Horner) as the other easings, in the curve parameter ``s`` instead of
    the segment's local time ``u``; ``s`` is found from ``u`` by solving ``x(s) = u``
    (bisection, exact to 1e-7). The curve stays within the convex hull of its control
    points, so handles whose control values lie inside a range never leave it.

Before the first key the curve holds the first value; after the last key, the last value.
"""

from __future__ import annotations

import numpy as np

from animatronic.show.model import EASINGS

__all__ = ["sample_keys", "smooth_tangents", "segment_coefficients", "bezier_parameter", "bezier_extrema", "EASE_CODE",
           "DEFAULT_HANDLES"]

EASE_CODE = {name: i for i, name in enumerate(EASINGS)}
_STEP, _LINEAR, _SMOOTH, _IN, _OUT, _BEZIER = (EASE_CODE[n] for n in ("step", "linear", "smooth", "ease-in", "ease-out", "bezier"))

#: The handles a key gets when it is given the bezier easing (CSS "ease-in-out").
DEFAULT_HANDLES = (0.42, 0.0, 0.58, 1.0)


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


def segment_coefficients(
    t_keys: np.ndarray, v_keys: np.ndarray, ease: np.ndarray, handles: np.ndarray | None = None
) -> np.ndarray:
    """Cubic coefficients of every segment of a keyframe curve.

    Every easing is a cubic in the segment's local time ``u`` in [0, 1): step holds,
    linear is ``u``, ease-in ``u²``, ease-out ``2u − u²``, smooth is cubic Hermite; a
    bezier segment is the cubic of its value in the curve parameter ``s`` (see
    :func:`bezier_parameter`). Segment 0 holds the first value before the first key,
    segment ``n`` the last after it.

    Parameters
    ----------
    handles : np.ndarray, shape=(n_keys, 4), optional
        ``[x1, y1, x2, y2]`` of each bezier key (other rows are ignored).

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
    sel = e == _BEZIER
    if sel.any():
        if handles is None:
            raise ValueError("bezier keys need their handles")
        y1, y2 = handles[:-1, 1][sel], handles[:-1, 3][sel]
        d = dv[sel]
        c[1, seg][sel] = 3 * y1 * d
        c[2, seg][sel] = (3 * y2 - 6 * y1) * d
        c[3, seg][sel] = (1 + 3 * y1 - 3 * y2) * d
    c[0, seg] = v0
    return c


def bezier_parameter(u: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    """The Bézier parameter ``s`` where ``x(s) = u``, for ``x(s)`` through (0, 0), (x1, ·),
    (x2, ·), (1, 1) with x1, x2 in [0, 1] (so ``x`` never decreases).

    Parameters
    ----------
    u, x1, x2 : np.ndarray, shape=(n,)

    Returns
    -------
    np.ndarray, shape=(n,)
    """
    u = np.clip(np.asarray(u, float), 0.0, 1.0)
    a1, a2, a3 = 3 * x1, 3 * x2 - 6 * x1, 1 + 3 * x1 - 3 * x2
    lo = np.zeros_like(u)
    hi = np.ones_like(u)
    for _ in range(24):  # 2^-24 ≈ 6e-8 of the segment
        mid = 0.5 * (lo + hi)
        below = ((a3 * mid + a2) * mid + a1) * mid < u
        lo = np.where(below, mid, lo)
        hi = np.where(below, hi, mid)
    out: np.ndarray = 0.5 * (lo + hi)
    return out


def bezier_extrema(t_keys: np.ndarray, v_keys: np.ndarray, ease: np.ndarray, handles: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Times and values where bezier segments turn (an extreme of the value inside a
    segment, beyond its keys: what a drawing must show besides the keys).

    Returns
    -------
    t, v : np.ndarray, shape=(m,)
        Sorted by time.
    """
    nk = len(t_keys)
    if nk < 2 or handles is None or not (ease[:-1] == _BEZIER).any():
        return np.zeros(0), np.zeros(0)
    j = np.flatnonzero(ease[:-1] == _BEZIER)
    y1, y2 = handles[j, 1], handles[j, 3]
    x1, x2 = handles[j, 0], handles[j, 2]
    # dY/ds = 3 [a s² + b s + c] with Y's cubic 3y1 s + (3y2 − 6y1) s² + (1 + 3y1 − 3y2) s³.
    a = 3 * (1 + 3 * y1 - 3 * y2)
    b = 2 * (3 * y2 - 6 * y1)
    c = 3 * y1
    ts, vs = [], []
    for sign in (-1.0, 1.0):
        with np.errstate(invalid="ignore", divide="ignore"):
            disc = b * b - 4 * a * c
            root = np.where(np.abs(a) > 1e-12, (-b + sign * np.sqrt(disc)) / (2 * a), -c / np.where(b == 0, np.nan, b))
        ok = np.isfinite(root) & (root > 1e-9) & (root < 1 - 1e-9)
        if not ok.any():
            continue
        r = root[ok]
        jj = j[ok]
        xs = ((1 + 3 * x1[ok] - 3 * x2[ok]) * r + (3 * x2[ok] - 6 * x1[ok])) * r * r + 3 * x1[ok] * r
        ys = ((1 + 3 * y1[ok] - 3 * y2[ok]) * r + (3 * y2[ok] - 6 * y1[ok])) * r * r + 3 * y1[ok] * r
        h = t_keys[jj + 1] - t_keys[jj]
        ts.append(t_keys[jj] + xs * h)
        vs.append(v_keys[jj] + ys * (v_keys[jj + 1] - v_keys[jj]))
    if not ts:
        return np.zeros(0), np.zeros(0)
    t_all, v_all = np.concatenate(ts), np.concatenate(vs)
    order = np.argsort(t_all, kind="stable")
    return t_all[order], v_all[order]


def sample_keys(
    t_keys: np.ndarray, v_keys: np.ndarray, ease: np.ndarray, t: np.ndarray, handles: np.ndarray | None = None
) -> np.ndarray:
    """Sample a keyframe curve at times ``t``.

    Parameters
    ----------
    t_keys, v_keys : np.ndarray, shape=(n_keys,)
        Key times (s, strictly increasing) and values.
    ease : np.ndarray, shape=(n_keys,)
        Easing code of each key's outgoing segment (index into ``EASINGS``).
    t : np.ndarray, shape=(n,)
        Times to sample.
    handles : np.ndarray, shape=(n_keys, 4), optional
        ``[x1, y1, x2, y2]`` of the bezier keys (:meth:`Track.key_handles`).

    Returns
    -------
    np.ndarray, shape=(n,)
        Curve values; zeros when there are no keys.
    """
    t = np.asarray(t, dtype=float)
    nk = len(t_keys)
    if nk == 0:
        return np.zeros_like(t)
    ease = np.asarray(ease)
    c = segment_coefficients(np.asarray(t_keys, float), np.asarray(v_keys, float), ease, handles)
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
    if nk > 1 and (ease[:-1] == _BEZIER).any():
        # Bezier segments: the cubic is in the curve parameter s, with x(s) = u.
        code = np.concatenate(([-1], ease[:-1], [-1]))
        hx = np.zeros((2, nk + 1))
        hx[:, 1:nk] = np.asarray(handles)[:-1][:, [0, 2]].T
        bez = take(code) == _BEZIER
        u[bez] = bezier_parameter(u[bez], take(hx[0])[bez], take(hx[1])[bez])
    # Horner on the gathered coefficients.
    out = take(c[3])
    out *= u
    out += take(c[2])
    out *= u
    out += take(c[1])
    out *= u
    out += take(c[0])
    return out
