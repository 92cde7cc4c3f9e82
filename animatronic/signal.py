"""Small signal helpers shared by the renderer and the audio generators.

Whole-array numpy; the two recursions (a rate limiter, an attack/release follower) are
small numba kernels, compiled once and cached on disk (``setup.sh`` compiles them at
install, so the first command after it does not wait for the compiler).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["runs", "paint", "rate_limit", "limit_in_place", "follow", "one_pole", "compile_kernels"]


def runs(mask: np.ndarray) -> np.ndarray:
    """Start and stop (exclusive) indices of every run of True.

    Parameters
    ----------
    mask : np.ndarray of bool, shape=(n,)

    Returns
    -------
    np.ndarray of int, shape=(n_runs, 2)
    """
    m = np.concatenate(([False], np.asarray(mask, dtype=bool), [False]))
    edges = np.flatnonzero(m[1:] != m[:-1])
    return edges.reshape(-1, 2)


def paint(n: int, starts: np.ndarray, ends: np.ndarray) -> np.ndarray:
    """Boolean mask of length ``n`` that is True on ``[starts[k], ends[k])`` for every k."""
    delta = np.zeros(n + 1, np.int64)
    np.add.at(delta, np.clip(starts, 0, n), 1)
    np.add.at(delta, np.clip(ends, 0, n), -1)
    return np.cumsum(delta[:-1]) > 0


def one_pole(ms: float, rate: float) -> float:
    """One-pole smoothing coefficient for a time constant in ms at ``rate`` Hz
    (1 = no smoothing)."""
    return 1.0 if ms <= 0 else 1.0 - math.exp(-1000.0 / (ms * rate))


def rate_limit(x: np.ndarray, max_step: np.ndarray) -> np.ndarray:
    """Limit how fast each column may change per frame.

    Parameters
    ----------
    x : np.ndarray, shape=(n, k)
    max_step : np.ndarray, shape=(k,)
        Largest change per frame (``max speed / rate``).

    Returns
    -------
    np.ndarray, shape=(n, k)
        ``y[0] = x[0]``, ``y[i] = y[i-1] + clip(x[i] - y[i-1], -step, step)``.
    """
    rows = np.ascontiguousarray(np.asarray(x, dtype=float).T)
    step = np.asarray(max_step, dtype=float)
    for j in range(rows.shape[0]):
        limit_in_place(rows[j], float(step[j]))
    return rows.T.copy()


def limit_in_place(y: np.ndarray, step: float) -> None:
    """:func:`rate_limit` of one contiguous float64 row, in place."""
    _kernels()["rate_limit"](y, float(step))


def follow(x: np.ndarray, up: float, down: float) -> np.ndarray:
    """Attack/release smoothing: a one-pole filter whose coefficient is ``up`` while the
    input rises above the output and ``down`` while it falls.

    Parameters
    ----------
    x : np.ndarray, shape=(n,)
    up, down : float
        Coefficients in (0, 1] (see :func:`one_pole`).

    Returns
    -------
    np.ndarray, shape=(n,)
    """
    y: np.ndarray = _kernels()["follow"](np.ascontiguousarray(x, dtype=np.float64), float(up), float(down))
    return y


_KERNELS: dict[str, Any] = {}


def _kernels() -> dict[str, Any]:
    # Recursions cannot be numpy expressions; numba compiles them once (cached on disk)
    # instead of a Python loop over frames. Imported here: numba takes a while to import.
    if not _KERNELS:
        import numba

        @numba.njit(cache=True, nogil=True)
        def limit(y: np.ndarray, step: float) -> None:  # pragma: no cover - compiled
            for i in range(1, y.shape[0]):
                d = y[i] - y[i - 1]
                if d > step:
                    y[i] = y[i - 1] + step
                elif d < -step:
                    y[i] = y[i - 1] - step

        @numba.njit(cache=True, nogil=True)
        def follow_(x: np.ndarray, up: float, down: float) -> np.ndarray:  # pragma: no cover - compiled
            y = np.empty_like(x)
            if len(x) == 0:
                return y
            y[0] = x[0]
            for i in range(1, len(x)):
                a = up if x[i] > y[i - 1] else down
                y[i] = y[i - 1] + a * (x[i] - y[i - 1])
            return y

        _KERNELS.update(rate_limit=limit, follow=follow_)
    return _KERNELS


def compile_kernels() -> None:
    """Run every kernel once, so that numba compiles (and caches) them now."""
    rate_limit(np.zeros((4, 1)), np.ones(1))
    follow(np.zeros(4), 0.5, 0.5)
