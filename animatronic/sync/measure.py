"""How well figures agree: frame arrival times from a virtual bus's recording."""

from __future__ import annotations

import numpy as np

__all__ = ["frame_arrivals", "agreement"]


def frame_arrivals(t: np.ndarray, goals: np.ndarray, values: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """Arrival time of each show frame sent, from what a virtual bus recorded.

    Parameters
    ----------
    t, goals : np.ndarray, shape=(m,), (m, k)
        The bus's recording (every goal-position write, ease frames included).
    values : np.ndarray, shape=(n, k)
        The show's frames in bus units.
    frames : np.ndarray of int, shape=(s,)
        Indices of the frames the player sent, in order (its log).

    Returns
    -------
    np.ndarray, shape=(n,)
        Arrival time per show frame; ``nan`` for frames not sent.
    """
    out = np.full(len(values), np.nan)
    if len(frames) == 0:
        return out
    block = values[frames]
    # The show's frames arrive as one consecutive block (the ease-in before, the rest after).
    n = len(block)
    for i in range(len(goals) - n + 1):
        if np.array_equal(goals[i], block[0]) and np.array_equal(goals[i : i + n], block):
            out[frames] = t[i : i + n]
            return out
    raise ValueError("the frames sent were not found in order in the bus's recording")


def agreement(a: np.ndarray, b: np.ndarray) -> dict[str, float]:
    """|arrival b − arrival a| over the frames both sent: count, mean (signed), p50, p99, max (ms)."""
    both = ~np.isnan(a) & ~np.isnan(b)
    d = (b[both] - a[both]) * 1e3
    if not len(d):
        return {"frames": 0, "mean": float("nan"), "p50": float("nan"), "p99": float("nan"), "max": float("nan")}
    ad = np.abs(d)
    return {"frames": int(len(d)), "mean": float(d.mean()), "p50": float(np.percentile(ad, 50)),
            "p99": float(np.percentile(ad, 99)), "max": float(ad.max())}
